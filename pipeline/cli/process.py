"""``pipeline process`` (see :mod:`pipeline.process.stage`) and the method options that process,
run and batch share, turned into :class:`pipeline.process.stage.ProcessOptions`."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from pipeline.cli.collector import freeze_imports
from pipeline.cli.ingest import operator_session
from pipeline.cli.options import (
    ALIGN,
    CONTROL,
    GAINS,
    GAINS_NAMES,
    GAINS_UNITS,
    GAPS,
    LOOP,
    LOOP_NAMES,
    LOOP_UNITS,
    MOTION,
    OPERATOR,
    OUTPUT_FORMS,
    PASSPORT_IN,
    PASSPORT_METHOD,
    PASSPORT_OUT,
    PROCEDURE,
    SPEC,
    TARGET_SIGMA,
    VERIFY,
    Values,
    argument,
    command,
    option,
    overwrite,
    parse_numbers,
)
from pipeline.cli.report import spec_failed
from pipeline.core.errors import PipelineError
from pipeline.core.fileio import check_archive_input
from pipeline.core.vocabulary import GapPolicy, PassportMethod, Procedure

if TYPE_CHECKING:  # for annotations only: the commands import the stages when they run
    from pipeline.core.session import Session
    from pipeline.process.stage import ProcessOptions

#: The method options of process, run and batch, in the order --help lists them.
METHOD_OPTIONS = (ALIGN, CONTROL, GAINS, LOOP)


def process_options(o: Values, session: Session) -> ProcessOptions:
    """ProcessOptions from the CLI's values (``--control-s all``, ``--gains auto|K1,K2,K3``,
    ``--loop OMEGA0,ZETA,TAU``; a command without a passport or --verify option leaves them
    unset); shared by ``process``, ``run`` and ``batch``. Everything is checked here, before
    any file is written: the passport is read, the verification archive opened."""
    from pipeline.nav.gains import DEFAULT_GAINS, LoopGains
    from pipeline.process.passport import load_passport
    from pipeline.process.stage import ProcessOptions

    control = None if o.control_s.strip().lower() == "all" else float(o.control_s)
    if o.gains is not None and o.loop is not None:
        raise PipelineError("--gains and --loop both given; use one")
    chosen: LoopGains | None = DEFAULT_GAINS
    if o.gains == "auto":
        chosen = None
    elif o.gains is not None:
        chosen = LoopGains(*parse_numbers(o.gains, GAINS_NAMES, GAINS_UNITS, positive=True))
    loop_triplet = None
    if o.loop is not None:
        omega0, zeta, tau = parse_numbers(o.loop, LOOP_NAMES, LOOP_UNITS, positive=True)
        loop_triplet = (omega0, zeta, tau)
    passport, passport_out, verify = (o.get("passport"), o.get("passport_out"), o.get("verify"))
    if passport is not None:
        load_passport(passport)
    if passport_out is not None and passport_out.suffix.lower() != ".toml":
        raise PipelineError(f"--passport-out {passport_out}: expected a file name ending in "
                            ".toml")
    if verify is not None:
        check_archive_input(verify, option="--verify")
    return ProcessOptions(
        loop=loop_triplet,
        align_s=o.align_s,
        control_s=control,
        gains=chosen,
        passport_in=passport,
        passport_out=passport_out,
        passport_method=PassportMethod(o.get("passport_method", PassportMethod.AUTO)).value,
        verify=verify,
        session=session,
        allow_motion=o.allow_motion,
        gaps=GapPolicy(o.gaps).value,
        overwrite=o.overwrite,
        target_sigma_dph=o.get("target_sigma_dph"),
        procedure=str(o.get("procedure", Procedure.AUTO)),
    )


@command(
    argument("archive", Path, "Archive written by ingest (.mcap)."),
    option("output", Path | None, None, "-o", "--output",
           help="Processed archive (default: ARCHIVE stem + .processed.mcap).",
           show_default=False),
    METHOD_OPTIONS, PASSPORT_IN, PASSPORT_OUT, PASSPORT_METHOD, VERIFY, SPEC, TARGET_SIGMA,
    MOTION, GAPS, PROCEDURE, OPERATOR, overwrite("Replace existing outputs."), OUTPUT_FORMS,
)
def process_command(**options: Any) -> None:
    """Run both modes and the three estimators; write the processed archive (with the
    calibration certificate attached as report.html) and passport.

    Exit code 0, 2 for a user error, 3 when --spec is given and a limit fails or cannot be
    checked (the archive is written first).
    """
    import json

    o = Values(options)
    check_archive_input(o.archive)  # before the navigator's (slow) import
    from pipeline.process.stage import default_processed_path, open_record, process

    freeze_imports()

    from pipeline.run import certificate_attachment

    opts = dataclasses.replace(
        process_options(o, operator_session(o)),
        attach=certificate_attachment(o.get("spec"), o.get("target_sigma_dph")))
    from pipeline.process.error_model import process_error_model, record_kind

    output = o.output or default_processed_path(o.archive)
    raw = open_record(o.archive, output, opts)
    result: Any = (process_error_model(o.archive, output, opts, record=raw)
                   if record_kind(raw, opts) == Procedure.MULTIPOSITION
                   else process(o.archive, output, opts, record=raw))
    if o.json_out:
        typer.echo(json.dumps(result.to_json(), indent=2))
    elif not o.quiet:
        typer.echo(result.summary())
    spec_failed(result.report)
