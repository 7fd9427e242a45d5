"""Automatic gains: the (omega0, zeta, tau) and window that minimise the predicted error.

For the record's own white-noise levels (ARW, VRW), the control duration asked for, and a
guess of the bias (the direct average), every loop on a grid over the usable range of
docs/method.md §4 (omega0 0.1-0.5 rad/s, zeta 0.7-1.0, heading tau 2-20 s) is scored by the linear
loop error model (:class:`pipeline.nav.estimators.LoopErrorModel`): its best window start and
the predicted 1 sigma from noise plus the residual transient. The loop with the smallest sum
over axes of sigma^2 + transient^2 wins; the prediction is reported beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core import timing
from pipeline.nav.estimators import ControlledPrediction, LoopErrorModel, predict_controlled
from pipeline.nav.gains import LoopGains, gains_from_loop

OMEGA0_GRID_RADPS = np.linspace(0.1, 0.5, 9)
ZETA_GRID = (0.7, 0.85, 1.0)
TAU_GRID_S = (2.0, 3.5, 5.0, 8.0, 12.0, 20.0)


@dataclass(frozen=True)
class AutoGains:
    """The chosen loop: gains, (omega0 [rad/s], zeta, tau [s]) and its prediction."""

    gains: LoopGains
    omega0_radps: float
    zeta: float
    tau_s: float
    prediction: ControlledPrediction


@timing.timed("estimators")
def choose_gains(arw_radpss: np.ndarray, vrw_mpss: np.ndarray, *, lat_rad: float,
                 height_m: float, c_ref: np.ndarray, control_s: float,
                 bias_guess_radps: np.ndarray, tilt0_sigma_rad: float = 0.0) -> AutoGains:
    """Grid search of the loop (module docstring) for a control run of ``control_s`` seconds
    starting at the aligned state; biases body [rad/s], noise densities body per axis."""
    best: AutoGains | None = None
    best_cost = np.inf
    for om in OMEGA0_GRID_RADPS:
        for zeta in ZETA_GRID:
            for tau in TAU_GRID_S:
                g = gains_from_loop(float(om), zeta, tau, lat_rad=lat_rad, height_m=height_m)
                model = LoopErrorModel(g.as_array(), lat_rad=lat_rad, height_m=height_m,
                                       c_ref=c_ref, arw_radpss=arw_radpss, vrw_mpss=vrw_mpss,
                                       tilt0_sigma_rad=tilt0_sigma_rad)
                pred = predict_controlled(model, control_nav_s=(0.0, control_s),
                                          bias_guess_radps=bias_guess_radps)
                cost = float(np.sum(pred.total_dph**2))
                if cost < best_cost:
                    best_cost = cost
                    best = AutoGains(g, float(om), zeta, tau, pred)
    assert best is not None
    return best
