"""The ``noise`` metadata record: IEEE Std 952 terms of every axis in the units users read.

Exactly these keys (issue 13; users' scripts read them), for each body axis x, y, z
(X right, Y forward, Z up):

    gyro_quantization_{axis}_urad       Q  [urad]
    gyro_arw_{axis}_dpsh                N  [deg/sqrt(h)]
    gyro_bias_instability_{axis}_dph    B  [deg/h]
    gyro_rrw_{axis}_dphpsh              K  [deg/h/sqrt(h)]
    gyro_rate_ramp_{axis}_dphph         R  [deg/h/h]
    accel_quantization_{axis}_mps       Q  [m/s]
    accel_vrw_{axis}_mpsph              N  [m/s/sqrt(h)]
    accel_bias_instability_{axis}_ug    B  [micro-g]
    accel_rrw_{axis}_ugpsh              K  [micro-g/sqrt(h)]
    accel_rate_ramp_{axis}_ugph         R  [micro-g/h]

each with ``<key>_lo`` and ``<key>_hi`` (the 68 % interval) and ``<key>_resolved`` ("true", or
"false" when the value is an upper bound and lo is 0), and ``max_tau_s``: the longest tau the
record supports. The fit of each sensor (``gyro``, ``accel``) and axis (issue 29):

    <sensor>_fit_chi2_dof_<axis>     chi-square per degree of freedom of the fit's residuals
                                     against the Allan estimates' covariance
    <sensor>_fit_dof_<axis>          its degrees of freedom (taus fitted - terms fitted)
    <sensor>_fit_ok_<axis>           "true" when the chi-square test at the 95 % level passes
    <sensor>_fit_tau_min_s_<axis>    the shortest tau fitted [s] (shorter ones left out)
    <sensor>_fit_tau_max_s_<axis>    the longest tau fitted [s]
    <sensor>_fit_terms_<axis>        the terms with a non-zero coefficient, comma-separated
                                     names (quantization, white, bias_instability,
                                     rate_random_walk, rate_ramp, then angle_markov,
                                     markov and sine when the fit took them)

IEEE 952 Annex C's correlated terms (:mod:`pipeline.nav.markov_terms`), only for the axes whose
fit took them (so a record the five terms describe holds none of these keys):

    gyro_markov_sigma_{axis}_dph            Markov rate: its standard deviation [deg/h]
    gyro_markov_tau_s_{axis}                its correlation time [s]
    gyro_angle_markov_sigma_{axis}_urad     bounded angle: its standard deviation [urad]
    gyro_angle_markov_tau_s_{axis}          its correlation time [s]
    accel_markov_sigma_{axis}_ug            Markov rate [micro-g]
    accel_markov_tau_s_{axis}               [s]
    accel_angle_markov_sigma_{axis}_mps     bounded velocity [m/s]
    accel_angle_markov_tau_s_{axis}         [s]

and its sinusoid (a vibration line, IEEE 952 Annex C), likewise only where the fit took one:

    gyro_sine_amplitude_{axis}_dph          the rate's amplitude A [deg/h]
    gyro_sine_period_s_{axis}               its period 1 / f0 [s]
    accel_sine_amplitude_{axis}_ug          [micro-g]
    accel_sine_period_s_{axis}              [s]

each sigma and amplitude with ``_lo``, ``_hi`` and ``_resolved`` as the terms above (the
interval for the fitted correlation time or period).

Values are ``repr`` of floats (metadata records hold strings). A record written before the
fit keys existed reads with no fits (:attr:`NoiseRecord.fits` empty).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from pipeline.archive.metadata.fields import RecordFields, flag_text, number_text
from pipeline.core.units import DEG_PER_RAD, DPH_PER_RADPS, MPS2_PER_UG, S_PER_H, SQRTS_PER_SQRTH
from pipeline.core.vocabulary import AXIS_KEYS, NOISE_RECORD

if TYPE_CHECKING:  # types only: the certificate reads these records without loading the
    # analysis (scipy, numba: about 2 s of imports on this machine)
    from pipeline.nav.noise import NoiseAnalysis

#: (sensor, term, key stem, unit suffix, factor from SI to the key's unit).
FIELDS: tuple[tuple[str, str, str, str, float], ...] = (
    ("gyro", "quantization", "gyro_quantization", "urad", 1e6),
    ("gyro", "white", "gyro_arw", "dpsh", DEG_PER_RAD * SQRTS_PER_SQRTH),
    ("gyro", "bias_instability", "gyro_bias_instability", "dph", DPH_PER_RADPS),
    ("gyro", "rate_random_walk", "gyro_rrw", "dphpsh", DPH_PER_RADPS * SQRTS_PER_SQRTH),
    ("gyro", "rate_ramp", "gyro_rate_ramp", "dphph", DPH_PER_RADPS * S_PER_H),
    ("accel", "quantization", "accel_quantization", "mps", 1.0),
    ("accel", "white", "accel_vrw", "mpsph", SQRTS_PER_SQRTH),
    ("accel", "bias_instability", "accel_bias_instability", "ug", 1.0 / MPS2_PER_UG),
    ("accel", "rate_random_walk", "accel_rrw", "ugpsh", SQRTS_PER_SQRTH / MPS2_PER_UG),
    ("accel", "rate_ramp", "accel_rate_ramp", "ugph", S_PER_H / MPS2_PER_UG),
)
MAX_TAU_KEY = "max_tau_s"
#: Suffixes of the interval and flag keys beside each term's value.
LO, HI, RESOLVED = "_lo", "_hi", "_resolved"
#: Correlated and sinusoidal terms: (sensor, term of pipeline.nav.markov_terms.EXTRA_TERMS,
#: key stem, unit suffix of the sigma or amplitude, factor from SI to it).
MARKOV_FIELDS: tuple[tuple[str, str, str, str, float], ...] = (
    ("gyro", "angle_markov", "gyro_angle_markov", "urad", 1e6),
    ("gyro", "markov", "gyro_markov", "dph", DPH_PER_RADPS),
    ("gyro", "sine", "gyro_sine", "dph", DPH_PER_RADPS),
    ("accel", "angle_markov", "accel_angle_markov", "mps", 1.0),
    ("accel", "markov", "accel_markov", "ug", 1.0 / MPS2_PER_UG),
    ("accel", "sine", "accel_sine", "ug", 1.0 / MPS2_PER_UG),
)
#: The correlated and sinusoidal terms' names as ``_fit_terms_`` lists them.
MARKOV_NAMES = ("angle_markov", "markov", "sine")
#: Key stems' ending of the sinusoid, whose keys name an amplitude and a period.
SINE_STEM = "_sine"
#: Sensors of the fit keys, in the record's order.
FIT_SENSORS = ("gyro", "accel")
#: Separator of the term names in ``<sensor>_fit_terms_<axis>``.
TERMS_SEPARATOR = ","


def is_flag_key(key: str) -> bool:
    """Whether a key of the record holds "true"/"false" (``_resolved``, ``_fit_ok_``)."""
    return key.endswith(RESOLVED) or any(key.startswith(f"{s}_fit_ok_") for s in FIT_SENSORS)


def fit_key(sensor: str, what: str, axis: str) -> str:
    """``<sensor>_fit_<what>_<axis>``, e.g. gyro_fit_chi2_dof_x."""
    return f"{sensor}_fit_{what}_{axis}"


def noise_key(stem: str, axis: str, unit: str) -> str:
    """``<stem>_<axis>_<unit>``, e.g. gyro_arw_x_dpsh."""
    return f"{stem}_{axis}_{unit}"


def term_keys() -> Iterator[tuple[int, tuple[str, str, str, str, float], str]]:
    """(axis index, the :data:`FIELDS` row, key) of every term value, in the record's order."""
    for row in FIELDS:
        for i, axis in enumerate(AXIS_KEYS):
            yield i, row, noise_key(row[2], axis, row[3])


