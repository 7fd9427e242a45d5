"""The ``processing`` metadata record: how a record was processed and what it said of itself.

Keys (docs/design.md §3; users' scripts read them): ``software``; the gains ``k1_per_s``,
``k2_per_m``, ``k3_per_s``, ``omega0_radps``, ``zeta``, ``tau_s`` and ``gains_source``
(loop/auto/given); the options ``align_s``, ``control_s`` ("all" or seconds),
``traditional_passes``, ``gaps``, ``accel_bias_sigma_ug`` (the levelling's prior used); the span
``span_first_sample``, ``span_end_sample``, ``filled_samples``, ``quiet_fraction``,
``calibration_start_s``, ``disturbed_blocks``, the motion test's sensitivity
``motion_rate_threshold_dph``, ``motion_force_threshold_ug``, ``motion_tilt_threshold_deg``,
``motion_rotation_threshold_deg``; the session facts used ``latitude_deg``, ``heading_ref_deg``,
``heading_ref_sigma_deg``, ``height_m``, ``longitude_deg`` and ``source.<fact>`` (where each came
from); ``notes`` (JSON list); ``predicted_sigma_{axis}_dph``; per method ``window.<method>`` ("a..b"
[s]), ``epoch_s.<method>`` (the traditional fit's), the 1 sigma budget
``sigma.<method>.<term>_{axis}_dph`` with ``sigma.<method>.dominant_{axis}``; ``check.<name>``
(:func:`checks`), ``verify.<name>`` (:func:`verification_summary`); and the temperature, warm-up and
sufficiency keys of :func:`thermal_keys`. Numbers are ``repr`` of floats.

The whole record is one value, :class:`ProcessingRecord`: what process writes is its
``to_record`` (:func:`processing_record`, :func:`thermal_keys`), and ``from_record`` reads every
key back, so that a record read and written again is the same string map, key order included
(the windows are held as written, to 2 decimals). :class:`ProcessingView` reads the record key
by key for a reader that says "not available" of what an archive lacks (the certificate).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from pipeline.archive.metadata.fields import RecordFields, axis_keys, number_text
from pipeline.core.errors import ArchiveError
from pipeline.core.vocabulary import AXIS_KEYS, PROCESSING_RECORD
from pipeline.nav.settings import ACCEL_BIAS_SIGMA_UG
from pipeline.nav.thermal import TempSensitivity, needed_window_s

if TYPE_CHECKING:  # types only: the certificate reads this record without the navigator
    from pipeline.nav.calibration import Calibration
    from pipeline.nav.estimators import BiasEstimate

SOFTWARE_KEY = "software"
NOTES_KEY = "notes"
DISTURBED_BLOCKS_KEY = "disturbed_blocks"
WARMUP_KEY = "warmup_s"
TEMP_SWING_KEY = "temp_swing_c"
TEMP_NOTE_KEY = "temp_sensitivity_note"
TEMP_SENSITIVITY_KEYS = axis_keys("gyro_temp_sensitivity_{axis}_dph_per_c")
TEMP_SENSITIVITY_SIGMA_KEYS = axis_keys("gyro_temp_sensitivity_{axis}_sigma_dph_per_c")
TARGET_SIGMA_KEY = "sufficiency.target_sigma_dph"
#: The motion test's sensitivity: a disturbed second's rate [deg/h] and specific force
#: [micro-g] off the medians, a moved unit's tilt and net rotation [deg].
MOTION_SENSITIVITY_KEYS = ("motion_rate_threshold_dph", "motion_force_threshold_ug",
                           "motion_tilt_threshold_deg", "motion_rotation_threshold_deg")
#: The accelerometer-bias 1 sigma of the levelling floor used [micro-g].
ACCEL_BIAS_SIGMA_KEY = "accel_bias_sigma_ug"
#: The session facts the record holds (the ones the calibration used).
SITE_KEYS = ("latitude_deg", "heading_ref_deg", "heading_ref_sigma_deg", "height_m",
             "longitude_deg")


#: Names of :func:`checks` (``check.<name>``).
EARTH_RATE_CHECK = "earth_rate_dph"
LATITUDE_CHECK = "latitude_from_gyro_deg"
GRAVITY_CHECK = "gravity_from_accel_mps2"
ARW_CHECKS = axis_keys("arw_{axis}_dpsh")
VRW_CHECKS = axis_keys("vrw_{axis}_mpsh")
#: The free-mode maxima of :func:`verification_summary`, before and after each estimate.
VERIFICATION_MAXIMA = ("max_speed_mps", "max_heading_deg", "max_position_m")
#: ``verification_summary`` of the record itself and of the ``--verify`` record.
IN_SAMPLE, OTHER = "in_sample", "other"
BEFORE = "before"


#: Prefixes of the dotted keys: ``source.<fact>`` (where a session fact came from),
#: ``window.<method>`` (the estimate's window "a..b" [s]), ``check.<name>`` (one of
#: :func:`checks`), ``verify.<name>`` (one of :func:`verification_summary`) and
#: ``sufficiency.<method>_s`` (the window the method needs for the target [s]).
SOURCE, WINDOW, CHECK, VERIFY, SUFFICIENCY = "source", "window", "check", "verify", "sufficiency"


def dotted_key(prefix: str, name: str) -> str:
    """``<prefix>.<name>``, a key of the ``processing`` record (prefixes above)."""
    return f"{prefix}.{name}"


def sigma_term_key(method: str, term: str, axis: str) -> str:
    """``sigma.<method>.<term>_<axis>_dph``: one 1 sigma contribution [deg/h]."""
    return f"sigma.{method}.{term}_{axis}_dph"


def sigma_dominant_key(method: str, axis: str) -> str:
    """``sigma.<method>.dominant_<axis>``: the term that dominates one estimate's 1 sigma on
    one body axis (written by process, read by the certificate)."""
    return f"sigma.{method}.dominant_{axis}"


# --- writing -----------------------------------------------------------------------------------


class SiteFacts(Protocol):
    """The session facts the calibration used (degrees, metres)."""

    @property
    def latitude_deg(self) -> float: ...

    @property
    def longitude_deg(self) -> float: ...

    @property
    def height_m(self) -> float: ...

    @property
    def heading_ref_deg(self) -> float | None: ...  # always set where a calibration ran

    @property
    def heading_ref_sigma_deg(self) -> float: ...


@dataclass(frozen=True)
class ProcessingSettings:
    """What process was asked: where the gains came from (loop/auto/given), the alignment [s],
    the control span [s] (None: all), the traditional passes, the gap policy and the
    accelerometer-bias prior of the levelling used [micro-g]."""

    gains_source: str
    align_s: float
    control_s: float | None
    traditional_passes: int
    gaps: str
    accel_bias_sigma_ug: float = ACCEL_BIAS_SIGMA_UG


@dataclass(frozen=True)
class ProcessingSpan:
    """The samples calibrated: [first_sample, end_sample) with ``filled_samples`` filled, the
    quiet fraction of the motion blocks, the start of the calibration [s], the disturbed
    blocks and the motion test's sensitivity (:data:`MOTION_SENSITIVITY_KEYS`)."""

    first_sample: int
    end_sample: int
    filled_samples: int
    quiet_fraction: float
    calibration_start_s: float
    disturbed_blocks: int
    #: The motion test's sensitivity: (rate [deg/h], specific force [micro-g] of a disturbed
    #: second, tilt [deg] and net rotation [deg] of a moved unit); None: not known.
    sensitivity: tuple[float, float, float, float] | None = None


