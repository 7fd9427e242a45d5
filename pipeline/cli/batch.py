"""``pipeline batch``: many dumps in parallel into the fleet table (see
:mod:`pipeline.batch.stage`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from pipeline.cli.collector import freeze_imports
from pipeline.cli.ingest import source_options
from pipeline.cli.options import (
    BATCH_SOURCE_OPTIONS,
    GAPS,
    MOTION,
    OUTPUT_FORMS,
    REQUIRED,
    SESSION_FILE,
    Values,
    argument,
    command,
    option,
    overwrite,
)
from pipeline.cli.process import METHOD_OPTIONS, process_options
from pipeline.core.errors import PipelineError


def echo_batch(result: Any, json_out: bool, quiet: bool) -> None:
    """The batch's rows, skipped inputs and fleet table: as JSON, as text or not at all."""
    import json

    if json_out:
        typer.echo(json.dumps({
            "rows": result.rows.to_dicts(), "skipped": [
                {"input": str(p), "reason": why} for p, why in result.skipped],
            "replaced": result.replaced, "fleet": str(result.fleet_path),
            "fleet_rows": result.fleet.height,
        }, indent=2, default=str))
    elif not quiet:
        from pipeline.batch.stage import fleet_text

        if result.rows.height:
            typer.echo(fleet_text(result.rows))
        for line in result.notes():
            typer.echo(line)
        typer.echo(f"fleet table: {result.fleet_path} ({result.fleet.height} rows; "
                   f"{result.rows.height} from this batch), {result.csv_path}")


@command(
    argument("inputs", str, "A directory of dumps, archives and ROS bags, or a glob (quote "
                            "it). With --format-spec a directory gives every regular file but "
                            "the known non-inputs (format, session and passport .toml files, "
                            ".json sidecars, archives, the pipeline's outputs, documents, "
                            "hidden files; docs/formats.md section 7): a unit's .dat dumps "
                            "are found whatever their suffix; a glob ('DIR/*.dat') takes "
                            "exactly the files it matches."),
    option("outdir", Path, REQUIRED, "-o", "--outdir",
           help="Directory for the outputs and the fleet table.", show_default=False),
    option("fleet", Path | None, None, "--fleet", help="Fleet table to add the rows to "
           "(.parquet; a CSV copy is written beside it). Inputs already in it (same sha256) are "
           "not processed again unless --overwrite. (default: OUTDIR/fleet.parquet)",
           show_default=False),
    option("engine", str, "local", "--engine", help="Where the units run: local (a process "
           "pool on this machine) or dask (one task per unit on a Dask cluster)."),
    option("scheduler", str | None, None, "--scheduler", help="--engine dask: address of the "
           "Dask scheduler, e.g. tcp://host:8786 (default: a local cluster of --jobs worker "
           "processes).", show_default=False),
    option("jobs", int | None, None, "--jobs", "-j",
           help="Parallel processes (default: one per core).", min=1, show_default=False),
    SESSION_FILE, BATCH_SOURCE_OPTIONS, METHOD_OPTIONS, MOTION, GAPS,
    overwrite("Replace existing outputs, and process again inputs already in the fleet table."),
    OUTPUT_FORMS,
)
def batch_command(**options: Any) -> None:
    """Run many dumps in parallel; add their rows to the fleet table (fleet.parquet + .csv).

    Each unit's own DUMP.session.toml beside its dump (serial, start time) wins over
    --session (what all units share). Exit code 1 when any row of this batch failed.
    """
    from pipeline.batch.engines import ENGINES
    from pipeline.batch.stage import batch
    from pipeline.core.session import Session

    o = Values(options)
    freeze_imports()
    if o.engine not in ENGINES:
        raise PipelineError(f"--engine: expected one of {', '.join(ENGINES)}, got {o.engine!r}")
    if o.scheduler is not None and o.engine != "dask":
        raise PipelineError("--scheduler: only with --engine dask")
    opts = process_options(o, Session())
    chatty = not o.quiet and not o.json_out

    def report(done: int, total: int, row: dict) -> None:
        if chatty:
            state = "ok" if row["status"] == "ok" else f"error: {row['error']}"
            typer.echo(f"[{done}/{total}] {row['input']}: {state}", err=True)

    result = batch(o.inputs, o.outdir, fleet=o.fleet, jobs=o.jobs, engine=o.engine,
                   scheduler=o.scheduler, process_options=opts, session_file=o.session,
                   overwrite=o.overwrite, progress=report,
                   source_options=source_options(o))
    echo_batch(result, o.json_out, o.quiet)
    if result.failed:
        raise PipelineError(f"{result.failed} of {result.rows.height} input(s) of this batch "
                            f"failed; see the error rows of {result.fleet_path}", exit_code=1)
