"""What a processed archive says about its unit, gathered into one plain dataclass per section.

Sources (docs/design.md §3): the metadata records ``session``, ``ingest``, ``processing``,
``gyro_bias.<method>``, ``truth`` (simulated records), ``noise`` (IEEE 952 terms, when the
processing wrote them) and ``allan`` (the Allan deviation they were fitted to), the attachments
``passport_before.toml`` / ``passport_after.toml`` (the dump beside them is never read), and the
channels ``/imu/temperature`` (1 Hz), ``/nav/*`` (10 Hz) and ``/estimate/*`` (1 Hz). Of
``/imu/data`` only its message count and first chunk are read, unless the archive predates the
``allan`` record: then its Allan deviation is computed streaming, one block in memory.
A quantity the archive does not hold is ``None`` here, and the report says
"not available in this archive"; nothing is made up and no NaN leaves this module.

Units at this edge as in the names (deg/h, deg, s, degC); body axes X right, Y forward, Z up;
times in record seconds (0 at the start of the first sample interval, :mod:`pipeline`).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.archive.metadata import allan_curves, allan_curves_from_record
from pipeline.archive.metadata.allan import AllanCurves
from pipeline.archive.metadata.gyro_bias import GyroBiasRecord
from pipeline.archive.metadata.ingest import ingest_counts
from pipeline.archive.metadata.noise import (
    FIELDS,
    AxisFit,
    MarkovTerm,
    NoiseRecord,
    noise_key,
)
from pipeline.archive.metadata.processing import (
    ACCEL_BIAS_SIGMA_KEY,
    ARW_CHECKS,
    BEFORE,
    EARTH_RATE_CHECK,
    GRAVITY_CHECK,
    LATITUDE_CHECK,
    SITE_KEYS,
    VRW_CHECKS,
    ProcessingView,
)
from pipeline.archive.metadata.truth import TruthRecord
from pipeline.archive.reader import ArchiveReader, TopicInfo
from pipeline.core.errors import ArchiveError
from pipeline.core.session import Session
from pipeline.core.units import DPH_PER_RADPS, S_PER_H, S_PER_NS
from pipeline.core.vocabulary import (
    ALLAN_RECORD,
    AXIS_KEYS,
    CONTROL_RATE_TOPIC,
    IMU_DATA_TOPIC,
    IMU_TEMPERATURE_TOPIC,
    INGEST_RECORD,
    METHODS,
    MODES,
    NOISE_RECORD,
    PASSPORT_AFTER_ATTACHMENT,
    PASSPORT_BEFORE_ATTACHMENT,
    PROCESSING_RECORD,
    SESSION_RECORD,
    TRUTH_RECORD,
    attitude_error_topic,
    gyro_bias_record,
    gyro_bias_topic,
    velocity_topic,
)
from pipeline.nav.earth import RATE_RADPS, gravity_mps2
from pipeline.nav.settings import ACCEL_BIAS_SIGMA_UG

if TYPE_CHECKING:
    from pipeline.nav.noise import NoiseAnalysis

#: How the report names each IEEE Std 952 term of the ``noise`` record (its FIELDS' term).
_TERM_LABELS = {("gyro", "quantization"): "quantization Q",
                ("gyro", "white"): "angle random walk N",
                ("accel", "quantization"): "quantization Q",
                ("accel", "white"): "velocity random walk N"}
_COMMON_LABELS = {"bias_instability": "bias instability B",
                  "rate_random_walk": "rate random walk K", "rate_ramp": "rate ramp R"}
#: The IEEE Std 952 terms of the ``noise`` record: (sensor, term key, label, unit), the term
#: key being the record's key stem without the sensor (``arw`` of gyro_arw_x_dpsh).
NOISE_TERMS: tuple[tuple[str, str, str, str], ...] = tuple(
    (sensor, stem.removeprefix(f"{sensor}_"),
     _TERM_LABELS.get((sensor, term)) or _COMMON_LABELS[term], unit)
    for sensor, term, stem, unit, _factor in FIELDS)
#: How each unit suffix of the noise keys reads in the report.
UNIT_TEXT = {"urad": "urad", "dpsh": "deg/sqrt(h)", "dph": "deg/h", "dphpsh": "deg/h/sqrt(h)",
             "dphph": "deg/h/h", "mps": "m/s", "mpsph": "m/s/sqrt(h)", "ug": "ug",
             "ugpsh": "ug/sqrt(h)", "ugph": "ug/h"}


def _float(meta: dict[str, str], key: str) -> float | None:
    """A finite float from a string map, else None."""
    try:
        value = float(meta[key])
    except (KeyError, ValueError, TypeError):
        return None
    return value if math.isfinite(value) else None


# --- sections -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Identification:
    """Who and what was tested."""

    unit: str | None
    serial: str | None
    record_file: str | None
    record_sha256: str | None
    software: str | None
    procedure: str | None
    procedure_revision: str | None
    operator: str | None
    record_date: str | None
    archive_name: str


@dataclass(frozen=True)
class TemperatureStats:
    """The sensor-block temperature over the record [degC]; drift is the linear trend [degC/h]."""

    min_c: float
    max_c: float
    mean_c: float
    drift_c_per_h: float
    swing_c: float


@dataclass(frozen=True)
class Conditions:
    """Under which conditions: site, Earth there, record, faults, temperature, windows."""

    latitude_deg: float | None
    longitude_deg: float | None
    height_m: float | None
    gravity_mps2: float | None
    earth_rate_horizontal_dph: float | None
    earth_rate_vertical_dph: float | None
    heading_ref_deg: float | None
    heading_ref_sigma_deg: float | None
    record_s: float
    rate_hz: float | None
    samples: int
    faults: dict[str, int]
    disturbed_s: float | None
    temperature: TemperatureStats | None
    warmup_s: float | None
    windows: dict[str, tuple[float, float]]
    notes: list[str]
    #: The priors of the sigma floors: given in the session (file or option), or not (the
    #: heading's then 0, the accelerometer bias's the default the processing record names).
    heading_ref_sigma_given: bool = True
    accel_bias_sigma_ug: float | None = None
    accel_bias_sigma_given: bool = True
    #: The motion test's sensitivity (rate [deg/h], force [ug], tilt [deg], rotation [deg]).
    motion_sensitivity: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class Estimate:
    """One method's final gyro-bias estimate [deg/h] with 1 sigma and its window [s]."""

    method: str
    bias_dph: tuple[float, float, float]
    sigma_dph: tuple[float, float, float]
    window_s: tuple[float, float] | None
    dominant_term: tuple[str, str, str] | None = None


