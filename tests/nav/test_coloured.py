"""The 1 sigma budget: closed-form floors and the Monte Carlo machinery of coloured terms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.nav.coloured import (
    attitude_floors,
    coloured_realisations,
    flicker_rate,
    sigma_budget,
)
from pipeline.nav.earth import RATE_RADPS
from pipeline.nav.rotations import dcm_from_euler
from pipeline.units import DPH_PER_RADPS


def test_heading_floor_is_earth_rate_cos_lat_per_radian_on_the_east_axis() -> None:
    # Issue 13: about 0.22 deg/h per degree at 34 deg. Heading 0: body X points east, so the
    # whole floor is on X; heading 90: body Y points east and carries it.
    lat = math.radians(34.0)
    expected = RATE_RADPS * math.cos(lat) * math.radians(1.0) * DPH_PER_RADPS
    assert expected == pytest.approx(0.2176, abs=1e-4)
    f0 = attitude_floors(dcm_from_euler(0.0, 0.0, 0.0), lat, math.radians(1.0), 0.0)
    np.testing.assert_allclose(f0["heading_reference"] * DPH_PER_RADPS, [expected, 0, 0],
                               atol=1e-12)
    f90 = attitude_floors(dcm_from_euler(math.radians(90.0), 0.0, 0.0), lat,
                          math.radians(1.0), 0.0)
    np.testing.assert_allclose(f90["heading_reference"] * DPH_PER_RADPS, [0, expected, 0],
                               atol=1e-12)


def test_levelling_floor_is_earth_rate_times_bias_over_g() -> None:
    # A level error Phi = b / g moves the subtracted Earth rate by W sin L Phi on the
    # horizontal axes and W cos L Phi on the vertical one.
    lat = math.radians(55.75)
    tilt = 100e-6 * 9.80665 / 9.81
    f = attitude_floors(np.eye(3), lat, 0.0, tilt)["levelling"]
    w = RATE_RADPS
    np.testing.assert_allclose(f, [w * math.sin(lat) * tilt, w * math.sin(lat) * tilt,
                                   w * math.cos(lat) * tilt], rtol=1e-12)


def test_budget_total_is_the_root_sum_of_squares_and_names_the_dominant() -> None:
    b = sigma_budget(np.array([0.03, 0.03, 0.03]), {"rate_random_walk": [0.04, 0.01, 0.0]},
                     {"heading_reference": np.array([0.0, 0.0, 0.1]) / DPH_PER_RADPS})
    np.testing.assert_allclose(b.total_dph, [0.05, math.hypot(0.03, 0.01), math.hypot(0.03, 0.1)])
    assert b.dominant == ["rate_random_walk", "white", "heading_reference"]


def test_flicker_floor_of_the_gauss_markov_sum() -> None:
    # The sum of Gauss-Markov processes has the flicker Allan floor (2 ln 2 / pi) B^2 inside
    # its band: checked on the mean Allan variance at tau = 32 s of 40 realisations (1 s grid,
    # poles 1 s .. 4096 s); 10 % covers the scatter (~5 %) and the ripple of the sum.
    rng = np.random.default_rng(3)
    b = 1e-6
    x = flicker_rate(rng, 8192, 1.0, b, 1.0, 4096.0, leading=(40,))
    m = 32
    means = x[:, : (8192 // m) * m].reshape(40, -1, m, 3).mean(axis=2)
    avar = 0.5 * np.mean(np.diff(means, axis=1) ** 2)
    assert avar == pytest.approx(2 * math.log(2) / math.pi * b * b, rel=0.10)


def test_rate_random_walk_realisations_grow_as_k_sqrt_t() -> None:
    reals = coloured_realisations(np.random.default_rng(1), 2000, 400, 1.0, np.zeros(3),
                                  np.full(3, 2e-7))
    assert set(reals) == {"rate_random_walk"}
    # std after t = K sqrt(t); 2000 realisations: 1.6 % scatter, 6 % is ~4 sigma.
    np.testing.assert_allclose(reals["rate_random_walk"][:, -1].std(axis=0),
                               2e-7 * math.sqrt(400.0), rtol=0.06)