def checks(cal: Calibration) -> dict[str, float]:
    """Self-consistency of the record: gyro-derived Earth rate and latitude, |f|, noise."""
    out = {
        EARTH_RATE_CHECK: float(cal.earth_rate_dph),
        LATITUDE_CHECK: float(cal.latitude_from_gyro_deg),
        GRAVITY_CHECK: float(cal.gravity_from_accel_mps2),
    }
    for i in range(3):
        out[ARW_CHECKS[i]] = float(cal.noise.arw_dpsh[i])
        out[VRW_CHECKS[i]] = float(cal.noise.vrw_mpsh[i])
    return out


def verification_summary(cal: Calibration) -> dict[str, float]:
    """Free-mode maxima before/after each estimate and their ratios, flat keys.

    ``in_sample.*`` on the processed record itself, ``other.*`` on the --verify record.
    """
    out: dict[str, float] = {}
    speed, heading, position = VERIFICATION_MAXIMA
    for prefix, ver in ((IN_SAMPLE, cal.verification), (OTHER, cal.verification_other)):
        if ver is None:
            continue
        out[f"{prefix}.duration_s"] = ver.duration_s
        out[f"{prefix}.{BEFORE}.{speed}"] = ver.before.max_speed_mps
        out[f"{prefix}.{BEFORE}.{heading}"] = ver.before.max_heading_deg
        out[f"{prefix}.{BEFORE}.{position}"] = ver.before.max_position_m
        for m, after in ver.after.items():
            ratio = ver.ratio[m]
            out[f"{prefix}.{m}.{speed}"] = after.max_speed_mps
            out[f"{prefix}.{m}.{heading}"] = after.max_heading_deg
            out[f"{prefix}.{m}.{position}"] = after.max_position_m
            out[f"{prefix}.{m}.speed_ratio"] = ratio.speed
            out[f"{prefix}.{m}.heading_ratio"] = ratio.heading
            out[f"{prefix}.{m}.position_ratio"] = ratio.position
    return out


