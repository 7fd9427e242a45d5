"""``pipeline report``: the calibration certificate (see :mod:`pipeline.certificate`), and the
spec's exit code that process and run share."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from pipeline.cli.collector import freeze_imports
from pipeline.cli.options import (
    OUTPUT_FORMS,
    PDF,
    REQUIRED,
    SPEC,
    TARGET_SIGMA,
    Values,
    argument,
    command,
    option,
    overwrite,
)
from pipeline.core.errors import PipelineError
from pipeline.core.fileio import check_archive_input, check_output_path


def spec_failed(result: object) -> None:
    """Exit with the spec's exit code when a spec was checked and did not pass."""
    from pipeline.core.spec import SPEC_FAILED_EXIT_CODE

    spec = getattr(result, "spec", None)
    if spec is not None and not spec.passed:
        bad = sum(1 for r in spec.rows if r.verdict != "pass")
        raise PipelineError(
            f"{spec.spec_name or 'spec'}: {spec.verdict} ({bad} of {len(spec.rows)} limits "
            "fail or cannot be checked; see the report)", exit_code=SPEC_FAILED_EXIT_CODE)


@command(
    argument("archive", Path, "Processed archive (.mcap)."),
    option("output", Path, REQUIRED, "-o", "--output", help="Certificate to write (.html).",
           show_default=False),
    PDF, SPEC, TARGET_SIGMA, overwrite("Replace existing outputs."), OUTPUT_FORMS,
)
def report_command(**options: Any) -> None:
    """The unit's calibration certificate (HTML, optional PDF) from a processed archive.

    Exit code 0, 2 for a user error, 3 when --spec is given and a limit fails or cannot be
    checked.
    """
    import json

    o = Values(options)
    check_archive_input(o.archive)
    check_output_path(o.output, inputs=(o.archive,), overwrite=o.overwrite, suffix=".html",
                      option="-o")
    if o.pdf is not None:
        check_output_path(o.pdf, inputs=(o.archive,), overwrite=o.overwrite, suffix=".pdf",
                          option="--pdf")
    from pipeline.certificate.stage import report

    freeze_imports()
    result = report(o.archive, o.output, pdf=o.pdf, spec=o.spec,
                    target_sigma_dph=o.target_sigma_dph, overwrite=o.overwrite)
    if o.json_out:
        typer.echo(json.dumps(result.to_json(), indent=2))
    elif not o.quiet:
        typer.echo(result.summary())
    spec_failed(result)
