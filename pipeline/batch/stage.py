"""``pipeline batch``: run many dumps or archives, one task per unit, and add their rows to the
fleet table.

Each input runs :func:`pipeline.run.run` as one task on an engine (:mod:`pipeline.batch.engines`:
the local process pool, or a Dask cluster); a failing input gives an error row and does not
stop the others. The rows go into the fleet table (:mod:`pipeline.fleet.table`), which
accumulates: an input whose sha256 already has an ``ok`` row there is not processed again
unless ``overwrite`` (then its row is replaced); the table is written once at the end,
atomically, so a killed batch leaves the previous table intact.

Session facts of each unit, lowest priority first: the dump's header, the batch's shared
session file (``--session``: what all units share, e.g. the stand), the unit's own session file
beside its dump (``DUMP.session.toml``: its serial and start time).
"""

from __future__ import annotations

import glob
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import polars as pl

from pipeline.batch.engines import Job, Progress, run_jobs
from pipeline.core.errors import PipelineError
from pipeline.core.fileio import check_output_path, is_mcap, is_rosbag2_folder, sha256_file
from pipeline.core.session import Session, default_session_path, load_session_file
from pipeline.core.sidecar import note_misnamed_session_files
from pipeline.core.vocabulary import METHODS, PROCESSED_SUFFIX, SESSION_SUFFIX, TRUTH_SUFFIX
from pipeline.fleet.table import combine, read_fleet, rows_to_frame, write_fleet
from pipeline.ingest.arrays import source_sha256
from pipeline.ingest.rosbag import SourceOptions
from pipeline.ingest.stage import source_form_of
from pipeline.process.stage import ProcessOptions

#: File names a directory scan picks up as inputs (dumps, raw archives, ROS bags).
INPUT_SUFFIXES = (".bin", ".csv", ".txt", ".imu", ".mcap", ".bag", ".ulg", ".mat")
#: With ``--format-spec`` a directory's dumps may have any name (a unit's ``.dat``, ``.raw``):
#: every regular file is an input but hidden ones, a fleet table's CSV copy (beside its
#: ``.parquet``) and those of these suffixes: format, session and passport files (``.toml``),
#: truth files and other sidecars, archives (``.mcap``), the pipeline's outputs, documents.
DESCRIBED_NON_INPUT_SUFFIXES = (".toml", ".json", ".yaml", ".yml", ".mcap", ".rrd", ".rbl",
                                ".html", ".pdf", ".parquet", ".md", ".rst")
#: ... and a folder's documents named without a suffix of their own (``LICENSE``,
#: ``README.txt``), by their stem in capitals.
DOCUMENT_STEMS = ("LICENSE", "LICENCE", "README", "COPYING", "NOTICE", "AUTHORS")
FLEET_CSV = "fleet.csv"
FLEET_PARQUET = "fleet.parquet"


def find_inputs(spec: str, format_spec: Path | None = None) -> list[Path]:
    """Inputs of a directory (its dumps, raw archives and ROS bags: ``.bag``, ``.mcap`` of ROS
    messages, rosbag2 folders; not our own outputs) or a glob (every file or rosbag2 folder
    it matches). With ``format_spec`` (``--format-spec``), a directory's inputs are the dumps
    it describes, whatever their names: every regular file but the known non-inputs
    (:func:`is_described_input`)."""
    path = Path(spec)
    if path.is_dir() and not is_rosbag2_folder(path):
        if format_spec is not None:
            found = [p for p in sorted(path.iterdir()) if is_described_input(p, format_spec)]
        else:
            found = [p for p in sorted(path.iterdir())
                     if (p.is_file() and _is_input(p)) or is_rosbag2_folder(p)]
    else:
        found = [Path(p) for p in sorted(glob.glob(spec))
                 if Path(p).is_file() or is_rosbag2_folder(Path(p))]
    if not found:
        looked = (f"every file but {', '.join(DESCRIBED_NON_INPUT_SUFFIXES)} files, hidden "
                  "ones and documents, as --format-spec takes" if format_spec is not None else
                  f"{', '.join(INPUT_SUFFIXES)} files and rosbag2 folders")
        raise PipelineError(f"{spec}: no dumps or archives found (looked for {looked})")
    return found


def _is_input(path: Path) -> bool:
    name = path.name
    if name.endswith((PROCESSED_SUFFIX, TRUTH_SUFFIX, SESSION_SUFFIX)):
        return False
    return path.suffix.lower() in INPUT_SUFFIXES