def sigma_budget_record(method: str, est: BiasEstimate) -> dict[str, str]:
    """``sigma.<method>.<term>_<axis>_dph`` (each 1 sigma contribution, :mod:`pipeline.nav.
    coloured`) and ``sigma.<method>.dominant_<axis>`` (the largest) of one estimate."""
    return MethodOutcome.of_estimate(est).budget_record(method)


def processing_record(cal: Calibration, estimates: Mapping[str, BiasEstimate],
                      settings: ProcessingSettings, span: ProcessingSpan, site: SiteFacts,
                      notes: list[str], sources: Mapping[str, str], software: str
                      ) -> dict[str, str]:
    """The ``processing`` record but for :func:`thermal_keys` (module docstring), in its
    key order (:meth:`ProcessingRecord.of_calibration`)."""
    return ProcessingRecord.of_calibration(cal, estimates, settings, span, site, notes, sources,
                                           software).to_record()


def thermal_keys(ts: TempSensitivity, warmup: float, estimates: Mapping[str, BiasEstimate],
                 target_sigma_dph: float | None = None) -> dict[str, str]:
    """Keys of the ``processing`` record for temperature, warm-up and data sufficiency, from
    the record's temperature sensitivity and warm-up time [s]
    (:class:`pipeline.nav.thermal.ThermalSums` of a record read block by block).

    ``gyro_temp_sensitivity_{axis}_dph_per_c`` and ``..._sigma_dph_per_c`` when the swing
    resolves it, else ``temp_sensitivity_note`` ("not resolvable: swing X deg C");
    ``temp_swing_c``; ``warmup_s`` (:func:`pipeline.nav.thermal.warmup_s`); with a target,
    ``sufficiency.target_sigma_dph`` and ``sufficiency.<method>_s``: the window each method
    needs for its worst axis to reach it on this record's noise budget
    (:func:`pipeline.nav.thermal.needed_window_s`; "inf" when its floors stay above).
    """
    return ThermalRecord.of_sensitivity(ts, warmup, estimates, target_sigma_dph).to_record()


def _needed_window_s(est: BiasEstimate, target_sigma_dph: float) -> float:
    """The window [s] ``est``'s worst axis needs to reach the target on its noise budget."""
    terms = est.details.get("sigma_terms_dph", {})
    w0 = float(est.window_end_s - est.window_start_s)
    need = 0.0
    for i in range(3):
        white = float(terms.get("white", est.sigma_dph)[i])
        rrw = float(terms.get("rate_random_walk", [0.0] * 3)[i])
        flat = math.sqrt(sum(float(terms.get(k, [0.0] * 3)[i]) ** 2 for k in
                             ("bias_instability", "heading_reference", "levelling")))
        need = max(need, needed_window_s(target_sigma_dph, w0, white, rrw, flat))
    return need


# --- the record as a value ---------------------------------------------------------------------

#: The gains' keys, in the record's order (:class:`RecordedGains`).
GAIN_KEYS = ("k1_per_s", "k2_per_m", "k3_per_s", "omega0_radps", "zeta", "tau_s")
#: The options' and the span's keys, in the record's order.
SETTINGS_KEYS = ("gains_source", "align_s", "control_s", "traditional_passes", "gaps",
                 ACCEL_BIAS_SIGMA_KEY)
SPAN_KEYS = ("span_first_sample", "span_end_sample", "filled_samples", "quiet_fraction",
             "calibration_start_s", DISTURBED_BLOCKS_KEY)