@dataclass(frozen=True)
class Biases:
    """Gyro biases: the estimates, passports, verification and the self-checks."""

    estimates: list[Estimate]
    truth_dph: tuple[float, float, float] | None
    passport_before_dph: tuple[float, float, float] | None
    passport_after_dph: tuple[float, float, float] | None
    passport_method: str | None
    verification: list[tuple[str, float | None, float | None, float | None]]
    verification_s: float | None
    earth_rate_dph: float | None
    latitude_from_gyro_deg: float | None
    gravity_from_accel_mps2: float | None


@dataclass(frozen=True)
class NoiseTerm:
    """One IEEE 952 term of one axis: value with its 68 % interval; resolved False means the
    value is an upper bound (its slope never dominates within the record's taus)."""

    sensor: str
    term: str
    label: str
    unit: str
    axis: str
    value: float
    lo: float | None
    hi: float | None
    resolved: bool


@dataclass(frozen=True)
class Noise:
    """The noise record's terms (empty when the archive has none), its fits by (sensor, axis)
    (taus, terms, chi-square; empty for a record written before them), the correlated terms
    the fits took (by their sigma key, :func:`pipeline.archive.metadata.noise.markov_keys`)
    and the white levels the processing used (``check.arw_*``, ``check.vrw_*`` of
    ``processing``)."""

    terms: list[NoiseTerm]
    max_tau_s: float | None
    arw_dpsh: tuple[float, float, float] | None
    vrw_mpsh: tuple[float, float, float] | None
    fits: dict[tuple[str, str], AxisFit] = field(default_factory=dict)
    markov: dict[str, MarkovTerm] = field(default_factory=dict)


