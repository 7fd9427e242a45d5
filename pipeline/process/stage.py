"""Process stage: archive in -> navigator in both modes -> estimates -> processed archive out.

Reads ``/imu/data`` with the fast reader, picks the record span to use (gaps, motion), runs the
calibration of :mod:`pipeline.nav.calibration` (free and controlled modes in one batched call,
the three estimators, the verification), and writes a self-contained processed archive: the
input channels, metadata and attachments, plus the navigator outputs, the running estimates,
the ``processing`` record, one ``gyro_bias.<method>`` record per estimator and the passports
before and after as attachments (docs/design.md §3). Nothing is written on failure.

Conventions: package docstring (:mod:`pipeline`); biases in body axes X right, Y forward,
Z up, deg/h at this edge.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as dt
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import __version__
from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.metadata import allan_record, noise_record, noise_values, thermal_keys
from pipeline.archive.metadata.gyro_bias import GyroBiasRecord
from pipeline.archive.metadata.processing import (
    ProcessingSettings,
    ProcessingSpan,
    checks,
    processing_record,
    verification_summary,
)
from pipeline.archive.reader import ArchiveReader
from pipeline.archive.timebase import log_time_ns
from pipeline.archive.writer import ArchiveWriter, ChannelStream
from pipeline.core import timing
from pipeline.core.errors import CalibrationError, PipelineError
from pipeline.core.fileio import atomic_output, check_archive_input, check_output_path, nearest_dir
from pipeline.core.session import OPTION_OF_FIELD, SESSION_SOURCE_RECORD, Session
from pipeline.core.site import Site
from pipeline.core.units import samples_in
from pipeline.core.vocabulary import (
    ALLAN_RECORD,
    CONTROL_RATE_TOPIC,
    DERIVED_TOPIC_PREFIXES,
    ERROR_MODEL_RECORD,
    GYRO_BIAS_RECORD_PREFIX,
    IMU_DATA_TOPIC,
    METHODS,
    MODES,
    NOISE_RECORD,
    PASSPORT_AFTER_ATTACHMENT,
    PASSPORT_AUTO,
    PASSPORT_BEFORE_ATTACHMENT,
    PROCESSED_SUFFIX,
    PROCESSING_RECORD,
    REPORT_ATTACHMENT,
    GapPolicy,
    Method,
    Procedure,
    attitude_error_topic,
    attitude_topic,
    gyro_bias_record,
    gyro_bias_topic,
    velocity_topic,
)
from pipeline.nav.blocks import WindowBlocks
from pipeline.nav.calibration import Calibration, NavBlock, NoisePrefix, calibrate
from pipeline.nav.estimators import BiasEstimate
from pipeline.nav.gains import DEFAULT_GAINS, LoopGains, gains_from_loop
from pipeline.nav.motion import MotionReport
from pipeline.nav.pose_motion import (
    MIN_ATTITUDE_BLOCKS,
    AttitudeSteps,
    attitude_steps,
    split_axes,
)
from pipeline.nav.sequence_detect import Sequence, detect_sequence_sums, is_multiposition
from pipeline.nav.settings import ACCEL_BIAS_SIGMA_UG, CalibrationSettings
from pipeline.nav.strapdown import quaternions
from pipeline.nav.thermal import ThermalSums
from pipeline.process.passes import ArchiveRecord, Groups, SpanPlan, SpanRecord, plan_span
from pipeline.process.passport import blank_passport, dumps_passport, fold_gyro_bias, load_passport
from pipeline.process.spans import (
    MotionSensitivity,
    SpanChoice,
    assess_motion_sums,
    motion_sensitivity,
    quietest_start,
)
from pipeline.process.summary import available_estimates, calibration_lines

#: What adds an attachment to the processed archive as it is being written (writer, output).
Attach = Callable[[ArchiveWriter, Path], object]


@dataclass
class ProcessOptions:
    """Options of the process stage (the CLI's, with units in the names).

    control_s None means control over the whole record after alignment; gains None means
    automatic gains (:mod:`pipeline.nav.autogains`); loop (omega0 [rad/s], zeta, tau [s]),
    when given, sets the gains at the record's latitude and height instead. gaps: "fill"
    replaces short runs of lost samples (each at most ``max_fill_s``) by the mean increment of
    the surrounding second and uses the longest span without longer gaps; "span" uses the
    longest span without any gap; "refuse" stops at the first gap. passport_method: the
    estimate folded into the passport ("auto": the one with the smallest mean 1 sigma).
    """

    align_s: float = 60.0
    control_s: float | None = 60.0
    gains: LoopGains | None = DEFAULT_GAINS
    loop: tuple[float, float, float] | None = None
    passport_in: Path | None = None
    passport_out: Path | None = None
    passport_method: str = PASSPORT_AUTO
    #: The record kind asked for (``--procedure``): static, multiposition or auto
    #: (:func:`pipeline.process.error_model.record_kind`); this stage is the static path.
    procedure: str = Procedure.AUTO
    verify: Path | None = None
    session: Session = field(default_factory=Session)
    allow_motion: bool = False
    gaps: str = GapPolicy.FILL
    max_fill_s: float = 1.0
    overwrite: bool = False
    traditional_passes: int = 3
    #: The data-sufficiency target of the processing record's thermal keys [deg/h] (and of the
    #: certificate, which the composer's ``attach`` makes).
    target_sigma_dph: float | None = None
    #: Called with the writer and the output path once everything else is written, to add an
    #: attachment made from the archive as written (``pipeline run`` and ``pipeline process``
    #: give the calibration certificate's, :func:`pipeline.run.certificate_attachment`); what it
    #: returns is ``ProcessResult.report``. None: nothing more is attached.
    attach: Attach | None = None

    def __post_init__(self) -> None:
        if self.passport_method not in (PASSPORT_AUTO, *METHODS):
            raise PipelineError(
                f"passport_method {self.passport_method!r}: expected auto, controlled, "
                "traditional or direct", field="passport_method"
            )


@dataclass(frozen=True)
class ProcessResult:
    """What the process stage did: paths written, the calibration, the span, notes."""

    output: Path
    passport_out: Path | None
    calibration: Calibration
    session: Session
    span: SpanChoice
    motion: MotionReport
    passport_method: str
    passport_after: dict[str, Any]
    notes: list[str]
    #: What ``ProcessOptions.attach`` returned (the certificate's ReportResult for ``pipeline
    #: run``), or None without it.
    report: Any = None

    def estimates(self) -> dict[str, BiasEstimate]:
        """The estimates that could be made, by method."""
        return available_estimates(self.calibration)

    def summary(self) -> str:
        """The table the CLI prints: method, X, Y, Z [deg/h] with 1 sigma, window; ratios."""
        lines = [
            f"processed {self.session.source_name or '?'} -> {self.output}",
            f"  span used: {self.span.first}..{self.span.end} "
            f"({(self.span.end - self.span.first) / (self.session.rate_hz or 100.0):.1f} s)",
        ]
        lines += calibration_lines(self.calibration, self.session, self.notes)
        if self.passport_out is not None:
            lines.append("")
            lines.append(f"passport ({self.passport_method}) -> {self.passport_out}")
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """Machine-readable summary (the CLI's --json)."""
        return {
            "output": str(self.output),
            "passport_out": str(self.passport_out) if self.passport_out else None,
            "passport_method": self.passport_method,
            "span": {
                "first_sample": self.span.first,
                "end_sample": self.span.end,
                "filled_samples": self.span.filled_samples,
            },
            "notes": self.notes,
            "estimates": {
                m: {
                    "bias_dph": [float(v) for v in e.bias_dph],
                    "sigma_dph": [float(v) for v in e.sigma_dph],
                    "window_start_s": float(e.window_start_s),
                    "window_end_s": float(e.window_end_s),
                    "sigma_terms_dph": e.details.get("sigma_terms_dph", {}),
                    "sigma_dominant": e.details.get("sigma_dominant", []),
                }
                for m, e in self.estimates().items()
            },
            "gains": {
                "k1_per_s": self.calibration.gains.k1_per_s,
                "k2_per_m": self.calibration.gains.k2_per_m,
                "k3_per_s": self.calibration.gains.k3_per_s,
                "auto": self.calibration.gains_auto,
            },
            "verification": verification_summary(self.calibration),
            "checks": checks(self.calibration),
            "noise": (noise_values(self.calibration.noise_terms)
                      if self.calibration.noise_terms is not None else {}),
        }


def default_processed_path(archive: Path) -> Path:
    """ARCHIVE.mcap -> ARCHIVE.processed.mcap beside it."""
    archive = Path(archive)
    return archive.with_name(archive.stem + PROCESSED_SUFFIX)


# --- session ---------------------------------------------------------------------------------


def required_site(session: Session, archive: Path) -> Site:
    """The site facts of ``session``; PipelineError saying which option sets what is missing.
    Longitude and height default to 0 (the caller notes the assumed height)."""
    if session.latitude_deg is None:
        raise PipelineError(
            f"{archive}: no latitude in the session record; give it with --latitude-deg"
        )
    if session.heading_ref_deg is None:
        raise PipelineError(
            f"{archive}: no reference heading (the heading the unit's Y axis was pointed to); "
            "give it with --heading-deg"
        )
    if not -90.0 <= session.latitude_deg <= 90.0:
        raise PipelineError(f"latitude_deg {session.latitude_deg}: expected -90..90 deg",
                            field="latitude_deg")
    if abs(session.latitude_deg) > 89.0:
        raise PipelineError(
            f"latitude_deg {session.latitude_deg}: the method needs a known north; "
            "latitudes beyond 89 deg are not supported", field="latitude_deg"
        )
    return Site(
        latitude_deg=float(session.latitude_deg),
        longitude_deg=float(session.longitude_deg or 0.0),
        height_m=float(session.height_m or 0.0),
        heading_ref_deg=float(session.heading_ref_deg),
        heading_ref_sigma_deg=float(session.heading_ref_sigma_deg or 0.0),
    )


#: The session facts the calibration uses; the processing record says where each came from.
USED_FIELDS = ("latitude_deg", "longitude_deg", "height_m", "heading_ref_deg",
               "heading_ref_sigma_deg", "accel_bias_sigma_ug")


def session_sources(archive: Path, stored: Session, options: Session) -> dict[str, str]:
    """Where each used session fact came from: the archive's ``session_source`` record (dump
    header, session file, an ingest option), else "archive session record"; an option given
    to process wins ("option --latitude-deg")."""
    recorded = ArchiveReader(archive).metadata().get(SESSION_SOURCE_RECORD, {})
    out: dict[str, str] = {}
    for name in USED_FIELDS:
        if getattr(options, name) is not None:
            out[name] = f"option {OPTION_OF_FIELD[name]}"
        elif getattr(stored, name) is not None:
            out[name] = recorded.get(name, "archive session record")
    return out


# --- the stage -------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Plan:
    """What the process stage decided before calibrating: the inputs, the session and site
    with where each fact came from, the span and its motion, the samples the calibration starts
    at (``start_block`` blocks of ``motion.block_s``, ``start_sample`` samples into the span),
    the optional verification record and the notes so far (appended to as it goes on)."""

    archive: Path
    output: Path
    inputs: tuple[Path, ...]
    passport_before: dict[str, Any] | None
    raw: ArchiveRecord
    span_plan: SpanPlan
    record: SpanRecord
    session: Session
    site: Site
    sources: dict[str, str]
    span: SpanChoice
    motion: MotionReport
    start_block: int
    start_sample: int
    quiet_blocks: np.ndarray
    verify_record: SpanRecord | None
    notes: list[str]
    sensitivity: MotionSensitivity
    attitudes: AttitudeSteps | None = None
    noise_prefix: NoisePrefix | None = None


def process(
    archive: Path,
    output: Path,
    options: ProcessOptions | None = None,
    progress: Callable[[str], None] | None = None,
    *,
    imu_blocks: Callable[[dict[str, np.ndarray]], None] | None = None,
    record: ArchiveRecord | None = None,
) -> ProcessResult:
    """Process ``archive`` into ``output`` (atomic); see the module docstring.

    ``imu_blocks``: called with each block of the archive's ``/imu/data`` as the first pass
    reads it (``ArchiveRecord``'s ``on_block``), so that a caller reduces the same samples
    without reading them again (``pipeline run``'s view); it must not change the block.
    ``record``: the archive already opened by :func:`open_record` (its first pass done, with
    its own ``imu_blocks``), so that a caller that looked at the record first (the record's
    kind, :func:`pipeline.process.error_model.record_kind`) does not scan it twice.

    Raises:
        PipelineError: bad archive, missing session facts, too short a record, a unit that
            moved (without ``allow_motion``), gaps with ``gaps="refuse"``, an output that is
            the input or exists without ``overwrite``. Nothing is written then.
    """
    opts = options or ProcessOptions()
    say = progress or (lambda _msg: None)
    if record is None:
        say(f"reading {IMU_DATA_TOPIC}")
        record = open_record(archive, output, opts, imu_blocks)
    plan = _plan(Path(archive), Path(output), opts, say, record)
    # The archive is opened before calibrating, so the /nav channels are written as the
    # navigator produces them (_NavWriter); a failed calibration still leaves no file (the
    # writer's temporary is removed when the block exits with the error).
    with ArchiveWriter(plan.output, overwrite=opts.overwrite, inputs=plan.inputs) as w:
        _copy_inputs(w, plan.archive)
        cal = _calibrate(w, plan, opts)
        method, after, report = _write(w, plan, cal, opts, say)
    if opts.passport_out is not None:
        with atomic_output(opts.passport_out) as tmp:
            tmp.write_text(dumps_passport(after), encoding="utf-8")

    return ProcessResult(
        output=plan.output,
        passport_out=opts.passport_out,
        calibration=cal,
        session=plan.session,
        span=plan.span,
        motion=plan.motion,
        passport_method=method,
        passport_after=after,
        notes=plan.notes,
        report=report,
    )


def open_record(archive: Path, output: Path, opts: ProcessOptions,
                imu_blocks: Callable[[dict[str, np.ndarray]], None] | None = None
                ) -> ArchiveRecord:
    """The raw record of ``archive`` after its first pass (:class:`ArchiveRecord`, spilling
    beside ``output``), the inputs and outputs checked first (PipelineError before any work).
    What the record's kind, the static and the multi-position process share: one scan."""
    _checked_inputs(archive, output, opts)
    return ArchiveRecord(archive, spill_dir=nearest_dir(Path(output).parent), on_block=imu_blocks)


def _inputs(archive: Path, opts: ProcessOptions) -> tuple[Path, ...]:
    """The files a process reads: the archive, the verification record, the passport in."""
    return tuple(p for p in (archive, opts.verify, opts.passport_in) if p is not None)


def _checked_inputs(archive: Path, output: Path, opts: ProcessOptions) -> tuple[Path, ...]:
    """The files read (:func:`_inputs`), after checking them and the outputs (PipelineError
    before any work)."""
    inputs = _inputs(archive, opts)
    check_archive_input(archive)
    check_output_path(output, inputs=inputs, overwrite=opts.overwrite, suffix=".mcap",
                      option="-o")
    if opts.passport_out is not None:
        check_output_path(opts.passport_out, inputs=(*inputs, output), overwrite=opts.overwrite,
                          suffix=".toml", option="--passport-out")
    return inputs


def _plan(archive: Path, output: Path, opts: ProcessOptions, say: Callable[[str], None],
          raw: ArchiveRecord) -> _Plan:
    """From the record after its first pass (:func:`open_record`), choose the span, the
    session facts and the start of the calibration (:class:`_Plan`)."""
    inputs = _inputs(archive, opts)
    passport_before = (
        load_passport(opts.passport_in) if opts.passport_in is not None else None
    )

    spill_dir = nearest_dir(output.parent)  # the output's directory, made later if new
    stored_session = raw.session
    session = stored_session.merged(opts.session)
    site = required_site(session, archive)
    sources = session_sources(archive, stored_session, opts.session)
    notes: list[str] = []
    if session.height_m is None:
        session = session.merged(Session(height_m=0.0))
        sources["height_m"] = "assumed 0 m (none given)"
        notes.append("no height in the session; assumed 0 m (--height-m sets it)")
    if session.longitude_deg is None:
        sources["longitude_deg"] = "assumed 0 deg (none given)"
    if raw.nonfinite:
        raise CalibrationError(
            f"{archive}: {IMU_DATA_TOPIC} holds {raw.nonfinite} non-finite sample(s), first at "
            f"sequence {raw.first_nonfinite_seq}; re-ingest the dump"
        )

    with _calibration_failure(archive):
        span_plan, span = plan_span(raw, opts.gaps, opts.max_fill_s)
    record = SpanRecord(raw, span_plan)
    notes += span.notes
    needed_s = opts.align_s + (opts.control_s or 0.0)
    have_s = record.n_samples * record.period_s
    if have_s < needed_s - 0.5 * record.period_s:
        raise CalibrationError(
            f"{archive}: record (span used) is {have_s:.1f} s; alignment {opts.align_s:g} s + "
            f"control {opts.control_s or 0:g} s need {needed_s:g} s (--align-s, --control-s)"
        )
    say("detecting motion")
    motion, sensitivity, sums = _motion(archive, raw, span_plan, record, opts, notes)
    start_block = quietest_start(motion, opts.align_s, opts.control_s)
    start_sample = 0
    if start_block > 0:
        _start_note(motion, start_block, needed_s, notes)
        start_sample = start_block * samples_in(motion.block_s, record.period_s)
        span = SpanChoice(span.first + start_sample, span.end, span.filled_samples, span.notes)

    say("navigating (free and controlled) and estimating")
    verify_record = None
    if opts.verify is not None:
        verify_raw = ArchiveRecord(opts.verify, spill_dir=spill_dir)
        with _calibration_failure(opts.verify):
            verify_plan, vspan = plan_span(verify_raw, opts.gaps, opts.max_fill_s)
        verify_record = SpanRecord(verify_raw, verify_plan)
        notes += [f"verification record {opts.verify.name}: {n}" for n in vspan.notes]
    quiet = motion.quiet[start_block:] if start_block > 0 else motion.quiet
    attitudes = _attitudes(sums[1], motion.quiet, motion.block_s, record.period_s, notes)
    return _Plan(archive, output, inputs, passport_before, raw, span_plan, record, session, site,
                 sources, span, motion, start_block, start_sample, quiet, verify_record, notes,
                 sensitivity, attitudes, _noise_prefix(record, motion, start_block,
                                                       start_sample, notes))


def _noise_prefix(record: SpanRecord, motion: MotionReport, start_block: int, start_sample: int,
                  notes: list[str]) -> NoisePrefix | None:
    """The span's seconds before the calibration's start, whose quiet ones the noise terms take
    too (with a note), or None when the calibration starts at the span's start."""
    if start_block == 0:
        return None
    quiet = motion.quiet[:start_block]
    notes.append(
        f"the noise terms take the quiet seconds of the whole span ({int(quiet.sum())} before "
        "the calibration's start with those after it), as pipeline noise does")
    return NoisePrefix(WindowBlocks(record, 0, start_sample), quiet)


def _attitudes(dv_sums_mps: np.ndarray, quiet: np.ndarray, block_s: float, period_s: float,
               notes: list[str]) -> AttitudeSteps | None:
    """The attitudes of the span's quiet blocks' accelerometer axes
    (:func:`pipeline.nav.pose_motion.attitude_steps`), when an axis is to be analysed attitude
    by attitude (with a note), else None."""
    steps = attitude_steps(dv_sums_mps, quiet, period_s=period_s, block_s=block_s)
    split = split_axes(steps)
    if not split:
        return None
    notes.append(f"the accelerometer's quiet seconds stand in more than one attitude: "
                 f"{steps.describe(split)} (per axis the attitudes and the largest step between "
                 "two); the noise terms of those axes are analysed attitude by attitude (attitudes "
                 f"of {MIN_ATTITUDE_BLOCKS} s or more, combined per tau), not across the steps")
    return steps


def _motion(archive: Path, raw: ArchiveRecord, span_plan: SpanPlan, record: SpanRecord,
            opts: ProcessOptions, notes: list[str]
            ) -> tuple[MotionReport, MotionSensitivity, tuple[np.ndarray, np.ndarray]]:
    """The span's motion report, the test's sensitivity and the 1-s sums it was made of;
    CalibrationError when the unit moved (without ``allow_motion``), else notes on what
    moved."""
    sums = _second_sums(raw, span_plan, record)
    motion, moved = assess_motion_sums(*sums, period_s=record.period_s,
                                       n_samples=record.n_samples)
    if moved and not opts.allow_motion:
        raise CalibrationError(f"{archive}: the unit moved: {moved}; allow_motion to go on"
                               f"{_multiposition_hint(sums, record.period_s, raw.motion_block_s)}",
                               field="allow_motion")
    if moved:
        notes.append(f"unit moved ({moved}); going on as --allow-motion asks")
    if motion.moved:
        notes.append(
            f"{int((~motion.quiet).sum())} disturbed 1-s block(s) "
            f"({100 * (1 - motion.quiet_fraction):.1f} % of the record): the estimators use the "
            "quiet ones (levelling, noise levels, the traditional fit); the direct and controlled "
            "means keep their whole window, as a motion that comes back integrates to nothing"
        )
    return motion, motion_sensitivity(motion, *sums), sums


def multiposition_sequence(sums: tuple[np.ndarray, np.ndarray], period_s: float,
                           block_s: float) -> Sequence | None:
    """The sequence found in a record's (K, 3) sums of dtheta [rad] and dv [m/s] over blocks of
    ``block_s`` [s] when it is a multi-position record
    (:func:`pipeline.nav.sequence_detect.is_multiposition`), else None."""
    if len(sums[0]) < 3:
        return None
    seq = detect_sequence_sums(*sums, period_s=period_s,
                               per_block=samples_in(block_s, period_s))
    return seq if is_multiposition(seq) else None


def _multiposition_hint(sums: tuple[np.ndarray, np.ndarray], period_s: float,
                        block_s: float) -> str:
    """What "the unit moved" adds for a multi-position record (:func:`multiposition_sequence`):
    that it looks like one and which procedure calibrates it; "" for any other."""
    seq = multiposition_sequence(sums, period_s, block_s)
    if seq is None:
        return ""
    return (f"; it looks like a multi-position record ({len(seq.static)} static positions, "
            f"{seq.turns} rotations): --procedure multiposition (or auto) calibrates it")


def _start_note(motion: MotionReport, start_block: int, needed_s: float,
                notes: list[str]) -> None:
    """Note where the calibration starts (the quietest ``needed_s`` of the span)."""
    need = int(math.ceil(needed_s / motion.block_s))
    share = float(motion.quiet[start_block : start_block + need].mean())
    notes.append(
        f"calibration starts at {start_block * motion.block_s:.0f} s of the span: the "
        f"quietest {needed_s:g} s for alignment + control ({100 * share:.0f} % quiet "
        "seconds); the samples before it are not used"
    )


def accel_bias_sigma_ug(session: Session) -> float:
    """The accelerometer-bias prior of the levelling [micro-g]: the session's, else
    :data:`pipeline.nav.settings.ACCEL_BIAS_SIGMA_UG`."""
    given = session.accel_bias_sigma_ug
    return ACCEL_BIAS_SIGMA_UG if given is None else float(given)


def _calibrate(w: ArchiveWriter, plan: _Plan, opts: ProcessOptions) -> Calibration:
    """Calibrate the span from its start, the /nav channels written into ``w`` as they come;
    the estimate windows in record seconds of the archive."""
    site, record, period_s = plan.site, plan.record, plan.record.period_s
    gains = opts.gains
    if opts.loop is not None:
        gains = gains_from_loop(*opts.loop, lat_rad=site.lat_rad, height_m=site.height_m)
    cal_t0_s = record.time_at(plan.start_sample)
    nav_writer = _NavWriter(w, float(cal_t0_s - period_s), plan.session.start_utc)
    with _calibration_failure(plan.archive):
        settings = CalibrationSettings(align_s=opts.align_s, control_s=opts.control_s,
                                       gains=gains, traditional_passes=opts.traditional_passes,
                                       block_s=plan.motion.block_s,
                                       accel_bias_sigma_ug=accel_bias_sigma_ug(plan.session))
        cal = calibrate(WindowBlocks(record, plan.start_sample), None, period_s=period_s,
                        site=site, settings=settings, other_record=plan.verify_record,
                        quiet_blocks=plan.quiet_blocks, nav_sink=nav_writer,
                        attitudes=plan.attitudes, noise_prefix=plan.noise_prefix)
    nav_writer.close()
    plan.notes.extend(cal.warnings)
    # Estimate windows in record seconds of the archive (0 at the start of its first sample),
    # whichever span the calibration used.
    offset_s = float(cal_t0_s - plan.raw.first_time_s)
    return dataclasses.replace(cal, estimates={
        m: None if est is None else dataclasses.replace(
            est,
            window_start_s=est.window_start_s + offset_s,
            window_end_s=est.window_end_s + offset_s,
            running_time_s=est.running_time_s + offset_s,
        )
        for m, est in cal.estimates.items()
    })


def _write(w: ArchiveWriter, plan: _Plan, cal: Calibration, opts: ProcessOptions,
           say: Callable[[str], None]) -> tuple[str, dict[str, Any], Any]:
    """Write the estimates, the records and the passports (and ``opts.attach``'s attachment);
    returns the passport's method, the passport after and what ``attach`` returned."""
    raw, record, period_s = plan.raw, plan.record, plan.record.period_s
    thermal = raw.thermal if _is_raw(raw, plan.span_plan) and plan.start_sample == 0 else None
    if thermal is None:  # a span or start of its own: a pass over it
        thermal = ThermalSums(period_s)
        for dth, temp in record.thermal_blocks(plan.start_sample):
            thermal.update(dth, temp)
    sensitivity, warmup = thermal.result()
    raw.drop_cache()  # the samples are not read again (the certificate reads the archive)
    if plan.verify_record is not None:
        plan.verify_record.record.drop_cache()

    session = plan.session
    method = _passport_method(cal, opts.passport_method)
    before = plan.passport_before or blank_passport(session.serial, session.unit)
    after = fold_gyro_bias(
        before,
        available_estimates(cal)[method].bias_dph,
        method=f"{method} (static, {_method_text(method)})",
        sigma_dph=available_estimates(cal)[method].sigma_dph,
        source_sha256=session.source_sha256,
        record=session.source_name,
        date=record_date(session),
    )

    say("writing the processed archive")
    _write_estimates(w, cal, float(raw.first_time_s - period_s), session.start_utc)
    processing = _processing_record(cal, opts, plan.span, plan.motion, plan.site, plan.notes,
                                    plan.start_block * plan.motion.block_s, plan.sources,
                                    accel_bias_sigma_ug(plan.session), plan.sensitivity)
    processing.update(thermal_keys(sensitivity, warmup, available_estimates(cal),
                                   opts.target_sigma_dph))
    w.add_metadata(PROCESSING_RECORD, processing)
    for m, est in available_estimates(cal).items():
        w.add_metadata(gyro_bias_record(m), GyroBiasRecord.of_estimate(est).to_record())
    if cal.noise_terms is not None:
        w.add_metadata(NOISE_RECORD, noise_record(cal.noise_terms))
        w.add_metadata(ALLAN_RECORD, allan_record(cal.noise_terms))
    w.add_attachment(PASSPORT_BEFORE_ATTACHMENT, dumps_passport(before).encode(),
                     "application/toml")
    w.add_attachment(PASSPORT_AFTER_ATTACHMENT, dumps_passport(after).encode(),
                     "application/toml")
    report = None
    if opts.attach is not None:
        say("writing the certificate")
        report = opts.attach(w, plan.output)
    return method, after, report


def _is_raw(raw: ArchiveRecord, plan: SpanPlan) -> bool:
    """True when the span is the raw record as it is (no gap filled, nothing left out)."""
    return plan.first_raw == 0 and plan.end_raw == raw.n_samples and plan.fill_after.size == 0


def _second_sums(raw: ArchiveRecord, plan: SpanPlan,
                 record: SpanRecord) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) sums of dtheta [rad] and dv [m/s] over each second of the span: the scan's own
    when the span is the raw record as it is, else from a pass over the span."""
    if _is_raw(raw, plan):
        return raw.second_sums
    per = samples_in(raw.motion_block_s, record.period_s)
    th, dv = Groups(per, 3), Groups(per, 3)
    for a, b in record.blocks():
        th.update(a)
        dv.update(b)
    return th.result(), dv.result()


@contextlib.contextmanager
def _calibration_failure(archive: Path) -> Iterator[None]:
    """A PipelineError of the science (a record it cannot use) becomes a CalibrationError
    (exit code 1) naming the archive."""
    try:
        yield
    except CalibrationError:
        raise
    except PipelineError as exc:
        text = str(exc)
        raise CalibrationError(text if text.startswith(str(archive)) else f"{archive}: {text}") \
            from None


def record_date(session: Session) -> dt.date | None:
    """The calibration date: the record's own (start_utc), so that processing the same record
    again gives the same archive; None (today) when the record has no start time."""
    if not session.start_utc:
        return None
    try:
        return dt.date.fromisoformat(session.start_utc.strip()[:10])
    except ValueError:
        return None


def _passport_method(cal: Calibration, wanted: str) -> str:
    ests = available_estimates(cal)
    if wanted == PASSPORT_AUTO:
        return min(ests, key=lambda m: float(np.mean(ests[m].sigma_dph)))
    if wanted not in ests:
        raise CalibrationError(
            f"passport_method {wanted}: no {wanted} estimate for this record "
            f"(available: {', '.join(ests)})", field="passport_method"
        )
    return wanted


def _method_text(method: str) -> str:
    return {
        Method.CONTROLLED: "control angular rates, docs/method.md §3 exact form",
        Method.TRADITIONAL: "free-inertial full-model fit",
        Method.DIRECT: "mean gyro minus Earth rate",
    }[Method(method)]


@timing.timed("write")
def _copy_inputs(w: ArchiveWriter, archive: Path) -> None:
    """Copy the input channels, metadata and attachments, leaving out earlier derived ones."""
    reader = ArchiveReader(archive)
    topics = [t for t in reader.topics() if not t.startswith(DERIVED_TOPIC_PREFIXES)]
    meta = [
        name
        for name, _ in reader.metadata_records()
        if name not in (PROCESSING_RECORD, NOISE_RECORD, ALLAN_RECORD, ERROR_MODEL_RECORD)
        and not name.startswith(GYRO_BIAS_RECORD_PREFIX)
    ]
    # Names from the summary's index: reading the attachments themselves would load the raw
    # dump (52 bytes a frame: 600 MB at 8 h and 400 Hz) only to learn its name.
    atts = [
        a.name
        for a in reader.summary.attachment_indexes
        if a.name not in (PASSPORT_BEFORE_ATTACHMENT, PASSPORT_AFTER_ATTACHMENT, REPORT_ATTACHMENT)
    ]
    w.copy_from(archive, topics=topics, metadata=meta, attachments=atts)


class _NavWriter:
    """The /nav channels (/nav/<mode>/attitude, velocity, attitude_error and
    /nav/controlled/control_rate, 10 Hz) written as :func:`calibrate` produces the outputs
    (its ``nav_sink``), so they are never held whole.

    The channels are registered in the order the whole-array writing used (the same channel
    ids), and each channel's messages are written in multiples of the writer's messages per
    chunk (:class:`pipeline.archive.writer.ChannelStream`), so every chunk holds the same
    messages as when the channel was written whole; only the chunks of different channels
    interleave in the file. ``t0_unit_s``: unit time of the start of the calibrated span minus
    one period [s] (the stamp of output k is t0_unit_s + nav_start_s + time_s[k]).
    """

    def __init__(self, w: ArchiveWriter, t0_unit_s: float, start_utc: str | None) -> None:
        self.t0_unit_s, self.start_utc = t0_unit_s, start_utc
        self._streams: dict[str, ChannelStream] = {}
        for mode in MODES:
            for topic, schema in ((attitude_topic(mode), sch.QUATERNION_STAMPED),
                                  (velocity_topic(mode), sch.VECTOR3_STAMPED),
                                  (attitude_error_topic(mode), sch.VECTOR3_STAMPED)):
                self._streams[topic] = ChannelStream(w, topic, schema)
        self._streams[CONTROL_RATE_TOPIC] = ChannelStream(w, CONTROL_RATE_TOPIC,
                                                          sch.VECTOR3_STAMPED)

    @timing.timed("write")
    def __call__(self, block: NavBlock) -> None:
        nav = block.nav
        stamp = log_time_ns(self.t0_unit_s + block.nav_start_s + nav.time_s, self.start_utc)
        phi = nav.attitude_error_rad(block.c_ref)
        for b, mode in enumerate(MODES):
            q = quaternions(nav.c_b_n[b])  # (M, 4) w, x, y, z
            self._streams[attitude_topic(mode)].add(
                stamp, codec.encode_quaternion_stamped(stamp, q[:, [1, 2, 3, 0]]))
            vel = np.zeros((len(stamp), 3))
            vel[:, :2] = nav.velocity_enu_mps[b]
            self._streams[velocity_topic(mode)].add(stamp,
                                                    codec.encode_vector3_stamped(stamp, vel))
            self._streams[attitude_error_topic(mode)].add(
                stamp, codec.encode_vector3_stamped(stamp, phi[b]))
        self._streams[CONTROL_RATE_TOPIC].add(
            stamp, codec.encode_vector3_stamped(stamp, nav.control_rate_radps[1]))

    @timing.timed("write")
    def close(self) -> None:
        """Write what is held."""
        for stream in self._streams.values():
            stream.close()


@timing.timed("write")
def _write_estimates(
    w: ArchiveWriter, cal: Calibration, t0_unit_s: float, start_utc: str | None
) -> None:
    """/estimate/<method>/gyro_bias: the running estimate and 1 sigma at 1 Hz."""
    for m, est in available_estimates(cal).items():
        ok = np.isfinite(est.running_bias_dph).all(axis=1)
        if not ok.any():
            continue
        stamp = log_time_ns(t0_unit_s + est.running_time_s[ok], start_utc)
        gains = cal.gains.as_array() if m == Method.CONTROLLED else np.zeros(3)
        sigma = np.where(np.isfinite(est.running_sigma_dph[ok]), est.running_sigma_dph[ok], -1.0)
        w.write_messages(
            gyro_bias_topic(m),
            sch.GYRO_BIAS_ESTIMATE,
            stamp,
            codec.encode_gyro_bias_estimate(
                stamp,
                est.running_bias_dph[ok],
                sigma,
                method=m,
                window_start_s=est.window_start_s,
                window_end_s=est.running_time_s[ok],
                k1_per_s=float(gains[0]),
                k2_per_m=float(gains[1]),
                k3_per_s=float(gains[2]),
            ),
        )


def _processing_record(
    cal: Calibration,
    opts: ProcessOptions,
    span: SpanChoice,
    motion: MotionReport,
    site: Site,
    notes: list[str],
    cal_start_s: float = 0.0,
    sources: dict[str, str] | None = None,
    accel_sigma_ug: float = ACCEL_BIAS_SIGMA_UG,
    sensitivity: MotionSensitivity | None = None,
) -> dict[str, str]:
    """The ``processing`` metadata record (:func:`pipeline.archive.metadata.processing.
    processing_record`) of this run: its options, span and site."""
    settings = ProcessingSettings(
        gains_source="loop" if opts.loop else ("auto" if opts.gains is None else "given"),
        align_s=float(opts.align_s),
        control_s=None if opts.control_s is None else float(opts.control_s),
        traditional_passes=opts.traditional_passes,
        gaps=opts.gaps,
        accel_bias_sigma_ug=accel_sigma_ug,
    )
    used = ProcessingSpan(
        first_sample=span.first,
        end_sample=span.end,
        filled_samples=span.filled_samples,
        quiet_fraction=motion.quiet_fraction,
        calibration_start_s=float(cal_start_s),
        disturbed_blocks=int((~motion.quiet).sum()),
        sensitivity=None if sensitivity is None else (
            sensitivity.rate_dph, sensitivity.force_ug, sensitivity.tilt_deg,
            sensitivity.rotation_deg),
    )
    return processing_record(cal, available_estimates(cal), settings, used, site, notes,
                             sources or {}, f"pipeline {__version__}")