PREDICTED_SIGMA_KEYS = axis_keys("predicted_sigma_{axis}_dph")
#: ``control_s`` of a control span to the end of the record.
CONTROL_ALL = "all"
#: Prefixes of the per-method keys that are not :data:`WINDOW`: ``epoch_s.<method>`` and
#: ``sigma.<method>.<term>_<axis>_dph`` / ``sigma.<method>.dominant_<axis>``.
EPOCH, SIGMA = "epoch_s", "sigma"
#: Every key of the record whose name is fixed, in the record's order (the dotted ones are
#: built from :data:`DOTTED_PREFIXES`).
KEYS: tuple[str, ...] = (
    SOFTWARE_KEY, *GAIN_KEYS, *SETTINGS_KEYS, *SPAN_KEYS, *MOTION_SENSITIVITY_KEYS, *SITE_KEYS,
    NOTES_KEY, *PREDICTED_SIGMA_KEYS, TEMP_SWING_KEY, WARMUP_KEY,
    *(k for pair in zip(TEMP_SENSITIVITY_KEYS, TEMP_SENSITIVITY_SIGMA_KEYS, strict=True)
      for k in pair), TEMP_NOTE_KEY, TARGET_SIGMA_KEY)
DOTTED_PREFIXES = (SOURCE, WINDOW, EPOCH, SIGMA, CHECK, VERIFY, SUFFICIENCY)

Triple = tuple[float, float, float]


def _triple(values: Any) -> Triple:
    return float(values[0]), float(values[1]), float(values[2])


def window_text(start_s: float, end_s: float) -> str:
    """``window.<method>``'s text: "a..b", record time [s] to 2 decimals."""
    return f"{start_s:.2f}..{end_s:.2f}"


@dataclass(frozen=True)
class RecordedGains:
    """The control loop's gains as written: K1 [1/s], K2 [1/m], K3 [1/s] and the natural
    frequency [rad/s], damping ratio and heading time constant [s] they give."""

    k1_per_s: float
    k2_per_m: float
    k3_per_s: float
    omega0_radps: float
    zeta: float
    tau_s: float


@dataclass(frozen=True)
class MethodOutcome:
    """What the record says of one method's estimate.

    Attributes:
        window_s: Its window, record time [s], as written: to 2 decimals (:func:`window_text`).
        epoch_s: The traditional fit's residual epoch [s], None for the other methods.
        sigma_terms_dph: Each 1 sigma contribution by term, body X, Y, Z [deg/h], in the
            record's order.
        dominant: The largest term per body axis, None when not written.
    """

    window_s: tuple[float, float]
    epoch_s: float | None = None
    sigma_terms_dph: Mapping[str, Triple] = field(default_factory=dict)
    dominant: tuple[str, str, str] | None = None

    @classmethod
    def of_estimate(cls, est: BiasEstimate) -> MethodOutcome:
        """The outcome of a :class:`pipeline.nav.estimators.BiasEstimate` (its window rounded
        as the record writes it)."""
        a, b = window_text(est.window_start_s, est.window_end_s).split("..")
        epoch = est.details.get("epoch_s")
        dominant = est.details.get("sigma_dominant", [])
        return cls((float(a), float(b)), None if epoch is None else float(epoch),
                   {t: _triple(v) for t, v in est.details.get("sigma_terms_dph", {}).items()},
                   (str(dominant[0]), str(dominant[1]), str(dominant[2])) if dominant else None)

    def to_record(self, method: str) -> dict[str, str]:
        """``window.<method>``, ``epoch_s.<method>`` and the 1 sigma budget's keys."""
        out = {dotted_key(WINDOW, method): window_text(*self.window_s)}
        if self.epoch_s is not None:
            out[dotted_key(EPOCH, method)] = number_text(self.epoch_s)
        out.update(self.budget_record(method))
        return out

    def budget_record(self, method: str) -> dict[str, str]:
        """The 1 sigma budget's keys: per body axis each term, then the dominant one."""
        out: dict[str, str] = {}
        for i, axis in enumerate(AXIS_KEYS):
            for term, values in self.sigma_terms_dph.items():
                out[sigma_term_key(method, term, axis)] = number_text(values[i])
            if self.dominant is not None:
                out[sigma_dominant_key(method, axis)] = self.dominant[i]
        return out