@dataclass(frozen=True)
class TempSensitivity:
    """Per-axis gyro-bias temperature sensitivity [deg/h/degC], None where not resolvable."""

    dph_per_c: tuple[float | None, float | None, float | None] | None
    swing_c: float | None
    note: str | None


@dataclass(frozen=True)
class Sufficiency:
    """Record length each method needs to reach ``target_sigma_dph`` [s] and whether it did."""

    target_sigma_dph: float | None
    rows: list[tuple[str, float | None, bool | None]]
    model: str


@dataclass
class Series:
    """Time series for the plots (record seconds; deg/h, m/s, deg, degC)."""

    allan_taus_s: np.ndarray | None = None
    #: (3, T, 3): Allan deviation, its 68 % low and high bound (chi-square on the Greenhall
    #: EDF) and the fitted model, axis last: gyros [deg/h], accelerometers [ug].
    allan_gyro_dph: np.ndarray | None = None
    allan_accel_ug: np.ndarray | None = None
    allan_model_gyro_dph: np.ndarray | None = None  # (T, 3)
    allan_model_accel_ug: np.ndarray | None = None  # (T, 3)
    #: tau of the fitted ADEV minimum per axis [s] (bias instability), gyro then accel.
    bias_instability_tau_s: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    velocity: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # mode
    heading_deg: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    control_rate_dph: tuple[np.ndarray, np.ndarray] | None = None
    running: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)
    temperature: tuple[np.ndarray, np.ndarray] | None = None


@dataclass
class CertificateData:
    """Everything the certificate shows, section by section."""

    identification: Identification
    conditions: Conditions
    biases: Biases
    noise: Noise
    temperature: TempSensitivity
    sufficiency: Sufficiency
    series: Series
    noise_record: dict[str, str]


# --- loading ------------------------------------------------------------------------------


def load_certificate_data(archive: Path, *, target_sigma_dph: float | None = None,
                          archive_name: str | None = None) -> CertificateData:
    """Gather a processed archive's certificate data; ArchiveError if it is not processed.

    ``archive_name``: the file name the certificate gives the archive (default: that of
    ``archive``; ``pipeline process`` reads a snapshot of its temporary output)."""
    reader = ArchiveReader(archive)
    meta = reader.metadata()
    if PROCESSING_RECORD not in meta:
        raise ArchiveError(f"{reader.path}: no 'processing' record: not a processed archive "
                           "(run `pipeline process` on it first)")
    session = meta.get(SESSION_RECORD, {})
    archive_path = str(reader.path)
    processing = ProcessingView.of(meta[PROCESSING_RECORD], archive_path)
    # Archives of earlier versions kept the temperature and warm-up keys in the noise record
    # (today it holds exactly the IEEE 952 keys): read those keys from both, noise first.
    thermal = ProcessingView.of({**meta[PROCESSING_RECORD], **meta.get(NOISE_RECORD, {})},
                                archive_path)
    samples, first_ns, period_s = _imu_timing(reader, _float(session, "rate_hz"))
    t0_ns = first_ns - int(round(period_s * 1e9))
    series = Series()
    temperature = _temperature(reader, t0_ns, series)
    estimates = _estimates(meta, processing, archive_path)
    atts = _passports(reader)
    ident = _identification(session, processing, meta.get(INGEST_RECORD, {}),
                             archive_name or reader.path.name)
    cond = _conditions(session, processing, thermal, meta.get(INGEST_RECORD, {}), samples,
                       period_s, temperature, estimates)
    biases = _biases(meta, processing, estimates, atts)
    noise = _noise(meta.get(NOISE_RECORD), processing, archive_path)
    _allan(reader, meta.get(ALLAN_RECORD), samples, period_s, series)
    _channels(reader, t0_ns, series)
    return CertificateData(
        identification=ident,
        conditions=cond,
        biases=biases,
        noise=noise,
        temperature=_temp_sensitivity(thermal, temperature),
        sufficiency=_sufficiency(estimates, processing, target_sigma_dph),
        series=series,
        noise_record=dict(meta.get(NOISE_RECORD, {})),
    )


