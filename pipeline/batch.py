"""``pipeline batch``: run many dumps or archives in parallel processes, write a fleet table.

Each input runs :func:`pipeline.run.run` in its own worker process (one per core by default);
a failing input gives a row with its error and does not stop the others. The fleet table has
one row per input: serial, date, the estimates and 1 sigma per method and body axis [deg/h],
the ingest fault counts, status and error message; it is written as CSV and Parquet (polars).
"""

from __future__ import annotations

import concurrent.futures as cf
import glob
import multiprocessing
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import polars as pl

from pipeline.errors import PipelineError
from pipeline.fileio import atomic_output, check_output_path
from pipeline.process import ProcessOptions
from pipeline.vocabulary import FAULT_COUNTERS, METHODS, PROCESSED_SUFFIX, TRUTH_SUFFIX

#: File names a directory scan picks up as inputs (dumps and raw archives).
INPUT_SUFFIXES = (".bin", ".csv", ".txt", ".imu", ".mcap")
FLEET_CSV = "fleet.csv"
FLEET_PARQUET = "fleet.parquet"


def find_inputs(spec: str) -> list[Path]:
    """Inputs of a directory (its dumps and raw archives, not our own outputs) or a glob."""
    path = Path(spec)
    if path.is_dir():
        found = [p for p in sorted(path.iterdir()) if p.is_file() and _is_input(p)]
    else:
        found = [Path(p) for p in sorted(glob.glob(spec)) if Path(p).is_file()]
    if not found:
        raise PipelineError(f"{spec}: no dumps or archives found (looked for "
                            f"{', '.join(INPUT_SUFFIXES)} files)")
    return found


def _is_input(path: Path) -> bool:
    name = path.name
    if name.endswith((PROCESSED_SUFFIX, TRUTH_SUFFIX, ".session.toml")):
        return False
    return path.suffix.lower() in INPUT_SUFFIXES


def unique_stems(inputs: list[Path]) -> list[str]:
    """Output stems: the file stem, or stem_suffix where two inputs share a stem."""
    stems = [p.stem for p in inputs]
    return [
        f"{p.stem}_{p.suffix.lstrip('.')}" if stems.count(p.stem) > 1 else p.stem
        for p in inputs
    ]


def fleet_columns() -> list[str]:
    """The fleet table's columns, in order."""
    cols = ["input", "status", "error", "serial", "unit", "date", "duration_s"]
    for m in METHODS:
        for axis in "xyz":
            cols += [f"{m}_{axis}_dph", f"{m}_sigma_{axis}_dph"]
    cols += [str(c) for c in FAULT_COUNTERS]
    cols += ["passport_method", "processed", "rrd", "passport"]
    return cols


def _row(source: Path, result: Any | None, error: str | None) -> dict[str, Any]:
    row: dict[str, Any] = {c: None for c in fleet_columns()}
    row["input"] = str(source)
    row["status"] = "ok" if error is None else "error"
    row["error"] = error
    if result is None:
        return row
    session = result.processed.session
    row["serial"] = session.serial
    row["unit"] = session.unit
    row["date"] = session.start_utc
    row["duration_s"] = result.ingest_counters.get("samples", 0) / (session.rate_hz or 100.0)
    for m, est in result.processed.estimates().items():
        for i, axis in enumerate("xyz"):
            row[f"{m}_{axis}_dph"] = float(est.bias_dph[i])
            row[f"{m}_sigma_{axis}_dph"] = float(est.sigma_dph[i])
    for key in FAULT_COUNTERS:
        row[key] = result.ingest_counters.get(key)
    row["passport_method"] = result.processed.passport_method
    row["processed"] = str(result.paths.processed)
    row["rrd"] = str(result.paths.rrd)
    row["passport"] = str(result.paths.passport)
    return row


def _init_worker() -> None:
    """One numba thread per worker process: the workers already fill the cores."""
    import numba

    numba.set_num_threads(1)


def _run_one(job: tuple[Path, Path, str, dict[str, Any]]) -> dict[str, Any]:
    """Worker: one input -> one fleet row; user errors and crashes alike become a row."""
    from pipeline.run import run

    source, outdir, stem, kwargs = job
    try:
        result = run(source, outdir, stem=stem, **kwargs)
    except PipelineError as exc:
        return _row(source, None, str(exc))
    except Exception as exc:  # noqa: BLE001 - one bad input must not stop the fleet
        return _row(source, None, f"internal error: {type(exc).__name__}: {exc}")
    return _row(source, result, None)


def batch(
    spec: str,
    outdir: Path,
    *,
    jobs: int | None = None,
    process_options: ProcessOptions | None = None,
    session_file: Path | None = None,
    overwrite: bool = False,
    progress: Callable[[int, int, dict[str, Any]], None] | None = None,
) -> pl.DataFrame:
    """Run every input of ``spec`` into ``outdir``; return the fleet table (also written)."""
    inputs = find_inputs(spec)
    outdir = Path(outdir)
    csv_path, parquet_path = outdir / FLEET_CSV, outdir / FLEET_PARQUET
    for out in (csv_path, parquet_path):
        check_output_path(out, overwrite=overwrite)
    outdir.mkdir(parents=True, exist_ok=True)
    kwargs: dict[str, Any] = {
        "process_options": process_options,
        "session_file": session_file,
        "overwrite": overwrite,
    }
    jobs_list = [(p, outdir, s, kwargs) for p, s in zip(inputs, unique_stems(inputs), strict=True)]
    workers = max(1, min(jobs or os.cpu_count() or 1, len(jobs_list)))
    rows: dict[int, dict[str, Any]] = {}
    ctx = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                  initializer=_init_worker)
    with pool:
        futures = {pool.submit(_run_one, job): i for i, job in enumerate(jobs_list)}
        for done, fut in enumerate(cf.as_completed(futures), start=1):
            i = futures[fut]
            try:
                rows[i] = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker that died
                rows[i] = _row(jobs_list[i][0], None, f"worker failed: {exc}")
            if progress is not None:
                progress(done, len(jobs_list), rows[i])
    table = pl.DataFrame([rows[i] for i in range(len(jobs_list))], schema=_schema(),
                         orient="row")
    with atomic_output(csv_path) as tmp:
        table.write_csv(tmp)
    with atomic_output(parquet_path) as tmp:
        table.write_parquet(tmp)
    return table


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


def _schema() -> dict[str, Any]:
    text = {"input", "status", "error", "serial", "unit", "date", "passport_method",
            "processed", "rrd", "passport"}
    return {
        c: pl.String if c in text else (pl.Int64 if c in FAULT_COUNTERS else pl.Float64)
        for c in fleet_columns()
    }
