"""The one call of the process stage: align, navigate both modes, three estimates, verify.

Inputs are the record's body increments (N, 3) [rad], [m/s] at ``period_s``; the site in rad
and m; the reference heading of the body Y axis [rad] (None: gyrocompass, with a warning that
the east bias is then unobservable). Times in the result are record seconds (0 at the start of
the first sample) unless named ``_nav_``.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pipeline.core import timing
from pipeline.core.errors import PipelineError
from pipeline.core.site import Site
from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG, S_PER_H, samples_in
from pipeline.core.vocabulary import Method
from pipeline.nav.alignment import gyrocompass, heading_rad, level
from pipeline.nav.allan_spans import LabelledAllan, analysis_by_attitude, combine_allan
from pipeline.nav.autogains import choose_gains
from pipeline.nav.blocks import ImuBlocks, WindowBlocks, as_blocks, collect, quiet_range, rechunk
from pipeline.nav.coloured import SigmaBudget, attitude_floors, sigma_budget
from pipeline.nav.earth import RATE_RADPS, gravity_mps2
from pipeline.nav.estimators import (
    BiasEstimate,
    ControlledPrediction,
    DirectSums,
    FitSettings,
    LoopErrorModel,
    controlled_coloured_sigma,
    controlled_estimate,
    free_residuals,
    predict_controlled,
    traditional_estimate,
    traditional_first_pass,
)
from pipeline.nav.gains import LoopGains, loop_from_gains
from pipeline.nav.noise import (
    NoiseAccumulator,
    NoiseAnalysis,
    NoiseLevels,
    analyse_noise,
    noise_levels_of,
)
from pipeline.nav.pose_motion import AttitudeSteps, attitude_labels, split_axes
from pipeline.nav.settings import CalibrationSettings
from pipeline.nav.strapdown import (
    NavConfig,
    Navigator,
    NavOutputs,
    NavResult,
    attitude_errors,
    nav_result,
    output_times,
)
from pipeline.nav.verify import Verification, verify


@dataclass(frozen=True)
class Calibration:
    """Everything :func:`calibrate` found.

    c_ref: C_b^n of the alignment; heading_ref_rad: the heading used (reference or
    gyrocompassed); nav: NavResult of [free, controlled] (batch 0 and 1) over the record after
    alignment (nav time 0 = record ``nav_start_s``), None when :func:`calibrate` gave them to
    a ``nav_sink`` instead; estimates: :class:`pipeline.core.vocabulary.Method`
    -> BiasEstimate (traditional None when the record is too short); noise: the
    record's white-noise levels; gains and (omega0 [rad/s], zeta, tau [s]) of the loop, whether
    chosen automatically, and the loop's predicted error; control_s_record: (start, end) of
    control [record s]; earth_rate_dph |mean gyro| and latitude_from_gyro_deg asin(w.f/|w||f|):
    the self-consistency check; verification: in-sample (and ``verification_other`` on an
    independent record when given); warnings: what the user should know; noise_terms: the
    IEEE Std 952 terms of the quiet samples (:func:`pipeline.nav.noise.analyse_noise`).
    """

    c_ref: np.ndarray
    heading_ref_rad: float
    nav_start_s: float
    nav: NavResult | None
    estimates: dict[str, BiasEstimate | None]
    noise: NoiseLevels
    gains: LoopGains
    loop: tuple[float, float, float]
    gains_auto: bool
    prediction: ControlledPrediction
    control_s_record: tuple[float, float]
    earth_rate_dph: float
    latitude_from_gyro_deg: float
    gravity_from_accel_mps2: float
    verification: Verification | None
    verification_other: Verification | None = None
    warnings: list[str] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)
    noise_terms: NoiseAnalysis | None = None


def _coloured_terms(terms: NoiseAnalysis) -> tuple[np.ndarray, np.ndarray] | None:
    """(B [rad/s], K [rad/s/sqrt(s)]) per body axis of the gyros for the sigma budget.

    A resolved term counts at its fitted coefficient c (Q^2 .. R^2 of
    :mod:`pipeline.nav.noise_terms`). An unresolved one counts at w c with w = nu / (nu + 2),
    nu its Satterthwaite degrees of freedom: c estimates the term's power with variance
    2 c^2 / nu, and w c is the least-mean-square-error multiple of it (w = c^2 / (c^2 +
    var c)), so a coefficient the fit cannot tell from nothing (nu -> 0) adds nothing and one
    near the resolved threshold (nu = 8) counts 80 %. Counting every fitted coefficient whole
    made the traditional 1 sigma of white-noise records 23-45 % too large
    (``benchmarks/accuracy.py``: the fit finds 0.002-0.012 deg/h of coloured sigma the records
    do not have, at nu = 0-3); counting them at their lower 1 sigma end made it 35-80 % too
    small on 4 h records with a rate random walk (``--coloured``: the walk's power is split
    over B, K and R at nu = 0.5-6, rarely resolved). A fitted rate ramp joins K as the random
    walk of equal Allan variance at the longest tau (R^2 tau^2 / 2 = K^2 tau / 3). None if all
    are zero."""
    names = ("bias_instability", "rate_random_walk", "rate_ramp")
    counted = np.zeros((len(terms.gyro), 3))
    for i, ax in enumerate(terms.gyro):
        for j, name in enumerate(names):
            c, term = float(ax.coefficients[2 + j]), ax.term(name)
            counted[i, j] = c if term.resolved else c * term.nu / (term.nu + 2.0)
    b = np.sqrt(counted[:, 0])
    k = np.sqrt(counted[:, 1] + 1.5 * counted[:, 2] * terms.max_tau_s)
    return (b, k) if np.any(b > 0) or np.any(k > 0) else None


def _apply_budget(est: BiasEstimate, budget: SigmaBudget) -> BiasEstimate:
    """The estimate with sigma_dph the budget's total; the terms and the dominant one go to
    details."""
    return dataclasses.replace(est, sigma_dph=budget.total_dph, details={
        **est.details,
        "sigma_white_dph": est.sigma_dph.tolist(),
        "sigma_terms_dph": {k: np.asarray(v).tolist() for k, v in budget.terms_dph.items()},
        "sigma_dominant": budget.dominant,
    })


def earth_rate_check(dtheta_rad: np.ndarray, dv_mps: np.ndarray, *,
                     period_s: float) -> tuple[float, float, float]:
    """The record's self-consistency from body increments (N, 3) [rad], [m/s] of a unit at
    rest: (earth_rate_dph, latitude_deg, gravity_mps2) = |mean gyro rate w| [deg/h] (the
    Earth rate the gyros see), asin(w.f / (|w||f|)) [deg] (the latitude: the vertical
    Earth-rate component is Omega sin L) and |mean specific force f| [m/s^2]."""
    return earth_rate_from_sums(np.asarray(dtheta_rad, float).sum(axis=0),
                                np.asarray(dv_mps, float).sum(axis=0), len(dtheta_rad),
                                period_s=period_s)


def earth_rate_from_sums(dtheta_sum_rad: np.ndarray, dv_sum_mps: np.ndarray, n: int, *,
                         period_s: float) -> tuple[float, float, float]:
    """:func:`earth_rate_check` from the sums (3,) of ``n`` increments."""
    w = np.asarray(dtheta_sum_rad, float)
    f = np.asarray(dv_sum_mps, float)
    cosang = float(w @ f / (np.linalg.norm(w) * np.linalg.norm(f)))
    return (float(np.linalg.norm(w)) * DPH_PER_RADPS / (n * period_s),
            math.degrees(math.asin(max(-1.0, min(1.0, cosang)))),
            float(np.linalg.norm(f)) / n / period_s)


def _quiet_count(flags: np.ndarray | None, per: int, n: int) -> int:
    """Quiet samples of ``n`` from per-block flags of ``per`` samples (samples past the last
    block take its flag, :func:`pipeline.nav.blocks.quiet_range`)."""
    if flags is None or len(flags) == 0:
        return n
    starts = np.minimum(np.arange(len(flags)) * per, n)
    ends = np.minimum(np.arange(1, len(flags) + 1) * per, n)
    ends[-1] = n
    return int((ends - starts)[flags].sum())


#: Samples whose per-sample quiet flags :func:`_quiet_seconds` makes at a time: about 16 B a
#: sample of index temporaries (:func:`pipeline.nav.blocks.quiet_range`), so the 16,384 s it
#: took at a time before were 105 MB at 400 Hz (the peak of process at 8 h); 2^20 samples keep
#: them near 16 MB at any rate.
QUIET_CHUNK = 1 << 20


def _quiet_seconds(flags: np.ndarray | None, per_block: int, start: int, stop: int,
                   per_s: int) -> np.ndarray:
    """((stop - start) // per_s,) bool: True for each second of samples start..stop whose
    samples are all quiet."""
    k = (stop - start) // per_s
    if flags is None:
        return np.ones(k, bool)
    out = np.empty(k, bool)
    step = max(1, QUIET_CHUNK // per_s)  # seconds at a time: the per-sample flags of a chunk
    for a in range(0, k, step):
        b = min(k, a + step)
        q = quiet_range(flags, per_block, start + a * per_s, start + b * per_s)
        assert q is not None
        out[a:b] = q.reshape(b - a, per_s).all(axis=1)
    return out


#: Samples per update of the noise accumulator: its temporaries are per chunk (about 200 B per
#: sample of what it is given), so feeding a record of 8 h at 400 Hz whole cost over 2 GB.
#: The quiet samples are regrouped into chunks of this size whatever the source's blocks, so
#: the noise terms of a record do not depend on how it is read.
NOISE_CHUNK = 1 << 16


def _noise_terms(dth: np.ndarray, dv: np.ndarray, period_s: float) -> NoiseAnalysis:
    """IEEE 952 terms of (N, 3) increments, the accumulator fed ``NOISE_CHUNK`` at a time
    (the same sums as one call up to float reassociation, 1e-12 relative)."""
    if len(dth) < 3:
        return analyse_noise(dth, dv, period_s)  # its own error for too short a record
    acc = NoiseAccumulator(period_s, len(dth))
    for a in range(0, len(dth), NOISE_CHUNK):
        acc.update(dth[a:a + NOISE_CHUNK], dv[a:a + NOISE_CHUNK])
    return acc.result()


@timing.timed("noise")
def _noise_update(acc: NoiseAccumulator, dth: np.ndarray, dv: np.ndarray) -> None:
    acc.update(dth, dv)


@timing.timed("noise")
def _noise_result(acc: NoiseAccumulator, attitudes: dict[int, LabelledAllan] | None = None
                  ) -> tuple[NoiseAnalysis, NoiseLevels]:
    """The IEEE 952 terms and the white levels of the same Allan accumulation (the axes of
    ``attitudes`` from theirs, :func:`pipeline.nav.allan_spans.analysis_by_attitude`)."""
    terms = (analysis_by_attitude(combine_allan([acc.allan()]), attitudes) if attitudes
             else acc.result())
    return terms, noise_levels_of(terms)


@dataclass(frozen=True)
class NoisePrefix:
    """The record's samples before the calibration's window (``blocks``) and their quiet flags
    per block of the calibration's ``block_s`` (``quiet_blocks``): quiet seconds the noise
    terms take too (the unit's noise is not the window's alone: the more still seconds, the
    longer the taus and the closer the terms, and the record's seconds are then the ones
    ``pipeline noise`` analyses)."""

    blocks: ImuBlocks
    quiet_blocks: np.ndarray

    def quiet_samples(self, per_block: int) -> int:
        """Quiet samples of the prefix."""
        return _quiet_count(np.asarray(self.quiet_blocks, bool), per_block,
                            self.blocks.n_samples)

    def quiet(self, per_block: int, attitudes: dict[int, LabelledAllan]
              ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Its quiet samples in order (every sample also to ``attitudes``, record sample 0 its
        first)."""
        at = 0
        for dth, dv in self.blocks.blocks():
            for by_attitude in attitudes.values():
                by_attitude.update(at, dth, dv)
            q = quiet_range(self.quiet_blocks, per_block, at, at + len(dth))
            yield (dth, dv) if q is None or q.all() else (dth[q], dv[q])
            at += len(dth)


@dataclass(frozen=True)
class NavBlock:
    """Consecutive 10 Hz outputs of both navigator modes, as :func:`calibrate` produces them.

    first: index of the block's first output among the record's (0 = the first after
    alignment); nav: those outputs of [free, controlled] (``nav.time_s`` [nav s], the same
    values as the whole record's ``time_s[first:first + M]``); c_ref: C_b^n of the alignment
    (for :meth:`NavResult.attitude_error_rad`); nav_start_s: the record time of nav time 0 [s].
    """

    first: int
    nav: NavResult
    c_ref: np.ndarray
    nav_start_s: float


#: What receives the navigator's outputs block after block, in order (:func:`calibrate`).
NavSink = Callable[[NavBlock], None]


class _Feed:
    """A :class:`Navigator` fed the part of each block that lies in samples lo..hi of the
    record; its outputs collected (``parts``; ``convert``-ed first when given), or, with a
    ``sink``, each given to it as a :class:`NavBlock` and only the first ``keep`` outputs
    collected (``convert``-ed too)."""

    def __init__(self, nav: Navigator, lo: int, hi: int, *, sink: NavSink | None = None,
                 keep: int | None = None, c_ref: np.ndarray | None = None,
                 nav_start_s: float = 0.0,
                 convert: Callable[[NavOutputs], Any] | None = None) -> None:
        self.nav, self.lo, self.hi = nav, lo, hi
        self.parts: list[Any] = []
        self.convert = convert
        self.sink, self.keep, self.c_ref, self.nav_start_s = sink, keep, c_ref, nav_start_s
        self.outputs = 0  # outputs produced so far

    def update(self, start: int, dth: np.ndarray, dv: np.ndarray) -> None:
        a, b = max(start, self.lo), min(start + len(dth), self.hi)
        if a >= b:
            return
        out = self.nav.feed(dth[a - start:b - start], dv[a - start:b - start])
        first, m = self.outputs, out.c_b_n.shape[1]
        self.outputs += m
        if self.sink is None:
            self.parts.append(out if self.convert is None else self.convert(out))
            return
        if m == 0:
            return
        if self.keep is not None and first < self.keep:
            k = min(m, self.keep - first)
            kept = NavOutputs(*(f[:, :k] for f in out))
            self.parts.append(kept if self.convert is None else self.convert(kept))
        cfg = self.nav.config
        assert self.c_ref is not None
        self.sink(NavBlock(first, nav_result([out], cfg.period_s, cfg.decimation, first=first),
                           self.c_ref, self.nav_start_s))


def _controlled_inputs(out: NavOutputs | NavResult, c_ref: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What :func:`pipeline.nav.estimators.controlled_estimate` reads of navigator outputs of
    both modes: the controlled mode's heading error H_hat - H_ref [rad] (M,), navigation-frame
    rate in body axes [rad/s] (M, 3) and V_E, V_N [m/s] (M, 2): 6 of the 38 numbers an output,
    the same bits as taken from the joined outputs (attitude errors are elementwise). With
    ``--control-s all`` every output is kept: 24 h at 100 Hz, 42 MB instead of 263 MB."""
    return (attitude_errors(out.c_b_n[1], c_ref)[:, 2], out.nav_rate_body_radps[1],
            out.velocity_enu_mps[1])


@dataclass(frozen=True)
class _Plan:
    """How one calibration lays over its record: samples of the record (n), of the alignment
    (na) and navigated after it (nav_samples, whole outputs of ``dec`` samples), the control
    span ctrl_s [s], the quiet flags per ``per_q`` samples (None: all quiet) and their count,
    and the outputs a ``nav_sink`` run keeps (None: all)."""

    source: ImuBlocks
    period_s: float
    site: Site
    settings: CalibrationSettings
    n: int
    na: int
    ctrl_s: float
    dec: int
    nav_samples: int
    flags: np.ndarray | None
    per_q: int
    n_quiet: int
    keep: int | None
    nav_sink: NavSink | None
    attitudes: AttitudeSteps | None = None
    noise_prefix: NoisePrefix | None = None

    @property
    def nav_start_s(self) -> float:
        """Record time of nav time 0, the end of the alignment [s]."""
        return self.na * self.period_s

    @property
    def nav_len_s(self) -> float:
        """Length of the record after alignment [s]."""
        return (self.n - self.na) * self.period_s


#: Seconds after alignment the traditional fit needs.
TRADITIONAL_MIN_S = 120.0
#: The traditional fit starts from the direct estimate when that bias would turn the free run
#: by more than this over the record [deg] (the paper's 1.7 deg/h over 70 min: 2 deg; a MEMS
#: unit's 250 deg/h over 15 min: 60 deg).
LARGE_BIAS_TURN_DEG = 5.0


def _plan(source: ImuBlocks, period_s: float, site: Site, settings: CalibrationSettings,
          quiet_blocks: np.ndarray | None, nav_sink: NavSink | None) -> _Plan:
    """The record's layout (:class:`_Plan`); PipelineError for too short a record."""
    align_s = settings.align_s
    n = source.n_samples
    na = samples_in(align_s, period_s)
    if na < 1 or na >= n:
        raise PipelineError(f"calibrate: align_s={align_s:g}: expected a positive alignment "
                            f"shorter than the record ({n * period_s:g} s)")
    nav_len_s = (n - na) * period_s
    ctrl = nav_len_s if settings.control_s is None else float(settings.control_s)
    if not 2.0 <= ctrl <= nav_len_s + 1e-9:
        raise PipelineError(
            f"calibrate: record of {n * period_s:g} s: expected at least align_s + control_s = "
            f"{align_s:g} + {ctrl:g} s")
    # Navigator outputs at 10 Hz whatever the rate (10 samples at 100 Hz, 40 at 400 Hz), so
    # their memory and the archive's /nav channels do not grow with the rate.
    dec = max(1, samples_in(0.1, period_s))
    flags = None if quiet_blocks is None else np.asarray(quiet_blocks, bool)
    per_q = max(1, samples_in(settings.block_s, period_s))
    nav_samples = (n - na) // dec * dec
    if nav_samples < 1:
        raise PipelineError(f"navigate: {n - na} samples: expected at least decimation={dec} "
                            "samples")
    # With a sink, the outputs kept: those ending up to 1 s past the control span (the
    # controlled window ends at its end, predict_controlled), at least 2.
    keep = None if nav_sink is None else max(2, int(math.floor((ctrl + 1.0) / (dec * period_s)))
                                             + 1)
    return _Plan(source, period_s, site, settings, n, na, ctrl, dec, nav_samples, flags, per_q,
                 _quiet_count(flags, per_q, n), keep, nav_sink)


def _align(dth: np.ndarray, dv: np.ndarray, heading_ref_rad: float | None, lat_rad: float,
           warn: list[str]) -> tuple[np.ndarray, float]:
    if heading_ref_rad is None:
        msg = ("no heading reference: gyrocompass alignment; the east gyro bias is absorbed "
               "into the heading (unobservable) and its estimate is meaningless")
        warnings.warn(msg, UserWarning, stacklevel=4)
        warn.append(msg)
        c = gyrocompass(dth, dv, lat_rad=lat_rad, warn=False)
        return c, heading_rad(c)
    return level(dv, heading_ref_rad=heading_ref_rad), float(heading_ref_rad)


def _level_record(plan: _Plan, warn: list[str]) -> tuple[np.ndarray, float]:
    """C_b^n and the heading [rad] of the alignment from its quiet samples."""
    dth_a, dv_a = collect(plan.source, 0, plan.na)
    q_a = quiet_range(plan.flags, plan.per_q, 0, plan.na)
    if q_a is not None:
        if not q_a.any():
            raise PipelineError(f"calibrate: no quiet second in the {plan.settings.align_s:g} s "
                                "of alignment")
        dth_a, dv_a = dth_a[q_a], dv_a[q_a]
    return _align(dth_a, dv_a, plan.site.heading_ref_rad, plan.site.lat_rad, warn)


def _nav_feed(plan: _Plan, c_ref: np.ndarray, h_ref: float, gains: LoopGains) -> _Feed:
    """Both navigator modes (free, controlled over the control span) fed the record after
    alignment; with a sink, only what the controlled estimate reads is kept."""
    config = NavConfig(np.stack([np.zeros(3), gains.as_array()]),
                       control_s=np.array([[0.0, 0.0], [0.0, plan.ctrl_s]]), decimation=plan.dec)
    nav = Navigator(plan.period_s, plan.site.position, c_ref, h_ref, config)
    return _Feed(nav, plan.na, plan.na + plan.nav_samples, sink=plan.nav_sink, keep=plan.keep,
                 c_ref=c_ref, nav_start_s=plan.nav_start_s,
                 convert=None if plan.nav_sink is None else
                 (lambda out: _controlled_inputs(out, c_ref)))


@dataclass
class _FirstPass:
    """What the first pass over the record gathered: the direct sums, the navigator of both
    modes (when the gains were given), the traditional fit's first pass, the noise terms and
    white levels and the quiet sums of dtheta [rad] and dv [m/s] for the Earth-rate check."""

    direct_sums: DirectSums
    nav: _Feed | None
    trad_first: _Feed | None
    terms: NoiseAnalysis
    noise: NoiseLevels
    w_sum: np.ndarray
    f_sum: np.ndarray


def _first_pass(plan: _Plan, c_ref: np.ndarray, h_ref: float) -> _FirstPass:
    """Pass 1 over the record: the noise accumulator (quiet samples, regrouped), the direct
    sums, the Earth-rate sums, the traditional fit's first pass and, when the gains are given,
    both navigator modes."""
    source, period_s, na, n = plan.source, plan.period_s, plan.na, plan.n
    site, settings = plan.site, plan.settings
    direct_sums = DirectSums(settings.direct_window_s or (plan.nav_start_s,
                                                          plan.nav_start_s + plan.ctrl_s),
                             period_s, n)
    nav = _nav_feed(plan, c_ref, h_ref, settings.gains) if settings.gains is not None else None
    trad_first: _Feed | None = None
    if plan.nav_len_s >= TRADITIONAL_MIN_S:
        trad_nav, trad_samples = traditional_first_pass(
            n_samples=n - na, period_s=period_s, position=site.position, c_ref=c_ref,
            heading_ref_rad=h_ref, decimation=plan.dec)
        # only the fit's residuals of each feed are kept (3 of the 19 numbers an output)
        trad_first = _Feed(trad_nav, na, na + trad_samples,
                           convert=lambda out: free_residuals(out, c_ref))
    n_quiet = plan.n_quiet
    if n_quiet < 3:
        analyse_noise(np.zeros((n_quiet, 3)), np.zeros((n_quiet, 3)), period_s)  # its error
    prefix = plan.noise_prefix
    acc = NoiseAccumulator(period_s, n_quiet + (prefix.quiet_samples(plan.per_q) if prefix
                                                else 0))
    attitudes = _attitude_accumulators(plan)
    offset = prefix.blocks.n_samples if prefix is not None else 0
    w_sum, f_sum = np.zeros(3), np.zeros(3)

    def quiet_blocks_of_pass() -> Iterator[tuple[np.ndarray, np.ndarray]]:
        at = 0
        for dth, dv in source.blocks():
            direct_sums.update(at, dth)
            if nav is not None:
                nav.update(at, dth, dv)
            if trad_first is not None:
                trad_first.update(at, dth, dv)
            q = quiet_range(plan.flags, plan.per_q, at, at + len(dth))
            for by_attitude in attitudes.values():
                by_attitude.update(offset + at, dth, dv)
            yield (dth, dv) if q is None or q.all() else (dth[q], dv[q])
            at += len(dth)

    if prefix is not None:  # its quiet seconds first, in record order
        for dth_q, dv_q in rechunk(prefix.quiet(plan.per_q, attitudes), NOISE_CHUNK):
            _noise_update(acc, dth_q, dv_q)
    for dth_q, dv_q in rechunk(quiet_blocks_of_pass(), NOISE_CHUNK):
        _noise_update(acc, dth_q, dv_q)
        w_sum += dth_q.sum(axis=0)
        f_sum += dv_q.sum(axis=0)
    terms, noise = _noise_result(acc, attitudes)
    return _FirstPass(direct_sums, nav, trad_first, terms, noise, w_sum, f_sum)


def _attitude_accumulators(plan: _Plan) -> dict[int, LabelledAllan]:
    """Per accelerometer axis analysed attitude by attitude, its accumulator of attitudes."""
    if plan.attitudes is None:
        return {}
    return {j: LabelledAllan(plan.period_s, plan.per_q, attitude_labels(plan.attitudes, j))
            for j in split_axes(plan.attitudes)}


def _noise_warnings(noise: NoiseLevels) -> list[str]:
    """A warning for each sensor whose white noise is only bounded by the Allan deviation."""
    out: list[str] = []
    for name, bounded, levels, unit in (
        ("gyro", noise.arw_bounded, noise.arw_dpsh, "deg/sqrt(h)"),
        ("accelerometer", noise.vrw_bounded, noise.vrw_mpsh, "m/s/sqrt(h)"),
    ):
        if bounded.any():
            axes = ", ".join(a for a, b in zip("XYZ", bounded, strict=True) if b)
            values = ", ".join(f"{v:.3g}" for v, b in zip(levels, bounded, strict=True) if b)
            out.append(f"{name} {axes}: no white noise found in the Allan deviation (vibration "
                       f"or quantisation); its upper bound {values} {unit} is used, so the "
                       "sigmas err on the safe side")
    return out


@dataclass(frozen=True)
class _Loop:
    """The control loop of a calibration: its gains (chosen automatically or not), the error
    model, the predicted error of the controlled estimate and the levelling's 1 sigma tilt
    [rad]."""

    gains: LoopGains
    auto: bool
    model: LoopErrorModel
    prediction: ControlledPrediction
    tilt0_sigma_rad: float


def _loop(plan: _Plan, c_ref: np.ndarray, noise: NoiseLevels, guess: np.ndarray) -> _Loop:
    """The loop's gains (given, or :func:`choose_gains` for the record's noise and the direct
    estimate ``guess`` [rad/s]), error model and prediction."""
    site, settings, ctrl = plan.site, plan.settings, plan.ctrl_s
    lat_rad, height_m = site.lat_rad, site.height_m
    g = float(gravity_mps2(lat_rad, height_m))
    tilt0 = float(np.mean(noise.vrw_mpss[:2])) / (g * math.sqrt(settings.align_s))
    gains = settings.gains
    if gains is None:
        gains = choose_gains(noise.arw_radpss, noise.vrw_mpss, lat_rad=lat_rad,
                             height_m=height_m, c_ref=c_ref, control_s=ctrl,
                             bias_guess_radps=guess, tilt0_sigma_rad=tilt0).gains
    model = LoopErrorModel(gains.as_array(), lat_rad=lat_rad, height_m=height_m, c_ref=c_ref,
                           arw_radpss=noise.arw_radpss, vrw_mpss=noise.vrw_mpss,
                           tilt0_sigma_rad=tilt0)
    start = settings.window_start_s
    pred = predict_controlled(model, control_nav_s=(0.0, ctrl), bias_guess_radps=guess,
                              start_s=None if start is None else start - plan.nav_start_s)
    return _Loop(gains, settings.gains is None, model, pred, tilt0)


def _controlled(plan: _Plan, c_ref: np.ndarray, h_ref: float, first: _FirstPass,
                loop: _Loop) -> tuple[BiasEstimate, NavResult | None]:
    """The controlled estimate from both navigator modes (the first pass's, or a pass of
    their own with automatic gains) and the NavResult when no sink took the outputs."""
    nav_run = first.nav
    if nav_run is None:  # automatic gains: both modes in a pass of their own
        nav_run = _nav_feed(plan, c_ref, h_ref, loop.gains)
        at = plan.na
        for dth, dv in plan.source.blocks(plan.na, plan.na + plan.nav_samples):
            nav_run.update(at, dth, dv)
            at += len(dth)
    nav: NavResult | None = None
    if plan.nav_sink is None:  # every output kept whole: the Calibration's nav
        nav = nav_result(nav_run.parts, plan.period_s, plan.dec)
        inputs = [_controlled_inputs(nav, c_ref)]
    else:  # the kept outputs, converted as they came
        inputs = nav_run.parts
    heading_err, rate_body, vel = (np.concatenate(x) for x in zip(*inputs, strict=True))
    time_s = output_times(0, len(heading_err), plan.period_s, plan.dec)
    nav_run.parts.clear()
    pred = loop.prediction
    if plan.keep is not None:  # only the control span's outputs: the window must lie in them
        assert (time_s.shape[0] == nav_run.outputs
                or time_s[-1] > pred.window_nav_s[1] + 1e-9), "controlled window not kept"
    ctl = controlled_estimate(time_s, rate_body, vel,
                              heading_err, c_ref=c_ref, lat_rad=plan.site.lat_rad,
                              height_m=plan.site.height_m, gains=tuple(loop.gains.as_array()),
                              window_nav_s=pred.window_nav_s, model=loop.model,
                              nav_start_s=plan.nav_start_s)
    ctl = dataclasses.replace(ctl, details={
        **ctl.details,
        "predicted_sigma_dph": pred.sigma_dph.tolist(),
        "predicted_transient_dph": pred.transient_dph.tolist(),
        "gains_auto": loop.auto,
    })
    return ctl, nav


def _traditional(plan: _Plan, c_ref: np.ndarray, h_ref: float, first: _FirstPass,
                 coloured: tuple[np.ndarray, np.ndarray] | None, direct: BiasEstimate,
                 warn: list[str]) -> BiasEstimate | None:
    """The traditional fit over the record after alignment (None, with a warning, when it is
    shorter than ``TRADITIONAL_MIN_S``). A bias that would turn the uncompensated free run by
    more than ``LARGE_BIAS_TURN_DEG`` over the record is fitted from the direct estimate: the
    navigator's errors are linear in the bias only for small turns."""
    first_pass = None
    if first.trad_first is not None:  # its feeds' residuals, the parts dropped once joined
        first_pass = np.concatenate(first.trad_first.parts, axis=1)
        first.trad_first.parts.clear()
    if plan.nav_len_s < TRADITIONAL_MIN_S:
        warn.append(f"traditional estimate skipped: {plan.nav_len_s:g} s after alignment, "
                    "expected at least 120 s")
        return None
    site, period_s = plan.site, plan.period_s
    turn_deg = float(np.linalg.norm(direct.bias_dph)) * plan.nav_len_s / S_PER_H
    start = direct.bias_dph / DPH_PER_RADPS if turn_deg > LARGE_BIAS_TURN_DEG else None
    fit = FitSettings(passes=plan.settings.traditional_passes, decimation=plan.dec,
                      quiet_s=_quiet_seconds(plan.flags, plan.per_q, plan.na, plan.n,
                                             samples_in(1.0, period_s)),
                      start_bias_radps=start)
    return traditional_estimate(WindowBlocks(plan.source, plan.na), None, period_s=period_s,
                                position=site.position, c_ref=c_ref, heading_ref_rad=h_ref,
                                arw_radpss=first.noise.arw_radpss,
                                vrw_mpss=first.noise.vrw_mpss, nav_start_s=plan.nav_start_s,
                                fit=fit, coloured_radps=coloured, first_pass=first_pass)


def _budgeted(plan: _Plan, c_ref: np.ndarray, made: dict[str, BiasEstimate | None],
              coloured_of: dict[str, Any]) -> dict[str, BiasEstimate | None]:
    """The estimates with sigma_dph their budget's total (:mod:`pipeline.nav.coloured`)."""
    site = plan.site
    g = float(gravity_mps2(site.lat_rad, site.height_m))
    floors = attitude_floors(c_ref, site.lat_rad, site.heading_ref_sigma_rad,
                             plan.settings.accel_bias_sigma_ug * MPS2_PER_UG / g)
    return {m: None if est is None
            else _apply_budget(est, sigma_budget(est.sigma_dph, coloured_of[m], floors))
            for m, est in made.items()}


def _verifications(plan: _Plan, c_ref: np.ndarray, h_ref: float,
                   ests: dict[str, BiasEstimate | None],
                   other_record: tuple[np.ndarray, np.ndarray] | ImuBlocks | None
                   ) -> tuple[Verification, Verification | None]:
    """Free mode without and with each estimate over the record after alignment and, when
    given, over an independent record aligned over its own first ``align_s``."""
    site, period_s, na, dec = plan.site, plan.period_s, plan.na, plan.dec
    comp = {k: v.bias_dph for k, v in ests.items() if v is not None}
    ver = verify(WindowBlocks(plan.source, na), None, period_s=period_s, position=site.position,
                 c_ref=c_ref, heading_ref_rad=h_ref, estimates_dph=comp, decimation=dec)
    if other_record is None:
        return ver, None
    other = (other_record if isinstance(other_record, ImuBlocks)
             else as_blocks(other_record[0], other_record[1], period_s))
    o_dth, o_dv = collect(other, 0, na)
    o_c, o_h = _align(o_dth, o_dv, site.heading_ref_rad, site.lat_rad, [])
    return ver, verify(WindowBlocks(other, na), None, period_s=period_s,
                       position=site.position, c_ref=o_c, heading_ref_rad=o_h,
                       estimates_dph=comp, decimation=dec)


def earth_rate_note(estimates: dict[str, BiasEstimate | None], arw_dpsh: np.ndarray,
                    quiet_s: float) -> str | None:
    """One note when this grade cannot sense the Earth rate on this record, else None.

    The gyros' error over the record on each body axis is the bias the best estimate (the
    smallest mean 1 sigma) found plus the white noise's mean over the quiet seconds
    (ARW / sqrt(record length)); where it exceeds the Earth rate, the mean gyro output says
    nothing about the Earth rate: no gyrocompass heading and no latitude check can come from
    this record (the checks' gyro-derived Earth rate and latitude are the biases'), while the
    estimates, which take the Earth rate from the site and the reference heading, stand.
    """
    made = [e for e in estimates.values() if e is not None]
    if not made or quiet_s <= 0:
        return None
    best = min(made, key=lambda e: float(np.mean(e.sigma_dph)))
    white_dph = np.asarray(arw_dpsh, float) / math.sqrt(quiet_s / S_PER_H)
    error_dph = np.abs(np.asarray(best.bias_dph, float)) + white_dph
    earth_dph = RATE_RADPS * DPH_PER_RADPS
    axis = int(np.argmax(error_dph))
    if error_dph[axis] <= earth_dph:
        return None
    return (f"this unit cannot sense the Earth rate on this record: its gyro bias and noise over "
            f"it ({error_dph[axis]:.3g} deg/h on {'XYZ'[axis]}) exceed the Earth rate "
            f"({earth_dph:.2f} deg/h), so there is no gyrocompass and no latitude check (the "
            "gyro-derived Earth rate and latitude of the checks are the biases', not the "
            "site's); the estimates take the Earth rate from the site and the reference heading")


@timing.timed("calibrate rest")
def calibrate(dtheta_rad: np.ndarray | ImuBlocks, dv_mps: np.ndarray | None, *, period_s: float,
              site: Site, settings: CalibrationSettings | None = None,
              other_record: tuple[np.ndarray, np.ndarray] | ImuBlocks | None = None,
              quiet_blocks: np.ndarray | None = None,
              nav_sink: NavSink | None = None,
              attitudes: AttitudeSteps | None = None,
              noise_prefix: NoisePrefix | None = None) -> Calibration:
    """Calibrate the gyro biases of a stationary record (module docstring for units).

    site: where the unit stood (its heading None: gyrocompass); settings: spans, loop and
    passes (:class:`pipeline.nav.settings.CalibrationSettings`, None: its defaults);
    other_record: (dtheta, dv) of an independent record of the same unit, aligned over its own
    first ``align_s``, for out-of-sample verification. quiet_blocks: (K,) bool per
    ``settings.block_s`` of the record (:func:`pipeline.nav.motion.detect_motion`): only quiet
    samples enter the levelling, the noise levels, the traditional fit's residuals and the
    Earth-rate check (None: all samples are quiet). The direct and controlled averages keep
    every sample of their window (see :func:`pipeline.nav.estimators.direct_estimate`).
    attitudes: the attitudes the quiet blocks' accelerometer axes stand in
    (:func:`pipeline.nav.pose_motion.attitude_steps` over the blocks of ``noise_prefix`` and
    the record's): an axis that stands in several is analysed attitude by attitude in the noise
    terms (:func:`pipeline.nav.allan_spans.analysis_by_attitude`; None: every axis joined).
    noise_prefix: samples before the record whose quiet seconds the noise terms take too
    (:class:`NoisePrefix`; None: the record's alone).

    The record: (dtheta_rad, dv_mps) (N, 3) arrays, or ``dtheta_rad`` an
    :class:`pipeline.nav.blocks.ImuBlocks` (``dv_mps`` None; ``other_record`` may be one too):
    the calibration makes passes over its blocks (one for the noise, direct and Earth-rate
    sums and, with given gains, both navigator modes; one for each traditional pass; one for
    the verification), so its memory does not grow with the record beyond the navigator's
    10 Hz outputs (none with a ``nav_sink``) and per-second flags.

    Each estimate's sigma_dph is the root sum of squares of its budget
    (:mod:`pipeline.nav.coloured`, details["sigma_terms_dph"] and ["sigma_dominant"]): white
    noise, the record's resolved bias instability and rate random walk, the reference heading's
    1 sigma ``site.heading_ref_sigma_deg`` and the levelling error of an accelerometer bias of
    1 sigma ``settings.accel_bias_sigma_ug`` per axis.

    nav_sink: given, it receives the navigator's outputs of both modes as they are produced,
    block after block in order (:class:`NavBlock`: together, the NavResult of the record), and
    the Calibration's ``nav`` is None: only the outputs of the control span (where the
    controlled window lies) are kept, and only what the controlled estimate reads of them (6
    float64 an output, not 19 for each mode), so the memory of the outputs does not grow with
    the record (87 MB at 8 h whole), and with ``control_s`` None (control over the whole
    record, every output kept) it grows by 48 B an output (42 MB at 24 h and 100 Hz, against
    263 MB). None: ``nav`` holds them all.
    """
    plan = replace(_plan(as_blocks(dtheta_rad, dv_mps, period_s), period_s, site,
                         settings or CalibrationSettings(), quiet_blocks, nav_sink),
                   attitudes=attitudes, noise_prefix=noise_prefix)
    warn: list[str] = []
    c_ref, h_ref = _level_record(plan, warn)
    first = _first_pass(plan, c_ref, h_ref)
    noise = first.noise
    warn += _noise_warnings(noise)
    direct = first.direct_sums.result(c_ref=c_ref, lat_rad=site.lat_rad,
                                      arw_radpss=noise.arw_radpss)
    loop = _loop(plan, c_ref, noise, direct.bias_dph / DPH_PER_RADPS)
    ctl, nav = _controlled(plan, c_ref, h_ref, first, loop)
    coloured = _coloured_terms(first.terms)
    trad = _traditional(plan, c_ref, h_ref, first, coloured, direct, warn)
    ests = _budgeted(plan, c_ref, {Method.CONTROLLED: ctl, Method.TRADITIONAL: trad,
                                   Method.DIRECT: direct}, {
        Method.CONTROLLED: (controlled_coloured_sigma(loop.model, loop.prediction.window_nav_s,
                                                      coloured) if coloured is not None else {}),
        Method.TRADITIONAL: trad.details["sigma_coloured_dph"] if trad is not None else {},
        Method.DIRECT: {},
    })
    ver, ver_other = _verifications(plan, c_ref, h_ref, ests, other_record)
    earth_rate_dph, lat_g, gravity = earth_rate_from_sums(first.w_sum, first.f_sum,
                                                          plan.n_quiet, period_s=period_s)
    unsensed = earth_rate_note(ests, noise.arw_dpsh, plan.n_quiet * period_s)
    if unsensed is not None:
        warn.append(unsensed)
    return Calibration(
        c_ref=c_ref,
        heading_ref_rad=h_ref,
        nav_start_s=plan.nav_start_s,
        nav=nav,
        estimates=ests,
        noise=noise,
        gains=loop.gains,
        loop=loop_from_gains(loop.gains, lat_rad=site.lat_rad, height_m=site.height_m),
        gains_auto=loop.auto,
        prediction=loop.prediction,
        control_s_record=(plan.nav_start_s, plan.nav_start_s + plan.ctrl_s),
        earth_rate_dph=earth_rate_dph,
        latitude_from_gyro_deg=lat_g,
        gravity_from_accel_mps2=gravity,
        verification=ver,
        verification_other=ver_other,
        warnings=warn,
        details={"tilt0_sigma_rad": loop.tilt0_sigma_rad, "quiet_fraction": plan.n_quiet / plan.n},
        noise_terms=first.terms,
    )