def record_facts(reader: ArchiveReader, archive_name: str | None = None
                 ) -> tuple[Identification, Conditions]:
    """Identification and conditions of an archive without a ``processing`` record (a
    multi-position record's: the session, ingest record and ``/imu/temperature`` only; what
    only the static processing knows, such as windows and warm-up, is None)."""
    meta = reader.metadata()
    session = meta.get(SESSION_RECORD, {})
    processing = ProcessingView.of({}, str(reader.path))
    samples, first_ns, period_s = _imu_timing(reader, _float(session, "rate_hz"))
    temperature = _temperature(reader, first_ns - int(round(period_s * 1e9)), Series())
    ingest = meta.get(INGEST_RECORD, {})
    ident = _identification(session, processing, ingest, archive_name or reader.path.name)
    cond = _conditions(session, processing, processing, ingest, samples, period_s,
                       temperature, [])
    return ident, cond


def _identification(session: dict[str, str], processing: ProcessingView,
                    ingest: dict[str, str], archive_name: str) -> Identification:
    facts = Session.text_facts(session)
    start = facts.start_utc
    return Identification(
        unit=facts.unit,
        serial=facts.serial,
        record_file=facts.source_name,
        record_sha256=facts.source_sha256,
        software=processing.software,
        procedure=facts.procedure,
        procedure_revision=facts.procedure_revision,
        operator=facts.operator,
        record_date=start,
        archive_name=archive_name,
    )


def _given(session: dict[str, str], processing: ProcessingView, fact: str) -> bool:
    """Whether a session fact was given: the processing record says where it came from (a
    session file, an option of ingest or process), or the session record holds it."""
    return (processing.source(fact) is not None
            or _float(session, fact) is not None)


def _conditions(session: dict[str, str], processing: ProcessingView, thermal: ProcessingView,
                ingest: dict[str, str], samples: int, period_s: float,
                temperature: TemperatureStats | None, estimates: list[Estimate]) -> Conditions:
    lat_key, heading_key, heading_sigma_key, height_key, lon_key = SITE_KEYS
    lat = processing.site(lat_key) or _float(session, lat_key)
    height = processing.site(height_key)
    if height is None:
        height = _float(session, height_key)
    g = earth_h = earth_v = None
    if lat is not None:
        lat_rad = math.radians(lat)
        g = float(gravity_mps2(lat_rad, height or 0.0))
        earth_h = RATE_RADPS * math.cos(lat_rad) * DPH_PER_RADPS
        earth_v = RATE_RADPS * math.sin(lat_rad) * DPH_PER_RADPS
    faults = ingest_counts(ingest)
    blocks = processing.disturbed_blocks()
    notes = processing.notes()
    heading = processing.site(heading_key)
    return Conditions(
        latitude_deg=lat,
        longitude_deg=_float(session, lon_key),
        height_m=height,
        gravity_mps2=g,
        earth_rate_horizontal_dph=earth_h,
        earth_rate_vertical_dph=earth_v,
        heading_ref_deg=heading if heading is not None else _float(session, heading_key),
        heading_ref_sigma_deg=_float(session, heading_sigma_key)
        or processing.site(heading_sigma_key),
        heading_ref_sigma_given=_given(session, processing, heading_sigma_key),
        accel_bias_sigma_ug=processing.number(ACCEL_BIAS_SIGMA_KEY)
        or _float(session, ACCEL_BIAS_SIGMA_KEY) or ACCEL_BIAS_SIGMA_UG,
        accel_bias_sigma_given=_given(session, processing, ACCEL_BIAS_SIGMA_KEY),
        motion_sensitivity=processing.motion_sensitivity(),
        record_s=samples * period_s,
        rate_hz=1.0 / period_s if period_s > 0 else None,
        samples=samples,
        faults=faults,
        disturbed_s=None if blocks is None else blocks * 1.0,  # motion blocks are 1 s
        temperature=temperature,
        warmup_s=thermal.warmup_s(),
        windows={e.method: e.window_s for e in estimates if e.window_s is not None},
        notes=notes,
    )


