"""``pipeline run``: ingest, process and view one dump (or archive) with the stages' defaults.

Outputs in OUTDIR, named by the input's stem: ``<stem>.mcap`` (raw archive; not written when
the input already is an MCAP archive), ``<stem>.processed.mcap``, ``<stem>.rrd``,
``<stem>.passport.toml`` and ``<stem>.report.html`` (the calibration certificate, also attached
to the processed archive; ``pdf`` writes it as PDF too). Every output is checked before any
work starts, so a run refuses early (without ``overwrite``) instead of failing half way; each
file is written atomically.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.archive.metadata.ingest import ingest_counters
from pipeline.archive.reader import ArchiveReader
from pipeline.archive.writer import ArchiveWriter
from pipeline.core import timing
from pipeline.core.errors import PipelineError
from pipeline.core.fileio import (
    RUN_DIRECTORY_HINT,
    RUN_KINDS,
    check_input_file,
    check_output_path,
    ensure_dir,
    is_mcap,
    is_rosbag2_folder,
)
from pipeline.core.session import Session
from pipeline.core.vocabulary import INGEST_RECORD, PROCESSED_SUFFIX, IngestCounter, Procedure
from pipeline.ingest.rosbag import SourceOptions
from pipeline.ingest.stage import IngestResult, ingest, source_form_of
from pipeline.process.error_model import ErrorModelResult, process_error_model, record_kind
from pipeline.process.stage import Attach, ProcessOptions, ProcessResult, open_record, process
from pipeline.process.summary import calibration_lines

# The view stage (and the certificate's) are imported where they run: ``pipeline process``
# imports this module for :func:`certificate_attachment` without the viewer's 0.8 s of imports.


@dataclass(frozen=True)
class RunOptions:
    """What one run does besides its input and output directory.

    session: operator facts (they win over the dump's and the session file's); session_file,
    truth, start_utc: as :func:`pipeline.ingest.stage.ingest` takes them; process_options: the
    process stage's (passport_out, overwrite and attach are set by the run); raw_rate_hz: the
    view's raw-sample rate [Hz] (None: the view stage's default); magnify: the view's 3-D
    magnification (None: automatic); overwrite: replace existing outputs; stem: the outputs'
    name (None: the input's stem); pdf: also write the certificate as PDF there; spec: the
    unit specification (TOML, docs/spec.md) the certificate checks against; source: how a ROS
    bag is read and whether the input is attached, the input's form forced (None: defaults).
    """

    session: Session | None = None
    session_file: Path | None = None
    truth: Path | None = None
    start_utc: str | None = None
    process_options: ProcessOptions | None = None
    raw_rate_hz: float | None = None
    magnify: float | None = None
    overwrite: bool = False
    stem: str | None = None
    pdf: Path | None = None
    spec: Path | None = None
    source: SourceOptions | None = None


def is_archive_input(source: Path, options: SourceOptions | None = None) -> bool:
    """True when ``source`` is one of our MCAP archives (processed from the start), not a dump
    or a ROS bag (an MCAP of ROS messages, a rosbag2 folder) to ingest first.

    Raises:
        PipelineError: an unreadable file.
    """
    forced = options.form if options is not None else None
    spec = options.format_spec if options is not None else None
    if forced is not None or spec is not None or is_rosbag2_folder(source):
        return False
    return is_mcap(source) and source_form_of(source) is None


def certificate_attachment(spec: Path | None = None,
                           target_sigma_dph: float | None = None) -> Attach:
    """The ``ProcessOptions.attach`` that attaches the calibration certificate (checked against
    ``spec`` when given, ``target_sigma_dph`` [deg/h] for its data-sufficiency section) to the
    processed archive as it is written; a bad spec is refused here, before any work."""
    if spec is not None:
        from pipeline.core.spec import load_spec

        load_spec(spec)

    def attach(writer: ArchiveWriter, output: Path) -> object:
        from pipeline.certificate.stage import attach_certificate

        return attach_certificate(writer, output, spec=spec, target_sigma_dph=target_sigma_dph)

    return attach


@dataclass(frozen=True)
class RunPaths:
    """The files of one run."""

    archive: Path
    processed: Path
    rrd: Path
    passport: Path
    report: Path
    pdf: Path | None = None

    def to_json(self) -> dict[str, str]:
        return {k: str(v) for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclass(frozen=True)
class RunResult:
    """What one run did: paths, the ingest result (None for an archive input), processing."""

    source: Path
    paths: RunPaths
    ingest: IngestResult | None
    #: The static path's result, or a multi-position record's error model.
    processed: ProcessResult | ErrorModelResult
    ingest_counters: dict[str, int]

    def summary(self) -> str:
        """The estimates table, the verification and the paths written."""
        if isinstance(self.processed, ErrorModelResult):
            lines = [f"pipeline run {self.source}", self.processed.summary(), "", "wrote:",
                     f"  raw archive        {self.paths.archive}",
                     f"  processed archive  {self.paths.processed}",
                     f"  Rerun recording    {self.paths.rrd}",
                     f"  passport           {self.paths.passport}",
                     f"  certificate        {self.paths.report}"]
            if self.paths.pdf is not None:
                lines.append(f"  certificate (PDF)  {self.paths.pdf}")
            return "\n".join(lines + self._spec_lines())
        cal = self.processed.calibration
        lines = [f"pipeline run {self.source}"]
        if self.ingest is not None:
            c, k = self.ingest_counters, IngestCounter
            lines.append(
                f"  ingest: {c.get(k.SAMPLES, 0)} samples, {c.get(k.FRAMES_CORRUPTED, 0)} "
                f"corrupted, {c.get(k.GAPS, 0)} gaps ({c.get(k.SAMPLES_MISSING, 0)} samples "
                f"missing), {c.get(k.DUPLICATES_DROPPED, 0)} duplicates dropped, "
                f"{c.get(k.RESYNCS, 0)} resyncs"
            )
        lines += calibration_lines(cal, self.processed.session, self.processed.notes)
        lines += ["", f"passport ({self.processed.passport_method} estimate folded in)", ""]
        lines.append("wrote:")
        if self.ingest is not None:
            lines.append(f"  raw archive        {self.paths.archive}")
        lines += [
            f"  processed archive  {self.paths.processed}",
            f"  Rerun recording    {self.paths.rrd}",
            f"  passport           {self.paths.passport}",
            f"  certificate        {self.paths.report}",
        ]
        if self.paths.pdf is not None:
            lines.append(f"  certificate (PDF)  {self.paths.pdf}")
        return "\n".join(lines + self._spec_lines())

    def _spec_lines(self) -> list[str]:
        spec = getattr(self.processed.report, "spec", None)
        return [] if spec is None else ["", f"spec {spec.spec_name or '?'}: {spec.verdict}"]

    def to_json(self) -> dict[str, Any]:
        """One JSON object: estimates with 1 sigma per method, ratios, checks, paths."""
        out = self.processed.to_json()
        paths = self.paths.to_json()
        if self.ingest is None:
            paths["archive"] = str(self.source)
        if isinstance(self.processed, ErrorModelResult):
            return {"source": str(self.source), "ingest": self.ingest_counters,
                    "session": self.processed.session.to_metadata(), **out,
                    "paths": paths}
        return {
            "source": str(self.source),
            "session": self.processed.session.to_metadata(),
            "ingest": self.ingest_counters,
            "estimates": out["estimates"],
            "gains": out["gains"],
            "verification": out["verification"],
            "checks": out["checks"],
            "notes": out["notes"],
            "passport_method": out["passport_method"],
            "paths": paths,
        }


def run_paths(source: Path, outdir: Path, stem: str | None = None) -> RunPaths:
    """The output files of ``source`` in ``outdir``."""
    stem = stem or Path(source).stem
    outdir = Path(outdir)
    return RunPaths(
        archive=outdir / f"{stem}.mcap",
        processed=outdir / f"{stem}{PROCESSED_SUFFIX}",
        rrd=outdir / f"{stem}.rrd",
        passport=outdir / f"{stem}.passport.toml",
        report=outdir / f"{stem}.report.html",
    )


def run(source: Path, outdir: Path, options: RunOptions | None = None,
        progress: Callable[[str], None] | None = None) -> RunResult:
    """Ingest (unless ``source`` is an archive), process and view ``source`` into ``outdir``.

    Raises PipelineError for a bad input or an existing output without ``options.overwrite``,
    before anything is written; when a later stage fails, the outputs of the stages that
    finished are removed again (a failed run leaves nothing behind).
    """
    opts = options or RunOptions()
    source = Path(source)
    say = progress or (lambda _msg: None)
    if not is_rosbag2_folder(source):
        check_input_file(source, RUN_KINDS, directory_hint=RUN_DIRECTORY_HINT)
    paths = run_paths(source, outdir, opts.stem)
    if opts.pdf is not None:
        paths = dataclasses.replace(paths, pdf=Path(opts.pdf))
    archive_input = is_archive_input(source, opts.source)
    outputs = [paths.processed, paths.rrd, paths.passport, paths.report]
    if paths.pdf is not None:
        outputs.append(paths.pdf)
    if not archive_input:
        outputs.insert(0, paths.archive)
    if Path(outdir).exists() and not Path(outdir).is_dir():
        raise PipelineError(f"-o {outdir}: is a file; expected a directory for the outputs")
    for out in outputs:
        check_output_path(out, inputs=(source,), overwrite=opts.overwrite)
    ensure_dir(Path(outdir))
    before = {out: _identity(out) for out in outputs}
    try:
        return _run_stages(source, paths, archive_input, say, opts)
    except BaseException:
        # A failed run leaves nothing behind: what the stages that finished wrote goes too
        # (files that were there before and were not replaced stay as they were).
        for out in outputs:
            if _identity(out) != before[out]:
                with contextlib.suppress(OSError):
                    out.unlink()
        raise


def _identity(path: Path) -> tuple[int, int] | None:
    """(inode, mtime in ns) of a file, None if absent: tells whether a stage replaced it."""
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns)


def _run_stages(source: Path, paths: RunPaths, archive_input: bool,
                say: Callable[[str], None], run_opts: RunOptions) -> RunResult:
    from pipeline.view.stage import DEFAULT_RAW_RATE_HZ, imu_plan, view

    raw_rate_hz = DEFAULT_RAW_RATE_HZ if run_opts.raw_rate_hz is None else run_opts.raw_rate_hz
    overwrite, session = run_opts.overwrite, run_opts.session
    ingested: IngestResult | None = None
    if archive_input:
        archive = source
        counters = _archive_counters(source)
    else:
        say("ingest")
        with timing.part("ingest"):
            ingested = ingest(
                source,
                paths.archive,
                session=session,
                session_file=run_opts.session_file,
                truth=run_opts.truth,
                start_utc=run_opts.start_utc,
                overwrite=overwrite,
                source=run_opts.source,
            )
        archive = paths.archive
        counters = ingested.counters()

    say("process")
    opts = run_opts.process_options or ProcessOptions()
    opts = dataclasses.replace(
        opts,
        passport_out=paths.passport,
        overwrite=overwrite,
        attach=certificate_attachment(run_opts.spec, opts.target_sigma_dph),
    )
    if archive_input and session is not None:
        opts = dataclasses.replace(opts, session=opts.session.merged(session))
    # One first pass over /imu/data serves the record's kind, the process stage and the
    # static view's reduction (the processed archive copies /imu/data; the view checks the
    # plan before using it): two passes fewer (8 h at 400 Hz: 2.7-2.9 s the view's). The
    # kind is known only after that pass, so a multi-position record is reduced too, unused.
    plan = imu_plan(archive, raw_rate_hz)
    reducer = plan.reducer() if plan is not None else None
    raw = open_record(archive, paths.processed, opts,
                      imu_blocks=reducer.add if reducer is not None else None)
    if record_kind(raw, opts) == Procedure.MULTIPOSITION:
        modelled = process_error_model(archive, paths.processed, opts, record=raw)
        from pipeline.certificate.stage import write_outputs

        with timing.part("write"):
            write_outputs(modelled.report, paths.report, paths.pdf)
        say("view")
        with timing.part("view"):
            # no envelope handed on: the sequence view reads /imu/data itself for the
            # unit's attitude and reduces the raw rates in the same pass
            view(paths.processed, save=paths.rrd, raw_rate_hz=raw_rate_hz,
                 overwrite=overwrite, announce=lambda _msg: None)
        return RunResult(source=source, paths=paths, ingest=ingested, processed=modelled,
                         ingest_counters=counters)
    processed = process(archive, paths.processed, opts, record=raw)
    from pipeline.certificate.stage import write_outputs

    with timing.part("write"):
        write_outputs(processed.report, paths.report, paths.pdf)

    say("view")
    with timing.part("view"):
        view(paths.processed, save=paths.rrd, raw_rate_hz=raw_rate_hz, magnify=run_opts.magnify,
             overwrite=overwrite, announce=lambda _msg: None,
             imu_envelope=reducer.result() if reducer is not None else None)
    return RunResult(
        source=source, paths=paths, ingest=ingested, processed=processed,
        ingest_counters=counters,
    )


def _archive_counters(archive: Path) -> dict[str, int]:
    """The ``ingest`` metadata counters of an archive (empty if it has none)."""
    return ingest_counters(ArchiveReader(archive).metadata().get(INGEST_RECORD, {}))