@dataclass(frozen=True)
class ThermalRecord:
    """The temperature, warm-up and sufficiency keys (:func:`thermal_keys`).

    Attributes:
        swing_c: Max - min of the 1 s temperature means [deg C].
        warmup_s: The warm-up time [s].
        sensitivity_dph_per_c: Gyro-bias temperature sensitivity, body X, Y, Z [deg/h/degC]
            with its 1 sigma, None when the swing does not resolve it.
        note: Why it is not resolved ("" when it is).
        target_sigma_dph: The sufficiency target [deg/h], None when not asked.
        sufficiency_s: The window each method needs for it [s] (inf: never), by method.
    """

    swing_c: float
    warmup_s: float
    sensitivity_dph_per_c: tuple[Triple, Triple] | None
    note: str = ""
    target_sigma_dph: float | None = None
    sufficiency_s: Mapping[str, float] = field(default_factory=dict)

    @classmethod
    def of_sensitivity(cls, ts: TempSensitivity, warmup_s: float,
                       estimates: Mapping[str, BiasEstimate],
                       target_sigma_dph: float | None = None) -> ThermalRecord:
        """The keys of :func:`thermal_keys` as a value."""
        sensitivity = (_triple(ts.dph_per_c), _triple(ts.sigma_dph_per_c)) if ts.resolved else None
        need = {} if target_sigma_dph is None else {
            m: _needed_window_s(est, target_sigma_dph) for m, est in estimates.items()}
        return cls(float(ts.swing_c), float(warmup_s), sensitivity,
                   "" if ts.resolved else ts.note, target_sigma_dph, need)

    def to_record(self) -> dict[str, str]:
        """The keys in the record's order."""
        out = {TEMP_SWING_KEY: number_text(self.swing_c), WARMUP_KEY: number_text(self.warmup_s)}
        if self.sensitivity_dph_per_c is not None:
            value, sigma = self.sensitivity_dph_per_c
            for i in range(3):
                out[TEMP_SENSITIVITY_KEYS[i]] = number_text(value[i])
                out[TEMP_SENSITIVITY_SIGMA_KEYS[i]] = number_text(sigma[i])
        else:
            out[TEMP_NOTE_KEY] = self.note
        if self.target_sigma_dph is not None:
            out[TARGET_SIGMA_KEY] = number_text(self.target_sigma_dph)
            for m, need_s in self.sufficiency_s.items():
                out[dotted_key(SUFFICIENCY, f"{m}_s")] = number_text(need_s)
        return out


