"""A still unit bumped into another attitude (issue 29): the axis whose still runs stand in
several attitudes is analysed attitude by attitude, so its Allan variance is the sensor's noise,
not the steps; the other axes stay joined, bit for bit.

The record is made here, white noise only (the truth is then a closed form at every tau): three
still runs of 300 s at 100 Hz, each pair separated by a 3-s bump (a 0.5 m/s^2 push on every
accelerometer axis, far beyond the motion test's 5 mg floor), after each of which the
accelerometer Y reads 3 mg more (a tilt of 0.17 deg about X). 3 mg is 35 times the 1-s block
noise of VRW 0.05 m/s/sqrt(h) (85 ug) and below the motion test's 5 mg, so the seconds after a
bump are still and the step between runs is found by the attitude test alone.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from pipeline.core.units import MPS2_PER_UG
from pipeline.noise.stage import Chunk, NoiseInput, NoiseResult, analyse_input, analyse_span

PERIOD_S = 0.01
RUN_S, BUMP_S = 300.0, 3.0
ARW_RADPSS = 0.02 * np.pi / 180.0 / 60.0
VRW_MPSS = 0.05 / 60.0
STEP_UG = 3000.0
GRAVITY_MPS2 = 9.80665


def _record(seed: int) -> NoiseInput:
    rng = np.random.default_rng(seed)
    run, bump = int(RUN_S / PERIOD_S), int(BUMP_S / PERIOD_S)
    n = 3 * run + 2 * bump
    dtheta = ARW_RADPSS * np.sqrt(PERIOD_S) * rng.standard_normal((n, 3))
    dv = VRW_MPSS * np.sqrt(PERIOD_S) * rng.standard_normal((n, 3))
    dv[:, 2] += GRAVITY_MPS2 * PERIOD_S
    for k in (1, 2):
        start = k * run + (k - 1) * bump
        dv[start:start + bump] += 0.5 * PERIOD_S
        dv[start + bump:, 1] += STEP_UG * MPS2_PER_UG * PERIOD_S

    def chunks() -> Iterator[Chunk]:
        yield Chunk(dtheta, dv, np.arange(n, dtype=np.int64), PERIOD_S)

    return NoiseInput(name="bumped", topic="/imu/data", chunks=chunks)


@pytest.fixture(scope="module", params=[1, 2])
def bumped(request) -> tuple[NoiseInput, NoiseResult]:
    source = _record(request.param)
    return source, analyse_input(source)


def test_only_the_axis_that_steps_is_analysed_by_attitude(bumped) -> None:
    _source, result = bumped
    span = result.span
    assert span.attitudes == (1, 3, 1)
    assert span.attitude_step_ug[1] == pytest.approx(STEP_UG, rel=0.01)
    assert span.split_axes() == (1,)
    assert "Y: each attitude's still seconds analysed alone" in span.summary()


def test_its_allan_deviation_is_the_sensors_not_the_steps(bumped) -> None:
    # White noise: AVAR = VRW^2 / tau at every tau. By attitude, each of the 300-s attitudes
    # gives taus to 82 s (2 tau <= 300 s) where the joined 900 s give 328 s; at each tau the
    # measured deviation lies within 3 of its 68 % half-widths of the truth (a whole curve
    # inside a 68 % band is not to be expected; 3 half-widths is a 0.3 % event per tau). N
    # within 3 % (seeds 1-6: 1.2 % at most, half-widths 0.24-0.44 %). Joined, the steps (3 mg
    # twice over 900 s) put the deviation at 41 s more than 10 times the truth.
    source, result = bumped
    an = result.analysis
    taus = an.allan.taus_s
    adev, lo, hi = an.adev_band("accel", 1)
    truth = VRW_MPSS / np.sqrt(taus)
    held = np.isfinite(adev)
    assert taus[held][-1] == pytest.approx(81.92)
    half = np.where(adev[held] > truth[held], adev[held] - lo[held], hi[held] - adev[held])
    assert np.all(np.abs(adev[held] - truth[held]) <= 3.0 * half)
    assert an.accel[1].white.value == pytest.approx(VRW_MPSS, rel=0.03)
    joined = analyse_span(source, replace(result.span, steps=None))
    at = int(np.argmin(np.abs(taus - 40.96)))
    assert np.sqrt(joined.allan.avar[at, 4]) > 10.0 * truth[at]


def test_the_other_axes_are_the_joined_analysis_bit_for_bit(bumped) -> None:
    source, result = bumped
    joined = analyse_span(source, replace(result.span, steps=None))
    for col in (0, 1, 2, 3, 5):
        np.testing.assert_array_equal(result.analysis.allan.avar[:, col],
                                      joined.allan.avar[:, col])
    assert result.analysis.max_tau_s == joined.max_tau_s
