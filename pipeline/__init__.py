"""Factory calibration of a stationary strapdown INS: dumps -> MCAP -> gyro biases -> Rerun.

Conventions (written once here; every module refers to them):

Frames
    n   navigation frame, ENU: x East, y North, z Up.
    b   body frame of the unit's case, RFU: X right, Y forward (longitudinal axis), Z up.
    ``C`` / ``C_b_n`` is the direction-cosine matrix C_b^n with v^n = C v^b,
    ``C = R3(-H) R1(pitch) R2(roll)``: heading H clockwise from true north, pitch nose up,
    roll right side down (docs/method.md §1; the paper's eq. 6 prints its transpose).
    Users with NED/FRD map with x_FRD = Y, y_FRD = X, z_FRD = -Z.

Errors
    Gyro error beta^b = measured - true [rad/s]; its ENU projection eps = C beta^b.
    Attitude error Phi: C_hat = (I - [Phi x]) C; for a level unit Phi_U = H_hat - H.
    Velocity error = computed velocity, since the true velocity is zero.

Units
    SI inside (rad, rad/s, m, m/s, m/s^2, s). Degrees, deg/h (``_dph``), deg/sqrt(h)
    (``_dpsh``), m/s/sqrt(h) (``_mpsh``), micro-g (``_ug``) only at the edges, always with the
    unit in the name. Every conversion constant is in :mod:`pipeline.core.units` (``X_PER_Y``).

Names
    Modes, methods, topics, record and entity names, fault kinds, log levels, status bits and
    sync bytes: :mod:`pipeline.core.vocabulary`, written once there.

Words (one meaning each)
    *record*: the samples of one recording (``ImuRecord``; in an archive, its ``/imu/data``).
    *metadata*: an archive's named string maps (MCAP Metadata records such as ``noise``),
    written and read only through :mod:`pipeline.archive.metadata`. *source*: the input file a
    record came from (its name, form and sha256). *dump*: a unit's own raw file. *report*: the
    calibration certificate that ``pipeline report`` makes; *summary*: the tables a command
    prints. *page*: an HTML page; memory pages appear only in :mod:`pipeline.cli.memory`.
    *blocks*: consecutive slices of a record read in passes (:mod:`pipeline.nav.blocks`).

Docstrings
    Google style: a summary line; what the function does, in which frame and unit, and briefly
    why; ``Args:``, ``Returns:`` and ``Raises:`` where they help. Measured figures live in
    ``benchmarks/README.md`` and ``docs/``; a docstring points there.

Arrays
    Time along axis 0 of per-sample arrays: increments ``(N, 3)``; a leading batch axis B
    carries configurations run together: attitudes ``(B, M, 3, 3)``, velocities ``(B, M, 2)``.

Time
    ``time_s`` is the end of a sample interval in seconds of unit time (since power-on);
    record time is ``time_s - time_s[0] + period_s`` (0 at the start of the first interval).
"""

__version__ = "0.1.0"

# Before any kernel is defined: a read-only install still caches them, or compiles them
# without a cache, instead of raising at import (pipeline/core/jitcache.py).
from pipeline.core.jitcache import choose_numba_cache as _choose_numba_cache  # noqa: E402

_choose_numba_cache()
