"""Verification: compensate a record with bias estimates, re-run free mode, score the errors.

The paper's check ("more than tenfold"): free-inertial errors of the record (or of an
independent record of the same unit, better) before and after removing the estimated gyro
biases. Speed error |V_EN| [m/s], heading error |H_hat - H_ref| [deg] and position error (the
horizontal distance travelled by the computed position [m]), all maxima over the record.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core import timing
from pipeline.core.site import Position
from pipeline.core.units import DPH_PER_RADPS
from pipeline.nav.blocks import ImuBlocks, as_blocks
from pipeline.nav.earth import radii_m
from pipeline.nav.rotations import attitude_error
from pipeline.nav.strapdown import NavConfig, Navigator


@dataclass(frozen=True)
class FreeErrors:
    """Maxima over a free-mode run: speed [m/s], heading [deg], position [m]."""

    max_speed_mps: float
    max_heading_deg: float
    max_position_m: float


@dataclass(frozen=True)
class FreeErrorRatios:
    """Dimensionless ratios before / after of the :class:`FreeErrors` maxima (> 1: the
    compensation helped)."""

    speed: float
    heading: float
    position: float


@dataclass(frozen=True)
class Verification:
    """Free-mode errors before (no compensation) and after each estimate, and their ratios.

    after and ratio are keyed by method; ratio = before / after per quantity (speed, heading,
    position), > 1 means the estimate helped. duration_s: the free run's length [s].
    """

    before: FreeErrors
    after: dict[str, FreeErrors]
    ratio: dict[str, FreeErrorRatios]
    duration_s: float


@timing.timed("verification")
def verify(dtheta_rad: np.ndarray | ImuBlocks, dv_mps: np.ndarray | None, *, period_s: float,
           position: Position, c_ref: np.ndarray, heading_ref_rad: float,
           estimates_dph: dict[str, np.ndarray], decimation: int = 10,
           chunk_samples: int = 1 << 18) -> Verification:
    """Run free mode over (dtheta_rad, dv_mps) (N, 3), the record after its alignment, from
    c_ref at ``position``, without and with each estimate (body deg/h) removed, in one batched
    navigator run fed ``chunk_samples`` at a time (or the blocks of ``dtheta_rad`` when it is a
    :class:`pipeline.nav.blocks.ImuBlocks`, ``dv_mps`` None); maxima over its outputs every
    ``decimation`` samples."""
    source = as_blocks(dtheta_rad, dv_mps, period_s, chunk_samples)
    names = list(estimates_dph)
    gb = np.zeros((1 + len(names), 3))
    for i, name in enumerate(names):
        gb[i + 1] = np.asarray(estimates_dph[name], float) / DPH_PER_RADPS
    n_b = len(gb)
    # Maxima taken chunk by chunk as the navigator runs (exact: a maximum does not depend on
    # the split), so memory is one chunk's outputs whatever the record's length.
    nav = Navigator(period_s, position, c_ref, heading_ref_rad,
                    NavConfig(np.zeros((n_b, 3)), gyro_bias_radps=gb, decimation=decimation))
    lat_rad, lon_rad, height_m = position.lat_rad, position.lon_rad, position.height_m
    r_m, r_n = (float(r) + height_m for r in radii_m(lat_rad))
    speed = np.zeros(n_b)
    head = np.zeros(n_b)
    pos = np.zeros(n_b)
    n_used = source.n_samples // decimation * decimation
    for dth, dv in source.blocks(0, n_used):
        out = nav.feed(dth, dv)
        if out.c_b_n.shape[1] == 0:
            continue
        speed = np.maximum(speed, np.linalg.norm(out.velocity_enu_mps, axis=-1).max(axis=1))
        # (x * 180) / pi, not x * DEG_PER_RAD: the recorded maxima stay bit for bit what
        # they were
        head = np.maximum(head, np.abs(attitude_error(out.c_b_n, c_ref)[..., 2]).max(axis=1)
                          * 180.0 / np.pi)
        north = (out.lat_rad - lat_rad) * r_m
        east = (out.lon_rad - lon_rad) * r_n * np.cos(lat_rad)
        pos = np.maximum(pos, np.hypot(north, east).max(axis=1))
    errs = [FreeErrors(float(speed[i]), float(head[i]), float(pos[i])) for i in range(n_b)]
    before = errs[0]
    after = {name: errs[i + 1] for i, name in enumerate(names)}

    def ratio(a: FreeErrors) -> FreeErrorRatios:
        return FreeErrorRatios(before.max_speed_mps / max(a.max_speed_mps, 1e-300),
                               before.max_heading_deg / max(a.max_heading_deg, 1e-300),
                               before.max_position_m / max(a.max_position_m, 1e-300))

    return Verification(before=before, after=after,
                        ratio={k: ratio(v) for k, v in after.items()},
                        duration_s=float(n_used * period_s))
