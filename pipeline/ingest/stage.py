"""The ingest stage: one dump (binary frames, vendor text, PSINS) -> one MCAP archive.

Archive content (docs/design.md §3): /imu/data, /imu/temperature, /imu/status, /ingest/log; metadata
records ``session``, ``truth`` (when a simulator truth file is given or lies beside the dump as
DUMP.truth.json) and ``ingest`` (counters); the original dump attached byte for byte.
MCAP log_time = unit time in ns plus ``start_utc`` as an epoch offset where known.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline import __version__
from pipeline.archive import schemas as sch
from pipeline.archive.metadata.ingest import ingest_record
from pipeline.archive.metadata.truth import TruthRecord
from pipeline.archive.timebase import log_time_ns
from pipeline.archive.writer import ArchiveWriter, ChannelStream
from pipeline.core.errors import PipelineError
from pipeline.core.fileio import check_dump_input, check_output_path
from pipeline.core.model import Diagnostics, ImuRecord
from pipeline.core.session import (
    OPTION_OF_FIELD,
    SESSION_SOURCE_RECORD,
    Session,
    check_session,
    default_session_path,
    load_session_file,
    load_truth,
)
from pipeline.core.sidecar import note_misnamed_session_files
from pipeline.core.vocabulary import (
    IMU_DATA_TOPIC,
    IMU_STATUS_TOPIC,
    IMU_TEMPERATURE_TOPIC,
    INGEST_LOG_TOPIC,
    INGEST_RECORD,
    SESSION_RECORD,
    SOURCE_RECORD,
    TRUTH_RECORD,
    DumpForm,
    FaultKind,
    IngestCounter,
    truth_path_for,
)
from pipeline.ingest import channels
from pipeline.ingest.arrays import ArraySamples
from pipeline.ingest.binary import BLOCK_BYTES, BLOCK_FRAMES, decode_frames
from pipeline.ingest.detect import ROS_FORMS, SOURCE_FORMS, detect_form, detect_source_form
from pipeline.ingest.dump import DumpSamples, open_dump
from pipeline.ingest.formatspec import SpecSamples, load_format_spec, open_spec_dump
from pipeline.ingest.frames import NAMED_FRAMES, parse_frame
from pipeline.ingest.mat import open_mat
from pipeline.ingest.psins import decode_psins
from pipeline.ingest.rosbag import RosbagSamples, SourceOptions
from pipeline.ingest.text import decode_text
from pipeline.ingest.ulog import open_ulog

MEDIA_TYPES = {
    DumpForm.BIN: "application/octet-stream",
    DumpForm.TEXT: "text/csv",
    DumpForm.PSINS: "text/plain",
}


@dataclass(frozen=True)
class IngestResult:
    """What ingest wrote: the archive path, the merged session, diagnostics and counts."""

    output: Path
    session: Session
    diagnostics: Diagnostics
    source_format: str
    samples: int
    duration_s: float
    messages: dict[str, int] = field(default_factory=dict)
    truth_file: Path | None = None
    session_file: Path | None = None
    session_file_found: bool = False
    session_source: dict[str, str] = field(default_factory=dict)

    def counters(self) -> dict[str, int]:
        """The ``ingest`` metadata counters."""
        d = self.diagnostics
        return {
            IngestCounter.SAMPLES: self.samples,
            IngestCounter.FRAMES_READ: d.frames_read,
            IngestCounter.FRAMES_VALID: d.frames_valid,
            IngestCounter.FRAMES_CORRUPTED: d.frames_corrupted,
            IngestCounter.RESYNCS: d.resyncs,
            IngestCounter.GAPS: d.gaps,
            IngestCounter.SAMPLES_MISSING: d.samples_missing,
            IngestCounter.DUPLICATES_DROPPED: d.duplicates_dropped,
            IngestCounter.FAULTS: len(d.faults),
            IngestCounter.STATUS_PROBLEMS: (
                d.count(FaultKind.INVALID_STATUS) + d.count(FaultKind.BIT_FAILED)
            ),
            IngestCounter.BAD_VALUES: d.count(FaultKind.BAD_VALUE),
        }

    def to_json(self) -> dict:
        """A JSON-able summary for ``--json``."""
        return {
            "output": str(self.output),
            "source_format": self.source_format,
            "duration_s": self.duration_s,
            "counters": self.counters(),
            "messages": dict(self.messages),
            "session": self.session.to_metadata(),
            "truth_file": str(self.truth_file) if self.truth_file else None,
            "session_file": str(self.session_file) if self.session_file else None,
            "session_file_found_beside_dump": self.session_file_found,
            "session_source": dict(self.session_source),
            "faults": [dataclasses.asdict(f) for f in self.diagnostics.faults],
        }

    def summary(self, max_faults: int = 8) -> str:
        """The one-screen summary printed by ``pipeline ingest``."""
        c, k = self.counters(), IngestCounter
        s = self.session
        lines = [
            f"ingest {s.source_name} ({self.source_format}) -> {self.output}",
            f"  samples            {c[k.SAMPLES]} ({self.duration_s:.2f} s at "
            f"{s.rate_hz:g} Hz)",
            f"  frames read        {c[k.FRAMES_READ]}",
            f"  frames valid       {c[k.FRAMES_VALID]}",
            f"  frames corrupted   {c[k.FRAMES_CORRUPTED]}",
            f"  resyncs            {c[k.RESYNCS]}",
            f"  gaps               {c[k.GAPS]} ({c[k.SAMPLES_MISSING]} samples missing)",
            f"  duplicates dropped {c[k.DUPLICATES_DROPPED]}",
            f"  bad values dropped {c[k.BAD_VALUES]}",
            f"  status problems    {c[k.STATUS_PROBLEMS]}",
            f"  session            lat {s.latitude_deg} deg, lon {s.longitude_deg} deg, "
            f"h {s.height_m} m, heading_ref {s.heading_ref_deg} deg, serial {s.serial}",
        ]
        if self.session_file is not None:
            how = ("found beside the dump; --session FILE or the options override it"
                   if self.session_file_found else "--session")
            lines.append(f"  session file       {self.session_file} ({how})")
        by_source: dict[str, list[str]] = {}
        for name, where in self.session_source.items():
            if name in OPTION_OF_FIELD:
                by_source.setdefault(where, []).append(name)
        if by_source:
            lines.append("  session from       " + "; ".join(
                f"{where}: {', '.join(names)}" for where, names in by_source.items()))
        faults = self.diagnostics.faults
        if faults:
            lines.append(f"  faults ({len(faults)}):")
            lines += [f"    {f.kind:<16} {f.message}" for f in faults[:max_faults]]
            if len(faults) > max_faults:
                lines.append(f"    ... {len(faults) - max_faults} more in {INGEST_LOG_TOPIC}")
        return "\n".join(lines)


def decode_dump(
    raw: bytes, name: str
) -> tuple[DumpForm, ImuRecord, Diagnostics, Session, np.ndarray | None]:
    """Detect the form and decode: (form, record, diagnostics, header session, byte offsets
    of the samples (binary only))."""
    form = detect_form(raw, name=name)
    if form == DumpForm.BIN:
        out = decode_frames(raw, name=name)
        return form, out.record, out.diagnostics, Session(), out.sample_offset
    if form == DumpForm.TEXT:
        record, diag, header = decode_text(raw, name=name)
    else:
        record, diag, header = decode_psins(raw, name=name)
    return form, record, diag, header, None


def source_form_of(path: Path, forced: DumpForm | None = None) -> DumpForm | None:
    """The form ``path`` is read as when it is not a unit dump (a ROS bag, a PX4 log, a MAT
    file): ``forced`` (``--format``) when it is one, None when ``forced`` is a unit dump's
    form, else the detected one (None: a unit dump, or one of our archives)."""
    if forced is not None:
        return forced if forced in SOURCE_FORMS else None
    return detect_source_form(path)


def _open_non_dump(path: Path, form: DumpForm, source: SourceOptions | None, *,
                   block_samples: int = BLOCK_FRAMES) -> DumpSamples:
    """Open the source ``path`` of ``form`` (one of ``SOURCE_FORMS``) as ``source`` says."""
    if form in ROS_FORMS:
        return RosbagSamples(path, form, source, block_samples=block_samples)
    if form == DumpForm.ULOG:
        return open_ulog(path, source, block_samples=block_samples)
    return open_mat(path, source, block_samples=block_samples)


def check_dump_source(source: SourceOptions | None) -> None:
    """Refuse the options of a ROS bag given with a unit dump (its axes are RFU, its times
    the unit's own; a dump read through ``--format-spec`` takes ``--frame``), and a
    ``--format`` that contradicts ``--format-spec``.

    Raises:
        PipelineError: ``--topic``, ``--temperature-topic``, ``--time log`` or a ``--frame``
            other than rfu (without ``--format-spec``); ``--format binary-spec`` without
            ``--format-spec``, another ``--format`` with it.
    """
    if source is None:
        return
    spec = source.format_spec
    if spec is not None and source.form not in (None, DumpForm.BINARY_SPEC):
        raise PipelineError(f"--format {source.form} and --format-spec {spec}: a format file "
                            "describes the dump; give one of the two")
    if spec is None and source.form == DumpForm.BINARY_SPEC:
        raise PipelineError(f"--format {source.form}: needs --format-spec UNIT.toml (the "
                            "format file describing the frames)")
    given = [flag for flag, value in (("--topic", source.topic),
                                      ("--temperature-topic", source.temperature_topic))
             if value is not None]
    if source.time != "header":
        given.append(f"--time {source.time}")
    if (spec is None and source.frame is not None
            and parse_frame(source.frame).axes != NAMED_FRAMES["rfu"]):
        given.append(f"--frame {source.frame}")
    if given:
        raise PipelineError(f"{', '.join(given)}: only for a ROS bag; a unit dump has no "
                            "topics, its times are the unit's and its axes the project's (rfu)")


def open_source(path: Path, source: SourceOptions | None = None, *,
                block_bytes: int = BLOCK_BYTES, block_frames: int = BLOCK_FRAMES) -> DumpSamples:
    """Open any input ingest reads, its samples in blocks: a unit dump (binary frames, vendor
    text, PSINS), a ROS bag, a PX4 log or a MAT file (:func:`source_form_of`), or a dump
    described by ``source.format_spec`` (:mod:`pipeline.ingest.formatspec`), read as
    ``source`` says. The one place an input's form is chosen, so every command reading
    inputs gets the forms ingest gets.
    The caller closes it.

    Raises:
        PipelineError: not a unit dump or a ROS bag, the options of a bag with a dump, a file
            that cannot be read or decoded.
    """
    path = Path(path)
    forced = source.form if source is not None else None
    if source is not None and source.format_spec is not None:
        check_dump_input(path)
        check_dump_source(source)
        spec = load_format_spec(source.format_spec, frame=source.frame)
        return open_spec_dump(path, spec, source, attach=source.attach, block_bytes=block_bytes,
                              block_frames=block_frames)
    src_form = source_form_of(path, forced)
    if src_form is not None:
        return _open_non_dump(path, src_form, source, block_samples=block_frames)
    check_dump_input(path)
    check_dump_source(source)
    return open_dump(path, block_bytes=block_bytes, block_frames=block_frames, form=forced)


def ingest(
    dump: Path,
    output: Path,
    *,
    session: Session | None = None,
    session_file: Path | None = None,
    truth: Path | None = None,
    start_utc: str | None = None,
    overwrite: bool = False,
    block_bytes: int = BLOCK_BYTES,
    block_frames: int = BLOCK_FRAMES,
    source: SourceOptions | None = None,
) -> IngestResult:
    """Decode ``dump`` and write the archive ``output`` atomically.

    ``dump`` may also be a ROS bag (:mod:`pipeline.ingest.rosbag`: an ``.mcap`` that is not
    one of our archives, a rosbag2 folder, a ROS 1 ``.bag``), read as ``source`` says (topic,
    temperature topic, time, frame); its ``source`` metadata record says how. With
    ``source.format_spec`` the dump is read as that format file says
    (:mod:`pipeline.ingest.formatspec`), the file attached beside it and named in the
    ``source`` record. Any input is
    attached unless ``source.attach`` is off (its sha256 is in the ``session`` record);
    ``source.form`` forces the form instead of detecting it. A unit dump refuses the options
    of a bag (:func:`check_dump_source`).

    The dump is decoded and written block by block (``block_bytes`` of the file read at a
    time, ``block_frames`` samples written at a time; the archive is the same for any sizes):
    memory does not grow with the length of the dump, whatever its form.

    Session facts, lowest priority first: the dump's header (text, PSINS), ``session_file``
    (TOML; when None, DUMP.session.toml beside the dump if there is one), ``session``
    (operator options), ``start_utc``. The rate is the dump's own. Where each field came from
    goes to the ``session_source`` metadata record (field -> "dump header", "session file
    NAME", "option --latitude-deg", ...).

    Raises:
        PipelineError: unreadable or bad dump, bad session or truth file, an output that is
            the input or exists without ``overwrite``. No output is left behind on error.
    """
    dump = Path(dump)
    output = Path(output)
    forced = source.form if source is not None else None
    spec_path = source.format_spec if source is not None else None
    src_form = source_form_of(dump, forced) if spec_path is None else None
    if src_form is None:
        check_dump_input(dump)
        check_dump_source(source)
    check_output_path(output, inputs=(dump,), overwrite=overwrite, suffix=".mcap", option="-o")
    src = open_source(dump, source, block_bytes=block_bytes, block_frames=block_frames)
    try:
        return _ingest(src, dump, output, session=session, session_file=session_file,
                       truth=truth, start_utc=start_utc, overwrite=overwrite,
                       attach=source is None or source.attach)
    finally:
        src.close()


def _ingest(
    src: DumpSamples,
    dump: Path,
    output: Path,
    *,
    session: Session | None,
    session_file: Path | None,
    truth: Path | None,
    start_utc: str | None,
    overwrite: bool,
    attach: bool = True,
) -> IngestResult:
    found = False
    if session_file is None and default_session_path(dump).exists():
        session_file, found = default_session_path(dump), True
    elif session_file is None:
        note_misnamed_session_files(dump)
    layers: list[tuple[Session, str | None]] = [(src.header, "dump header")]
    if session_file is not None:
        layers.append((load_session_file(session_file),
                       f"session file {Path(session_file).name}"))
    if session is not None:
        check_session(session, "options")
        layers.append((session, None))
    if start_utc is not None:
        layers.append((Session(start_utc=start_utc), None))
    merged = Session()
    sources: dict[str, str] = {}
    for layer, where in layers:
        merged = merged.merged(layer)
        for name in layer.to_metadata():
            sources[name] = where or f"option {OPTION_OF_FIELD.get(name, name)}"
    merged = merged.merged(Session(
        rate_hz=float(1.0 / src.period_s),
        source_name=dump.name,
        source_sha256=src.sha256,
        source_format=src.form,
    ))

    candidate = Path(truth) if truth is not None else truth_path_for(dump)
    truth_path: Path | None = None
    truth_meta = None
    if truth is not None or candidate.is_file():
        truth_path = candidate
        truth_meta = TruthRecord.of_truth(load_truth(truth_path)).to_record()

    with ArchiveWriter(output, overwrite=overwrite, inputs=(dump,)) as w:
        imu = ChannelStream(w, IMU_DATA_TOPIC, sch.IMU)
        temperature = channels.TemperatureMeans(src.period_s)
        status = channels.StatusSpans()
        for block in src.blocks():
            log_ns = log_time_ns(block.time_s, merged.start_utc)
            if log_ns.size and log_ns[0] < 0:  # unit time increases: the first is the least
                raise PipelineError(f"{dump}: unit time before the epoch of start_utc")
            imu.add(log_ns, channels.imu_messages(block, log_ns), block.sequence)
            temperature.add(block, log_ns)
            status.add(block, log_ns)
        imu.close()
        diag = src.diagnostics()
        n = src.n_samples
        result = IngestResult(
            output=output,
            session=merged,
            diagnostics=diag,
            source_format=src.form,
            samples=n,
            duration_s=float(n * src.period_s),
            truth_file=truth_path,
            session_file=Path(session_file) if session_file is not None else None,
            session_file_found=found,
            session_source=sources,
        )
        t_ns, t_msgs = temperature.messages()
        if t_ns.size:
            w.write_messages(IMU_TEMPERATURE_TOPIC, sch.TEMPERATURE, t_ns, t_msgs)
        s_ns, s_msgs = status.messages()
        w.write_messages(IMU_STATUS_TOPIC, sch.IMU_STATUS, s_ns, s_msgs)
        stamps = log_time_ns(src.fault_times_s(), merged.start_utc)
        l_ns, l_msgs = channels.log_messages(diag, stamps, dump.name)
        if l_msgs:
            w.write_messages(INGEST_LOG_TOPIC, sch.LOG, l_ns, l_msgs)
        result = dataclasses.replace(result, messages={
            IMU_DATA_TOPIC: n,
            IMU_TEMPERATURE_TOPIC: int(t_ns.size),
            IMU_STATUS_TOPIC: int(s_ns.size),
            INGEST_LOG_TOPIC: len(l_msgs),
        })
        w.add_metadata(SESSION_RECORD, merged.to_metadata())
        if sources:
            w.add_metadata(SESSION_SOURCE_RECORD, sources)
        if truth_meta is not None:
            w.add_metadata(TRUTH_RECORD, truth_meta)
        w.add_metadata(INGEST_RECORD, ingest_record(result.counters(), __version__))
        _write_source(w, src, dump, attach)
    return result


def _write_source(w: ArchiveWriter, src: DumpSamples, dump: Path, attach: bool) -> None:
    """The ``source`` record of a source that is not a unit dump of ours (a ROS bag, a PX4
    log, a MAT file) or of a dump read through a format file, and the
    attachments: the input (a format file beside its dump), unless ``attach`` is off."""
    if isinstance(src, RosbagSamples | ArraySamples):
        w.add_metadata(SOURCE_RECORD, src.source_record())
        for name, path in src.attachments():
            w.add_attachment_file(name, path, "application/octet-stream")
    elif isinstance(src, SpecSamples):
        w.add_metadata(SOURCE_RECORD, src.source_record())
        for name, path, media_type in src.attachments():
            w.add_attachment_file(name, path, media_type)
    elif attach:
        w.add_attachment_file(dump.name, dump, MEDIA_TYPES[src.form])
