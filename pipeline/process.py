"""Process stage: archive in -> navigator in both modes -> estimates -> processed archive out.

Reads ``/imu/data`` with the fast reader, picks the record span to use (gaps, motion), runs the
calibration of :mod:`pipeline.nav.calibration` (free and controlled modes in one batched call,
the three estimators, the verification), and writes a self-contained processed archive: the
input channels, metadata and attachments, plus the navigator outputs, the running estimates,
the ``processing`` record, one ``gyro_bias.<method>`` record per estimator and the passports
before and after as attachments (DESIGN.md "The archive"). Nothing is written on failure.

Conventions: package docstring (:mod:`pipeline`); biases in body axes X right, Y forward,
Z up, deg/h at this edge.
"""

from __future__ import annotations

import datetime as dt
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import __version__
from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.reader import ArchiveReader, read_imu_record
from pipeline.archive.timebase import log_time_ns
from pipeline.archive.writer import ArchiveWriter
from pipeline.errors import PipelineError
from pipeline.fileio import atomic_output, check_output_path
from pipeline.model import ImuRecord, Session
from pipeline.nav.calibration import Calibration, calibrate
from pipeline.nav.earth import DPH_PER_RADPS, RATE_RADPS, gravity_mps2
from pipeline.nav.estimators import BiasEstimate
from pipeline.nav.gains import DEFAULT_GAINS, LoopGains, gains_from_loop
from pipeline.nav.motion import MotionReport, detect_motion
from pipeline.nav.rotations import quat_from_dcm
from pipeline.passport import blank_passport, dumps_passport, fold_gyro_bias, load_passport

MODES = ("free", "controlled")
METHODS = ("controlled", "traditional", "direct")
#: Topics a processed archive adds; they are not copied when an archive is processed again.
DERIVED_PREFIXES = ("/nav/", "/estimate/")
PASSPORT_BEFORE = "passport_before.toml"
PASSPORT_AFTER = "passport_after.toml"
#: A disturbed record counts as "moved" (refused without --allow-motion) when fewer than this
#: share of its 1-s blocks are quiet, or its attitude differs between quiet spans by more than
#: MOVED_TILT_DEG (tilt) or its net rotation exceeds MOVED_ROTATION_DEG.
MOVED_QUIET_FRACTION = 0.5
MOVED_TILT_DEG = 0.5
MOVED_ROTATION_DEG = 1.0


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
    passport_method: str = "auto"
    verify: Path | None = None
    session: Session = field(default_factory=Session)
    allow_motion: bool = False
    gaps: str = "fill"
    max_fill_s: float = 1.0
    overwrite: bool = False
    traditional_passes: int = 3


@dataclass
class SpanChoice:
    """Which samples of the archive were used: [first, end) indices, filled samples, notes."""

    first: int
    end: int
    filled_samples: int
    notes: list[str]


@dataclass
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
        lines += [f"  note: {n}" for n in self.notes]
        lines.append(checks_line(self.calibration, self.session))
        lines.append(gains_line(self.calibration))
        lines.append("")
        lines.append(estimates_table(self.calibration))
        ver = verification_lines(self.calibration)
        if ver:
            lines.append("")
            lines += ver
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
        }


def default_processed_path(archive: Path) -> Path:
    """ARCHIVE.mcap -> ARCHIVE.processed.mcap beside it."""
    archive = Path(archive)
    return archive.with_name(archive.stem + ".processed.mcap")


# --- the span of the record to use -----------------------------------------------------------


