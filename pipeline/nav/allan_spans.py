"""The Allan variance of several still spans of one record, combined, and its IEEE 952 fit.

A record that changes pose (a turntable sequence, a unit turned by hand) stands still in
pieces. The overlapping estimator (:mod:`pipeline.nav.allan`) runs on each span alone, never
across a rotation or a disturbance (a second difference across one would hold the step between
two poses' Earth-rate and gravity projections); at each tau the spans' estimates are averaged,
each weighted by its count of terms (the positions it summed, M_i):

    AVAR(tau) = sum_i M_i(tau) AVAR_i(tau) / M(tau),   M = sum_i M_i,

the mean square second difference over every position of every span. The spans are
independent, so with w_i = M_i / M the combined estimate's variance is sum_i w_i^2 Var_i: its
equivalent degrees of freedom per noise exponent are 1 / sum_i (w_i^2 / EDF_i) and its
covariance across taus a, b is sum_i w_ia w_ib Cov_i(a, b), from each span's
:func:`pipeline.nav.noise_terms.edf_table` and :func:`~pipeline.nav.noise_terms.
covariance_basis`. A tau a span is too short for has no term of it (w = 0), so the longest
taus are the longest span's alone. These go into the fit of one record,
:func:`pipeline.nav.noise_terms.fit_axis`, per axis; a single span gives exactly
:func:`pipeline.nav.noise.analysis_from_allan` of it.

The one approximation: when the fit tries the correlated (Markov) terms it makes their share of
the covariance from one record length; it is given the longest span's, whose positions are a
subset of the combined ones at every tau, so those entries come out too large (wider
intervals), never too small.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.nav.allan import AllanAccumulator, AllanVariance, octave_max_m
from pipeline.nav.allan_cov import N_RANDOM
from pipeline.nav.noise import NoiseAnalysis, analysis_with_tables
from pipeline.nav.noise_terms import AxisNoise, covariance_basis, edf_table, fit_axis

#: Columns of a noise analysis: gyro X, Y, Z, accelerometer X, Y, Z.
N_COLUMNS = 6


@dataclass(frozen=True)
class CombinedAllan:
    """The spans' Allan variances combined (module docstring).

    allan: the combined estimate (``count`` the positions of every span, ``n_samples`` the
    increments of every span); edf_by_alpha: its EDF per noise exponent (as
    :func:`pipeline.nav.noise_terms.edf_table`); cov_by_term: its covariance basis (as
    :func:`~pipeline.nav.noise_terms.covariance_basis`); longest_samples: the longest span's
    increments; spans: how many were combined.
    """

    allan: AllanVariance
    edf_by_alpha: dict[int, np.ndarray]
    cov_by_term: np.ndarray
    longest_samples: int
    spans: int


def _check(parts: Sequence[AllanVariance], longest: AllanVariance) -> None:
    for p in parts:
        t = len(p.taus_s)
        if (p.period_s != longest.period_s or p.avar.shape[1] != longest.avar.shape[1]
                or not np.array_equal(p.m, longest.m[:t])
                or not np.array_equal(p.stride, longest.stride[:t])):
            raise PipelineError("Allan variance of spans: expected one period, one set of "
                                "columns and the same octave taus and strides in every span")


def combine_allan(parts: Sequence[AllanVariance]) -> CombinedAllan:
    """The Allan variances of still spans of one record (same period, columns and octaves),
    combined per tau weighted by their counts of terms, with the EDF and covariance of the
    combination (module docstring).

    Raises:
        PipelineError: no span with a tau, or spans of different periods, columns or octaves.
    """
    parts = [p for p in parts if len(p.taus_s)]
    if not parts:
        raise PipelineError("Allan variance of spans: no span long enough for one tau")
    longest = max(parts, key=lambda p: (len(p.taus_s), p.n_samples))
    _check(parts, longest)
    if len(parts) == 1:  # the record's own tables, bit for bit
        return CombinedAllan(longest, edf_table(longest.m, longest.stride, longest.n_samples),
                             covariance_basis(longest.taus_s, longest.m, longest.stride,
                                              longest.n_samples), int(longest.n_samples), 1)
    n_tau = len(longest.taus_s)
    counts = np.zeros((len(parts), n_tau))
    sums = np.zeros((n_tau, longest.avar.shape[1]))
    for i, p in enumerate(parts):
        t = len(p.taus_s)
        counts[i, :t] = p.count
        sums[:t] += p.count[:, None] * p.avar
    total = counts.sum(axis=0)
    w = counts / total
    inv_edf: dict[int, np.ndarray] = {}
    cov = np.zeros((n_tau, n_tau, N_RANDOM, N_RANDOM))
    made: dict[int, tuple[dict[int, np.ndarray], np.ndarray]] = {}
    for i, p in enumerate(parts):
        t = len(p.taus_s)
        if p.n_samples not in made:  # spans of one length share their tables
            made[p.n_samples] = (edf_table(p.m, p.stride, p.n_samples),
                                 covariance_basis(p.taus_s, p.m, p.stride, p.n_samples))
        edf_i, cov_i = made[p.n_samples]
        for alpha, e in edf_i.items():
            inv_edf.setdefault(alpha, np.zeros(n_tau))[:t] += w[i, :t] ** 2 / e
        cov[:t, :t] += np.einsum("a,b,abjk->abjk", w[i, :t], w[i, :t], cov_i)
    allan = AllanVariance(taus_s=longest.taus_s, m=longest.m, stride=longest.stride,
                          count=total.astype(np.int64), avar=sums / total[:, None],
                          n_samples=int(sum(p.n_samples for p in parts)),
                          period_s=longest.period_s)
    return CombinedAllan(allan, {a: 1.0 / v for a, v in inv_edf.items()}, cov,
                         int(longest.n_samples), len(parts))


def analysis_of_spans(parts: Sequence[AllanVariance]) -> NoiseAnalysis:
    """The IEEE 952 terms of the six columns (gyro X, Y, Z, accelerometer X, Y, Z) fitted to
    the spans' Allan variances combined (:func:`combine_allan`)."""
    comb = combine_allan(parts)
    return analysis_with_tables(comb.allan, comb.longest_samples, comb.edf_by_alpha,
                                comb.cov_by_term)