def _estimates(meta: dict[str, dict[str, str]], processing: ProcessingView,
               archive: str) -> list[Estimate]:
    """The ``gyro_bias.<method>`` records in method order; a malformed one is left out."""
    out = []
    for m in METHODS:
        rec = meta.get(gyro_bias_record(m))
        if rec is None:
            continue
        try:
            g = GyroBiasRecord.from_record(rec, m, archive)
        except ArchiveError:
            continue
        out.append(Estimate(
            method=m,
            bias_dph=g.bias_dph,
            sigma_dph=g.sigma_dph,
            window_s=(g.window_start_s, g.window_end_s),
            dominant_term=processing.dominant_terms(m),
        ))
    return out


def _triple(values: Sequence[float | None]) -> tuple[float, float, float] | None:
    """Three known floats as a tuple (body X, Y, Z), else None."""
    x, y, z = values
    return None if x is None or y is None or z is None else (x, y, z)


def _vec3(values: object) -> tuple[float, float, float] | None:
    if isinstance(values, list) and len(values) == 3 and all(
        isinstance(v, int | float) and math.isfinite(v) for v in values
    ):
        return (float(values[0]), float(values[1]), float(values[2]))
    return None


def _biases(meta: dict[str, dict[str, str]], processing: ProcessingView,
            estimates: list[Estimate], atts: dict[str, bytes]) -> Biases:
    passports: dict[str, dict] = {}
    for name in ("passport_before.toml", "passport_after.toml"):
        if name in atts:
            try:
                passports[name] = tomllib.loads(atts[name].decode("utf-8"))
            except (tomllib.TOMLDecodeError, UnicodeDecodeError):
                passports[name] = {}
    before = _vec3(passports.get("passport_before.toml", {}).get("gyro", {}).get("bias_dph"))
    after_pp = passports.get("passport_after.toml", {})
    after = _vec3(after_pp.get("gyro", {}).get("bias_dph"))
    method_text = str(after_pp.get("calibration", {}).get("method", "")) or None
    passport_method = method_text.split(" ", 1)[0] if method_text else None
    ver = []
    for m in (BEFORE, *METHODS):
        row = (m, *processing.verification_maxima(m))
        if any(v is not None for v in row[1:]):
            ver.append(row)
    return Biases(
        estimates=estimates,
        truth_dph=TruthRecord.from_record(meta.get(TRUTH_RECORD, {})).effective_gyro_bias_dph,
        passport_before_dph=before,
        passport_after_dph=after,
        passport_method=passport_method,
        verification=ver,
        verification_s=processing.verification_duration_s(),
        earth_rate_dph=processing.check(EARTH_RATE_CHECK),
        latitude_from_gyro_deg=processing.check(LATITUDE_CHECK),
        gravity_from_accel_mps2=processing.check(GRAVITY_CHECK),
    )


def noise_terms(noise: NoiseRecord | None) -> list[NoiseTerm]:
    """The terms of a ``noise`` record as the report shows them (none for None)."""
    terms = []
    if noise is not None:
        for sensor, term, label, unit in NOISE_TERMS:
            for a in AXIS_KEYS:
                t = noise.terms[noise_key(f"{sensor}_{term}", a, unit)]
                terms.append(NoiseTerm(sensor=sensor, term=term, label=label, unit=unit, axis=a,
                                       value=t.value, lo=t.lo, hi=t.hi, resolved=t.resolved))
    return terms


