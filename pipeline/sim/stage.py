"""The simulate stage: a configuration -> the dump, its truth (OUT.truth.json) and the session
simulated (OUT.session.toml)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from pipeline.core.errors import PipelineError
from pipeline.core.fileio import atomic_output, check_output_path, sha256_file
from pipeline.core.session import Session, default_session_path, dumps_session
from pipeline.core.vocabulary import SimulatedForm, truth_path_for
from pipeline.sim.config import SimConfig
from pipeline.sim.encode import CSV_DECIMALS, csv_metadata, write_bin, write_csv
from pipeline.sim.faults import FaultSpec
from pipeline.sim.record import simulate_record


def dump_format_for(path: Path, fmt: str | None) -> str:
    """'bin' or 'csv': ``fmt`` if given, else from the suffix (.csv/.txt -> csv), else bin."""
    if fmt is not None:
        if fmt not in tuple(SimulatedForm):
            raise PipelineError(f"format: {fmt!r}: expected bin or csv", field="format")
        return fmt
    return "csv" if Path(path).suffix.lower() in (".csv", ".txt") else "bin"


def simulated_session(cfg: SimConfig) -> Session:
    """The operator's facts of the simulated record: unit, serial, the stand's position, the
    reference heading (= the simulated heading of body Y) and the start time."""
    return Session(unit=cfg.unit, serial=cfg.serial, latitude_deg=float(cfg.latitude_deg),
                   longitude_deg=float(cfg.longitude_deg), height_m=float(cfg.height_m),
                   heading_ref_deg=float(cfg.heading_deg), start_utc=cfg.start_utc)


def session_path_for(dump_path: Path) -> Path:
    """DUMP.session.toml beside the dump (x.bin -> x.bin.session.toml), which ingest reads."""
    return default_session_path(dump_path)


def simulate_to_file(cfg: SimConfig, out: Path, fmt: str | None = None,
                     faults: FaultSpec | None = None, *, sep: str = ";", decimal: str = ",",
                     overwrite: bool = False) -> dict:
    """Simulate ``cfg`` and write the dump ``out``, ``out``.truth.json and
    ``out``.session.toml (the session simulated, which ingest picks up); return the truth.

    The truth is :func:`simulate_record`'s dict plus "dump" (file name, format, sha256,
    size) and "injected_faults" (the list :func:`encode_bin` returned; empty for text).
    Faults exist only in the binary form; asking for them with csv is an error.
    """
    out = Path(out)
    kind = dump_format_for(out, fmt)
    truth_path = truth_path_for(out)
    session_path = session_path_for(out)
    for path in (out, truth_path, session_path):
        check_output_path(path, overwrite=overwrite)
    spec = faults or FaultSpec()
    if kind == "csv" and (spec.n_events or spec.garbage_bytes or spec.truncate_last):
        raise PipelineError(f"{out}: faults are injected only into binary dumps; expected "
                            "format bin or no fault options", field="format")
    record, truth = simulate_record(cfg)
    if kind == "bin":
        report = write_bin(record, out, spec)
        truth["fault_spec"] = dataclasses.asdict(spec)
        truth["dump"] = {"format": "bin"}
    else:
        report = []
        write_csv(record, out, csv_metadata(cfg), sep=sep, decimal=decimal)
        truth["dump"] = {"format": "csv", "sep": sep, "decimal": decimal,
                         "decimals": dict(CSV_DECIMALS)}
    truth["dump"].update(name=out.name, size_bytes=out.stat().st_size, sha256=sha256_file(out))
    truth["injected_faults"] = report
    with atomic_output(truth_path) as tmp:
        tmp.write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    session = simulated_session(cfg)
    rotations = [seg for seg in truth.get("sequence", []) if seg["kind"] == "rotation"]
    if rotations:  # the turntable's commanded sequence, which the fit checks
        session.commanded_rotations = ", ".join(f"{seg['axis']}{seg['angle_deg']:+g}"
                                                for seg in rotations)
    with atomic_output(session_path) as tmp:
        tmp.write_text(dumps_session(session, comment=(
            f"The session of the simulated record {out.name} (pipeline simulate).\n"
            "pipeline ingest reads it from beside the dump; --session and the options win.")),
            encoding="utf-8")
    return truth