@dataclass(frozen=True)
class ProcessingRecord:
    """The whole ``processing`` record as a value: ``to_record`` writes exactly what process
    writes, ``from_record`` reads every key back (a round trip both ways, key order included).

    Attributes:
        software: ``pipeline <version>``.
        gains: The control loop's gains.
        settings: What process was asked.
        span: The samples calibrated.
        site: The session facts used, by :data:`SITE_KEYS` [deg, m].
        notes: What the user should know.
        sources: Where each session fact came from, by fact.
        predicted_sigma_dph: The predicted controlled 1 sigma, body X, Y, Z [deg/h].
        methods: Each estimate's window, epoch and 1 sigma budget, by method.
        checks: :func:`checks`, by name.
        verification: :func:`verification_summary`, by name.
        thermal: The temperature keys, None when not written.
    """

    software: str
    gains: RecordedGains
    settings: ProcessingSettings
    span: ProcessingSpan
    site: Mapping[str, float]
    notes: tuple[str, ...]
    sources: Mapping[str, str]
    predicted_sigma_dph: Triple
    methods: Mapping[str, MethodOutcome]
    checks: Mapping[str, float]
    verification: Mapping[str, float]
    thermal: ThermalRecord | None = None

    @classmethod
    def of_calibration(cls, cal: Calibration, estimates: Mapping[str, BiasEstimate],
                       settings: ProcessingSettings, span: ProcessingSpan, site: SiteFacts,
                       notes: list[str], sources: Mapping[str, str], software: str
                       ) -> ProcessingRecord:
        """The record of a calibration but for :attr:`thermal`.

        Args:
            cal: The calibration (gains, prediction, checks, verification).
            estimates: The estimates it could make, by method.
            settings: What process was asked.
            span: The samples calibrated.
            site: The session facts used.
            notes: What the user should know.
            sources: Where each session fact came from, by fact.
            software: ``pipeline <version>``.
        """
        g = cal.gains
        return cls(software, RecordedGains(g.k1_per_s, g.k2_per_m, g.k3_per_s, g.omega0_radps,
                                           g.zeta, g.tau_s),
                   settings, span, {k: float(getattr(site, k)) for k in SITE_KEYS},
                   tuple(notes), dict(sources), _triple(cal.prediction.total_dph),
                   {m: MethodOutcome.of_estimate(est) for m, est in estimates.items()},
                   checks(cal), verification_summary(cal))

    def to_record(self) -> dict[str, str]:
        """The record's string map, in its key order (module docstring)."""
        g, s, p = self.gains, self.settings, self.span
        rec = {SOFTWARE_KEY: self.software}
        rec.update({k: number_text(getattr(g, k)) for k in GAIN_KEYS})
        rec.update(zip(SETTINGS_KEYS, (
            s.gains_source, number_text(s.align_s),
            CONTROL_ALL if s.control_s is None else number_text(s.control_s),
            str(s.traditional_passes), s.gaps, number_text(s.accel_bias_sigma_ug)), strict=True))
        rec.update(zip(SPAN_KEYS, (
            str(p.first_sample), str(p.end_sample), str(p.filled_samples),
            number_text(p.quiet_fraction), number_text(p.calibration_start_s),
            str(p.disturbed_blocks)), strict=True))
        if p.sensitivity is not None:
            rec.update({k: number_text(v) for k, v in zip(MOTION_SENSITIVITY_KEYS,
                                                             p.sensitivity, strict=True)})
        rec.update({k: number_text(self.site[k]) for k in SITE_KEYS})
        rec[NOTES_KEY] = json.dumps(list(self.notes))
        rec.update({dotted_key(SOURCE, k): v for k, v in self.sources.items()})
        rec.update({k: number_text(v) for k, v in zip(PREDICTED_SIGMA_KEYS,
                                                         self.predicted_sigma_dph, strict=True)})
        for m, outcome in self.methods.items():
            rec.update(outcome.to_record(m))
        rec.update({dotted_key(CHECK, k): number_text(v) for k, v in self.checks.items()})
        rec.update({dotted_key(VERIFY, k): number_text(v) for k, v in self.verification.items()})
        if self.thermal is not None:
            rec.update(self.thermal.to_record())
        return rec

    @classmethod
    def from_record(cls, record: Mapping[str, str], archive: str = "archive"
                    ) -> ProcessingRecord:
        """Read every key of a ``processing`` record.

        Raises:
            ArchiveError: a key is missing, malformed or not one of this record's (naming the
                archive, the record and the key).
        """
        f = RecordFields(record, PROCESSING_RECORD, archive)
        dotted = _DottedKeys.of(f)
        control = f.text("control_s")
        settings = ProcessingSettings(
            f.text("gains_source"), f.number("align_s"),
            None if control == CONTROL_ALL else f.number("control_s"),
            f.integer("traditional_passes"), f.text("gaps"), f.number(ACCEL_BIAS_SIGMA_KEY))
        sensitivity = None
        if any(k in record for k in MOTION_SENSITIVITY_KEYS):
            r, force, t, o = (f.number(k) for k in MOTION_SENSITIVITY_KEYS)
            sensitivity = (r, force, t, o)
        span = ProcessingSpan(
            f.integer("span_first_sample"), f.integer("span_end_sample"),
            f.integer("filled_samples"), f.number("quiet_fraction"),
            f.number("calibration_start_s"), f.integer(DISTURBED_BLOCKS_KEY), sensitivity)
        try:
            notes: Any = json.loads(f.text(NOTES_KEY))
        except ValueError:
            notes = None
        if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
            raise ArchiveError(f"{f.where(NOTES_KEY)}: expected a JSON list of texts")
        thermal = _thermal_from(f, dotted.sufficiency) if TEMP_SWING_KEY in record else None
        gx, gy, gz, omega0, zeta, tau = (f.real(k) for k in GAIN_KEYS)
        return cls(f.text(SOFTWARE_KEY), RecordedGains(gx, gy, gz, omega0, zeta, tau), settings,
                   span, {k: f.number(k) for k in SITE_KEYS}, tuple(notes), dotted.sources,
                   f.triple("predicted_sigma_{axis}_dph"), dotted.methods, dotted.checks,
                   dotted.verification, thermal)


def _thermal_from(f: RecordFields, sufficiency: dict[str, float]) -> ThermalRecord:
    """The temperature keys of a record that holds ``temp_swing_c``."""
    sensitivity = None
    if TEMP_NOTE_KEY not in f.record:
        sensitivity = (_triple([f.number(k) for k in TEMP_SENSITIVITY_KEYS]),
                       _triple([f.number(k) for k in TEMP_SENSITIVITY_SIGMA_KEYS]))
    target = f.number(TARGET_SIGMA_KEY) if TARGET_SIGMA_KEY in f.record else None
    return ThermalRecord(f.number(TEMP_SWING_KEY), f.number(WARMUP_KEY), sensitivity,
                         f.record.get(TEMP_NOTE_KEY, ""), target, sufficiency)