def _noise(record: dict[str, str] | None, processing: ProcessingView, archive: str) -> Noise:
    """The ``noise`` record's terms (none when it is absent or malformed) and the white
    levels of the processing checks."""
    noise = None
    if record is not None:
        try:
            noise = NoiseRecord.from_record(record, archive)
        except ArchiveError:
            noise = None
    return Noise(
        terms=noise_terms(noise),
        max_tau_s=None if noise is None else noise.max_tau_s,
        arw_dpsh=_triple([processing.check(k) for k in ARW_CHECKS]),
        vrw_mpsh=_triple([processing.check(k) for k in VRW_CHECKS]),
        fits={} if noise is None else dict(noise.fits),
        markov={} if noise is None else dict(noise.markov),
    )


def _temperature(reader: ArchiveReader, t0_ns: int, series: Series) -> TemperatureStats | None:
    if IMU_TEMPERATURE_TOPIC not in reader.topics():
        return None
    try:
        cols = reader.read_topic(IMU_TEMPERATURE_TOPIC)
    except ArchiveError:
        return None
    temp = np.asarray(cols["temperature"], dtype=float)
    t_s = (np.asarray(cols["log_time_ns"], dtype=np.int64) - t0_ns) * S_PER_NS
    ok = np.isfinite(temp)
    if ok.sum() < 2:
        return None
    temp, t_s = temp[ok], t_s[ok]
    series.temperature = (t_s, temp)
    slope_c_per_s = float(np.polyfit(t_s, temp, 1)[0])
    return TemperatureStats(
        min_c=float(temp.min()), max_c=float(temp.max()), mean_c=float(temp.mean()),
        drift_c_per_h=slope_c_per_s * S_PER_H, swing_c=float(temp.max() - temp.min()),
    )


def _temp_sensitivity(thermal: ProcessingView, temperature: TemperatureStats | None
                      ) -> TempSensitivity:
    values = thermal.temp_sensitivity_dph_per_c()
    swing = temperature.swing_c if temperature else None
    if all(v is None for v in values):
        return TempSensitivity(None, swing, thermal.temp_note())
    return TempSensitivity(values, swing, thermal.temp_note())


def _sufficiency(estimates: list[Estimate], processing: ProcessingView,
                 target_sigma_dph: float | None) -> Sufficiency:
    """White-noise scaling of each method's 1 sigma to the window length that reaches the
    target: sigma ~ 1/sqrt(window), so window_needed = window * (sigma_max / target)^2. It
    ignores coloured noise (bias instability, rate random walk), which makes long windows
    gain less; the noise record's own figures replace it when the archive holds them."""
    if target_sigma_dph is None:
        return Sufficiency(None, [], "")
    rows: list[tuple[str, float | None, bool | None]] = []
    for e in estimates:
        sigma = max(e.sigma_dph)
        reached = sigma <= target_sigma_dph
        need = processing.sufficiency_s(e.method)
        if need is None and e.window_s is not None:
            length = e.window_s[1] - e.window_s[0]
            need = length * (sigma / target_sigma_dph) ** 2 if length > 0 else None
        rows.append((e.method, need, reached))
    return Sufficiency(target_sigma_dph, rows,
                       "white-noise scaling of each window: 1 sigma ~ 1/sqrt(window length); "
                       "coloured noise (bias instability, rate random walk) is not in it")


def _imu_timing(reader: ArchiveReader, rate_hz: float | None) -> tuple[int, int, float]:
    """(samples, log time of the first [ns], sample period [s]) of /imu/data from the
    summary's message count and its first chunk only (the session's rate, else the median
    step of that chunk); ArchiveError when the channel is missing or empty."""
    samples = reader.topics().get(IMU_DATA_TOPIC, TopicInfo("", 0)).message_count
    first = next(reader.iter_imu(), None)  # one chunk; the generator closes its file
    if first is None or samples == 0:
        raise ArchiveError(f"{reader.path}: {IMU_DATA_TOPIC} has no messages")
    t = first["log_time_ns"]
    if rate_hz:
        period_s = 1.0 / rate_hz
    else:
        period_s = float(np.median(np.diff(t))) * S_PER_NS if len(t) > 1 else 0.01
    return samples, int(t[0]), period_s


