"""Overlapping Allan variance at octave taus, accumulated chunk by chunk, with its EDF.

Input: per-sample increments (angle [rad] or velocity [m/s], body axes) at a fixed period T,
fed as column blocks ``(n, k_i)``. Output: the overlapping Allan variance of the *rate*
(rad/s or m/s^2) at tau = m T, m = 1, 2, 4, ... With theta the running sum of the increments
(theta_0 = 0, theta has N + 1 points for N increments),

    AVAR(m) = sum_n (theta[n + 2m] - 2 theta[n + m] + theta[n])^2 / (2 (m T)^2 count),

n = 0, s, 2s, ... <= N - 2m; stride s = 1 is the fully overlapping estimator (allantools
``oadev``). Above ``m = overlap`` the stride is ``m / overlap`` (``overlap`` positions per tau):
each such tau then needs only theta at multiples of s, so the accumulator keeps ``2 overlap + 1``
values per tau instead of the last ``2 m`` samples, and its work is ~(log2(overlap) + 2) N instead
of log2(N) N per axis. The equivalent degrees of freedom follow the stride (Greenhall's S = m / s;
at overlap 64 they are within 1 % of the fully overlapping ones, :func:`edf_oadev`).
``overlap=None`` is the fully overlapping estimator at every tau (memory O(largest m)).

Why our own kernel (measured by ``benchmarks/noise.py``, 11.5 M samples x 6 axes, the 8 h
400 Hz record, on the 2-core machine while shared, load average 8-12): allantools ``oadev``
(numpy per tau, fully overlapping) took 16.9 s for one axis (~101 s for six); this
accumulator and the fit of all six axes 12.8 s before and 4.1-5.2 s after taking each coarse
tau's theta from the next finer one and the rate offset from the first 65,536 samples (a
numpy pass over the 34 M gyro values took 0.4-1.2 s meanwhile, ~30 ms idle: expect ~10x
less on an idle machine). It is checked against allantools ``oadev`` / ``calc_adev_phase``
(same stride) to 1e-10.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from pipeline.errors import PipelineError

#: Default positions per tau above which the estimator strides (see the module docstring).
DEFAULT_OVERLAP = 64
#: Samples whose mean is the rate offset removed before integrating (module docstring).
_REF_SAMPLES = 65536
#: Samples per cache block in the dense kernel (8192 doubles = 64 KiB per axis).
_BLOCK = 8192


@numba.njit(cache=True)
def _integrate(x: np.ndarray, ref: np.ndarray, theta0: np.ndarray, out: np.ndarray,
               row0: int, col0: int) -> None:
    """out[row0 + j, col0 + i] = theta0[j] + sum_{l <= i} (x[l, j] - ref[j])."""
    n, k = x.shape
    for j in range(k):
        acc = theta0[j]
        r = ref[j]
        for i in range(n):
            acc += x[i, j] - r
            out[row0 + j, col0 + i] = acc


def _second_diff_sums_py(buf: np.ndarray, first: np.ndarray, end: np.ndarray, ms: np.ndarray,
                      out: np.ndarray) -> None:
    """out[a, j] += sum_{first[j] <= n < end[j]} (buf[a, n+2m] - 2 buf[a, n+m] + buf[a, n])^2.

    Blocks of n are shared by every level so that buf[a, n + m] of the small m stays in cache.
    """
    k = buf.shape[0]
    n_lev = len(ms)
    if n_lev == 0:
        return
    lo = first.min()
    hi = end.max()
    for a in numba.prange(k):
        row = buf[a]
        for b0 in range(lo, hi, _BLOCK):
            b1 = min(b0 + _BLOCK, hi)
            for j in range(n_lev):
                s0 = max(b0, first[j])
                s1 = min(b1, end[j])
                m = ms[j]
                acc = 0.0
                for n in range(s0, s1):
                    d = row[n + 2 * m] - 2.0 * row[n + m] + row[n]
                    acc += d * d
                out[a, j] += acc


_sums_serial = numba.njit(cache=True, fastmath=True)(_second_diff_sums_py)
_sums_parallel = numba.njit(cache=True, parallel=True, fastmath=True)(_second_diff_sums_py)
#: Differences per call above which the axes run in parallel threads: below it the threads'
#: start and join cost more than they save (measured: 90,000 samples x 6 axes x 7 taus,
#: 47 ms parallel vs 11 ms serial on the loaded 2-core machine).
_PARALLEL_MIN_WORK = 20_000_000


def _second_diff_sums(buf: np.ndarray, first: np.ndarray, end: np.ndarray, ms: np.ndarray,
                      out: np.ndarray) -> None:
    work = int(np.sum(np.maximum(end - first, 0))) * buf.shape[0]
    kernel = _sums_parallel if work >= _PARALLEL_MIN_WORK else _sums_serial
    kernel(buf, first, end, ms, out)


class _Buffer:
    """theta values at global indices start, start + step, ... (k rows), grown and compacted."""

    def __init__(self, k: int, step: int, keep: int) -> None:
        self.step = step
        self.keep = keep  # values that must survive a compaction (2 m + 1 of its widest level)
        self.data = np.zeros((k, max(4 * keep, 1024)))
        self.start = 0  # global theta index of data[:, 0]
        self.count = 1  # theta_0 = 0 is the first value

    def make_room(self, extra: int) -> None:
        if self.count + extra <= self.data.shape[1]:
            return
        drop = max(0, self.count - self.keep)
        kept = self.count - drop
        if kept + extra > self.data.shape[1]:
            grown = np.zeros((self.data.shape[0], 2 * (kept + extra)))
            grown[:, :kept] = self.data[:, drop:self.count]
            self.data = grown
        else:
            self.data[:, :kept] = self.data[:, drop:self.count].copy()
        self.start += drop * self.step
        self.count = kept

    @property
    def end(self) -> int:
        """Global theta index one step past the last value held."""
        return self.start + self.count * self.step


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
    supports: ``octave_max_m(n)``); overlap: positions per tau above which the estimator strides
    (None: fully overlapping at every tau). Taus the record turns out too short for are
    left out of the result. The rate offset removed before integrating (the first chunk's
    mean, so that Earth rate or gravity do not cost float precision in theta) does not change
    the Allan variance.
    """

    def __init__(self, n_columns: int, period_s: float, max_m: int,
                 overlap: int | None = DEFAULT_OVERLAP) -> None:
        if not (period_s > 0 and math.isfinite(period_s)):
            raise PipelineError(f"Allan variance: period {period_s!r} s: expected a positive "
                                "number")
        if n_columns < 1 or max_m < 1:
            raise PipelineError(f"Allan variance: {n_columns} columns, max_m {max_m}: expected "
                                "at least one of each")
        self.k = int(n_columns)
        self.period_s = float(period_s)
        self.m = 2 ** np.arange(int(math.floor(math.log2(max_m))) + 1, dtype=np.int64)
        cap = np.inf if overlap is None else int(overlap)
        self.stride = np.array([max(1, int(m // cap)) if m > cap else 1 for m in self.m],
                               dtype=np.int64)
        self.sums = np.zeros((self.k, len(self.m)))
        self.counts = np.zeros(len(self.m), dtype=np.int64)
        self.next_n = np.zeros(len(self.m), dtype=np.int64)  # global theta index per level
        self.n = 0
        self.ref: np.ndarray | None = None
        self.theta_last = np.zeros(self.k)
        dense = self.stride == 1
        self.dense_levels = np.flatnonzero(dense)
        self.coarse_levels = np.flatnonzero(~dense)
        m_dense = int(self.m[self.dense_levels].max()) if self.dense_levels.size else 0
        self.dense = _Buffer(self.k, 1, 2 * m_dense + 1)
        self.coarse = {int(j): _Buffer(self.k, int(self.stride[j]),
                                       2 * int(self.m[j] // self.stride[j]) + 1)
                       for j in self.coarse_levels}

    def update(self, *blocks: np.ndarray) -> None:
        """Add the next increments: blocks (n, k_i) of the same n whose columns add up to k."""
        arrs = [np.ascontiguousarray(b, dtype=float) for b in blocks]
        arrs = [a[:, None] if a.ndim == 1 else a for a in arrs]
        if sum(a.shape[1] for a in arrs) != self.k or len({a.shape[0] for a in arrs}) != 1:
            raise PipelineError(f"Allan variance: blocks {[a.shape for a in arrs]}: expected "
                                f"one length and {self.k} columns in all")
        n_new = arrs[0].shape[0]
        if n_new == 0:
            return
        if self.ref is None:  # the first samples' mean: close enough to keep theta small
            self.ref = np.concatenate([a[:_REF_SAMPLES].mean(axis=0) for a in arrs])
        buf = self.dense
        buf.make_room(n_new)
        col0 = buf.count
        row = 0
        for a in arrs:
            c = a.shape[1]
            _integrate(a, self.ref[row:row + c], self.theta_last[row:row + c], buf.data, row,
                       col0)
            row += c
        buf.count += n_new
        self.n += n_new
        self.theta_last = buf.data[:, buf.count - 1].copy()
        self._run(buf, self.dense_levels)
        # Coarse levels: theta at global indices that are multiples of their stride, each
        # taken from the previous (finer) level's new values, so the copies halve per level.
        g0 = self.n - n_new  # global index of theta before this chunk
        src, src_from = buf, col0  # buffer and first new column in it
        for j, cb in self.coarse.items():
            s = cb.step
            first = (g0 // s + 1) * s
            if first > self.n:
                break
            first_col = (first - src.start) // src.step
            if first_col < src_from:  # cannot happen: first > g0 >= the new values' start
                raise PipelineError("Allan variance: internal buffer misalignment")
            vals = src.data[:, first_col:src.count:s // src.step]
            cb.make_room(vals.shape[1])
            new_from = cb.count
            cb.data[:, cb.count:cb.count + vals.shape[1]] = vals
            cb.count += vals.shape[1]
            self._run(cb, np.array([j]))
            src, src_from = cb, new_from

    def _run(self, buf: _Buffer, levels: np.ndarray) -> None:
        if levels.size == 0:
            return
        s = buf.step
        m_loc = self.m[levels] // s
        first = (self.next_n[levels] - buf.start) // s
        last_excl = buf.count - 2 * m_loc  # positions whose n + 2m is held
        end = np.maximum(first, last_excl)
        out = np.zeros((self.k, len(levels)))
        _second_diff_sums(buf.data, first.astype(np.int64), end.astype(np.int64),
                          m_loc.astype(np.int64), out)
        self.sums[:, levels] += out
        self.counts[levels] += end - first
        self.next_n[levels] = buf.start + end * s

    def result(self) -> AllanVariance:
        """The Allan variance at every tau with at least one position so far."""
        ok = self.counts > 0
        m = self.m[ok]
        tau = m * self.period_s
        avar = (self.sums[:, ok] / (2.0 * tau**2 * self.counts[ok])).T
        return AllanVariance(taus_s=tau, m=m, stride=self.stride[ok], count=self.counts[ok],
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
        if math.ceil(r) <= d:  # Greenhall leaves this case out; NIST SP 1065 Table 5 instead
            nn = float(n_phase)
            return max(1.0, (nn + 1.0) * (nn - 2.0 * m) / (2.0 * (nn - m)))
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
