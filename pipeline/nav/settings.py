"""The settings of one calibration (:func:`pipeline.nav.calibration.calibrate`): spans, loop,
passes and budgets, as one value instead of a list of scalars.

Conventions: package docstring (:mod:`pipeline`); spans in seconds, record seconds where named.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.nav.gains import LoopGains

#: 1 sigma of an accelerometer bias per axis the levelling is assumed to carry [micro-g] when
#: nothing better is known (a navigation-grade residual after a multi-position calibration).
ACCEL_BIAS_SIGMA_UG = 100.0


@dataclass(frozen=True)
class CalibrationSettings:
    """How :func:`pipeline.nav.calibration.calibrate` treats a record.

    align_s: levelling span at the start [s]; control_s: control duration after alignment [s]
    (None: the whole record); gains: the loop (None: chosen by
    :func:`pipeline.nav.autogains.choose_gains` from the record's noise); traditional_passes:
    Gauss-Newton passes of the traditional fit; window_start_s: start of the controlled
    averaging window [record s] (None: the predicted-error optimum); direct_window_s: the direct
    mean's window [record s] (None: the control span); block_s: the span of each quiet flag
    given with the record [s] (:func:`pipeline.nav.motion.detect_motion`);
    accel_bias_sigma_ug: 1 sigma of an accelerometer bias per axis the levelling carries
    [micro-g], a term of every sigma budget (:mod:`pipeline.nav.coloured`).
    """

    align_s: float = 60.0
    control_s: float | None = 60.0
    gains: LoopGains | None = None
    traditional_passes: int = 3
    window_start_s: float | None = None
    direct_window_s: tuple[float, float] | None = None
    block_s: float = 1.0
    accel_bias_sigma_ug: float = ACCEL_BIAS_SIGMA_UG
