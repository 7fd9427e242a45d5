"""The science API cannot be called wrong: every parameter after
the leading arrays (or the model / gains it works on) is keyword-only, and results are frozen."""

import inspect

import numpy as np
import pytest

from pipeline.nav import alignment, autogains, calibration, estimators, gains, motion, strapdown
from pipeline.nav import verify as verification

#: function -> how many leading positional parameters it keeps.
LEADING = {
    strapdown.navigate: 2,
    calibration.calibrate: 2,
    calibration.earth_rate_check: 2,
    estimators.direct_estimate: 1,
    estimators.controlled_estimate: 4,
    estimators.traditional_estimate: 2,
    estimators.predict_controlled: 1,
    estimators.LoopErrorModel.__init__: 2,  # self, gains
    verification.verify: 2,
    autogains.choose_gains: 2,
    alignment.level: 1,
    alignment.gyrocompass: 2,
    motion.detect_motion: 2,
    gains.gains_from_loop: 3,  # the loop (omega0, zeta, tau); the site is keyword-only
    gains.loop_from_gains: 1,
    gains.averaging_window_s: 1,
}


@pytest.mark.parametrize("fn", list(LEADING), ids=lambda f: f.__qualname__)
def test_parameters_after_the_arrays_are_keyword_only(fn):
    params = list(inspect.signature(fn).parameters.values())
    keep = LEADING[fn]
    assert [p.kind for p in params[:keep]] == [inspect.Parameter.POSITIONAL_OR_KEYWORD] * keep
    assert all(p.kind == inspect.Parameter.KEYWORD_ONLY for p in params[keep:]), fn.__qualname__


def test_a_positional_call_is_refused():
    z = np.zeros((100, 3))
    with pytest.raises(TypeError):
        strapdown.navigate(z, z, 0.01, 0.9, 0.0, 0.0, np.eye(3), 0.0, np.zeros(3))


@pytest.mark.parametrize("cls", [estimators.BiasEstimate, estimators.ControlledPrediction,
                                 calibration.Calibration, strapdown.NavResult,
                                 verification.Verification, verification.FreeErrors,
                                 verification.FreeErrorRatios, motion.MotionReport,
                                 autogains.AutoGains], ids=lambda c: c.__name__)
def test_results_are_frozen(cls):
    # a stage that wants another window or offset builds a new value (dataclasses.replace)
    assert cls.__dataclass_params__.frozen