def _passports(reader: ArchiveReader) -> dict[str, bytes]:
    """The passport attachments only (the archive also carries the dump, which is not read)."""
    out = {}
    for name in (PASSPORT_BEFORE_ATTACHMENT, PASSPORT_AFTER_ATTACHMENT):
        att = reader.attachment(name)
        if att is not None:
            out[name] = bytes(att.data)
    return out


#: Samples per update of the noise accumulator when an older archive has no ``allan`` record
#: (its temporaries are per update: about 200 B per sample).
NOISE_CHUNK = 1 << 16


def stream_noise_analysis(reader: ArchiveReader, samples: int, period_s: float
                          ) -> NoiseAnalysis | None:
    """The noise analysis of all of /imu/data read block by block into a
    :class:`pipeline.nav.noise.NoiseAccumulator` (memory: one block, whatever the length);
    None for fewer than 8 samples."""
    if samples < 8:
        return None
    # imported here: scipy and numba (about 2 s) only for archives without an allan record
    from pipeline.nav.noise import NoiseAccumulator

    acc = NoiseAccumulator(period_s, samples)
    for block in reader.iter_imu(min_samples=NOISE_CHUNK):
        acc.update(block["angular_velocity_radps"] * period_s,
                   block["linear_acceleration_mps2"] * period_s)
    return acc.result()


def _allan(reader: ArchiveReader, record: dict[str, str] | None, samples: int,
           period_s: float, series: Series) -> None:
    """Allan deviation of the six axes with its 68 % band and fitted model: the ``allan``
    record the process stage wrote beside the ``noise`` record (the same analysis, of the
    quiet samples), else, for an archive processed before that record existed, the analysis of
    all of /imu/data streamed (:func:`stream_noise_analysis`)."""
    if record is not None:
        curves = allan_curves_from_record(record, str(reader.path))
    else:
        analysis = stream_noise_analysis(reader, samples, period_s)
        if analysis is None:
            return
        curves = allan_curves(analysis)
    allan_series(series, curves)


def allan_series(series: Series, curves: AllanCurves) -> None:
    """Put the Allan curves into ``series`` (the plots' units); nothing for no tau."""
    if len(curves.taus_s) == 0:
        return
    series.allan_taus_s = curves.taus_s
    series.allan_gyro_dph, series.allan_model_gyro_dph = curves.band["gyro"], curves.model["gyro"]
    series.allan_accel_ug, series.allan_model_accel_ug = (curves.band["accel"],
                                                          curves.model["accel"])
    for sensor in ("gyro", "accel"):
        tx, ty, tz = (float(v) for v in curves.bias_instability_tau_s[sensor])
        series.bias_instability_tau_s[sensor] = (tx, ty, tz)


#: Time bins of the 10 Hz navigation channels' envelopes: each line is drawn from the minimum
#: and maximum of every bin (2 points per bin), so a spike shows; the widest plot is 900 px.
ENVELOPE_BINS = 1000


