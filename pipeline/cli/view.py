"""``pipeline view``: a processed archive on a Rerun timeline (see :mod:`pipeline.view`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from pipeline.cli.collector import freeze_imports
from pipeline.cli.options import QUIET, VIEWER_OPTIONS, Values, argument, command, option, overwrite
from pipeline.core.fileio import check_archive_input


@command(
    argument("archive", Path, "Processed archive (.mcap)."),
    option("save", Path | None, None, help="Write the recording to this .rrd (default: "
           "<stem>.rrd next to the archive, unless --spawn or --serve is given).",
           show_default=False),
    VIEWER_OPTIONS,
    overwrite("Replace an existing .rrd."),
    option("json_out", bool, False, "--json", help="Print the .rrd written as JSON."),
    QUIET,
)
def view_command(**options: Any) -> None:
    """Show a processed archive on a Rerun timeline (.rrd file, native or web viewer)."""
    import json

    from pipeline.view import view

    o = Values(options)
    check_archive_input(o.archive)
    freeze_imports()

    def announce(line: str) -> None:
        # The serve address prints even with --quiet or --json (on stderr with --json).
        if line.startswith("wrote "):
            if not (o.quiet or o.json_out):
                typer.echo(line)
        else:
            typer.echo(line, err=o.json_out)

    rrd = view(o.archive, save=o.save, spawn=o.spawn, serve=o.serve, raw_rate_hz=o.raw_rate_hz,
               magnify=o.magnify, overwrite=o.overwrite, web_port=o.web_port,
               grpc_port=o.grpc_port, announce=announce)
    if o.json_out:
        typer.echo(json.dumps({"archive": str(o.archive), "rrd": str(rrd) if rrd else None}))