@dataclass
class _DottedKeys:
    """The dotted keys of a record, read in its order."""

    sources: dict[str, str] = field(default_factory=dict)
    methods: dict[str, MethodOutcome] = field(default_factory=dict)
    checks: dict[str, float] = field(default_factory=dict)
    verification: dict[str, float] = field(default_factory=dict)
    sufficiency: dict[str, float] = field(default_factory=dict)

    @classmethod
    def of(cls, f: RecordFields) -> _DottedKeys:
        """Every key not in :data:`KEYS`, each by its prefix.

        Raises:
            ArchiveError: a key this record does not have, or a malformed value.
        """
        out = cls()
        budgets: dict[str, dict[str, dict[str, float]]] = {}
        dominant: dict[str, dict[str, str]] = {}
        epochs: dict[str, float] = {}
        for key in f.record:
            if key in _FIXED:
                continue
            prefix, _, name = key.partition(".")
            if prefix == SOURCE:
                out.sources[name] = f.text(key)
            elif prefix == WINDOW:
                out.methods[name] = MethodOutcome(_window(f, key))
            elif prefix == EPOCH:
                epochs[name] = f.number(key)
            elif prefix == CHECK:
                out.checks[name] = f.number(key)
            elif prefix == VERIFY:
                out.verification[name] = f.number(key)
            elif prefix == SUFFICIENCY and name.endswith("_s"):
                out.sufficiency[name.removesuffix("_s")] = f.real(key)
            elif prefix != SIGMA or not _budget_entry(f, key, budgets, dominant):
                raise ArchiveError(f"{f.where(key)}: not a key of this record")
        orphans = (set(epochs) | set(budgets) | set(dominant)) - set(out.methods)
        if orphans:
            key = dotted_key(WINDOW, sorted(orphans)[0])
            raise ArchiveError(f"{f.where(key)} missing")
        for m, outcome in out.methods.items():
            terms = {t: _triple([v[a] for a in AXIS_KEYS]) for t, v in budgets.get(m, {}).items()}
            d = dominant.get(m)
            out.methods[m] = MethodOutcome(
                outcome.window_s, epochs.get(m), terms,
                None if d is None else (d[AXIS_KEYS[0]], d[AXIS_KEYS[1]], d[AXIS_KEYS[2]]))
        return out


_FIXED = frozenset(KEYS)


def parse_window(text: str) -> tuple[float, float] | None:
    """A window's "a..b" [s] (:func:`window_text`), None when it is not two finite numbers
    with a <= b."""
    start, sep, end = text.partition("..")
    try:
        a, b = float(start), float(end)
    except ValueError:
        return None
    return (a, b) if sep and math.isfinite(a) and math.isfinite(b) and a <= b else None


def _window(f: RecordFields, key: str) -> tuple[float, float]:
    """``window.<method>``'s "a..b" [s].

    Raises:
        ArchiveError: not a window "a..b" (:func:`parse_window`).
    """
    window = parse_window(f.text(key))
    if window is None:
        raise ArchiveError(f"{f.where(key)}: expected a window 'a..b' [s], got {f.text(key)!r}")
    return window


def _budget_entry(f: RecordFields, key: str, budgets: dict[str, dict[str, dict[str, float]]],
                  dominant: dict[str, dict[str, str]]) -> bool:
    """Read ``sigma.<method>.<term>_<axis>_dph`` or ``sigma.<method>.dominant_<axis>`` into
    ``budgets`` (method -> term -> axis -> [deg/h]) or ``dominant``; False for another key."""
    _, method, rest = key.split(".", 2) if key.count(".") >= 2 else ("", "", "")
    for axis in AXIS_KEYS:
        if rest == f"dominant_{axis}":
            dominant.setdefault(method, {})[axis] = f.text(key)
            return True
        if rest.endswith(f"_{axis}_dph"):
            term = rest.removesuffix(f"_{axis}_dph")
            budgets.setdefault(method, {}).setdefault(term, {})[axis] = f.number(key)
            return True
    return False


