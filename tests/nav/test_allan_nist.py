"""The Allan deviation against published numbers, not only against allantools.

NIST Special Publication 1065, *Handbook of Frequency Stability Analysis* (W. J. Riley, 2008),
§12 "Test data sets" (Tables 31 and 32, pp. 107-108), gives for two data sets the deviations
that Stable32 and other tools agree on, to 7 significant digits:

* the NBS14 10-point set, fractional frequency data 892, 809, 823, 798, 671, 644, 883, 903, 677
  (tau0 = 1): overlapping ADEV 91.22945 at tau = 1 and 85.95287 at tau = 2;
* the 1000-point set made by the minimal-standard generator n[i+1] = 16807 n[i] mod
  (2^31 - 1), n[0] = 1234567890, frequency data n / (2^31 - 1): ADEV and overlapping ADEV
  0.2922319 at tau = 1 (the publication's other taus, 10 and 100, are not octaves: this
  estimator works at tau = 2^k tau0).

Frequency data y with tau0 = 1 s are the increments of a rate of y per second: fed as
increments at a 1 s period, :func:`allan_variance` must give these numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.nav.allan import allan_variance

NBS14_FREQUENCY = [892.0, 809.0, 823.0, 798.0, 671.0, 644.0, 883.0, 903.0, 677.0]
NBS14_OADEV = {1: 91.22945, 2: 85.95287}
NBS14_1000_OADEV_TAU1 = 2.922319e-01
PUBLISHED_DIGITS = 1e-6  # 7 significant digits: half a unit in the last is 5e-7 relative


def _nbs14_1000() -> np.ndarray:
    n = np.empty(1000)
    state = 1234567890
    for i in range(1000):
        n[i] = state
        state = (16807 * state) % 2147483647
    return n / 2147483647.0


@pytest.mark.parametrize("overlap", [None, 64])
def test_the_nbs14_10_point_set(overlap: int | None) -> None:
    av = allan_variance(np.array(NBS14_FREQUENCY), period_s=1.0, overlap=overlap)
    for m, published in NBS14_OADEV.items():
        i = int(np.flatnonzero(av.m == m)[0])
        assert av.adev[i, 0] == pytest.approx(published, rel=PUBLISHED_DIGITS)


def test_the_1000_point_set_at_tau0() -> None:
    av = allan_variance(_nbs14_1000(), period_s=1.0)
    assert av.taus_s[0] == 1.0
    assert av.adev[0, 0] == pytest.approx(NBS14_1000_OADEV_TAU1, rel=PUBLISHED_DIGITS)