def channel_envelope(reader: ArchiveReader, topic: str, field: str, t0_ns: int,
                     bins: int | None = None, window_ns: tuple[int, int] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(t_s (M,), y (M, k)): one field of a fixed-layout channel as the min/max envelope over
    ``bins`` (default :data:`ENVELOPE_BINS`) equal bins of its log time (of ``window_ns``
    only, when given), read chunk by chunk (memory: one chunk plus the bins, whatever the
    record's length). Each non-empty bin gives two points at its mean time, its minimum then
    its maximum per column; no more than 2 x bins messages are returned whole, every sample.
    Times in record seconds from ``t0_ns``."""
    bins = ENVELOPE_BINS if bins is None else bins
    start, end = window_ns if window_ns is not None else reader.topic_time_span_ns(topic)
    span = end - start + 1
    lo = hi = tsum = None
    n = np.zeros(bins, dtype=np.int64)
    raw: list[tuple[np.ndarray, np.ndarray]] | None = []
    count = 0
    for block in reader.iter_topic(topic, (field,)):
        t = np.asarray(block["log_time_ns"], dtype=np.int64)
        y = np.asarray(block[field], dtype=float).reshape(len(t), -1)
        keep = (t >= start) & (t <= end)
        t, y = t[keep], y[keep]
        if len(t) == 0:
            continue
        count += len(t)
        if raw is not None:
            raw = raw + [(t, y)] if count <= 2 * bins else None
        if lo is None or hi is None or tsum is None:
            lo = np.full((bins, y.shape[1]), np.inf)
            hi = np.full((bins, y.shape[1]), -np.inf)
            tsum = np.zeros(bins)
        idx = np.clip((t - start) * bins // span, 0, bins - 1)
        order = np.argsort(idx, kind="stable")
        idx, t, y = idx[order], t[order], y[order]
        first = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
        where = idx[first]
        lo[where] = np.minimum(lo[where], np.minimum.reduceat(y, first, axis=0))
        hi[where] = np.maximum(hi[where], np.maximum.reduceat(y, first, axis=0))
        tsum[where] += np.add.reduceat((t - t0_ns) * S_PER_NS, first)
        n[where] += np.diff(np.r_[first, len(t)])
    if lo is None or hi is None or tsum is None:
        return np.zeros(0), np.zeros((0, 1))
    if raw is not None:  # few enough to draw every sample, in log-time order
        t_all = np.concatenate([r[0] for r in raw])
        y_all = np.concatenate([r[1] for r in raw])
        order = np.argsort(t_all, kind="stable")
        return (t_all[order] - t0_ns) * S_PER_NS, y_all[order]
    full = n > 0
    t_mid = tsum[full] / n[full]
    y_out = np.stack([lo[full], hi[full]], axis=1).reshape(2 * int(full.sum()), -1)
    return np.repeat(t_mid, 2), y_out


def active_window_ns(reader: ArchiveReader, topic: str, field: str) -> tuple[int, int] | None:
    """(first, last) log time [ns] where any column of ``field`` is non-zero, padded by 5 s
    or 5 % of that span (what the control-rate plot shows); None if it never is. Streamed."""
    first = last = None
    for block in reader.iter_topic(topic, (field,)):
        t = np.asarray(block["log_time_ns"], dtype=np.int64)
        y = np.asarray(block[field], dtype=float).reshape(len(t), -1)
        on = t[np.abs(y).max(axis=1) > 0]
        if on.size:
            first = int(on.min()) if first is None else min(first, int(on.min()))
            last = int(on.max()) if last is None else max(last, int(on.max()))
    if first is None or last is None:
        return None
    pad = int(max(5e9, 0.05 * (last - first)))
    return (first - pad, last + pad)


def _channels(reader: ArchiveReader, t0_ns: int, series: Series) -> None:
    """The plots' channels: the 10 Hz navigation ones as envelopes (:func:`channel_envelope`),
    the 1 Hz running estimates whole."""
    topics = reader.topics()

    def times(cols: dict[str, object]) -> np.ndarray:
        return (np.asarray(cols["log_time_ns"], dtype=np.int64) - t0_ns) * S_PER_NS

    for mode in MODES:
        vt = velocity_topic(mode)
        if vt in topics:
            t, v = channel_envelope(reader, vt, "vector", t0_ns)
            series.velocity[mode] = (t, v[:, :2])
        at = attitude_error_topic(mode)
        if at in topics:
            t, phi = channel_envelope(reader, at, "vector", t0_ns)
            series.heading_deg[mode] = (t, np.degrees(phi[:, 2]))
    if CONTROL_RATE_TOPIC in topics:
        # the plot shows the span where control acts: the envelope's bins over it alone
        window = active_window_ns(reader, CONTROL_RATE_TOPIC, "vector")
        t, w = channel_envelope(reader, CONTROL_RATE_TOPIC, "vector", t0_ns, window_ns=window)
        series.control_rate_dph = (t, w * DPH_PER_RADPS)
    for m in METHODS:
        et = gyro_bias_topic(m)
        if et in topics:
            cols = reader.read_topic(et)
            sigma = np.asarray(cols["sigma_dph"], dtype=float)
            sigma = np.where(sigma < 0, np.nan, sigma)
            series.running[m] = (times(cols), np.asarray(cols["bias_dph"]), sigma)