def is_described_input(path: Path, format_spec: Path) -> bool:
    """Whether a directory's ``path`` is a dump for ``--format-spec`` (:func:`find_inputs`):
    a regular file, not hidden, not the format file, not of
    :data:`DESCRIBED_NON_INPUT_SUFFIXES`, not a document of :data:`DOCUMENT_STEMS`, not a
    fleet table's CSV copy."""
    if not path.is_file() or path.name.startswith("."):
        return False
    if path.resolve() == Path(format_spec).resolve():
        return False
    suffix = path.suffix.lower()
    if suffix in DESCRIBED_NON_INPUT_SUFFIXES or path.stem.upper() in DOCUMENT_STEMS:
        return False
    return not (suffix == ".csv" and path.with_suffix(".parquet").is_file())


def unit_source(path: Path, options: SourceOptions | None) -> SourceOptions | None:
    """The source options of one input: all of them for a ROS bag (topic, time, frame); for a
    unit dump whether the input is attached and, given one, the format file that describes it
    (and ``--frame``); for an archive only whether attached."""
    if options is None or is_rosbag2_folder(path) or source_form_of(path) is not None:
        return options
    if options.format_spec is not None and not is_mcap(path):
        return SourceOptions(attach=options.attach, format_spec=options.format_spec,
                             frame=options.frame)
    return SourceOptions(attach=options.attach)


def unique_stems(inputs: list[Path]) -> list[str]:
    """Output stems: the file stem, or stem_suffix where two inputs share a stem."""
    stems = [p.stem for p in inputs]
    return [
        f"{p.stem}_{p.suffix.lstrip('.')}" if stems.count(p.stem) > 1 else p.stem
        for p in inputs
    ]


def unit_session_path(dump: Path) -> Path | None:
    """The unit's own session file beside its dump (``x.bin.session.toml``), None if absent."""
    path = default_session_path(dump)
    return path if path.is_file() else None


def input_sha256(path: Path) -> str | None:
    """The identity of an input: sha256 of a dump's bytes; for an archive, the sha256 of the
    dump it was made from (its session's ``source_sha256``), else of the archive file."""
    from pipeline.archive.reader import ArchiveReader

    try:
        if is_rosbag2_folder(path):
            return source_sha256(path)
        if is_mcap(path):
            try:
                sha = ArchiveReader(path).session().source_sha256
            except PipelineError:
                sha = None
            return sha or sha256_file(path)
        return sha256_file(path)
    except (OSError, PipelineError):  # unreadable: its run gives the error row
        return None


def _check_outputs(source: Path, outdir: Path, stem: str, overwrite: bool) -> None:
    """Refuse before any work when a unit's outputs exist without ``overwrite`` (left by a batch
    that was stopped before it wrote the table, or by another command)."""
    from pipeline.run import is_archive_input, run_paths

    paths = run_paths(source, outdir, stem)
    outputs = [paths.processed, paths.rrd, paths.passport, paths.report]
    try:
        if not is_archive_input(source):
            outputs.insert(0, paths.archive)
    except PipelineError:
        return  # unreadable input: its run gives the error row
    for out in outputs:
        if out.exists() and not overwrite:
            raise PipelineError(f"{out}: exists but {source} is not in the fleet table (a batch "
                                "stopped before it wrote the table?); pass --overwrite to "
                                "process it again")
        check_output_path(out, inputs=(source,), overwrite=True)


@dataclass
class BatchResult:
    """What a batch did: its own rows, the whole fleet table after it, what it skipped."""

    rows: pl.DataFrame
    fleet: pl.DataFrame
    fleet_path: Path
    csv_path: Path
    skipped: list[tuple[Path, str]] = field(default_factory=list)
    replaced: int = 0

    @property
    def failed(self) -> int:
        """Rows of this batch that failed."""
        return int((self.rows["status"] != "ok").sum()) if self.rows.height else 0

    def notes(self) -> list[str]:
        """What was skipped or replaced, one line each."""
        out = [f"skipped {p}: {why}" for p, why in self.skipped]
        if self.replaced:
            out.append(f"replaced {self.replaced} earlier row(s) of the same records in "
                       f"{self.fleet_path}")
        return out


