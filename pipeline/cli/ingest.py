"""``pipeline ingest`` (a dump -> the raw archive) and ``pipeline inspect`` (what an archive
holds); the session facts an operator gives on the command line."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from pipeline.cli.collector import freeze_imports
from pipeline.cli.options import (
    JSON,
    OUTPUT_FORMS,
    REQUIRED,
    SERIAL,
    SESSION_FILE,
    SITE,
    START_UTC,
    TRUTH,
    Values,
    argument,
    command,
    option,
    overwrite,
)
from pipeline.core.fileio import check_archive_input, check_dump_input, check_output_path

if TYPE_CHECKING:  # for annotations only: the commands import the stages when they run
    from pipeline.core.session import Session


def operator_session(o: Values) -> Session:
    """The session facts given on the command line (unset ones None; a command without
    --heading-sigma-deg leaves it None)."""
    from pipeline.core.session import Session

    return Session(serial=o.serial, latitude_deg=o.latitude_deg, longitude_deg=o.longitude_deg,
                   height_m=o.height_m, heading_ref_deg=o.heading_deg,
                   heading_ref_sigma_deg=o.get("heading_sigma_deg"))


@command(
    argument("dump", Path, "Unit dump: binary frames (.bin), vendor text export (.csv/.txt) or "
                           "PSINS .imu; the form is detected from the content."),
    option("output", Path, REQUIRED, "-o", "--output", help="Archive to write (.mcap).",
           show_default=False),
    SERIAL, SITE, SESSION_FILE, TRUTH, START_UTC,
    overwrite("Replace an existing archive."), OUTPUT_FORMS,
)
def ingest_command(**options: Any) -> None:
    """Decode a unit dump into an MCAP archive, reporting every fault found."""
    import json

    o = Values(options)
    check_dump_input(o.dump)
    check_output_path(o.output, inputs=(o.dump,), overwrite=o.overwrite, suffix=".mcap",
                      option="-o")
    from pipeline.ingest.stage import ingest

    freeze_imports()

    result = ingest(o.dump, o.output, session=operator_session(o), session_file=o.session,
                    truth=o.truth, start_utc=o.start_utc, overwrite=o.overwrite)
    if o.json_out:
        typer.echo(json.dumps(result.to_json(), indent=2))
    elif not o.quiet:
        typer.echo(result.summary())


@command(
    argument("archive", Path, "Archive to describe (.mcap)."),
    JSON,
    option("quiet", bool, False, "--quiet", "-q", help="Print nothing; the exit code says "
                                                        "whether the archive is readable."),
)
def inspect_command(**options: Any) -> None:
    """Channels with schema and counts, time span, session (and where each fact came from),
    the latitude/heading a processed archive used, faults, records, attachments."""
    import json

    from pipeline.archive.inspect import format_inspection, inspect_archive

    o = Values(options)
    check_archive_input(o.archive)
    info = inspect_archive(o.archive)
    if o.json_out:
        typer.echo(json.dumps(info, indent=2))
    elif not o.quiet:
        typer.echo(format_inspection(info))