def analysis_of_columns(tables: Sequence[CombinedAllan], column_table: Sequence[int]
                        ) -> NoiseAnalysis:
    """The six columns each fitted on a combination of its own: column j (gyro X, Y, Z,
    accelerometer X, Y, Z) on ``tables[column_table[j]]``, whose taus are the first of the
    longest table's (the same octaves). A column whose table reaches fewer taus holds NaN
    beyond them (its Allan variance, interval and EDF): its fit's ``tau_max_s`` says where it
    ends. ``count`` and ``n_samples`` are the longest table's.

    Raises:
        PipelineError: not six columns, or tables of different periods or octaves.
    """
    if len(column_table) != N_COLUMNS:
        raise PipelineError(f"noise analysis: {len(column_table)} columns: expected 6")
    longest = max(tables, key=lambda t: len(t.allan.taus_s))
    _check([t.allan for t in tables], longest.allan)
    n_tau = len(longest.allan.taus_s)
    avar = np.full((n_tau, N_COLUMNS), np.nan)
    fits = []
    for j, k in enumerate(column_table):
        a = tables[k].allan
        t = len(a.taus_s)
        avar[:t, j] = a.avar[:, j]
        fits.append(_padded(fit_axis(a.taus_s, a.m, a.stride, a.avar[:, j],
                                     tables[k].longest_samples, tables[k].edf_by_alpha,
                                     tables[k].cov_by_term), n_tau))
    allan = replace(longest.allan, avar=avar)
    max_tau = float(allan.taus_s[-1]) if n_tau else 0.0
    return NoiseAnalysis(allan=allan, gyro=(fits[0], fits[1], fits[2]),
                         accel=(fits[3], fits[4], fits[5]), max_tau_s=max_tau)


def _padded(ax: AxisNoise, n_tau: int) -> AxisNoise:
    """``ax`` with its per-tau arrays padded to ``n_tau`` taus (NaN; dominant -1)."""
    extra = n_tau - len(ax.edf)
    if extra <= 0:
        return ax
    nan = np.full(extra, np.nan)
    return replace(ax, edf=np.concatenate([ax.edf, nan]),
                   avar_lo=np.concatenate([ax.avar_lo, nan]),
                   avar_hi=np.concatenate([ax.avar_hi, nan]),
                   dominant=np.concatenate([ax.dominant, np.full(extra, -1, np.int64)]))


class LabelledAllan:
    """Chunk-by-chunk Allan variances of parts of a record: one accumulator per label of its
    blocks (labels (K,) int per block of ``per_block`` samples, -1: left out), each fed its
    label's samples in record order (its blocks joined): a record's still spans, each alone,
    or the attitudes of one axis (:func:`pipeline.nav.pose_motion.attitude_labels`)."""

    def __init__(self, period_s: float, per_block: int, labels: np.ndarray) -> None:
        self._labels = np.asarray(labels, np.int64)
        self._per = int(per_block)
        counts = np.bincount(self._labels[self._labels >= 0])
        self._accs = [AllanAccumulator(N_COLUMNS, period_s, octave_max_m(int(c) * self._per))
                      for c in counts]

    def update(self, at: int, dtheta_rad: np.ndarray, dv_mps: np.ndarray) -> None:
        """Add the samples ``at .. at + n`` of the record (n, 3) [rad], [m/s]."""
        block = (at + np.arange(len(dtheta_rad))) // self._per
        label = np.full(len(block), -1, np.int64)
        inside = block < len(self._labels)
        label[inside] = self._labels[block[inside]]
        for k in np.unique(label[label >= 0]):
            keep = label == k
            self._accs[int(k)].update(dtheta_rad[keep], dv_mps[keep])

    def combined(self) -> CombinedAllan:
        """The labels' Allan variances combined per tau (:func:`combine_allan`)."""
        return combine_allan([acc.result() for acc in self._accs])

    def result(self) -> NoiseAnalysis:
        """The six columns' IEEE 952 terms fitted to the combination (one label: its own
        record's analysis, bit for bit; :func:`analysis_of_spans`)."""
        return analysis_of_spans([acc.result() for acc in self._accs])


def analysis_by_attitude(joined: CombinedAllan, attitudes: dict[int, LabelledAllan]
                         ) -> NoiseAnalysis:
    """The six columns of ``joined`` (a record's still seconds joined, with its tables:
    :func:`combine_allan` of its one Allan variance), but accelerometer axis j (0, 1, 2) of
    ``attitudes`` from its attitudes, each alone, combined per tau
    (:func:`analysis_of_columns`)."""
    order = sorted(attitudes)
    tables = [joined] + [attitudes[j].combined() for j in order]
    column = [0, 0, 0] + [1 + order.index(j) if j in attitudes else 0 for j in range(3)]
    return analysis_of_columns(tables, column)