def markov_keys(stem: str, axis: str, unit: str) -> tuple[str, str]:
    """(sigma key, correlation time key) of a correlated term, e.g. gyro_markov_sigma_x_dph,
    gyro_markov_tau_s_x; for the sinusoid (amplitude key, period key), e.g.
    gyro_sine_amplitude_x_dph, gyro_sine_period_s_x."""
    if stem.endswith(SINE_STEM):
        return f"{stem}_amplitude_{axis}_{unit}", f"{stem}_period_s_{axis}"
    return f"{stem}_sigma_{axis}_{unit}", f"{stem}_tau_s_{axis}"


@dataclass(frozen=True)
class NoiseTerm:
    """One term of one axis in the key's unit: value with its 68 % interval [lo, hi];
    ``resolved`` False when the value is an upper bound (then lo is 0)."""

    value: float
    lo: float
    hi: float
    resolved: bool


@dataclass(frozen=True)
class AxisFit:
    """The fit of one sensor axis: chi-square per degree of freedom, its degrees of freedom,
    whether the test passes, the taus fitted [s] and the terms fitted (module docstring)."""

    chi2_dof: float
    dof: int
    ok: bool
    tau_min_s: float
    tau_max_s: float
    terms: tuple[str, ...]

    def values(self, sensor: str, axis: str) -> dict[str, float | bool | str]:
        """The fit's keys of ``sensor`` and ``axis`` with their values."""
        return {fit_key(sensor, "chi2_dof", axis): self.chi2_dof,
                fit_key(sensor, "dof", axis): float(self.dof),
                fit_key(sensor, "ok", axis): self.ok,
                fit_key(sensor, "tau_min_s", axis): self.tau_min_s,
                fit_key(sensor, "tau_max_s", axis): self.tau_max_s,
                fit_key(sensor, "terms", axis): TERMS_SEPARATOR.join(self.terms)}

    @classmethod
    def read(cls, f: RecordFields, sensor: str, axis: str) -> AxisFit:
        """The fit of ``sensor`` and ``axis`` from a record's fields."""
        text = f.text(fit_key(sensor, "terms", axis))
        return cls(f.number(fit_key(sensor, "chi2_dof", axis)),
                   int(f.number(fit_key(sensor, "dof", axis))),
                   f.flag(fit_key(sensor, "ok", axis)),
                   f.number(fit_key(sensor, "tau_min_s", axis)),
                   f.number(fit_key(sensor, "tau_max_s", axis)),
                   tuple(t for t in text.split(TERMS_SEPARATOR) if t))


