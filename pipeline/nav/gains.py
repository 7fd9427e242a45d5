"""Gains of the controlled (balanced) mode and the loop they make (docs/method.md §2 step 4, §4).

Control law (ENU): w_c = (-K2 V_N, +K2 V_E, -K3 (H_hat - H_ref)) added to the navigation-frame
rate, and -K1 V added to the horizontal velocity derivative. The horizontal error dynamics are
then a damped oscillator

    omega0 = sqrt(g (K2 + 1/R)),   zeta = K1 / (2 omega0),   heading time constant tau = 1/K3,

and the gains follow from (omega0, zeta, tau) as K2 = omega0^2/g - 1/R, K1 = 2 zeta omega0,
K3 = 1/tau (PSINS ``gcctrl`` style: derived, never typed in by hand). K1 in 1/s, K2 in 1/m
(rad/s of control rate per m/s of velocity), K3 in 1/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.core.units import STANDARD_GRAVITY_MPS2
from pipeline.nav.earth import gravity_mps2, radii_m

#: Nominal gravity [m/s^2] and Earth radius [m] used by the latitude-free properties of
#: :class:`LoopGains` (the exact values at a site come from :func:`loop_from_gains`).
NOMINAL_G_MPS2 = STANDARD_GRAVITY_MPS2
NOMINAL_R_M = 6371000.0
#: Settled means the slowest mode has decayed by this factor (docs/method.md §3: ln(1e4)).
SETTLE_FACTOR = 1e4


@dataclass(frozen=True)
class LoopGains:
    """Control gains K1 [1/s], K2 [1/m], K3 [1/s]; all zero is the free mode.

    The properties use nominal g and R (:data:`NOMINAL_G_MPS2`, :data:`NOMINAL_R_M`); they
    differ from the site values of :func:`loop_from_gains` by well under 1 %.
    """

    k1_per_s: float
    k2_per_m: float
    k3_per_s: float

    @property
    def is_free(self) -> bool:
        """True when every gain is zero (free-inertial mode)."""
        return self.k1_per_s == 0.0 and self.k2_per_m == 0.0 and self.k3_per_s == 0.0

    @property
    def omega0_radps(self) -> float:
        """Natural frequency sqrt(g (K2 + 1/R)) [rad/s] (the Schuler frequency when K2 = 0)."""
        return math.sqrt(NOMINAL_G_MPS2 * (self.k2_per_m + 1.0 / NOMINAL_R_M))

    @property
    def zeta(self) -> float:
        """Damping ratio K1 / (2 omega0) [-]."""
        return self.k1_per_s / (2.0 * self.omega0_radps)

    @property
    def tau_s(self) -> float:
        """Heading time constant 1/K3 [s] (inf when K3 = 0)."""
        return math.inf if self.k3_per_s == 0.0 else 1.0 / self.k3_per_s

    @property
    def settle_s(self) -> float:
        """Time for the slowest loop mode to decay by 1e4: ln(1e4) / min(zeta omega0, K3) [s].

        The horizontal decay rate is zeta omega0 = K1/2 up to critical damping; past it
        (zeta > 1) the slow real root omega0 (zeta - sqrt(zeta^2 - 1)) is used. inf if any
        loop is undamped.
        """
        return settle_time_s(self.omega0_radps, self.zeta, self.k3_per_s)

    def as_array(self) -> np.ndarray:
        """(3,) [K1 1/s, K2 1/m, K3 1/s], the row :func:`pipeline.nav.strapdown.navigate` takes."""
        return np.array([self.k1_per_s, self.k2_per_m, self.k3_per_s])


#: docs/method.md §4 defaults: omega0 0.20 rad/s (31 s period), zeta 1.0, tau 5 s, settled in 46 s.
DEFAULT_GAINS = LoopGains(0.40, 4.1e-3, 0.20)
#: Free-inertial mode.
FREE = LoopGains(0.0, 0.0, 0.0)


def settle_time_s(omega0_radps: float, zeta: float, k3_per_s: float) -> float:
    """ln(1e4) / (slowest decay rate) [s] of the horizontal loop and the heading loop."""
    if zeta <= 1.0:
        horizontal = zeta * omega0_radps
    else:
        horizontal = omega0_radps * (zeta - math.sqrt(zeta * zeta - 1.0))
    rate = min(horizontal, k3_per_s)
    return math.inf if rate <= 0.0 else math.log(SETTLE_FACTOR) / rate


def _site_g_r(lat_rad: float, height_m: float) -> tuple[float, float]:
    """Gravity [m/s^2] and geometric-mean radius plus height [m] at a site."""
    r_m, r_n = radii_m(lat_rad)
    return float(gravity_mps2(lat_rad, height_m)), float(np.sqrt(r_m * r_n)) + height_m


def gains_from_loop(omega0_radps: float, zeta: float, tau_s: float, *, lat_rad: float,
                    height_m: float) -> LoopGains:
    """Gains from the loop's natural frequency [rad/s], damping [-] and heading tau [s].

    K2 = omega0^2/g - 1/R, K1 = 2 zeta omega0, K3 = 1/tau (docs/method.md §4), with g and R at the
    site (latitude [rad], height [m]). Raises PipelineError for a loop slower than Schuler
    (K2 would be negative), a negative damping or a non-positive tau.
    """
    g, r = _site_g_r(lat_rad, height_m)
    if not (math.isfinite(omega0_radps) and omega0_radps ** 2 / g > 1.0 / r):
        raise PipelineError(
            f"gains: omega0_radps={omega0_radps!r}: expected a natural frequency above the "
            f"Schuler frequency {math.sqrt(g / r):.3e} rad/s"
        )
    if not (math.isfinite(zeta) and zeta >= 0.0):
        raise PipelineError(f"gains: zeta={zeta!r}: expected a damping ratio >= 0")
    if not tau_s > 0.0:
        raise PipelineError(f"gains: tau_s={tau_s!r}: expected a heading time constant > 0 s")
    return LoopGains(
        k1_per_s=2.0 * zeta * omega0_radps,
        k2_per_m=omega0_radps ** 2 / g - 1.0 / r,
        k3_per_s=0.0 if math.isinf(tau_s) else 1.0 / tau_s,
    )


def loop_from_gains(gains: LoopGains, *, lat_rad: float,
                    height_m: float) -> tuple[float, float, float]:
    """(omega0 [rad/s], zeta [-], tau [s]) of ``gains`` at the site, inverse of gains_from_loop."""
    g, r = _site_g_r(lat_rad, height_m)
    omega0 = math.sqrt(g * (gains.k2_per_m + 1.0 / r))
    zeta = gains.k1_per_s / (2.0 * omega0)
    tau = math.inf if gains.k3_per_s == 0.0 else 1.0 / gains.k3_per_s
    return omega0, zeta, tau


def averaging_window_s(gains: LoopGains, *, control_start_s: float,
                       control_end_s: float) -> tuple[float, float]:
    """(start, end) [s] of the averaging window: from settled (start + settle_s) to control end.

    Raises PipelineError when the control span is not longer than the settling time.
    """
    start = control_start_s + gains.settle_s
    if not start < control_end_s:
        raise PipelineError(
            f"gains: control span {control_start_s:g}..{control_end_s:g} s: expected it longer "
            f"than the settling time {gains.settle_s:.1f} s of K=({gains.k1_per_s:g}, "
            f"{gains.k2_per_m:g}, {gains.k3_per_s:g})"
        )
    return start, control_end_s


def stack_gains(gains: list[LoopGains] | tuple[LoopGains, ...]) -> np.ndarray:
    """(B, 3) gain rows for the batch axis of the navigator."""
    return np.stack([g.as_array() for g in gains]) if gains else np.zeros((0, 3))