# --- reading -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class ProcessingView:
    """The ``processing`` record of an archive, read key by key for a reader that says "not
    available" of what it lacks (the certificate): numbers are None when absent or malformed.
    """

    fields: RecordFields

    @classmethod
    def of(cls, record: Mapping[str, str], archive: str = "archive") -> ProcessingView:
        """The view of ``record`` (the ``processing`` record of ``archive``)."""
        return cls(RecordFields(record, PROCESSING_RECORD, archive))

    def number(self, key: str) -> float | None:
        """A number the record may hold (one of this module's keys)."""
        return self.fields.number_or_none(key)

    def text(self, key: str) -> str | None:
        """A text the record may hold."""
        return self.fields.record.get(key)

    @property
    def software(self) -> str | None:
        """``pipeline <version>`` that processed the archive."""
        return self.text(SOFTWARE_KEY)

    def site(self, fact: str) -> float | None:
        """A session fact used (one of :data:`SITE_KEYS`)."""
        return self.number(fact)

    def source(self, fact: str) -> str | None:
        """``source.<fact>``: where a session fact came from, when the record says."""
        return self.text(dotted_key(SOURCE, fact))

    def motion_sensitivity(self) -> tuple[float, float, float, float] | None:
        """(rate [deg/h], force [micro-g], tilt [deg], rotation [deg]) the motion test finds,
        None when the record does not hold them all (an archive of an earlier version)."""
        values = [self.number(k) for k in MOTION_SENSITIVITY_KEYS]
        if any(v is None for v in values):
            return None
        r, f, t, o = (float(v) for v in values if v is not None)
        return (r, f, t, o)

    def notes(self) -> list[str]:
        """The notes (an empty list when absent or not a JSON list)."""
        try:
            value: Any = json.loads(self.text(NOTES_KEY) or "[]")
        except (ValueError, TypeError):
            return []
        return [str(n) for n in value] if isinstance(value, list) else []

    def disturbed_blocks(self) -> float | None:
        """How many motion blocks were disturbed."""
        return self.number(DISTURBED_BLOCKS_KEY)

    def check(self, name: str) -> float | None:
        """One of :func:`checks`."""
        return self.number(dotted_key(CHECK, name))

    def verification(self, name: str) -> float | None:
        """One of :func:`verification_summary`."""
        return self.number(dotted_key(VERIFY, name))

    def verification_maxima(self, who: str, prefix: str = IN_SAMPLE
                            ) -> tuple[float | None, float | None, float | None]:
        """Free-mode maximum speed [m/s], heading [deg] and position [m] error ``before``
        (:data:`BEFORE`) or after ``who``'s estimate, on the record itself by default."""
        s, h, p = (self.verification(f"{prefix}.{who}.{q}") for q in VERIFICATION_MAXIMA)
        return s, h, p

    def verification_duration_s(self, prefix: str = IN_SAMPLE) -> float | None:
        """How long the free-mode verification ran [s]."""
        return self.verification(f"{prefix}.duration_s")

    def dominant_terms(self, method: str) -> tuple[str, str, str] | None:
        """The term dominating ``method``'s 1 sigma per body axis, when the record holds all."""
        x, y, z = (self.text(sigma_dominant_key(method, a)) or "" for a in AXIS_KEYS)
        return (x, y, z) if x and y and z else None

    def sufficiency_s(self, method: str) -> float | None:
        """The window ``method`` needs for the target [s] (:func:`thermal_keys`)."""
        return self.number(dotted_key(SUFFICIENCY, f"{method}_s"))

    def warmup_s(self) -> float | None:
        """The warm-up time [s]."""
        return self.number(WARMUP_KEY)

    def temp_sensitivity_dph_per_c(self) -> tuple[float | None, float | None, float | None]:
        """The gyro-bias temperature sensitivity per body axis [deg/h/degC], None where
        absent."""
        x, y, z = (self.number(k) for k in TEMP_SENSITIVITY_KEYS)
        return x, y, z

    def temp_note(self) -> str | None:
        """Why the sensitivity is not resolved, when it is not."""
        return self.text(TEMP_NOTE_KEY) or None

    def window_s(self, method: str) -> tuple[float, float] | None:
        """``window.<method>``: the record time [s] the method's estimate averaged over, None
        when absent or not "a..b" with a <= b."""
        return parse_window(self.text(dotted_key(WINDOW, method)) or "")

    def spans(self) -> CalibrationSpans | None:
        """Where the calibration ran in record time (:class:`CalibrationSpans`), None when the
        record lacks ``align_s`` (not a processed archive's). Without ``calibration_start_s``
        (archives processed before the quietest span was sought) the calibration started at 0."""
        align = self.number("align_s")
        if align is None:
            return None
        start = self.number("calibration_start_s") or 0.0
        control = self.number("control_s")  # None: "all" (control to the end of the record)
        windows = {}
        for key in self.fields.record:
            prefix, _, method = key.partition(".")
            if prefix == WINDOW and (window := self.window_s(method)) is not None:
                windows[method] = window
        return CalibrationSpans(start, start + align,
                                None if control is None else start + align + control, windows)


@dataclass(frozen=True)
class CalibrationSpans:
    """The spans of a processed record, record time [s]: alignment from ``alignment_start_s``
    (the calibration start) to ``alignment_end_s``, control from there to ``control_end_s``
    (None: to the end of the record), and each method's estimate window by method."""

    alignment_start_s: float
    alignment_end_s: float
    control_end_s: float | None
    windows_s: dict[str, tuple[float, float]]