def choose_span(record: ImuRecord, gaps: str, max_fill_s: float) -> tuple[ImuRecord, SpanChoice]:
    """The record to calibrate on: gaps filled, bridged or refused as ``gaps`` says.

    A gap is a jump of the unit's sequence counter by more than one. "fill" replaces each run of
    at most ``max_fill_s`` of lost samples by the mean increment of the second of samples
    around it (a stationary unit: the error is about one sample of white noise per lost sample)
    and then, like "span", keeps the longest run without remaining gaps; "refuse" raises.
    """
    if gaps not in ("fill", "span", "refuse"):
        raise PipelineError(f"--gaps {gaps!r}: expected fill, span or refuse")
    n = len(record)
    if n == 0:
        raise PipelineError("/imu/data has no samples")
    jumps = np.diff(record.sequence)
    bad = np.flatnonzero(jumps != 1)
    notes: list[str] = []
    if bad.size == 0:
        return record, SpanChoice(0, n, 0, notes)
    missing = jumps[bad] - 1
    if np.any(jumps[bad] < 1):
        i = int(bad[np.argmax(jumps[bad] < 1)])
        raise PipelineError(
            f"/imu/data: sequence not increasing at sample {i + 1} "
            f"({record.sequence[i]} then {record.sequence[i + 1]}); re-ingest the dump"
        )
    if gaps == "refuse":
        i = int(bad[0])
        raise PipelineError(
            f"/imu/data: {len(bad)} gap(s), first after sequence {record.sequence[i]} "
            f"({int(missing[0])} samples lost at {record.record_time_s[i]:.2f} s); "
            "use --gaps span or --gaps fill to go on"
        )
    max_fill = int(math.floor(max_fill_s * record.rate_hz + 1e-9))
    fillable = (missing <= max_fill) if gaps == "fill" else np.zeros(len(bad), bool)
    if np.any(fillable):
        record = _fill_gaps(record, bad[fillable], missing[fillable])
        filled = int(missing[fillable].sum())
        notes.append(
            f"filled {filled} lost sample(s) in {int(fillable.sum())} gap(s) of at most "
            f"{max_fill_s:g} s with the mean increment of the surrounding second"
        )
    else:
        filled = 0
    jumps = np.diff(record.sequence)
    cuts = np.flatnonzero(jumps != 1)
    if cuts.size == 0:
        return record, SpanChoice(0, len(record), filled, notes)
    starts = np.concatenate([[0], cuts + 1])
    ends = np.concatenate([cuts + 1, [len(record)]])
    k = int(np.argmax(ends - starts))
    first, end = int(starts[k]), int(ends[k])
    t = record.record_time_s
    notes.append(
        f"{cuts.size} gap(s) not filled; using the longest clean span, samples {first}..{end} "
        f"({t[first] - record.period_s:.2f}..{t[end - 1]:.2f} s of record time)"
    )
    return record.slice(slice(first, end)), SpanChoice(first, end, filled, notes)


