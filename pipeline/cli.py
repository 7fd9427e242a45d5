"""The ``pipeline`` command: thin typer front end that parses options and calls the stages.

User errors (:class:`pipeline.errors.PipelineError`) become one line on stderr and a non-zero
exit code, never a traceback.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import click
import typer

from pipeline.errors import PipelineError

app = typer.Typer(
    name="pipeline",
    help="Factory calibration of a stationary strapdown INS: ingest, process, view.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


def parse_triplet(text: str, option: str) -> tuple[float, float, float]:
    """Parse 'x,y,z' (three numbers) given to ``option``."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 3:
        raise PipelineError(f"{option}: expected three comma-separated numbers X,Y,Z, got {text!r}")
    try:
        return (float(parts[0]), float(parts[1]), float(parts[2]))
    except ValueError:
        raise PipelineError(f"{option}: expected numbers X,Y,Z, got {text!r}") from None


# --- simulate -------------------------------------------------------------------------------
# (owned by the simulator; see pipeline/simulate.py)


# --- ingest / inspect -----------------------------------------------------------------------
# (owned by the ingest stage; see pipeline/ingest/ and pipeline/archive/)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the console script and of ``python -m pipeline``."""
    try:
        rc = app(args=argv, standalone_mode=False)
    except PipelineError as exc:
        print(f"pipeline: error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except click.exceptions.Abort:
        print("pipeline: aborted", file=sys.stderr)
        sys.exit(130)
    except KeyboardInterrupt:
        print("pipeline: interrupted", file=sys.stderr)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    sys.exit(rc if isinstance(rc, int) else 0)


_ = (Path, Annotated)  # re-exported for the command sections below