def batch(
    spec: str,
    outdir: Path,
    *,
    fleet: Path | None = None,
    jobs: int | None = None,
    engine: str = "local",
    scheduler: str | None = None,
    process_options: ProcessOptions | None = None,
    session_file: Path | None = None,
    overwrite: bool = False,
    progress: Progress | None = None,
    source_options: SourceOptions | None = None,
) -> BatchResult:
    """Run every new input of ``spec`` into ``outdir`` and add its row to the fleet table
    ``fleet`` (default ``outdir/fleet.parquet``, with a CSV copy beside it);
    ``source_options``: how each ROS bag is read (:func:`unit_source`)."""
    inputs = find_inputs(spec, source_options.format_spec if source_options else None)
    outdir = Path(outdir)
    fleet_path = Path(fleet) if fleet is not None else outdir / FLEET_PARQUET
    if fleet_path.suffix.lower() != ".parquet":
        raise PipelineError(f"fleet: {fleet_path}: expected a .parquet path", field="fleet")
    csv_path = fleet_path.with_suffix(".csv")
    old = read_fleet(fleet_path) if fleet_path.exists() else None
    shared = load_session_file(session_file) if session_file is not None else Session()

    done = set() if old is None else set(
        old.filter(pl.col("status") == "ok")["sha256"].drop_nulls().to_list())
    first_of: dict[str, Path] = {}
    todo: list[Job] = []
    skipped: list[tuple[Path, str]] = []
    error_rows: list[dict[str, Any]] = []
    for source, stem in zip(inputs, unique_stems(inputs), strict=True):
        sha = input_sha256(source)
        if sha is not None and sha in first_of:
            skipped.append((source, f"same content (sha256) as {first_of[sha]}"))
            continue
        if sha is not None:
            first_of[sha] = source
        if sha in done and not overwrite:
            skipped.append((source, f"already in {fleet_path} (same sha256); "
                                    "--overwrite processes it again"))
            continue
        try:
            own = unit_session_path(source)
            if own is None:
                note_misnamed_session_files(source, session_file)
            session = shared if own is None else shared.merged(load_session_file(own))
        except PipelineError as exc:
            from pipeline.fleet.table import error_row

            error_rows.append(error_row(source, sha, str(exc)))
            continue
        _check_outputs(source, outdir, stem, overwrite)
        # Outputs checked above, before any work: the task may replace what an attempt of its
        # own left (a worker killed mid-task is retried on the same outputs).
        kwargs = {"session": session, "process_options": process_options, "overwrite": True,
                  "source": unit_source(source, source_options)}
        todo.append(Job(len(todo), source, outdir, stem, sha, kwargs))
    if todo:
        outdir.mkdir(parents=True, exist_ok=True)
    rows = run_jobs(todo, engine=engine, workers=jobs, scheduler=scheduler, progress=progress)
    new = rows_to_frame(error_rows + rows)
    # Re-read: the table at the end is the one to append to (the start's copy was a check).
    old = read_fleet(fleet_path) if fleet_path.exists() else None
    replaced = 0 if old is None else int(old["sha256"].is_in(
        new["sha256"].drop_nulls().implode()).sum())
    table = combine(old, new)
    if new.height or old is None:
        write_fleet(table, fleet_path, csv=csv_path)
    return BatchResult(rows=new, fleet=table, fleet_path=fleet_path, csv_path=csv_path,
                       skipped=skipped, replaced=replaced)


def fleet_text(table: pl.DataFrame) -> str:
    """A terminal summary of the fleet table: one line per input, estimates in deg/h."""
    lines = [f"{'input':<28} {'serial':<12} {'status':<6} " + "  ".join(
        f"{m + ' X,Y,Z [deg/h]':<26}" for m in METHODS)]
    for row in table.iter_rows(named=True):
        name = Path(row["input"]).name
        if row["status"] != "ok":
            lines.append(f"{name:<28} {row['serial'] or '-':<12} {'error':<6} {row['error']}")
            continue
        cells = []
        for m in METHODS:
            vals = [row[f"{m}_{a}_dph"] for a in "xyz"]
            cells.append(
                f"{'-':<26}" if vals[0] is None else f"{', '.join(f'{v:+.3f}' for v in vals):<26}"
            )
        lines.append(f"{name:<28} {row['serial'] or '-':<12} {'ok':<6} " + "  ".join(cells))
    return "\n".join(lines)