def _fill_gaps(record: ImuRecord, after: np.ndarray, missing: np.ndarray) -> ImuRecord:
    """Insert ``missing[i]`` samples after index ``after[i]``: mean increments of one second."""
    per_s = max(1, int(round(record.rate_hz)))
    n = len(record)
    count = np.ones(n, dtype=np.int64)
    count[after] += missing
    src = np.repeat(np.arange(n), count)  # the index each output row comes from
    new_pos = np.cumsum(count) - count  # output index of each original sample
    is_new = np.ones(len(src), bool)
    is_new[new_pos] = False
    seq = np.repeat(record.sequence, count) + (np.arange(len(src)) - new_pos[src])
    time = np.repeat(record.time_s, count) + (np.arange(len(src)) - new_pos[src]) * record.period_s
    dth = record.dtheta_rad[src].copy()
    dv = record.dv_mps[src].copy()
    for i in np.flatnonzero(is_new):
        j = src[i]
        lo, hi = max(0, j - per_s // 2 + 1), min(n, j + per_s // 2 + 1)
        dth[i] = record.dtheta_rad[lo:hi].mean(axis=0)
        dv[i] = record.dv_mps[lo:hi].mean(axis=0)
    return ImuRecord(
        time_s=time,
        dtheta_rad=dth,
        dv_mps=dv,
        period_s=record.period_s,
        temperature_c=record.temperature_c[src],
        status=record.status[src],
        sequence=seq,
        extra={k: v[src] for k, v in record.extra.items()},
    )


# --- motion ----------------------------------------------------------------------------------


def assess_motion(record: ImuRecord) -> tuple[MotionReport, str | None]:
    """Detect disturbed seconds; return the report and, if the unit *moved*, why.

    Disturbed-but-stationary (short bursts, the attitude comes back) is not "moved": the
    estimators then use the quiet spans. Moved means: under half of the seconds quiet, a tilt
    difference of more than MOVED_TILT_DEG between quiet spans, or a net rotation of more than
    MOVED_ROTATION_DEG beyond Earth rate and bias over the record.
    """
    report = detect_motion(record.dtheta_rad, record.dv_mps, record.period_s)
    if report.quiet_fraction < MOVED_QUIET_FRACTION:
        return report, (
            f"only {100 * report.quiet_fraction:.0f} % of the 1-s blocks are quiet "
            f"(rate within {report.rate_threshold_dph:g} deg/h and specific force within "
            f"{report.force_threshold_ug:g} ug of the record's medians)"
        )
    per = int(round(report.block_s / record.period_s))
    k = len(report.quiet)
    force = record.dv_mps[: k * per].reshape(k, per, 3).sum(axis=1)
    quiet_force = force[report.quiet]
    ref = np.median(quiet_force, axis=0)
    cosang = quiet_force @ ref / (np.linalg.norm(quiet_force, axis=1) * np.linalg.norm(ref))
    tilt_deg = float(np.degrees(np.arccos(np.clip(cosang.min(), -1.0, 1.0))))
    if tilt_deg > MOVED_TILT_DEG:
        return report, (
            f"the specific force direction changed by {tilt_deg:.2f} deg between quiet "
            f"seconds (more than {MOVED_TILT_DEG} deg): the unit was tilted or moved"
        )
    rate = record.dtheta_rad[: k * per].reshape(k, per, 3).sum(axis=1)
    net = (rate - np.median(rate[report.quiet], axis=0)).sum(axis=0)
    rot_deg = float(np.degrees(np.linalg.norm(net)))
    if rot_deg > MOVED_ROTATION_DEG:
        return report, (
            f"the unit turned by {rot_deg:.2f} deg net over the record (more than "
            f"{MOVED_ROTATION_DEG} deg beyond Earth rate)"
        )
    return report, None


def quietest_start(motion: MotionReport, align_s: float, control_s: float | None) -> int:
    """Block index where alignment + control should start: 0 when those first seconds are
    quiet, else the earliest start of the quietest window of that length (control over the
    whole record: 0)."""
    if control_s is None:
        return 0
    need = int(math.ceil((align_s + control_s) / motion.block_s))
    quiet = motion.quiet.astype(float)
    if need >= len(quiet) or quiet[:need].all():
        return 0
    share = np.convolve(quiet, np.ones(need), mode="valid")
    return int(np.argmax(share))


# --- session ---------------------------------------------------------------------------------


def required_session(session: Session, archive: Path) -> Session:
    """Check the session holds what the method needs; say which option sets what is missing."""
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
        raise PipelineError(f"--latitude-deg {session.latitude_deg}: expected -90..90 deg")
    if abs(session.latitude_deg) > 89.0:
        raise PipelineError(
            f"--latitude-deg {session.latitude_deg}: the method needs a known north; "
            "latitudes beyond 89 deg are not supported"
        )
    return session


# --- the stage -------------------------------------------------------------------------------


def process(
    archive: Path,
    output: Path,
    options: ProcessOptions | None = None,
    progress: Callable[[str], None] | None = None,
) -> ProcessResult:
    """Process ``archive`` into ``output`` (atomic); see the module docstring.

    Raises:
        PipelineError: bad archive, missing session facts, too short a record, a unit that
            moved (without ``allow_motion``), gaps with ``gaps="refuse"``, an output that is
            the input or exists without ``overwrite``. Nothing is written then.
    """
    opts = options or ProcessOptions()
    say = progress or (lambda _msg: None)
    archive, output = Path(archive), Path(output)
    inputs = tuple(p for p in (archive, opts.verify, opts.passport_in) if p is not None)
    check_output_path(output, inputs=inputs, overwrite=opts.overwrite)
    if opts.passport_out is not None:
        check_output_path(opts.passport_out, inputs=(*inputs, output), overwrite=opts.overwrite)
    if not archive.is_file():
        raise PipelineError(f"{archive}: archive not found")
    if opts.passport_method not in ("auto", *METHODS):
        raise PipelineError(
            f"--passport-method {opts.passport_method!r}: expected auto, controlled, "
            "traditional or direct"
        )
    passport_before = (
        load_passport(opts.passport_in) if opts.passport_in is not None else None
    )

    say("reading /imu/data")
    full_record, stored_session = read_imu_record(archive)
    session = required_session(stored_session.merged(opts.session), archive)
    notes: list[str] = []
    if session.height_m is None:
        session = session.merged(Session(height_m=0.0))
        notes.append("no height in the session; assumed 0 m (--height-m sets it)")
    finite = np.isfinite(full_record.dtheta_rad) & np.isfinite(full_record.dv_mps)
    bad = ~finite.all(axis=1)
    if bad.any():
        raise PipelineError(
            f"{archive}: /imu/data holds {int(bad.sum())} non-finite sample(s), first at "
            f"sequence {full_record.sequence[np.argmax(bad)]}; re-ingest the dump"
        )

    record, span = choose_span(full_record, opts.gaps, opts.max_fill_s)
    notes += span.notes
    needed_s = opts.align_s + (opts.control_s or 0.0)
    have_s = len(record) * record.period_s
    if have_s < needed_s - 0.5 * record.period_s:
        raise PipelineError(
            f"{archive}: record (span used) is {have_s:.1f} s; alignment {opts.align_s:g} s + "
            f"control {opts.control_s or 0:g} s need {needed_s:g} s (--align-s, --control-s)"
        )

    say("detecting motion")
    motion, moved = assess_motion(record)
    if moved and not opts.allow_motion:
        raise PipelineError(f"{archive}: the unit moved: {moved}; --allow-motion to go on")
    if moved:
        notes.append(f"unit moved ({moved}); going on as --allow-motion asks")
    if motion.moved:
        notes.append(
            f"{int((~motion.quiet).sum())} disturbed 1-s block(s) "
            f"({100 * (1 - motion.quiet_fraction):.1f} % of the record): the estimators use the "
            "quiet ones (levelling, noise levels, the traditional fit); the direct and controlled "
            "means keep their whole window, as a motion that comes back integrates to nothing"
        )

    start_block = quietest_start(motion, opts.align_s, opts.control_s)
    if start_block > 0:
        per_block = int(round(motion.block_s / record.period_s))
        need = int(math.ceil(needed_s / motion.block_s))
        share = float(motion.quiet[start_block : start_block + need].mean())
        notes.append(
            f"calibration starts at {start_block * motion.block_s:.0f} s of the span: the "
            f"quietest {needed_s:g} s for alignment + control ({100 * share:.0f} % quiet "
            "seconds); the samples before it are not used"
        )
        record = record.slice(slice(start_block * per_block, None))
        span = SpanChoice(
            span.first + start_block * per_block, span.end, span.filled_samples, span.notes
        )
        quiet_blocks = motion.quiet[start_block:]
    else:
        quiet_blocks = motion.quiet

    say("navigating (free and controlled) and estimating")
    verify_record = None
    if opts.verify is not None:
        verify_record, _ = read_imu_record(opts.verify)
        verify_record, vspan = choose_span(verify_record, opts.gaps, opts.max_fill_s)
        notes += [f"verification record {opts.verify.name}: {n}" for n in vspan.notes]
    lat = math.radians(session.latitude_deg)
    lon = math.radians(session.longitude_deg or 0.0)
    gains = opts.gains
    if opts.loop is not None:
        gains = gains_from_loop(*opts.loop, lat, float(session.height_m))
    cal = calibrate(
        record.dtheta_rad,
        record.dv_mps,
        record.period_s,
        lat,
        lon,
        float(session.height_m),
        math.radians(session.heading_ref_deg),
        align_s=opts.align_s,
        control_s=opts.control_s,
        gains=gains,
        traditional_passes=opts.traditional_passes,
        other_record=None
        if verify_record is None
        else (verify_record.dtheta_rad, verify_record.dv_mps),
        quiet_blocks=quiet_blocks,
        block_s=motion.block_s,
    )
    notes += list(cal.warnings)
    # Estimate windows in record seconds of the archive (0 at the start of its first sample),
    # whichever span the calibration used.
    offset_s = float(record.time_s[0] - full_record.time_s[0])
    for est in available_estimates(cal).values():
        est.window_start_s += offset_s
        est.window_end_s += offset_s
        est.running_time_s = est.running_time_s + offset_s

    method = _passport_method(cal, opts.passport_method)
    before = passport_before or blank_passport(session.serial, session.unit)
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
    with ArchiveWriter(output, overwrite=opts.overwrite, inputs=inputs) as w:
        _copy_inputs(w, archive)
        _write_nav(w, cal, float(record.time_s[0] - record.period_s), session.start_utc)
        _write_estimates(w, cal, float(full_record.time_s[0] - record.period_s),
                         session.start_utc)
        w.add_metadata("processing", processing_record(
            cal, opts, span, motion, session, notes, start_block * motion.block_s))
        for m, est in available_estimates(cal).items():
            w.add_metadata(f"gyro_bias.{m}", estimate_record(est))
        w.add_attachment(PASSPORT_BEFORE, dumps_passport(before).encode(), "application/toml")
        w.add_attachment(PASSPORT_AFTER, dumps_passport(after).encode(), "application/toml")
    if opts.passport_out is not None:
        with atomic_output(opts.passport_out) as tmp:
            tmp.write_text(dumps_passport(after), encoding="utf-8")

    return ProcessResult(
        output=output,
        passport_out=opts.passport_out,
        calibration=cal,
        session=session,
        span=span,
        motion=motion,
        passport_method=method,
        passport_after=after,
        notes=notes,
    )


def record_date(session: Session) -> dt.date | None:
    """The calibration date: the record's own (start_utc), so that processing the same record
    again gives the same archive; None (today) when the record has no start time."""
    if not session.start_utc:
        return None
    try:
        return dt.date.fromisoformat(session.start_utc.strip()[:10])
    except ValueError:
        return None


def available_estimates(cal: Calibration) -> dict[str, BiasEstimate]:
    """The estimates calibrate() could make (traditional needs a long enough record)."""
    return {m: e for m, e in cal.estimates.items() if e is not None}


def _passport_method(cal: Calibration, wanted: str) -> str:
    ests = available_estimates(cal)
    if wanted == "auto":
        return min(ests, key=lambda m: float(np.mean(ests[m].sigma_dph)))
    if wanted not in ests:
        raise PipelineError(
            f"--passport-method {wanted}: no {wanted} estimate for this record "
            f"(available: {', '.join(ests)})"
        )
    return wanted


def _method_text(method: str) -> str:
    return {
        "controlled": "control angular rates, METHOD.md §3 exact form",
        "traditional": "free-inertial full-model fit",
        "direct": "mean gyro minus Earth rate",
    }[method]


def _copy_inputs(w: ArchiveWriter, archive: Path) -> None:
    """Copy the input channels, metadata and attachments, leaving out earlier derived ones."""
    reader = ArchiveReader(archive)
    topics = [t for t in reader.topics() if not t.startswith(DERIVED_PREFIXES)]
    meta = [
        name
        for name, _ in reader.metadata_records()
        if name != "processing" and not name.startswith("gyro_bias.")
    ]
    atts = [
        a.name for a in reader.attachments() if a.name not in (PASSPORT_BEFORE, PASSPORT_AFTER)
    ]
    w.copy_from(archive, topics=topics, metadata=meta, attachments=atts)


def _write_nav(w: ArchiveWriter, cal: Calibration, t0_unit_s: float, start_utc: str | None) -> None:
    """/nav/<mode>/attitude, velocity, attitude_error and /nav/controlled/control_rate, 10 Hz."""
    nav = cal.nav
    stamp = log_time_ns(t0_unit_s + cal.nav_start_s + nav.time_s, start_utc)
    phi = nav.attitude_error_rad(cal.c_ref)
    for b, mode in enumerate(MODES):
        q = quat_from_dcm(nav.c_b_n[b])  # (M, 4) w, x, y, z
        w.write_messages(
            f"/nav/{mode}/attitude",
            sch.QUATERNION_STAMPED,
            stamp,
            codec.encode_quaternion_stamped(stamp, q[:, [1, 2, 3, 0]]),
        )
        vel = np.zeros((len(stamp), 3))
        vel[:, :2] = nav.velocity_enu_mps[b]
        w.write_messages(
            f"/nav/{mode}/velocity",
            sch.VECTOR3_STAMPED,
            stamp,
            codec.encode_vector3_stamped(stamp, vel),
        )
        w.write_messages(
            f"/nav/{mode}/attitude_error",
            sch.VECTOR3_STAMPED,
            stamp,
            codec.encode_vector3_stamped(stamp, phi[b]),
        )
    w.write_messages(
        "/nav/controlled/control_rate",
        sch.VECTOR3_STAMPED,
        stamp,
        codec.encode_vector3_stamped(stamp, nav.control_rate_radps[1]),
    )


def _write_estimates(
    w: ArchiveWriter, cal: Calibration, t0_unit_s: float, start_utc: str | None
) -> None:
    """/estimate/<method>/gyro_bias: the running estimate and 1 sigma at 1 Hz."""
    for m, est in available_estimates(cal).items():
        ok = np.isfinite(est.running_bias_dph).all(axis=1)
        if not ok.any():
            continue
        stamp = log_time_ns(t0_unit_s + est.running_time_s[ok], start_utc)
        gains = cal.gains.as_array() if m == "controlled" else np.zeros(3)
        sigma = np.where(np.isfinite(est.running_sigma_dph[ok]), est.running_sigma_dph[ok], -1.0)
        w.write_messages(
            f"/estimate/{m}/gyro_bias",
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


# --- records and tables ----------------------------------------------------------------------


def estimate_record(est: Any) -> dict[str, str]:
    """The ``gyro_bias.<method>`` metadata record: exactly the keys of DESIGN.md."""
    b, s = est.bias_dph, est.sigma_dph
    return {
        "x_dph": repr(float(b[0])),
        "y_dph": repr(float(b[1])),
        "z_dph": repr(float(b[2])),
        "sigma_x_dph": repr(float(s[0])),
        "sigma_y_dph": repr(float(s[1])),
        "sigma_z_dph": repr(float(s[2])),
        "window_start_s": repr(float(est.window_start_s)),
        "window_end_s": repr(float(est.window_end_s)),
    }


def processing_record(
    cal: Calibration,
    opts: ProcessOptions,
    span: SpanChoice,
    motion: MotionReport,
    session: Session,
    notes: list[str],
    cal_start_s: float = 0.0,
) -> dict[str, str]:
    """The ``processing`` metadata record: software, gains, windows, passes, span, checks."""
    g = cal.gains
    rec: dict[str, str] = {
        "software": f"pipeline {__version__}",
        "k1_per_s": repr(g.k1_per_s),
        "k2_per_m": repr(g.k2_per_m),
        "k3_per_s": repr(g.k3_per_s),
        "omega0_radps": repr(g.omega0_radps),
        "zeta": repr(g.zeta),
        "tau_s": repr(g.tau_s),
        "gains_source": "loop" if opts.loop else ("auto" if opts.gains is None else "given"),
        "align_s": repr(float(opts.align_s)),
        "control_s": "all" if opts.control_s is None else repr(float(opts.control_s)),
        "traditional_passes": str(opts.traditional_passes),
        "gaps": opts.gaps,
        "span_first_sample": str(span.first),
        "span_end_sample": str(span.end),
        "filled_samples": str(span.filled_samples),
        "quiet_fraction": repr(motion.quiet_fraction),
        "calibration_start_s": repr(float(cal_start_s)),
        "disturbed_blocks": str(int((~motion.quiet).sum())),
        "latitude_deg": repr(float(session.latitude_deg)),
        "heading_ref_deg": repr(float(session.heading_ref_deg)),
        "height_m": repr(float(session.height_m)),
        "notes": json.dumps(notes),
    }
    for i, axis in enumerate("xyz"):
        rec[f"predicted_sigma_{axis}_dph"] = repr(float(cal.prediction.total_dph[i]))
    for m, est in available_estimates(cal).items():
        rec[f"window.{m}"] = f"{est.window_start_s:.2f}..{est.window_end_s:.2f}"
    for key, value in checks(cal).items():
        rec[f"check.{key}"] = repr(float(value))
    for key, value in verification_summary(cal).items():
        rec[f"verify.{key}"] = repr(float(value))
    return rec


def checks(cal: Calibration) -> dict[str, float]:
    """Self-consistency of the record: gyro-derived Earth rate and latitude, |f|, noise."""
    out = {
        "earth_rate_dph": float(cal.earth_rate_dph),
        "latitude_from_gyro_deg": float(cal.latitude_from_gyro_deg),
        "gravity_from_accel_mps2": float(cal.gravity_from_accel_mps2),
    }
    for i, axis in enumerate("xyz"):
        out[f"arw_{axis}_dpsh"] = float(cal.noise.arw_dpsh[i])
        out[f"vrw_{axis}_mpsh"] = float(cal.noise.vrw_mpsh[i])
    return out


def gains_line(cal: Calibration) -> str:
    """The loop used and the controlled estimate's predicted 1 sigma for this record's noise."""
    g = cal.gains
    omega0, zeta, tau = cal.loop
    pred = ", ".join(f"{v:.3f}" for v in cal.prediction.total_dph)
    return (
        f"  gains: K1 {g.k1_per_s:.3g} 1/s, K2 {g.k2_per_m:.3g} 1/m, K3 {g.k3_per_s:.3g} 1/s "
        f"(omega0 {omega0:.3f} rad/s, zeta {zeta:.2f}, tau {tau:.1f} s; "
        f"{'chosen automatically' if cal.gains_auto else 'as given'}); predicted controlled "
        f"1 sigma X, Y, Z = {pred} deg/h"
    )


def checks_line(cal: Calibration, session: Session) -> str:
    """The record's self-consistency in one line: Earth rate, latitude and gravity as the
    sensors see them, beside what the site says."""
    lat = float(session.latitude_deg)
    g = float(gravity_mps2(math.radians(lat), float(session.height_m or 0.0)))
    return (
        f"  checks: gyro-derived Earth rate {cal.earth_rate_dph:.3f} deg/h "
        f"(Earth {RATE_RADPS * DPH_PER_RADPS:.3f}), latitude {cal.latitude_from_gyro_deg:.2f} deg "
        f"(session {lat:.2f}), |f| {cal.gravity_from_accel_mps2:.5f} m/s^2 "
        f"(normal gravity {g:.5f})"
    )


def verification_summary(cal: Calibration) -> dict[str, float]:
    """Free-mode maxima before/after each estimate and their ratios, flat keys.

    ``in_sample.*`` on the processed record itself, ``other.*`` on the --verify record.
    """
    out: dict[str, float] = {}
    for prefix, ver in (("in_sample", cal.verification), ("other", cal.verification_other)):
        if ver is None:
            continue
        out[f"{prefix}.duration_s"] = ver.duration_s
        out[f"{prefix}.before.max_speed_mps"] = ver.before.max_speed_mps
        out[f"{prefix}.before.max_heading_deg"] = ver.before.max_heading_deg
        out[f"{prefix}.before.max_position_m"] = ver.before.max_position_m
        for m, after in ver.after.items():
            ratio = ver.ratio[m]
            out[f"{prefix}.{m}.max_speed_mps"] = after.max_speed_mps
            out[f"{prefix}.{m}.max_heading_deg"] = after.max_heading_deg
            out[f"{prefix}.{m}.max_position_m"] = after.max_position_m
            out[f"{prefix}.{m}.speed_ratio"] = ratio.max_speed_mps
            out[f"{prefix}.{m}.heading_ratio"] = ratio.max_heading_deg
            out[f"{prefix}.{m}.position_ratio"] = ratio.max_position_m
    return out


def estimates_table(cal: Calibration) -> str:
    """Method, X, Y, Z [deg/h] with +-1 sigma, window [s]."""
    head = f"{'method':<12} {'X [deg/h]':>18} {'Y [deg/h]':>18} {'Z [deg/h]':>18}  window [s]"
    rows = [head, "-" * len(head)]
    ests = available_estimates(cal)
    for m in METHODS:
        e = ests.get(m)
        if e is None:
            continue
        cells = [f"{e.bias_dph[i]:+8.4f} ± {e.sigma_dph[i]:.4f}" for i in range(3)]
        rows.append(
            f"{m:<12} {cells[0]:>18} {cells[1]:>18} {cells[2]:>18}  "
            f"{e.window_start_s:.0f}..{e.window_end_s:.0f}"
        )
    return "\n".join(rows)


def verification_lines(cal: Calibration) -> list[str]:
    """Before/after table of the free-mode verification: maxima and before/after ratios."""
    lines: list[str] = []
    for title, ver in (
        ("verification on this record (in sample)", cal.verification),
        ("verification on the independent record", cal.verification_other),
    ):
        if ver is None:
            continue
        lines.append(f"{title}, free mode over {ver.duration_s:.0f} s:")
        lines.append(
            f"  {'compensation':<12} {'speed [m/s]':>12} {'heading [deg]':>14} "
            f"{'position [m]':>13}   ratios speed/heading/position"
        )
        b = ver.before
        lines.append(
            f"  {'none':<12} {b.max_speed_mps:12.3f} {b.max_heading_deg:14.4f} "
            f"{b.max_position_m:13.0f}"
        )
        for m in METHODS:
            if m not in ver.after:
                continue
            a, r = ver.after[m], ver.ratio[m]
            lines.append(
                f"  {m:<12} {a.max_speed_mps:12.3f} {a.max_heading_deg:14.4f} "
                f"{a.max_position_m:13.0f}   {r.max_speed_mps:.1f}x / {r.max_heading_deg:.1f}x"
                f" / {r.max_position_m:.1f}x"
            )
    return lines
