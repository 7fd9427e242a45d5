"""Unit conversions: every conversion constant of the project, written once.

Naming scheme: ``X_PER_Y`` is how many X one Y holds, so a value in Y times ``X_PER_Y`` is
in X, and a value in X divided by it is in Y: ``bias_dph = bias_radps * DPH_PER_RADPS``,
``bias_radps = bias_dph / DPH_PER_RADPS``. The unit abbreviations are the name suffixes of
the package docstring (:mod:`pipeline`): ``RAD``, ``DEG``, ``ARCSEC``, ``RADPS`` (rad/s),
``DPH`` (deg/h), ``DPSH`` (deg/sqrt(h)), ``RADPSS`` (rad/sqrt(s)), ``MPSH`` (m/s/sqrt(h)),
``MPSS`` (m/s/sqrt(s)), ``MPS2`` (m/s^2), ``UG`` (micro-g), ``UGPG2`` (micro-g/g^2),
``S2PM`` (s^2/m), ``G`` (standard gravity), ``S``, ``H``, ``US``, ``NS``; ``SQRTS_PER_SQRTH``
is 60 (sqrt(1 h) = 60 sqrt(1 s)).

Each constant keeps the exact expression the modules used before it moved here, so that
converted numbers stay bit for bit what they were. Pure Python: this module imports nothing
of MCAP, Rerun or the CLI (the science core :mod:`pipeline.nav` imports it).
"""

from __future__ import annotations

import math

# --- time ----------------------------------------------------------------------------------------

S_PER_H = 3600.0
S_PER_DAY = 86_400
SQRTS_PER_SQRTH = 60.0
NS_PER_S = 1_000_000_000
NS_PER_US = 1000
S_PER_NS = 1e-9
S_PER_US = 1e-6


def samples_in(duration_s: float, period_s: float) -> int:
    """The whole number of samples of ``period_s`` [s] nearest ``duration_s`` [s], a half
    rounded up: the one conversion of a duration to samples (blocks, seconds, windows).

    A duration can be a whole and a half samples: 0.1 s at 75 Hz is 7.5. Python's ``round``
    would take the even neighbour of an exact half, and either neighbour of a half that the
    period's measurement moved: a period from a record's clock is exact to 1 us over the
    record's length (75 Hz over 240 s: 13,333.33335 us, so 0.1 s is 7.49999999 samples).
    Here a half within 1e-3 samples goes up, far more than any such shift, so every stage
    counts the same samples for the same seconds. Other durations give ``round``'s answer.
    """
    x = duration_s / period_s
    return int(math.floor(x + 0.5 + 1e-3))


# --- angles and angular rates --------------------------------------------------------------------

DEG_PER_RAD = 180.0 / math.pi
RAD_PER_DEG = math.pi / 180.0
ARCSEC_PER_RAD = 180.0 * 3600.0 / math.pi
RAD_PER_ARCSEC = math.pi / (180.0 * 3600.0)
DPH_PER_RADPS = DEG_PER_RAD * S_PER_H
ARCMIN_PER_DEG = 60.0

# --- noise densities -----------------------------------------------------------------------------

#: deg/sqrt(h) -> rad/sqrt(s): deg -> rad, and sqrt(h) = 60 sqrt(s).
RADPSS_PER_DPSH = RAD_PER_DEG / SQRTS_PER_SQRTH
#: m/s/sqrt(h) -> m/s/sqrt(s).
MPSS_PER_MPSH = 1.0 / SQRTS_PER_SQRTH

# --- specific force ------------------------------------------------------------------------------

#: Standard gravity g0 [m/s^2]: the micro-g of accelerometer biases is 1e-6 g0.
STANDARD_GRAVITY_MPS2 = 9.80665
#: micro-g in m/s^2 (standard gravity convention for accelerometer biases).
MPS2_PER_UG = 9.80665e-6
UG_PER_MPS2 = 1e6 / STANDARD_GRAVITY_MPS2
#: micro-g in g (of whatever gravity the source scales with, e.g. PSINS' local g).
G_PER_UG = 1e-6
#: The accelerometers' quadratic term: micro-g per g^2 (standard gravity) in one s^2/m, i.e.
#: in one 1/(m/s^2) (``k_ugpg2 = k_s2pm * UGPG2_PER_S2PM``).
UGPG2_PER_S2PM = STANDARD_GRAVITY_MPS2**2 / MPS2_PER_UG

# --- dimensionless -------------------------------------------------------------------------------

#: A part per million as a ratio (scale factors).
RATIO_PER_PPM = 1e-6