@dataclass(frozen=True)
class MarkovTerm:
    """A correlated term of one axis: its sigma in the key's unit (:class:`NoiseTerm`) and its
    correlation time [s]; for the sinusoid its amplitude and its period [s]."""

    sigma: NoiseTerm
    tau_s: float


@dataclass(frozen=True)
class NoiseRecord:
    """The ``noise`` record: ``terms`` by key (:func:`noise_key`, in the key's unit), the
    longest tau the record supports [s], ``fits`` by (sensor, axis) (empty for a record
    written before they existed) and the correlated and sinusoidal terms the fits took,
    ``markov`` by their sigma or amplitude key (:func:`markov_keys`)."""

    terms: dict[str, NoiseTerm]
    max_tau_s: float
    fits: dict[tuple[str, str], AxisFit] = field(default_factory=dict)
    markov: dict[str, MarkovTerm] = field(default_factory=dict)

    @classmethod
    def of_analysis(cls, analysis: NoiseAnalysis) -> NoiseRecord:
        """The record of an analysis (:func:`pipeline.nav.noise.analyse_noise`, SI units)."""
        terms: dict[str, NoiseTerm] = {}
        for i, (sensor, term, _stem, _unit, factor), key in term_keys():
            t = analysis.axes(sensor)[i].term(term)
            terms[key] = NoiseTerm(float(t.value) * factor, float(t.lo) * factor,
                                   float(t.hi) * factor, bool(t.resolved))
        fits = {}
        for sensor in FIT_SENSORS:
            for i, axis in enumerate(AXIS_KEYS):
                r = analysis.axes(sensor)[i].fit
                fits[(sensor, axis)] = AxisFit(float(r.chi2_dof), int(r.dof), bool(r.ok),
                                               float(r.tau_min_s), float(r.tau_max_s),
                                               tuple(r.terms))
        markov = {}
        for sensor, name, stem, unit, factor in MARKOV_FIELDS:
            for i, axis in enumerate(AXIS_KEYS):
                for m in analysis.axes(sensor)[i].markov:
                    if m.name == name:
                        t = m.sigma
                        markov[markov_keys(stem, axis, unit)[0]] = MarkovTerm(
                            NoiseTerm(float(t.value) * factor, float(t.lo) * factor,
                                      float(t.hi) * factor, bool(t.resolved)), float(m.corr_s))
        return cls(terms, float(analysis.max_tau_s), fits, markov)

    def values(self) -> dict[str, float | bool | str]:
        """The record's keys with numbers (bools for ``_resolved`` and ``_fit_ok_``, the
        comma-separated names for ``_fit_terms_``): what ``--json`` prints."""
        out: dict[str, float | bool | str] = {}
        for key, t in self.terms.items():
            out[key] = t.value
            out[key + LO] = t.lo
            out[key + HI] = t.hi
            out[key + RESOLVED] = t.resolved
        out[MAX_TAU_KEY] = self.max_tau_s
        for (sensor, axis), fit in self.fits.items():
            out.update(fit.values(sensor, axis))
        for key, m in self.markov.items():
            out[key] = m.sigma.value
            out[key + LO] = m.sigma.lo
            out[key + HI] = m.sigma.hi
            out[key + RESOLVED] = m.sigma.resolved
            out[_tau_key_of(key)] = m.tau_s
        return out

    def to_record(self) -> dict[str, str]:
        """The record's string map (module docstring)."""
        return {k: v if isinstance(v, str) else flag_text(v) if isinstance(v, bool)
                else number_text(v) for k, v in self.values().items()}

    @classmethod
    def from_record(cls, record: Mapping[str, str], archive: str = "archive") -> NoiseRecord:
        """Read a ``noise`` record: every term of :data:`FIELDS` with its interval and flag,
        and the fits when the record has them (a record written before them has none).

        Raises:
            ArchiveError: a key is missing or malformed (naming archive, record and key).
        """
        f = RecordFields(record, NOISE_RECORD, archive)
        terms = {key: NoiseTerm(f.number(key), f.number(key + LO), f.number(key + HI),
                                f.flag(key + RESOLVED))
                 for _i, _row, key in term_keys()}
        fits = {}
        if fit_key(FIT_SENSORS[0], "chi2_dof", AXIS_KEYS[0]) in record:
            fits = {(sensor, axis): AxisFit.read(f, sensor, axis)
                    for sensor in FIT_SENSORS for axis in AXIS_KEYS}
        markov = {}
        for _sensor, _name, stem, unit, _factor in MARKOV_FIELDS:
            for axis in AXIS_KEYS:
                key, tau_key = markov_keys(stem, axis, unit)
                if key in record:
                    markov[key] = MarkovTerm(NoiseTerm(f.number(key), f.number(key + LO),
                                                       f.number(key + HI),
                                                       f.flag(key + RESOLVED)),
                                             f.number(tau_key))
        return cls(terms, f.number(MAX_TAU_KEY), fits, markov)


def _tau_key_of(sigma_key: str) -> str:
    """The correlation time key beside a correlated term's sigma key."""
    for _sensor, _name, stem, unit, _factor in MARKOV_FIELDS:
        for axis in AXIS_KEYS:
            key, tau_key = markov_keys(stem, axis, unit)
            if key == sigma_key:
                return tau_key
    raise KeyError(sigma_key)


def noise_values(analysis: NoiseAnalysis) -> dict[str, float | bool | str]:
    """:meth:`NoiseRecord.values` of an analysis."""
    return NoiseRecord.of_analysis(analysis).values()


def noise_record(analysis: NoiseAnalysis) -> dict[str, str]:
    """The ``noise`` metadata record of an analysis (module docstring)."""
    return NoiseRecord.of_analysis(analysis).to_record()


def noise_values_from_record(record: Mapping[str, str], archive: str = "archive"
                             ) -> dict[str, float | bool | str]:
    """Parse a ``noise`` metadata record back into :func:`noise_values` form.

    Raises:
        ArchiveError: a key is missing or malformed (:meth:`NoiseRecord.from_record`).
    """
    return NoiseRecord.from_record(record, archive).values()
