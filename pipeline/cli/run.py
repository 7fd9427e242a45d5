"""``pipeline run``: ingest, process, view and report one dump (see :mod:`pipeline.run`)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from pipeline.cli.collector import freeze_imports
from pipeline.cli.ingest import operator_session, source_options
from pipeline.cli.options import (
    GAPS,
    MOTION,
    OPERATOR,
    OUTPUT_FORMS,
    PASSPORT_IN,
    PASSPORT_METHOD,
    PDF,
    PROCEDURE,
    SESSION_FILE,
    SOURCE_OPTIONS,
    SPEC,
    START_UTC,
    TARGET_SIGMA,
    TRUTH,
    VERIFY,
    VIEWER_OPTIONS,
    Values,
    argument,
    command,
    option,
    overwrite,
)
from pipeline.cli.process import METHOD_OPTIONS, process_options
from pipeline.cli.report import spec_failed
from pipeline.core.errors import PipelineError
from pipeline.core.fileio import (
    RUN_DIRECTORY_HINT,
    RUN_KINDS,
    check_input_file,
    is_rosbag2_folder,
)

if TYPE_CHECKING:  # for annotations only: the commands import the stages when they run
    from pipeline.run import RunResult


def progress_enabled(quiet: bool, json_out: bool) -> bool:
    """Progress bars on a terminal only, and never with --quiet or --json."""
    return not quiet and not json_out and sys.stderr.isatty()


def with_progress(o: Values, work: Callable[[Callable[[str], None] | None], RunResult]
                  ) -> RunResult:
    """``work(progress)`` with a spinner naming the stage where :func:`progress_enabled`."""
    if not progress_enabled(o.quiet, o.json_out):
        return work(None)
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                  transient=True) as bar:
        task = bar.add_task("starting", total=None)
        return work(lambda stage: bar.update(task, description=stage))


@command(
    argument("dump", Path, "Unit dump (.bin, .csv/.txt, .imu), a raw archive (.mcap) or a ROS "
                           "bag (ROS 2 .mcap, rosbag2 folder, ROS 1 .bag)."),
    option("outdir", Path, Path("."), "-o", "--outdir", help="Directory for the outputs."),
    SESSION_FILE, TRUTH, START_UTC, SOURCE_OPTIONS, METHOD_OPTIONS, PASSPORT_IN,
    PASSPORT_METHOD, VERIFY, SPEC, PDF, TARGET_SIGMA, MOTION, GAPS, PROCEDURE, VIEWER_OPTIONS,
    OPERATOR, overwrite("Replace existing outputs."), OUTPUT_FORMS,
)
def run_command(**options: Any) -> None:
    """Ingest, process and view one dump: archive, processed archive, .rrd, passport and the
    calibration certificate (<stem>.report.html, also attached to the processed archive).

    Exit code 0, 2 for a user error, 3 when --spec is given and a limit fails or cannot be
    checked (every output is written first).
    """
    import json

    o = Values(options)
    if not is_rosbag2_folder(o.dump):  # before slow imports
        check_input_file(o.dump, RUN_KINDS, directory_hint=RUN_DIRECTORY_HINT)
    from pipeline.run import RunOptions, run

    freeze_imports()
    operator = operator_session(o)
    opts = process_options(o, operator)

    def run_with(progress: Callable[[str], None] | None) -> RunResult:
        return run(o.dump, o.outdir, RunOptions(
            session=operator, session_file=o.session, truth=o.truth, start_utc=o.start_utc,
            process_options=opts, raw_rate_hz=o.raw_rate_hz, magnify=o.magnify,
            overwrite=o.overwrite, pdf=o.pdf, spec=o.get("spec"), source=source_options(o)),
            progress=progress)

    result = with_progress(o, run_with)
    if o.json_out:
        typer.echo(json.dumps(result.to_json(), indent=2))
    elif not o.quiet:
        typer.echo(result.summary())
    if (o.spawn or o.serve) and not result.paths.rrd.exists():
        raise PipelineError(f"{result.paths.rrd}: no Rerun recording is made for a "
                            "multi-position record yet; expected a static record for "
                            "--spawn/--serve")
    if o.spawn or o.serve:
        from pipeline.view.sinks import serve_web, spawn_viewer
        # The outputs are complete and stay, whatever the viewer does.

        if o.spawn:
            spawn_viewer(result.paths.rrd)
        if o.serve:
            serve_web(result.paths.rrd, web_port=o.web_port, grpc_port=o.grpc_port,
                      announce=typer.echo)
    spec_failed(result.processed.report)
