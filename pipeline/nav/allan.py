"""Overlapping Allan variance at octave taus, accumulated chunk by chunk, with its EDF.

Input: per-sample increments (angle [rad] or velocity [m/s], body axes) at a fixed period T,
fed as column blocks ``(n, k_i)``. Output: the overlapping Allan variance of the *rate*
(rad/s or m/s^2) at tau = m T, m = 1, 2, 4, ... With theta the running sum of the increments
(theta_0 = 0, theta has N + 1 points for N increments),

    AVAR(m) = sum_n (theta[n + 2m] - 2 theta[n + m] + theta[n])^2 / (2 (m T)^2 count),

n = 0, s, 2s, ... <= N - 2m; stride s = 1 is the fully overlapping estimator (allantools
``oadev``). Above ``m = overlap`` (a power of 2) the stride is ``m / overlap`` (``overlap``
positions per tau): each such tau then needs only theta at multiples of s, and its cluster is
``overlap`` of those, so the taus above ``overlap`` form a chain of levels, level l holding theta
at multiples of 2^l (each taken from the level below, every second value) and summing the
second differences of lag ``overlap`` in its own samples. The equivalent degrees of freedom
follow the stride (Greenhall's S = m / s; at overlap 64 they are within 1 % of the fully
overlapping ones, :func:`edf_oadev`). ``overlap=None`` is the fully overlapping estimator at
every tau (memory O(largest m)).

The kernel (:func:`_fused_py`) makes one pass per column and cache block of 4096 samples:
integrate into a block that holds the last 2 x 64 angles before it, sum the squared second
differences of the seven stride-1 taus over it, hand every second angle to the next level and
sum that level, and so on; the state between chunks is only those histories, so memory is
O(block + levels x overlap) per column whatever the record length, and the columns run in
parallel threads (``numba.prange``, 2 cores). Per sample and column this is about 8 vectorised
second differences plus one add of the running sum; nothing of size N is written.

Why our own kernel: allantools ``oadev`` (numpy per tau, fully overlapping) is many times
slower on long records and holds arrays of the record's length, and so did the previous form of
this accumulator (``benchmarks/noise.py`` times both; figures: benchmarks/README.md). It is
checked against allantools ``oadev`` / ``calc_adev_phase`` (same stride) to 1e-10.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from pipeline.core.errors import PipelineError

#: Default positions per tau above which the estimator strides (see the module docstring).
DEFAULT_OVERLAP = 64
#: Samples whose mean is the rate offset removed before integrating (module docstring).
_REF_SAMPLES = 65536
#: Samples per block of the fused kernel: the block's angles and their history (2 x 64 back)
#: stay in the L1/L2 cache while all the dense taus are summed over them.
_BLOCK = 4096


def _fused_py(x1: np.ndarray, x2: np.ndarray, ref: np.ndarray, theta_last: np.ndarray,
              hist0: np.ndarray, hists: np.ndarray, cnt: np.ndarray, ms0: np.ndarray,
              cap: int, sums: np.ndarray) -> None:
    """One pass per column over new increments: integrate, sum the squared second differences
    of every tau, decimate by 2 into the next coarse level, all per cache block.

    x1 (n, k1), x2 (n, k - k1): the increments (columns of x1 first); ref (k,): rate offset
    removed; theta_last (k,): the last angle (in/out); hist0 (k, H0): the last H0 = 2 max(ms0)
    angles, right-aligned (in/out); hists (k, L, 2 cap): the same for coarse levels 1 .. L
    (level l holds the angles at multiples of 2^l); cnt (L + 1,): values each level has held
    so far (theta_0 included); ms0: the stride-1 cluster sizes; cap: the cluster size, in its
    own level's samples, of every coarse level; sums (k, len(ms0) + L): added to.
    """
    n = x1.shape[0]
    k1 = x1.shape[1]
    k = theta_last.shape[0]
    h0 = hist0.shape[1]
    n_coarse = hists.shape[1]
    hc = 2 * cap
    n0 = len(ms0)
    for j in numba.prange(k):
        w0 = np.empty(h0 + _BLOCK)
        w0[:h0] = hist0[j]
        wl = np.empty((max(n_coarse, 1), hc + _BLOCK // 2 + 1))
        for lev in range(n_coarse):
            wl[lev, :hc] = hists[j, lev]
        c = cnt.copy()
        acc = np.zeros(n0 + n_coarse)
        th = theta_last[j]
        r = ref[j]
        for b0 in range(0, n, _BLOCK):
            nv = min(_BLOCK, n - b0)
            if j < k1:
                for i in range(nv):
                    th += x1[b0 + i, j] - r
                    w0[h0 + i] = th
            else:
                for i in range(nv):
                    th += x2[b0 + i, j - k1] - r
                    w0[h0 + i] = th
            c0 = c[0]
            for li in range(n0):
                m = ms0[li]
                s = 0.0
                for i in range(max(0, 2 * m - c0), nv):
                    d = w0[h0 + i] - 2.0 * w0[h0 + i - m] + w0[h0 + i - 2 * m]
                    s += d * d
                acc[li] += s
            src = w0
            hs = h0
            ns = nv
            for lev in range(n_coarse):
                dst = wl[lev]
                nn = 0
                for i in range((c[lev]) % 2, ns, 2):  # the source's even-indexed values
                    dst[hc + nn] = src[hs + i]
                    nn += 1
                for i in range(hs):  # keep the source's last hs values as its history
                    src[i] = src[ns + i]
                c[lev] += ns
                cl = c[lev + 1]
                s = 0.0
                for i in range(max(0, hc - cl), nn):
                    d = dst[hc + i] - 2.0 * dst[hc + i - cap] + dst[hc + i - hc]
                    s += d * d
                acc[n0 + lev] += s
                src = dst
                hs = hc
                ns = nn
            for i in range(hs):
                src[i] = src[ns + i]
            c[n_coarse] += ns
        theta_last[j] = th
        hist0[j] = w0[:h0]
        for lev in range(n_coarse):
            hists[j, lev] = wl[lev, :hc]
        for li in range(n0 + n_coarse):
            sums[j, li] += acc[li]


_fused_serial = numba.njit(cache=True, fastmath=True)(_fused_py)
_fused_parallel = numba.njit(cache=True, parallel=True, fastmath=True)(_fused_py)
#: Samples x columns per update above which the columns run in parallel threads: below it the
#: threads' start and join cost about what they save (measured under load 8: chunks of 4096 x 6
#: took the same time either way over 2 M samples, chunks of 65,536 x 6 0.55 s parallel vs
#: 0.65 s serial).
_PARALLEL_MIN_WORK = 100_000


@dataclass(frozen=True)
class AllanVariance:
    """Overlapping Allan variance of k columns at octave taus.

    taus_s (T,), m (T,) cluster sizes, stride (T,) samples between positions, count (T,)
    positions summed; avar (T, k) [unit^2/s^2] of the rate; n_samples: increments used;
    period_s: T.
    """

    taus_s: np.ndarray
    m: np.ndarray
    stride: np.ndarray
    count: np.ndarray
    avar: np.ndarray
    n_samples: int
    period_s: float

    @property
    def adev(self) -> np.ndarray:
        """(T, k) Allan deviation [unit/s]."""
        return np.sqrt(self.avar)


class AllanAccumulator:
    """Feed increments chunk by chunk; :meth:`result` gives the overlapping Allan variance.

    n_columns: k, the total columns of the blocks given to :meth:`update`; period_s: T;
    max_m: the largest cluster size to accumulate (the taus a record of the expected length
    supports: ``octave_max_m(n)``); overlap: positions per tau above which the estimator strides,
    a power of 2 (None: fully overlapping at every tau, memory O(max_m)). Taus the record turns
    out too short for are left out of the result. The rate offset removed before integrating
    (the first chunk's mean, so that Earth rate or gravity do not cost float precision in theta)
    does not change the Allan variance. The state between chunks is the last angle and the
    last 2 m angles each level needs, so any chunking gives the same sums up to float
    reassociation (1e-12 relative).
    """

    def __init__(self, n_columns: int, period_s: float, max_m: int,
                 overlap: int | None = DEFAULT_OVERLAP) -> None:
        if not (period_s > 0 and math.isfinite(period_s)):
            raise PipelineError(f"Allan variance: period {period_s!r} s: expected a positive "
                                "number")
        if n_columns < 1 or max_m < 1:
            raise PipelineError(f"Allan variance: {n_columns} columns, max_m {max_m}: expected "
                                "at least one of each")
        if overlap is not None and (overlap < 1 or overlap & (overlap - 1)):
            raise PipelineError(f"Allan variance: overlap {overlap!r}: expected a power of 2 "
                                "or None")
        self.k = int(n_columns)
        self.period_s = float(period_s)
        self.m = 2 ** np.arange(int(math.floor(math.log2(max_m))) + 1, dtype=np.int64)
        cap = int(self.m[-1]) if overlap is None else min(int(overlap), int(self.m[-1]))
        self.cap = cap
        self.stride = np.maximum(self.m // cap, 1)
        self.ms0 = self.m[self.stride == 1]
        n_coarse = int(np.sum(self.stride > 1))
        self.sums = np.zeros((self.k, len(self.m)))
        self.n = 0
        self.ref: np.ndarray | None = None
        self.theta_last = np.zeros(self.k)
        self.hist0 = np.zeros((self.k, 2 * int(self.ms0[-1])))
        self.hists = np.zeros((self.k, n_coarse, 2 * cap))

    def _level_counts(self) -> np.ndarray:
        """Angles each chain level has held so far: theta_0 .. theta_n at multiples of 2^l."""
        return np.array([self.n // 2**lev + 1 for lev in range(self.hists.shape[1] + 1)],
                        dtype=np.int64)

    def update(self, *blocks: np.ndarray) -> None:
        """Add the next increments: blocks (n, k_i) of the same n whose columns add up to k."""
        arrs = [np.ascontiguousarray(b, dtype=np.float64) for b in blocks]
        arrs = [a[:, None] if a.ndim == 1 else a for a in arrs]
        if sum(a.shape[1] for a in arrs) != self.k or len({a.shape[0] for a in arrs}) != 1:
            raise PipelineError(f"Allan variance: blocks {[a.shape for a in arrs]}: expected "
                                f"one length and {self.k} columns in all")
        n_new = arrs[0].shape[0]
        if n_new == 0:
            return
        if self.ref is None:  # the first samples' mean: close enough to keep theta small
            self.ref = np.concatenate([a[:_REF_SAMPLES].mean(axis=0) for a in arrs])
        if len(arrs) > 2:  # the kernel takes two blocks (gyro, accelerometer): join the rest
            arrs = [arrs[0], np.ascontiguousarray(np.concatenate(arrs[1:], axis=1))]
        x2 = arrs[1] if len(arrs) == 2 else arrs[0][:, :0]
        kernel = _fused_parallel if n_new * self.k >= _PARALLEL_MIN_WORK else _fused_serial
        kernel(arrs[0], x2, self.ref, self.theta_last, self.hist0, self.hists,
               self._level_counts(), self.ms0, self.cap, self.sums)
        self.n += n_new

    @property
    def counts(self) -> np.ndarray:
        """(T,) positions summed per tau so far: n = 0, s, 2 s, ... <= N - 2 m."""
        room = self.n - 2 * self.m
        return np.where(room >= 0, room // self.stride + 1, 0)

    def result(self) -> AllanVariance:
        """The Allan variance at every tau with at least one position so far."""
        counts = self.counts
        ok = counts > 0
        m = self.m[ok]
        tau = m * self.period_s
        avar = (self.sums[:, ok] / (2.0 * tau**2 * counts[ok])).T
        return AllanVariance(taus_s=tau, m=m, stride=self.stride[ok], count=counts[ok],
                             avar=np.maximum(avar, 0.0), n_samples=self.n,
                             period_s=self.period_s)


def octave_max_m(n_samples: int) -> int:
    """The largest octave cluster size with at least one position in N increments:
    2m <= N (theta has N + 1 points). 1 for N < 2 (then no tau exists)."""
    return max(1, int(n_samples) // 2)


def allan_variance(*blocks: np.ndarray, period_s: float, overlap: int | None = DEFAULT_OVERLAP,
                   max_m: int | None = None) -> AllanVariance:
    """Whole-array convenience: one :class:`AllanAccumulator` fed with the whole record."""
    n = int(np.shape(blocks[0])[0])
    k = sum(1 if np.ndim(b) == 1 else int(np.shape(b)[1]) for b in blocks)
    acc = AllanAccumulator(k, period_s, max_m or octave_max_m(n), overlap)
    acc.update(*blocks)
    return acc.result()


# --- equivalent degrees of freedom (Greenhall 2004, as in allantools' edf_greenhall) ----------

#: IEEE 952 term -> power-law exponent alpha of the rate PSD S(f) ~ f^alpha: quantization is
#: white phase (+2), random walk white rate (0), bias instability flicker rate (-1), rate random
#: walk (-2); a rate ramp has no stationary PSD and takes the random-walk EDF (the closest
#: slope the Allan variance converges for).
ALPHA = {"quantization": 2, "white": 0, "bias_instability": -1, "rate_random_walk": -2,
         "rate_ramp": -2}


def _sw(t: np.ndarray | float, alpha: int) -> np.ndarray:
    t = np.asarray(t, float)
    at = np.abs(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        lg = np.where(at > 0, np.log(np.where(at > 0, at, 1.0)), 0.0)
    if alpha == 2:
        return -at
    if alpha == 1:
        return t**2 * lg
    if alpha == 0:
        return at**3
    if alpha == -1:
        return t**4 * lg
    if alpha == -2:
        return at**5
    if alpha == -3:
        return t**6 * lg
    return at**7


def _sx(t: np.ndarray | float, f: float, alpha: int) -> np.ndarray | float:
    if math.isinf(f):
        return _sw(t, alpha + 2)
    return f * f * (2.0 * _sw(t, alpha) - _sw(t - 1.0 / f, alpha) - _sw(t + 1.0 / f, alpha))


def _sz(t: np.ndarray | float, f: float, alpha: int) -> np.ndarray | float:
    """Greenhall eq. (9) for d = 2 (the Allan variance)."""
    return (6.0 * _sx(t, f, alpha) - 4.0 * _sx(t - 1.0, f, alpha) - 4.0 * _sx(t + 1.0, f, alpha)
            + _sx(t - 2.0, f, alpha) + _sx(t + 2.0, f, alpha))


def _basic_sum(j: float, m_pos: float, s: float, f: float, alpha: int) -> float:
    first = float(_sz(0.0, f, alpha)) ** 2
    second = (1.0 - j / m_pos) * float(_sz(j / s, f, alpha)) ** 2
    jj = np.arange(1, int(j))
    third = float(np.sum(2.0 * (1.0 - jj / m_pos) * _sz(jj / s, f, alpha) ** 2))
    return first + second + third


#: Greenhall's Table 2, d = 2 (unmodified variance, alpha <= 0): (a0, a1) by alpha.
_TABLE2_D2 = {2: (35.0 / 18.0, 1.0), 0: (2.0 / 3.0, 1.0 / 3.0), -1: (0.852, 0.375),
              -2: (1.079, 0.368)}


def _edf_one(alpha: int, m: int, s_pos: float, n_phase: int) -> float:
    """EDF of the (overlapping, stride m / s_pos) Allan variance at cluster size m."""
    d = 2
    f = float(m)
    length = m / f + m * d
    m_pos = 1.0 + math.floor(s_pos * (n_phase - length) / m)
    if m_pos < 1:
        return 1.0
    j = min(m_pos, (d + 1) * s_pos)
    r = m_pos / s_pos
    j_max = 100
    if alpha == 2:
        if math.ceil(r) <= d:  # Greenhall leaves this case out: the exact count instead
            return _edf_white_phase(m_pos, s_pos)
        a0 = math.comb(4 * d, 2 * d) / math.comb(2 * d, d) ** 2
        return 1.0 / ((1.0 / m_pos) * (a0 - (d / 2.0) / r))
    if j <= j_max:
        m_prime = float(m) if m * (d + 1) <= j_max else math.inf
        inv = _basic_sum(j, m_pos, s_pos, m_prime, alpha) / (
            float(_sz(0.0, m_prime, alpha)) ** 2 * m_pos)
        return 1.0 / inv
    if r > d + 1:
        a0, a1 = _TABLE2_D2[alpha]
        return 1.0 / ((1.0 / r) * (a0 - a1 / r))
    m_prime = j_max / r
    inv = _basic_sum(j_max, j_max, m_prime, math.inf, alpha) / (
        float(_sz(0.0, math.inf, alpha)) ** 2 * j_max)
    return 1.0 / inv


def _edf_white_phase(positions: float, s_pos: float) -> float:
    """Exact EDF of the Allan variance of white phase noise (the angle quantization) from
    ``positions`` second differences d_n, ``s_pos`` positions per cluster size m apart.

    d_n = x_{n+2m} - 2 x_{n+m} + x_n of white x (variance s^2): Var d = 6 s^2, and two d share
    a point only m apart (covariance -4 s^2) or 2m apart (s^2), so for Gaussian x (Cov(d_a^2,
    d_b^2) = 2 Cov(d_a, d_b)^2) EDF = 2 (M 6)^2 / (2 sum_ab Cov_ab^2) = 36 M^2 / (36 M + 32
    (M - S)+ + 2 (M - 2S)+). Used where Greenhall's sum leaves the case out (at most 2 S
    positions: the longest taus), where NIST SP 1065's Table 5 formula counts the fully
    overlapping positions, not those of a strided estimator (at a stride of 32, 26 positions
    of the 805 it counts)."""
    m_pos, s = float(positions), float(s_pos)
    return 36.0 * m_pos ** 2 / (36.0 * m_pos + 32.0 * max(m_pos - s, 0.0)
                                + 2.0 * max(m_pos - 2.0 * s, 0.0))


def edf_oadev(alpha: int, m: np.ndarray, stride: np.ndarray, n_samples: int) -> np.ndarray:
    """Equivalent degrees of freedom of the Allan variance at cluster sizes m (T,) with the
    given strides, for N increments (N + 1 phase points) and noise exponent alpha
    (:data:`ALPHA`). Greenhall (2004) as allantools ``edf_greenhall(alpha, 2, m, N + 1,
    overlapping=True)`` computes it for stride 1, with S = m / stride positions per tau; at
    least 1 (a single difference is one chi-square degree of freedom)."""
    out = np.empty(len(m))
    for i, (mi, si) in enumerate(zip(np.asarray(m), np.asarray(stride), strict=True)):
        out[i] = _edf_one(int(alpha), int(mi), float(mi) / float(si), int(n_samples) + 1)
    return np.maximum(out, 1.0)
