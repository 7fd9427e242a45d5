"""The Allan accumulator against allantools (the independent implementation) and its EDF."""

from __future__ import annotations

import allantools
import numpy as np
import pytest
from allantools import ci

from pipeline.core.errors import PipelineError
from pipeline.nav.allan import AllanAccumulator, allan_variance, edf_oadev, octave_max_m

PERIOD_S = 0.01


def _data(n: int = 20_001) -> np.ndarray:
    """White rate noise plus a random walk and a large constant (Earth rate, gravity)."""
    rng = np.random.default_rng(1)
    x = rng.standard_normal((n, 2)) * 1e-3 + np.array([5e-2, -3e-2])
    x[:, 1] += np.cumsum(rng.standard_normal(n)) * 1e-5
    return x


def test_fully_overlapping_equals_allantools_oadev() -> None:
    # allantools takes the rate (increment / period) as "freq" data; 1e-10 relative is the
    # float error of its own cumulative sum of 20,000 samples with a constant part (~1e-11
    # observed), far below any statistical effect (the EDF at the longest tau is ~1).
    x = _data()
    av = allan_variance(x, period_s=PERIOD_S, overlap=None)
    assert len(av.taus_s) == 14  # m = 1 .. 8192 <= N/2
    for j in range(2):
        taus, ad, _, ns = allantools.oadev(x[:, j] / PERIOD_S, rate=1 / PERIOD_S,
                                           data_type="freq", taus=av.taus_s)
        np.testing.assert_allclose(taus, av.taus_s, rtol=1e-12)
        np.testing.assert_allclose(av.adev[:, j], ad, rtol=1e-10)
        np.testing.assert_array_equal(ns, av.count)


@pytest.mark.parametrize("overlap", [64, 4])
def test_strided_taus_equal_allantools_at_the_same_stride(overlap: int) -> None:
    # Above m = overlap the estimator strides by m / overlap; allantools' calc_adev_phase takes
    # the stride as an argument, so each tau is checked exactly, count of positions included.
    x = _data()
    av = allan_variance(x, period_s=PERIOD_S, overlap=overlap)
    assert np.all(av.stride[av.m > overlap] == av.m[av.m > overlap] // overlap)
    for j in range(2):
        phase = np.concatenate([[0.0], np.cumsum(x[:, j])])  # angle: rate x time
        for i, (m, s) in enumerate(zip(av.m, av.stride, strict=True)):
            dev, _, count = allantools.allantools.calc_adev_phase(phase, 1 / PERIOD_S, int(m),
                                                                  int(s))
            assert count == av.count[i]
            assert av.adev[i, j] == pytest.approx(dev, rel=1e-10)


def test_chunk_by_chunk_equals_the_whole_array() -> None:
    # Chunks of 777 samples in two column blocks, against one call: the same sums in another
    # order (1e-12 relative: float reassociation only).
    x = _data()
    acc = AllanAccumulator(2, PERIOD_S, octave_max_m(len(x)))
    for i in range(0, len(x), 777):
        acc.update(x[i:i + 777, :1], x[i:i + 777, 1])
    whole = allan_variance(x, period_s=PERIOD_S)
    part = acc.result()
    np.testing.assert_array_equal(part.count, whole.count)
    np.testing.assert_allclose(part.avar, whole.avar, rtol=1e-12)


@pytest.mark.parametrize("alpha", [2, 0, -1, -2])
def test_edf_equals_allantools_edf_greenhall(alpha: int) -> None:
    # Stride 1 (fully overlapping): the same formulas (Greenhall 2004) as allantools.
    n = 20_000
    m = np.array([1, 2, 4, 8, 32, 64, 256, 1024, 4096])
    ours = edf_oadev(alpha, m, np.ones_like(m), n)
    ref = [ci.edf_greenhall(alpha, 2, int(mi), n + 1, overlapping=True) for mi in m]
    np.testing.assert_allclose(ours, ref, rtol=1e-12)


def test_striding_at_64_positions_keeps_the_edf_of_the_coloured_terms() -> None:
    # Why the default overlap of 64 costs nothing where the coloured terms live: their EDF is
    # within 1 % of the fully overlapping estimator's (Greenhall with S = 64 vs S = m).
    n = 1_000_000
    m = np.array([128, 1024, 16384, 131072])
    for alpha in (0, -1, -2):
        full = edf_oadev(alpha, m, np.ones_like(m), n)
        strided = edf_oadev(alpha, m, m // 64, n)
        np.testing.assert_allclose(strided, full, rtol=0.01)


def test_three_blocks_and_odd_chunks_equal_one_call() -> None:
    # The kernel takes two column blocks and joins any further ones; chunks of 1, 2 and 4093
    # samples cross every level's parity and the 4096-sample cache block (the coarse levels
    # take every second angle of the level below, so an odd chunk start must not shift them).
    x = np.column_stack([_data(), _data()[:, ::-1]])[:, :3]
    acc = AllanAccumulator(3, PERIOD_S, octave_max_m(len(x)))
    i = 0
    for step in [1, 2, 4093] * 100:
        if i >= len(x):
            break
        acc.update(x[i:i + step, :1], x[i:i + step, 1], x[i:i + step, 2:])
        i += step
    whole = allan_variance(x, period_s=PERIOD_S)
    np.testing.assert_array_equal(acc.result().count, whole.count)
    np.testing.assert_allclose(acc.result().avar, whole.avar, rtol=1e-12)


def test_overlap_must_be_a_power_of_two() -> None:
    with pytest.raises(PipelineError, match="power of 2"):
        AllanAccumulator(1, PERIOD_S, 1024, overlap=48)


@pytest.mark.parametrize(("n", "overlap"), [(4900, 64), (139_000, 64), (5000, None)])
def test_the_quantization_edf_at_the_longest_taus_counts_the_positions_used(n, overlap) -> None:
    # White phase noise (the angle quantization): two second differences share a point only
    # m or 2m apart, so where fewer than m / stride positions are summed (the longest tau of a
    # strided estimator: 26 positions of stride 32 in 4900 samples) they are independent and
    # the EDF is their count. The closed form must also equal the diagonal of the exact
    # covariance of the octave estimates (pipeline/nav/allan_cov.py, computed independently
    # from the positions), at stride 1 as well; NIST SP 1065's Table 5 formula, which counts
    # every overlapping position, gave 691 for those 26.
    from pipeline.nav.noise_terms import covariance_basis, design

    acc = AllanAccumulator(1, PERIOD_S, octave_max_m(n), overlap)
    acc.update(np.zeros((n, 1)))
    r = acc.result()
    edf = edf_oadev(2, r.m, r.stride, n)
    basis = covariance_basis(r.taus_s, r.m, r.stride, n)
    i = np.arange(len(r.m))
    exact = 2.0 * design(r.taus_s)[:, 0] ** 2 / basis[i, i, 0, 0]
    np.testing.assert_allclose(edf[-3:], exact[-3:], rtol=1e-9)
    few = r.count <= r.m // r.stride
    assert few[-1] and np.array_equal(edf[few], r.count[few].astype(float))
