"""IEEE Std 952 noise terms of one axis fitted to its Allan variance, with 68 % intervals.

Model of the Allan variance of the rate (IEEE Std 952-1997 Annex C; SI, per axis):

    AVAR(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2

quantization Q [rad | m/s], angle / velocity random walk N [rad/sqrt(s) | m/s/sqrt(s)], bias
instability B [rad/s | m/s^2] (the flicker floor: min ADEV = 0.664 B), rate random walk K
[rad/s/sqrt(s) | m/s^2/sqrt(s)], rate ramp R [rad/s^2 | m/s^3]. The model is linear in the
coefficients c = (Q^2, N^2, B^2, K^2, R^2) >= 0.

Fit: non-negative weighted least squares over the octave taus from the shortest at which the
model passes a chi-square test (:func:`goodness`, :data:`FIT_LEVEL`; shorter taus, dominated by
structure the five terms lack, are left out; at least :data:`MIN_FIT_TAUS` kept; when no start
passes, the one of least chi-square per degree of freedom, with every coefficient's variance
times that ratio), each Allan variance weighted by
its standard error AVAR_model sqrt(2 / EDF), with the equivalent degrees of freedom of the
overlapping estimator for the term that dominates the model at that tau (Greenhall,
:func:`pipeline.nav.allan.edf_oadev`); four reweighting passes put the fitted model, not the
noisy data, in the weights (no downward bias).

IEEE 952 Annex C's further terms (:mod:`pipeline.nav.markov_terms`) join where the chi-square
asks for them: the correlated ones (a bounded angle, a first-order Markov rate) over the taus
chosen, or a Markov rate from the earlier start it needs (:func:`_with_markov`), and a
sinusoid (a vibration line, deterministic: no variance of its own in the estimates'
covariance) from the shortest start at which it makes the fit pass (:func:`_with_sine`),
which brings back taus the five terms had to leave out.

68 % interval of a coefficient: its estimate is a weighted sum of the per-tau Allan variances,
c = G y, so Cov(c) = G Cov(y) G^T with Cov(y) the exact covariance of the octave estimates for
the fitted model (:mod:`pipeline.nav.allan_cov`: they share samples, so neighbouring octaves
are correlated, 0.4 to 0.9 by term; G linearised with the fitted correlation times and
periods free as well, :func:`_linear`); its own distribution is taken as a scaled chi-square with
the Satterthwaite degrees of freedom nu = 2 c^2 / var(c), and the interval is
nu c / chi2_{0.841}(nu) .. nu c / chi2_{0.159}(nu), square-rooted for the term;
``benchmarks/noise.py`` measures the coverage this gives by Monte Carlo.

A term is *resolved* when it is in the fit, dominates the fitted model at one tau at least
(the sinusoid need not), and its coefficient is at least twice its standard error (nu >= 8).
Otherwise it is reported as an upper bound: every term only adds to the Allan variance, so
at each tau c_j g_j(tau) is below the 84 % chi-square upper bound of the measured AVAR; the
bound is the smallest of these over the taus (value = hi = bound, lo = 0). Nothing here
returns NaN: a record with a single tau gives bounds, a noise-free record gives zeros.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.special import gammaincinv

from pipeline.core.errors import PipelineError
from pipeline.nav.allan import ALPHA, edf_oadev
from pipeline.nav.allan_cov import N_RANDOM, cov_basis, cov_basis_markov
from pipeline.nav.markov_terms import (
    EXTRA_TERMS,
    MARKOV_TERMS,
    SINE_PEAK,
    SINE_TERM,
    markov_alpha,
    markov_column,
)
from pipeline.nav.nnls import nnls

#: Term names in the order of the coefficient vector.
TERMS = ("quantization", "white", "bias_instability", "rate_random_walk", "rate_ramp")
#: AVAR of flicker rate noise of coefficient B: (2 ln 2 / pi) B^2 (min ADEV = 0.664 B).
FLICKER_FLOOR = 2.0 * math.log(2.0) / math.pi
#: One-sided tails of the 68.27 % (1 sigma) interval.
TAIL_LO = 0.5 * (1.0 - math.erf(1.0 / math.sqrt(2.0)))
TAIL_HI = 1.0 - TAIL_LO
#: Satterthwaite degrees of freedom at which a term counts as resolved (c >= 2 sd(c)).
RESOLVED_NU = 8.0
#: Level of the goodness-of-fit test: a fit passes when its chi-square is below this quantile
#: of the chi-square distribution with its degrees of freedom.
FIT_LEVEL = 0.95
#: Level at which leaving short taus out must lower the chi-square (:func:`_choose_taus`).
DROP_LEVEL = 0.99
#: Fewest octave taus a fit keeps: the search for the first tau stops this many before the end.
MIN_FIT_TAUS = 5
#: Correlation times tried for a Markov term, per octave of the taus fitted.
MARKOV_GRID_PER_OCTAVE = 2
#: Golden-section steps refining each correlation time within half a grid step (0.62^12 of
#: it: below 0.1 % of T).
REFINE_STEPS = 12
#: Step in log T of the model's central-difference derivative in a correlation time or period
#: T (:func:`_time_columns`): its truncation error ~1e-8 and its rounding ~1e-12 of it.
TIME_STEP = 1e-4
#: Parameters each Markov term adds to a fit (its variance and its correlation time): the
#: degrees of freedom of the chi-square drop that must pay for it (:func:`_with_markov`).
MARKOV_PARAMETERS = 2
#: Indices of the random terms' coefficients among TERMS + EXTRA_TERMS, in the order of the
#: Markov covariance basis (:func:`pipeline.nav.allan_cov.cov_basis_markov`); the sinusoid
#: (index 7) is deterministic and in no basis.
MARKOV_RANDOM = np.array([0, 1, 2, 3, 5, 6])
#: Periods tried for a sinusoid, per octave: its Allan variance's zeros make the misfit vary
#: within an octave, so the grid is finer than the Markov terms'.
SINE_GRID_PER_OCTAVE = 8


def design(taus_s: np.ndarray) -> np.ndarray:
    """(T, 5) columns g_j(tau) of the model: AVAR = sum_j c_j g_j, c = squares of TERMS."""
    t = np.asarray(taus_s, float)
    return np.stack([3.0 / t**2, 1.0 / t, np.full_like(t, FLICKER_FLOOR), t / 3.0,
                     t**2 / 2.0], axis=1)


def chi2_ppf(q: float, df: np.ndarray | float) -> np.ndarray:
    """The chi-square quantile of probability ``q`` with ``df`` degrees of freedom:
    2 gammaincinv(df / 2, q), the formula ``scipy.stats.chi2.ppf`` evaluates (the same bits,
    tests/nav/test_scipy_oracles.py), without importing scipy.stats (slow to import; figures:
    benchmarks/README.md; scipy.special is the one scipy module ``pipeline process`` loads)."""
    return 2.0 * gammaincinv(np.asarray(df, float) / 2.0, q)


def chi2_bounds(var: np.ndarray, edf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """68 % interval (lo, hi) of a variance estimated with ``edf`` degrees of freedom
    (NIST SP 1065 eq. 45, as allantools' ``confidence_interval``)."""
    v = np.asarray(var, float)
    e = np.maximum(np.asarray(edf, float), 1e-3)
    return e * v / chi2_ppf(TAIL_HI, e), e * v / chi2_ppf(TAIL_LO, e)


@dataclass(frozen=True)
class NoiseTerm:
    """One IEEE 952 coefficient (SI, see the module docstring).

    value: the estimate, or the upper bound when not resolved; lo, hi: its 68 % interval
    (0 .. bound when not resolved); resolved: measured rather than bounded; nu: Satterthwaite
    degrees of freedom of its squared coefficient (0 when not in the fit).
    """

    value: float
    lo: float
    hi: float
    resolved: bool
    nu: float


@dataclass(frozen=True)
class MarkovTerm:
    """One IEEE 952 Annex C correlated or sinusoidal term of a fit
    (:mod:`pipeline.nav.markov_terms`).

    name: of EXTRA_TERMS; sigma: its standard deviation (rad or m/s for the bounded angle,
    rad/s or m/s^2 for the Markov rate), for the sinusoid its amplitude A (rad/s or m/s^2),
    with its 68 % interval for the fitted time (the upper bound when not resolved); corr_s:
    the correlation time T [s], for the sinusoid its period 1 / f0 [s] (the point of least
    misfit); variance: the fitted coefficient (sigma^2 or A^2 as fitted, also when sigma
    reports a bound).
    """

    name: str
    sigma: NoiseTerm
    corr_s: float
    variance: float

    def avar(self, taus_s: np.ndarray) -> np.ndarray:
        """Its fitted AVAR at ``taus_s`` [unit^2/s^2]."""
        return self.variance * markov_column(self.name, taus_s, self.corr_s)


@dataclass(frozen=True)
class FitRange:
    """Which taus the fit of one axis used and how well the model fits them.

    tau_min_s, tau_max_s: the shortest and longest tau fitted [s] (every octave between is
    used); chi2_dof: chi-square per degree of freedom of the residuals against the Allan
    estimates' covariance (:func:`goodness`; 0 when dof is 0); dof: its degrees of freedom
    (taus fitted minus coefficients fitted); ok: the test at :data:`FIT_LEVEL` passes;
    terms: the names (of TERMS, then EXTRA_TERMS) of the terms with a non-zero coefficient.
    """

    tau_min_s: float
    tau_max_s: float
    chi2_dof: float
    dof: int
    ok: bool
    terms: tuple[str, ...]


@dataclass(frozen=True)
class AxisNoise:
    """The five terms of one axis, the fitted coefficients and the per-tau statistics.

    coefficients (5,): c = (Q^2, N^2, B^2, K^2, R^2) of the fit (0 for terms left out);
    bias_instability_tau_s: tau of the fitted ADEV minimum [s]; edf (T,): degrees of freedom
    used per tau; dominant (T,): index into TERMS of the term dominating the fit per tau;
    avar_lo, avar_hi (T,): 68 % chi-square interval of the measured AVAR per tau; fit: the
    taus fitted and the goodness of the fit (:class:`FitRange`); markov: the correlated and
    sinusoidal terms the fit took (empty unless the chi-square rule asked for them,
    :func:`_with_markov`, :func:`_with_sine`). dominant indexes TERMS + EXTRA_TERMS.
    """

    quantization: NoiseTerm
    white: NoiseTerm
    bias_instability: NoiseTerm
    rate_random_walk: NoiseTerm
    rate_ramp: NoiseTerm
    bias_instability_tau_s: float
    coefficients: np.ndarray
    edf: np.ndarray
    dominant: np.ndarray
    avar_lo: np.ndarray
    avar_hi: np.ndarray
    fit: FitRange
    markov: tuple[MarkovTerm, ...] = ()

    def term(self, name: str) -> NoiseTerm:
        """The term by its name in TERMS."""
        return getattr(self, name)

    def model_avar(self, taus_s: np.ndarray) -> np.ndarray:
        """Fitted AVAR at ``taus_s`` [unit^2/s^2]."""
        taus = np.asarray(taus_s, float)
        out = design(taus) @ self.coefficients
        for term in self.markov:
            out = out + term.avar(taus)
        return out


def _zero_axis(taus_s: np.ndarray) -> AxisNoise:
    n_tau = len(taus_s)
    z = NoiseTerm(0.0, 0.0, 0.0, False, 0.0)
    fit = FitRange(float(taus_s[0]) if n_tau else 0.0, float(taus_s[-1]) if n_tau else 0.0,
                   0.0, 0, False,
                   ())
    return AxisNoise(z, z, z, z, z, 0.0, np.zeros(5), np.ones(n_tau),
                     np.zeros(n_tau, dtype=np.int64), np.zeros(n_tau), np.zeros(n_tau), fit)


def _weighted_nnls(a: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    aw = a * w[:, None]
    scale = np.linalg.norm(aw, axis=0)
    scale[scale == 0] = 1.0
    c, _ = nnls(aw / scale, y * w, maxiter=200)
    return c / scale


def edf_table(m: np.ndarray, stride: np.ndarray, n_samples: int) -> dict[int, np.ndarray]:
    """EDF per tau for every noise exponent of :data:`pipeline.nav.allan.ALPHA` (shared by
    the axes of one record)."""
    return {al: edf_oadev(al, m, stride, n_samples) for al in sorted(set(ALPHA.values()))}


def position_counts(m: np.ndarray, stride: np.ndarray, n_samples: int) -> np.ndarray:
    """(T,) positions n = 0, s, 2 s, ... <= N - 2 m of each tau (as the accumulator sums)."""
    room = int(n_samples) - 2 * np.asarray(m, np.int64)
    return np.where(room >= 0, room // np.asarray(stride, np.int64) + 1, 0)


def covariance_basis(taus_s: np.ndarray, m: np.ndarray, stride: np.ndarray,
                     n_samples: int) -> np.ndarray:
    """(T, T, 4, 4) basis of the octave estimates' covariance
    (:func:`pipeline.nav.allan_cov.cov_basis`), shared by the axes of one record."""
    taus = np.asarray(taus_s, float)
    if len(taus) == 0:
        return np.zeros((0, 0, N_RANDOM, N_RANDOM))
    period_s = float(taus[0] / m[0])
    count = np.maximum(position_counts(m, stride, n_samples), 1)
    return cov_basis(np.asarray(m), np.asarray(stride), count, period_s,
                     design(np.array([period_s]))[0, :N_RANDOM])


def covariance_basis_markov(taus_s: np.ndarray, m: np.ndarray, stride: np.ndarray,
                            n_samples: int, markov: tuple[tuple[str, float], ...],
                            base: np.ndarray) -> np.ndarray:
    """(T, T, 6, 6) basis of the octave estimates' covariance with the Markov terms of
    correlation times ``markov`` ((name, T [s]) of MARKOV_TERMS, one axis's:
    :func:`pipeline.nav.allan_cov.cov_basis_markov`); ``base``: :func:`covariance_basis`."""
    taus = np.asarray(taus_s, float)
    period_s = float(taus[0] / m[0])
    corr = dict(markov)
    t_any = next(iter(corr.values()))
    t_angle = corr.get(MARKOV_TERMS[0], t_any)
    t_rate = corr.get(MARKOV_TERMS[1], t_any)
    one = np.array([period_s])
    g = np.concatenate([design(one)[0, :N_RANDOM], markov_column(MARKOV_TERMS[0], one, t_angle),
                        markov_column(MARKOV_TERMS[1], one, t_rate)])
    count = np.maximum(position_counts(m, stride, n_samples), 1)
    return cov_basis_markov(np.asarray(m), np.asarray(stride), count, period_s, g, t_angle,
                            t_rate, base)


@dataclass(frozen=True)
class _Model:
    """The columns of a fit at every tau ``taus_s`` [s] of the record: the design ``a`` (T, J),
    the noise exponent of each column at each tau ``alpha`` (T, J) (for the EDF), the indices
    of the random terms' coefficients in the covariance basis's order, and the extra terms
    ((name, correlation time or period [s])) of columns 5, 6 and 7 (a zero column for one not
    taken)."""

    a: np.ndarray
    alpha: np.ndarray
    random: np.ndarray
    taus_s: np.ndarray
    markov: tuple[tuple[str, float], ...] = ()


def _five_term_model(taus_s: np.ndarray) -> _Model:
    alpha = np.array([ALPHA[t] for t in TERMS])
    return _Model(design(taus_s), np.tile(alpha, (len(taus_s), 1)), np.arange(N_RANDOM),
                  np.asarray(taus_s, float))


def _markov_model(taus_s: np.ndarray, markov: tuple[tuple[str, float], ...]) -> _Model:
    """The five terms, both Markov columns and the sinusoid's (zero where ``markov`` lacks the
    term); the random terms those of the Markov basis when a Markov term is taken, else the
    four of the record's basis (the sinusoid adds none)."""
    base = _five_term_model(taus_s)
    corr = dict(markov)
    cols, alphas = [base.a], [base.alpha]
    for name in EXTRA_TERMS:
        if name in corr:
            cols.append(markov_column(name, taus_s, corr[name])[:, None])
            alphas.append(markov_alpha(name, taus_s, corr[name])[:, None])
        else:
            cols.append(np.zeros((len(taus_s), 1)))
            alphas.append(np.zeros((len(taus_s), 1), dtype=np.int64))
    random = MARKOV_RANDOM if set(corr) & set(MARKOV_TERMS) else np.arange(N_RANDOM)
    return _Model(np.hstack(cols), np.hstack(alphas), random, base.taus_s, markov)


def _fit_weighted(a: np.ndarray, y: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
                  rows: slice, alpha: np.ndarray) -> np.ndarray:
    """Coefficients (J,) of the reweighted non-negative fit to the taus ``rows`` of the design
    ``a`` (T, J) and the Allan variance ``y`` (T,) (module docstring); ``alpha`` (T, J): the
    noise exponent of each column at each tau."""
    a, y, alpha = a[rows], y[rows], alpha[rows]
    edf = edf_by_alpha[0][rows].copy()
    model = np.maximum(y, 1e-3 * y.max())
    c = np.zeros(a.shape[1])
    for _ in range(4):
        c_new = _weighted_nnls(a, y, 1.0 / (model * np.sqrt(2.0 / edf)))
        fitted = (a * c_new).sum(axis=1)
        c = c_new
        if not np.all(fitted > 0):
            break
        model = fitted
        edf = _edf_of(a, c, edf_by_alpha, alpha, rows)
    return c


def _edf_of(a: np.ndarray, c: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
            alpha: np.ndarray, rows: slice) -> np.ndarray:
    """EDF per tau of the term dominating the model ``a @ c`` there (taus ``rows`` of the
    record's :func:`edf_table`; ``alpha`` the exponents of those rows)."""
    dominant = np.argmax(a * c, axis=1)
    return np.array([edf_by_alpha[int(alpha[i, d])][rows][i] for i, d in enumerate(dominant)])


@dataclass(frozen=True)
class _Linear:
    """The fit as a linear map of its taus' Allan variances y: c_active = G y; cov_y: the
    covariance of y for the fitted model (:mod:`pipeline.nav.allan_cov`); ``g_free`` the map
    to c_active with the correlation times and periods fitted free as well (linearised about
    the fit: their uncertainty in the coefficients' variances; G when there are none)."""

    active: np.ndarray
    g: np.ndarray
    cov_y: np.ndarray
    g_free: np.ndarray


def _weighted_pinv(design: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(K, T) the weighted least-squares map of the columns ``design`` (T, K), weights w."""
    aw = design * w[:, None]
    scale = np.linalg.norm(aw, axis=0)
    scale[scale == 0] = 1.0
    return np.linalg.pinv(aw / scale) / scale[:, None] * w[None, :]


def _linear(a: np.ndarray, c: np.ndarray, edf: np.ndarray, cov_by_term: np.ndarray,
            random: np.ndarray, times: np.ndarray | None = None) -> _Linear:
    """:class:`_Linear` of coefficients ``c`` fitted to the design rows ``a`` (T, J) with EDFs
    ``edf`` (T,) (the last pass's weights) and the covariance basis of those taus, whose terms
    are the coefficients ``random`` of ``c``; ``times`` (T, E): the model's derivatives in the
    log of each correlation time or period fitted (:func:`_time_columns`; none: None)."""
    w = 1.0 / ((a @ c) * np.sqrt(2.0 / edf))
    active = np.flatnonzero(c > 0)
    g = _weighted_pinv(a[:, active], w)
    g_free = g if times is None else _weighted_pinv(np.hstack([a[:, active], times]), w)[
        :active.size]
    cr = c[random]
    return _Linear(active, g, np.einsum("abjk,j,k->ab", cov_by_term, cr, cr), g_free)


def _time_columns(model: _Model, c: np.ndarray, taus_s: np.ndarray) -> np.ndarray | None:
    """(T, E) the derivative of the model in log T of each extra term taken (its correlation
    time or period T; central difference of step :data:`TIME_STEP`), or None when none is
    taken."""
    cols = []
    for name, corr_s in model.markov:
        coef = c[len(TERMS) + EXTRA_TERMS.index(name)]
        if coef > 0:
            up = markov_column(name, taus_s, corr_s * math.exp(TIME_STEP))
            down = markov_column(name, taus_s, corr_s * math.exp(-TIME_STEP))
            cols.append(coef * (up - down) / (2.0 * TIME_STEP))
    return np.column_stack(cols) if cols else None


def goodness(a: np.ndarray, y: np.ndarray, c: np.ndarray, lin: _Linear) -> tuple[float, int]:
    """(chi-square, degrees of freedom) of the residuals r = y - a c of a fit.

    The residuals are r = (I - H) y with H = a_active G the fit's hat matrix, so their
    covariance is (I - H) Cov(y) (I - H)^T, of rank T - J (J fitted coefficients); the
    statistic r^T pinv(Cov r) r (over the positive eigenvalues of Cov r) is chi-square with
    T - J degrees of freedom for Gaussian estimates (the Allan variances are chi-square
    themselves, so this is an approximation where their EDF is small, the longest taus).
    Computed relative to the model, so that taus many decades apart weigh alike in the
    pseudo-inverse. dof 0: (0, 0)."""
    dof = len(y) - lin.active.size
    model = a @ c
    if dof < 1 or not np.all(model > 0):
        return 0.0, max(dof, 0)
    rel = 1.0 / model
    proj = np.eye(len(y)) - a[:, lin.active] @ lin.g
    cov_r = (proj @ lin.cov_y @ proj.T) * np.outer(rel, rel)
    r = (y - model) * rel
    # the covariance model is positive semi-definite up to rounding: an eigenvalue below the
    # cut (negative ones included, which a pseudo-inverse by |eigenvalue| would keep and
    # invert, making the statistic negative) is a direction of no variance, left out
    w, v = np.linalg.eigh(cov_r)
    keep = w > 1e-10 * w.max()
    proj_r = v[:, keep].T @ r
    return float(np.sum(proj_r**2 / w[keep])), dof


@dataclass(frozen=True)
class _Choice:
    """A fit of ``model`` over the taus from index ``first`` on: coefficients, chi-square and
    its dof."""

    first: int
    c: np.ndarray
    lin: _Linear
    chi2: float
    dof: int
    model: _Model

    @property
    def ok(self) -> bool:
        """The chi-square test at :data:`FIT_LEVEL` passes (False when dof is 0)."""
        return self.dof >= 1 and self.chi2 <= float(chi2_ppf(FIT_LEVEL, self.dof))


def _fit_from(model: _Model, y: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
              cov_rows: np.ndarray, first: int) -> _Choice | None:
    """The fit of ``model`` to the taus from ``first`` on (``cov_rows``: the covariance basis
    of those taus), or None when every coefficient comes out 0. Each extra term taken counts
    one more fitted parameter (its correlation time or period) in the degrees of freedom and
    in the coefficients' covariance (:func:`_time_columns`)."""
    rows = slice(first, None)
    c = _fit_weighted(model.a, y, edf_by_alpha, rows, model.alpha)
    if not np.any(c > 0):
        return None
    edf = _edf_of(model.a[rows], c, edf_by_alpha, model.alpha[rows], rows)
    times = _time_columns(model, c, model.taus_s[rows])
    lin = _linear(model.a[rows], c, edf, cov_rows, model.random, times)
    chi2, dof = goodness(model.a[rows], y[rows], c, lin)
    n_times = 0 if times is None else times.shape[1]
    return _Choice(first, c, lin, chi2, max(dof - n_times, 0), model)


def _choose_taus(model: _Model, y: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
                 cov_by_term: np.ndarray) -> _Choice:
    """The fit from the shortest tau at which the five terms pass the chi-square test
    (:data:`FIT_LEVEL`), trying each octave from the first on while :data:`MIN_FIT_TAUS`
    remain; when none passes, the one of smallest chi-square per degree of freedom.

    Short taus are left out only when they are what the model misses: a later start is taken
    only if leaving the taus before it out lowers the chi-square significantly (by more than
    the :data:`DROP_LEVEL` quantile of chi-square with as many degrees of freedom as taus left
    out). A misfit elsewhere (the longest taus, whose few degrees of freedom make the test an
    approximation) then keeps every tau and widens the intervals instead of discarding the
    taus that resolve the white noise."""
    n_tau = len(y)
    tried: list[_Choice] = []
    for first in range(max(1, n_tau - MIN_FIT_TAUS + 1)):
        rows = slice(first, None)
        if not np.any(y[rows] > 0):
            break
        choice = _fit_from(model, y, edf_by_alpha, cov_by_term[rows, rows], first)
        if choice is None:
            continue
        if choice.ok and (not tried or _drop_pays(tried[0], choice)):
            return choice
        tried.append(choice)
    judged = [t for t in tried[1:] if t.dof >= 1 and _drop_pays(tried[0], t)]
    if judged:
        return min(judged, key=lambda t: t.chi2 / t.dof)
    return tried[0]


def _drop_pays(base: _Choice, later: _Choice) -> bool:
    """Whether the taus ``later`` leaves out of ``base`` carry a significant share of its
    chi-square (the test of :func:`_choose_taus`)."""
    dropped = base.dof - later.dof
    if dropped < 1 or base.dof < 1:
        return dropped >= 1
    return base.chi2 - later.chi2 > float(chi2_ppf(DROP_LEVEL, dropped))


@dataclass(frozen=True)
class _Taus:
    """The record's octave taus [s], cluster sizes, strides, increments and its
    :func:`covariance_basis`, for the Markov terms' covariance bases (made per axis, kept by
    correlation times in ``bases``)."""

    taus_s: np.ndarray
    m: np.ndarray
    stride: np.ndarray
    n_samples: int
    base: np.ndarray
    bases: dict[tuple[tuple[str, float], ...], np.ndarray] = field(default_factory=dict)

    def markov_basis(self, times: tuple[tuple[str, float], ...]) -> np.ndarray:
        """:func:`covariance_basis_markov` of every tau for these correlation times."""
        if times not in self.bases:
            self.bases[times] = covariance_basis_markov(self.taus_s, self.m, self.stride,
                                                        self.n_samples, times, self.base)
        return self.bases[times]

    def basis_of(self, model: _Model) -> np.ndarray:
        """The covariance basis a model's random terms index: the Markov basis of its Markov
        terms' times, or the record's own when it has none (the sinusoid needs none)."""
        times = tuple((n, t) for n, t in model.markov if n in MARKOV_TERMS)
        return self.markov_basis(times) if times else self.base


def _markov_grid(taus_s: np.ndarray, first: int) -> np.ndarray:
    """Correlation times tried: the record's first tau times 2^(k / MARKOV_GRID_PER_OCTAVE),
    from the first tau fitted (index ``first``) to the last (shorter or longer ones make a
    Markov term the white or the walk term the five already have); one grid for every start,
    so that the starts share their covariance bases."""
    k = np.arange(int(math.floor(math.log2(taus_s[-1] / taus_s[0]) * MARKOV_GRID_PER_OCTAVE
                                 + 1e-9)) + 1)
    grid = taus_s[0] * 2.0 ** (k / MARKOV_GRID_PER_OCTAVE)
    return grid[grid >= taus_s[first] * (1.0 - 1e-9)]


def _markov_cost(a5: np.ndarray, y: np.ndarray, w: np.ndarray, taus_s: np.ndarray,
                 times: tuple[tuple[str, float], ...]) -> float:
    """Weighted square misfit of the columns ``a5`` (the five terms, and any extra ones kept)
    plus the extra terms of ``times`` (inf when one of those comes out 0 or the solver
    fails)."""
    a = np.hstack([a5] + [markov_column(n, taus_s, t)[:, None] for n, t in times])
    try:
        c = _weighted_nnls(a, y, w)
    except PipelineError:  # a column all but collinear with the others: not this point
        return math.inf
    if not np.all(c[a5.shape[1]:] > 0):
        return math.inf
    return float(np.sum(((a @ c - y) * w) ** 2))


def _best_times(base: _Choice, y: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
                rec: _Taus, names: tuple[str, ...], weighted_by: _Choice | None = None
                ) -> tuple[tuple[str, float], ...] | None:
    """The correlation times of the Markov terms ``names`` whose fit, weighted as the
    five-term fit ``base`` was (or the fit ``weighted_by``, from the same start), leaves the
    least weighted square misfit at its taus: the best point of :func:`_markov_grid`, then
    each time refined within half a grid step by a golden section search on log T
    (:data:`REFINE_STEPS`); None when no grid point gives every term a share of the fit."""
    rows = slice(base.first, None)
    taus = rec.taus_s[rows]
    grid = _markov_grid(rec.taus_s, base.first)
    weights = base if weighted_by is None else weighted_by
    fitted = weights.model.a[rows] @ weights.c
    edf = _edf_of(weights.model.a[rows], weights.c, edf_by_alpha, weights.model.alpha[rows],
                  rows)
    w = 1.0 / (fitted * np.sqrt(2.0 / edf))
    kept = np.flatnonzero(np.any(base.model.a[rows] != 0.0, axis=0))
    a5, yr = base.model.a[rows][:, kept], y[rows]
    best, best_cost = None, math.inf
    for idx in np.ndindex(*(len(grid),) * len(names)):
        times = tuple((n, float(grid[i])) for n, i in zip(names, idx, strict=True))
        cost = _markov_cost(a5, yr, w, taus, times)
        if cost < best_cost:
            best, best_cost = times, cost
    if best is None:
        return None
    half = 0.5 / MARKOV_GRID_PER_OCTAVE * math.log(2.0)
    current = dict(best)
    for name in names:
        def cost_of(log_t: float, name: str = name) -> float:
            trial = dict(current)
            trial[name] = math.exp(log_t)
            return _markov_cost(a5, yr, w, taus, tuple(trial.items()))
        x_best, f_best = _golden(cost_of, math.log(current[name]), half)
        if f_best < best_cost:
            current[name], best_cost = math.exp(x_best), f_best
    return tuple((n, float(current[n])) for n in names)


def _golden(cost_of: Callable[[float], float], centre: float,
            half: float) -> tuple[float, float]:
    """(x, cost) of least ``cost_of`` in centre +- half by a golden-section search of
    :data:`REFINE_STEPS` steps."""
    lo, hi = centre - half, centre + half
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - golden * (hi - lo), lo + golden * (hi - lo)
    f1, f2 = cost_of(x1), cost_of(x2)
    for _ in range(REFINE_STEPS):
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - golden * (hi - lo)
            f1 = cost_of(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + golden * (hi - lo)
            f2 = cost_of(x2)
    return (x1, f1) if f1 < f2 else (x2, f2)


def _with_markov(base: _Choice, y: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
                 rec: _Taus) -> _Choice:
    """The five-term fit ``base`` (:func:`_choose_taus`), or one with a Markov rate from an
    earlier start where that pays (:func:`_markov_earlier`), or else, over its taus, a fit with
    IEEE 952 Annex C's correlated terms where they pay (:func:`_markov_over`). A fit of the five
    terms that passes its test from the first tau is a record they describe: no correlated
    term is tried (the search over T would find chance improvements)."""
    if base.ok and base.first == 0:
        return base
    early = _markov_earlier(base, y, edf_by_alpha, rec)
    return early if early is not None else _markov_over(base, y, edf_by_alpha, rec)


def _markov_earlier(base: _Choice, y: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
                    rec: _Taus) -> _Choice | None:
    """A fit with a Markov rate from a start before that of the five-term fit ``base``: the
    shortest at which it passes the chi-square test, its rate is resolved (nu >=
    :data:`RESOLVED_NU`) and it lowers the chi-square of the five terms from the same start
    by more than the :data:`DROP_LEVEL` quantile of chi-square with
    :data:`MARKOV_PARAMETERS` degrees of freedom, that level holding for the search over every
    correlation time of :func:`_markov_grid` and start tried as a whole (Bonferroni). None
    when no start does (or ``base`` starts at the first tau).

    Why: a Markov rate of correlation time T is a rate random walk below T and white noise
    above it, a hump the five terms cannot follow; they pass only from taus well beyond T,
    where the rate's share looks like white noise, and the white noise fitted there is the
    rate's (20-41 times the true N on a simulated white + Markov record, T 20 s), over taus
    where the term itself has nothing left to fit. From the start it needs, it is resolved and
    N with it. Only the rate: a bounded angle from earlier starts took over the lasergyro's
    white noise (its accelerometer Y's model 2.1 times the measured deviation), and a
    correlation time below the second tau, the unit's own filtering of its samples (a
    first-order low pass of white noise is a Markov rate), is left out by the five terms'
    start instead, so that its share at the long taus stays in N, which the 1 sigma uses."""
    if base.first < 1:
        return None
    grid = _markov_grid(rec.taus_s, 0)
    level = 1.0 - (1.0 - DROP_LEVEL) / (len(grid) * base.first)
    bound = float(chi2_ppf(level, MARKOV_PARAMETERS))
    rate = len(TERMS) + EXTRA_TERMS.index(MARKOV_TERMS[1])
    for first in range(base.first):
        rows = slice(first, None)
        plain = _fit_from(base.model, y, edf_by_alpha, rec.basis_of(base.model)[rows, rows],
                          first)
        if plain is None or plain.dof < 1 or np.any(plain.model.a[rows] @ plain.c <= 0):
            continue
        fit = _rate_fit(plain, y, edf_by_alpha, rec)
        if (fit is not None and fit.ok and plain.chi2 - fit.chi2 > bound
                and _nu(fit, rate) >= RESOLVED_NU):
            return fit
    return None


def _rate_fit(plain: _Choice, y: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
              rec: _Taus) -> _Choice | None:
    """The five terms of ``plain`` and a Markov rate over its taus, T found with the five
    terms' weights, then again with that fit's own; None when T falls below the second tau
    (:func:`_markov_earlier`), the rate takes no share or the solver fails."""
    rows = slice(plain.first, None)
    rate = len(TERMS) + EXTRA_TERMS.index(MARKOV_TERMS[1])
    fit = None
    for _ in range(2):
        times = _best_times(plain, y, edf_by_alpha, rec, (MARKOV_TERMS[1],), fit)
        if times is None or times[0][1] < rec.taus_s[min(1, len(rec.taus_s) - 1)]:
            break
        try:
            again = _fit_from(_markov_model(rec.taus_s, times), y, edf_by_alpha,
                              rec.markov_basis(times)[rows, rows], plain.first)
        except PipelineError:  # the solver did not converge on these columns: not taken
            break
        if again is None or again.c[rate] <= 0:
            break
        fit = again
    return fit


def _markov_over(base: _Choice, y: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
                 rec: _Taus) -> _Choice:
    """The five-term fit ``base``, or that fit with IEEE 952 Annex C's correlated terms (a
    bounded angle, a Markov rate, or both; :mod:`pipeline.nav.markov_terms`) over the same
    taus when they lower its chi-square significantly: by more than the :data:`DROP_LEVEL`
    quantile of chi-square with :data:`MARKOV_PARAMETERS` degrees of freedom per term added
    (the same rule that leaves short taus out), and both only when they beat the better single
    one by that margin too. A record the five terms describe keeps them alone."""
    n_fit = len(y) - base.first
    if (base.dof < 1 or n_fit < MIN_FIT_TAUS or _markov_cannot_pay(base)
            or np.any(base.model.a[base.first:] @ base.c <= 0)):
        return base
    rows = slice(base.first, None)
    fits: list[_Choice] = []
    for names in ((MARKOV_TERMS[0],), (MARKOV_TERMS[1],), MARKOV_TERMS):
        times = _best_times(base, y, edf_by_alpha, rec, names)
        if times is None:
            continue
        model = _markov_model(rec.taus_s, (*times, *[(n, t) for n, t in base.model.markov
                                                      if n == SINE_TERM]))
        try:
            fit = _fit_from(model, y, edf_by_alpha, rec.markov_basis(times)[rows, rows],
                            base.first)
        except PipelineError:  # the solver did not converge on these columns: not taken
            continue
        if fit is None or fit.dof < 1 or not np.all(fit.c[len(TERMS):][
                [MARKOV_TERMS.index(n) for n in names]] > 0):
            continue
        if _markov_pays(base, fit, len(names)):
            fits.append(fit)
    def count(f: _Choice) -> int:
        return sum(n in MARKOV_TERMS for n, _t in f.model.markov)

    singles = [f for f in fits if count(f) == 1]
    best = min(singles, key=lambda f: f.chi2) if singles else base
    both = [f for f in fits if count(f) == 2]
    if both and (best is base or _markov_pays(best, both[0], 1)):
        best = both[0]
    return best


def _with_sine(choice: _Choice, y: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
               rec: _Taus) -> _Choice:
    """The fit ``choice`` (:func:`_with_markov`), or one with IEEE 952 Annex C's sinusoid (a
    vibration line) added to its terms, from the shortest start at which that passes the
    chi-square test and the sinusoid pays: it lowers the chi-square of the same terms without
    it, from the same start, by more than the :data:`DROP_LEVEL` quantile of chi-square with
    :data:`MARKOV_PARAMETERS` degrees of freedom (its amplitude and its period), that level
    holding for the search over every period and start tried as a whole (Bonferroni's bound,
    each octave of periods one trial: the :data:`SINE_GRID_PER_OCTAVE` periods of an octave
    resolve one line's zeros, not independent chances; counted per period, the bound refused
    the Xsens unit's accelerometer Z line, four cycles of 12.2 s plain in its 1-s means, and
    per octave five-term records take a chance line on 0.6 % of their axes,
    ``benchmarks/false_terms.py``), and its amplitude is resolved (nu >=
    :data:`RESOLVED_NU`). A line the fit cannot tell from zero, or that beats the chi-square
    only as the best of many tries, is a chance improvement of the search, not a line.

    Starts up to the choice's own are tried (all of them when the choice fails its test): a
    line the five terms lack makes them fail at every start that holds it, so the choice
    leaves those taus out; with the line, they are fitted again. A fit that passes from the
    first tau is a record its terms describe: no sinusoid is tried."""
    if choice.ok and choice.first == 0:
        return choice
    last = choice.first if choice.ok else len(y) - MIN_FIT_TAUS
    for first in range(max(0, last) + 1):
        rows = slice(first, None)
        if not np.any(y[rows] > 0):
            break
        plain = choice if first == choice.first else _fit_from(
            choice.model, y, edf_by_alpha, rec.basis_of(choice.model)[rows, rows], first)
        if plain is None or plain.dof < 1:
            continue
        # the drop the best of the periods tried at each of the starts must beat: DROP_LEVEL
        # for the search as a whole (Bonferroni over the octaves of periods and the starts),
        # which alone finds a chance improvement; a fit whose whole chi-square is below it
        # cannot pay, and is not searched
        periods = _sine_periods(rec.taus_s[first:])
        trials = math.ceil(len(periods) / SINE_GRID_PER_OCTAVE) * (last + 1)
        level = 1.0 - (1.0 - DROP_LEVEL) / trials
        bound = float(chi2_ppf(level, MARKOV_PARAMETERS))
        if plain.chi2 <= bound:
            continue
        sine = _sine_fit(plain, y, edf_by_alpha, rec, periods)
        if (sine is not None and sine.ok and plain.chi2 - sine.chi2 > bound
                and _nu(sine, len(TERMS) + EXTRA_TERMS.index(SINE_TERM)) >= RESOLVED_NU):
            return sine
    return choice


def _sine_periods(taus_s: np.ndarray) -> np.ndarray:
    """Periods [s] tried for a line over the taus ``taus_s`` fitted: from the first (a shorter
    line aliases at the octave taus) to the one whose Allan deviation peaks at the last
    (T = tau / :data:`SINE_PEAK`), :data:`SINE_GRID_PER_OCTAVE` to the octave."""
    octaves = math.log2(taus_s[-1] / SINE_PEAK / taus_s[0])
    return taus_s[0] * 2.0 ** (np.arange(int(octaves * SINE_GRID_PER_OCTAVE) + 1)
                               / SINE_GRID_PER_OCTAVE)


def _sine_fit(plain: _Choice, y: np.ndarray, edf_by_alpha: dict[int, np.ndarray],
              rec: _Taus, grid: np.ndarray) -> _Choice | None:
    """The fit ``plain`` with a sinusoid added over its taus, of the period whose fit
    (weighted as ``plain`` was) leaves the least weighted square misfit: the best of ``grid``
    (:func:`_sine_periods`) refined within half a step by a golden-section search on log T.
    None when no period gives the sinusoid a share of the fit, or the solver fails."""
    rows = slice(plain.first, None)
    taus = rec.taus_s[rows]
    a_rows = plain.model.a[rows]
    kept = np.flatnonzero(np.any(a_rows != 0.0, axis=0))
    edf = _edf_of(a_rows, plain.c, edf_by_alpha, plain.model.alpha[rows], rows)
    w = 1.0 / ((a_rows @ plain.c) * np.sqrt(2.0 / edf))
    a_fixed, yr = a_rows[:, kept], y[rows]

    def cost_of(log_t: float) -> float:
        return _markov_cost(a_fixed, yr, w, taus, ((SINE_TERM, math.exp(log_t)),))

    costs = [cost_of(math.log(t)) for t in grid]
    if not np.isfinite(np.min(costs)):
        return None
    log_t, _ = _golden(cost_of, math.log(grid[int(np.argmin(costs))]),
                       0.5 / SINE_GRID_PER_OCTAVE * math.log(2.0))
    if not math.isfinite(cost_of(log_t)):
        log_t = math.log(grid[int(np.argmin(costs))])
    model = _markov_model(rec.taus_s, (*[(n, t) for n, t in plain.model.markov
                                         if n != SINE_TERM], (SINE_TERM, math.exp(log_t))))
    try:
        fit = _fit_from(model, y, edf_by_alpha, rec.basis_of(model)[rows, rows], plain.first)
    except PipelineError:  # the solver did not converge on these columns: not taken
        return None
    if fit is None or fit.dof < 1 or fit.c[len(TERMS) + EXTRA_TERMS.index(SINE_TERM)] <= 0:
        return None
    return fit


def _markov_cannot_pay(base: _Choice) -> bool:
    """Whether the chi-square of ``base`` is too small for any Markov term to lower it
    significantly (then none is tried)."""
    return base.chi2 <= float(chi2_ppf(DROP_LEVEL, MARKOV_PARAMETERS))


def _markov_pays(smaller: _Choice, larger: _Choice, added: int) -> bool:
    """Whether ``added`` Markov terms lower the chi-square of ``smaller`` significantly."""
    return smaller.chi2 - larger.chi2 > float(chi2_ppf(DROP_LEVEL, MARKOV_PARAMETERS * added))


def _variance(j: int, choice: _Choice) -> float:
    """The variance of coefficient ``j`` of a fit (0 when it is not in the fit), times
    chi-square / dof when the fit fails its test and that ratio exceeds 1 (the residuals then
    say the model is short)."""
    hit = np.flatnonzero(choice.lin.active == j)
    if choice.c[j] <= 0 or not hit.size:
        return 0.0
    g = choice.lin.g_free[hit[0]]
    var = max(float(g @ choice.lin.cov_y @ g), 1e-300 * choice.c[j] ** 2)
    if not choice.ok and choice.dof >= 1:
        var *= max(1.0, choice.chi2 / choice.dof)
    return var


def _nu(choice: _Choice, j: int) -> float:
    """Satterthwaite degrees of freedom 2 c^2 / var(c) of coefficient ``j`` of a fit (0 when
    it is not in the fit; :func:`_variance`)."""
    var = _variance(j, choice)
    return 2.0 * choice.c[j] ** 2 / var if var > 0 else 0.0


def _term(j: int, choice: _Choice, a: np.ndarray, dominant: np.ndarray,
          hi_y: np.ndarray) -> NoiseTerm:
    """Term ``j`` (of TERMS + MARKOV_TERMS) of a fit: resolved with its interval, or the upper
    bound (module docstring); the coefficient's variance times chi-square / dof when the fit
    fails the test and that ratio exceeds 1 (the residuals then say the model is short)."""
    c = choice.c
    var = _variance(j, choice)
    nu = _nu(choice, j)
    # a line need not dominate a tau: its shape (zeros at the multiples of its period) tells
    # it from the power laws where it is only a part of the Allan variance
    shown = bool(np.any(dominant[choice.first:] == j)) or j == len(TERMS) + EXTRA_TERMS.index(
        SINE_TERM)
    if shown and c[j] > 0 and nu >= RESOLVED_NU:
        c_lo = nu * c[j] / float(chi2_ppf(TAIL_HI, nu))
        c_hi = nu * c[j] / float(chi2_ppf(TAIL_LO, nu))
        return NoiseTerm(math.sqrt(c[j]), math.sqrt(c_lo), math.sqrt(c_hi), True, float(nu))
    # the measured deviation's upper band at the tau where it binds the term, or, for a term
    # the fit holds but cannot resolve, its coefficient plus two of its (widened) sd, whichever
    # is larger: the band alone, a minimum over many taus, falls below a term the fit sees
    col = a[:, j]
    band = float(np.min(hi_y[col > 0] / col[col > 0])) if np.any(col > 0) else 0.0
    bound_c = max(band, c[j] + 2.0 * math.sqrt(var))
    bound = math.sqrt(bound_c)
    return NoiseTerm(bound, 0.0, bound, False, float(nu))


def fit_axis(taus_s: np.ndarray, m: np.ndarray, stride: np.ndarray, avar: np.ndarray,
             n_samples: int, edf_by_alpha: dict[int, np.ndarray] | None = None,
             cov_by_term: np.ndarray | None = None) -> AxisNoise:
    """Fit the five terms of one axis to its Allan variance (T,) at taus_s with cluster sizes
    m and strides (for the EDF) over ``n_samples`` increments, from the shortest tau at which
    they pass the chi-square test on, with the correlated terms where the chi-square asks for
    them (:func:`_with_markov`); see the module docstring. ``edf_by_alpha``: :func:`edf_table`
    of these taus; ``cov_by_term``: :func:`covariance_basis` of them (each computed when not
    given)."""
    taus = np.asarray(taus_s, float)
    y = np.asarray(avar, float)
    n_tau = len(taus)
    if n_tau == 0 or not np.any(y > 0):
        return _zero_axis(taus)
    if edf_by_alpha is None:
        edf_by_alpha = edf_table(m, stride, n_samples)
    if cov_by_term is None:
        cov_by_term = covariance_basis(taus, m, stride, n_samples)
    choice = _choose_taus(_five_term_model(taus), y, edf_by_alpha, cov_by_term)
    rec = _Taus(taus, np.asarray(m), np.asarray(stride), int(n_samples), cov_by_term)
    choice = _with_sine(_with_markov(choice, y, edf_by_alpha, rec), y, edf_by_alpha, rec)
    c, a, alpha = choice.c, choice.model.a, choice.model.alpha
    dominant = np.argmax(a * c, axis=1) if np.any(c > 0) else np.ones(n_tau, dtype=np.int64)
    edf = np.array([edf_by_alpha[int(alpha[i, d])][i] for i, d in enumerate(dominant)])
    lo_y, hi_y = chi2_bounds(y, edf)
    quantization, white, bias_instability, rate_random_walk, rate_ramp = (
        _term(j, choice, a, dominant, hi_y) for j in range(len(TERMS)))
    markov = tuple(MarkovTerm(name, _term(len(TERMS) + EXTRA_TERMS.index(name), choice, a,
                                          dominant, hi_y), corr_s,
                              float(c[len(TERMS) + EXTRA_TERMS.index(name)]))
                   for name, corr_s in choice.model.markov
                   if c[len(TERMS) + EXTRA_TERMS.index(name)] > 0)
    grid = np.geomspace(taus[0], taus[-1], 256) if n_tau > 1 else taus
    model_grid = _markov_model(grid, choice.model.markov).a @ c if markov else design(grid) @ c
    tau_min = float(grid[int(np.argmin(model_grid))]) if np.any(model_grid > 0) else float(
        taus[int(np.argmin(y))])
    names = TERMS + EXTRA_TERMS
    fit = FitRange(tau_min_s=float(taus[choice.first]), tau_max_s=float(taus[-1]),
                   chi2_dof=choice.chi2 / choice.dof if choice.dof else 0.0, dof=choice.dof,
                   ok=choice.ok, terms=tuple(names[j] for j in np.flatnonzero(c > 0)))
    return AxisNoise(quantization=quantization, white=white, bias_instability=bias_instability,
                     rate_random_walk=rate_random_walk, rate_ramp=rate_ramp,
                     bias_instability_tau_s=tau_min, coefficients=c[:len(TERMS)], edf=edf,
                     dominant=dominant, avar_lo=lo_y, avar_hi=hi_y, fit=fit, markov=markov)
