"""``pipeline fleet``: the fleet table's analytics and page (see :mod:`pipeline.fleet.stage`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from pipeline.cli.options import OUTPUT_FORMS, Values, argument, command, option, overwrite
from pipeline.core.errors import PipelineError


@command(
    argument("table", Path, "Fleet table written by pipeline batch (.parquet)."),
    option("output", Path | None, None, "-o", "--output", help="The page to write (.html).",
           show_default=False),
    option("spec", Path | None, None, "--spec",
           help="Specification TOML (as for pipeline report): pass/fail counts.",
           show_default=False),
    overwrite("Replace an existing page."), OUTPUT_FORMS,
)
def fleet_command(**options: Any) -> None:
    """Fleet analytics: repeatability and drift per serial, distributions, outliers, spec."""
    import json

    from pipeline.fleet.stage import fleet

    o = Values(options)
    if o.output is None and not o.json_out:
        raise PipelineError("-o/--output: give the page to write (.html), or --json")
    result = fleet(o.table, o.output, spec=o.spec, overwrite=o.overwrite)
    if o.json_out:
        typer.echo(json.dumps(result.to_json(), indent=2))
    elif not o.quiet:
        typer.echo(result.summary())
