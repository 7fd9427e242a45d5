"""WGS-84 Earth model against published constants and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.nav.earth import (
    A_M,
    E2,
    GE_MPS2,
    GP_MPS2,
    RATE_RADPS,
    earth_rate_enu,
    gravity_mps2,
    radii_m,
    schuler_period_s,
)


def test_normal_gravity_published_values():
    # Somigliana's formula reproduces its defining equator and pole values exactly. At 45 deg
    # it gives 9.80619777 m/s^2 with the NIMA TR8350.2 (2000) constants the module uses
    # (hand evaluation: k = b gp / (a ge) - 1, e^2 = f (2 - f)); the 1984 equatorial value
    # 9.7803267714 would give the older 9.8061992. 1e-8 is rounding of the hand value.
    assert float(gravity_mps2(0.0)) == pytest.approx(GE_MPS2, rel=1e-15)
    assert float(gravity_mps2(math.pi / 2)) == pytest.approx(GP_MPS2, rel=1e-15)
    assert float(gravity_mps2(math.radians(45.0))) == pytest.approx(9.80619777, abs=1e-8)
    f = 1.0 / 298.257223563
    assert f * (2.0 - f) == pytest.approx(E2, rel=1e-12)


def test_free_air_gradient():
    # Near the surface dg/dh = -2 g/a (1 + f + m - 2 f sin^2 L): -3.0877e-6 s^-2 at the equator
    # (the textbook -0.3086 mGal/m); 1000 m changes g by ~3.1 mm/s^2, the h^2 term adds
    # 3 g h^2/a^2 = 7e-7 relative: 0.1 % tolerance on the difference.
    dg = float(gravity_mps2(0.0, 1000.0) - gravity_mps2(0.0, 0.0))
    assert dg / 1000.0 == pytest.approx(-3.0877e-6, rel=1e-3)
    # Vectorised over latitude and height.
    assert gravity_mps2(np.zeros((2, 3)), np.ones((2, 3))).shape == (2, 3)


def test_radii_of_curvature():
    # Equator: R_N = a, R_M = a (1 - e^2); pole: both a / sqrt(1 - e^2) = 6,399,593.626 m.
    r_m, r_n = radii_m(0.0)
    assert float(r_n) == pytest.approx(A_M, rel=1e-15)
    assert float(r_m) == pytest.approx(A_M * (1.0 - E2), rel=1e-15)
    r_m, r_n = radii_m(math.pi / 2)
    assert float(r_m) == pytest.approx(6399593.626, abs=1e-3)
    assert float(r_n) == pytest.approx(6399593.626, abs=1e-3)


def test_earth_rate_and_schuler_period():
    # w_ie^n = (0, Omega cos L, Omega sin L); Schuler period 84.4 min (docs/method.md §1).
    lat = math.radians(55.75)
    np.testing.assert_allclose(
        earth_rate_enu(lat), [0.0, RATE_RADPS * math.cos(lat), RATE_RADPS * math.sin(lat)],
        rtol=1e-15)
    assert np.linalg.norm(earth_rate_enu(lat)) == pytest.approx(7.292115e-5, rel=1e-15)
    assert earth_rate_enu(np.zeros(4)).shape == (4, 3)
    assert schuler_period_s(lat, 156.0) / 60.0 == pytest.approx(84.4, abs=0.1)
