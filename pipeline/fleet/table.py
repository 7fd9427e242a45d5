"""The fleet table: one row per processed unit-session, kept in one Parquet file that accumulates.

Columns (units in the names, :mod:`pipeline`; also in the Parquet metadata ``units``):

- ``input`` (path given to the batch), ``sha256`` (of the dump's bytes: the row's identity; an
  archive input is known by its session's ``source_sha256``), ``status`` (``ok``/``error``),
  ``error``;
- ``serial``, ``unit``, ``site``, ``start_utc`` (UTC timestamp, microseconds), ``duration_s``,
  ``temperature_mean_c`` (mean of the 1 Hz temperature means of the record);
- ``<method>_<axis>_dph`` and ``<method>_sigma_<axis>_dph`` for the three methods and body axes
  X, Y, Z [deg/h];
- the ingest fault counters and their sum ``faults``;
- ``passport_method``, the output paths, ``software_version``;
- every numeric key of the processed archive's ``noise`` metadata record when it has one
  (e.g. ``gyro_arw_x_dpsh``), as Float64 columns after the fixed ones;
- of a multi-position record, the 24 coefficients of its ``error_model`` record and the
  accelerometers' quadratic term, each with its 1 sigma, under the record's keys
  (``gyro_matrix_xy_ppm``, ``gyro_matrix_xy_ppm_sigma``, ``accel_quadratic_x_ugpg2``; empty
  where not observable), likewise after the fixed ones; its method columns stay empty.

The Parquet file carries ``units`` (JSON: column -> unit) and ``software_version`` in its
key-value metadata. Writes go through :func:`pipeline.core.fileio.atomic_output`: a killed batch
leaves the previous table as it was.
"""

from __future__ import annotations

import datetime as dt
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import polars as pl

from pipeline import __version__
from pipeline.archive.metadata.error_model import (
    ErrorModelRecord,
    coefficient_keys,
    nuisance_keys,
)
from pipeline.archive.metadata.noise import MAX_TAU_KEY, NoiseRecord
from pipeline.archive.reader import ArchiveReader
from pipeline.core import vocabulary
from pipeline.core.errors import ArchiveError, PipelineError
from pipeline.core.fileio import atomic_output
from pipeline.core.vocabulary import AXIS_KEYS, ERROR_MODEL_RECORD, NOISE_RECORD

T = TypeVar("T")
#: Counters of the ``ingest`` metadata record that the fleet table reports (column names).
FAULT_COUNTERS: tuple[str, ...] = tuple(str(c) for c in vocabulary.FAULT_COUNTERS)
#: The methods, as plain strings (column name parts).
METHODS: tuple[str, ...] = tuple(str(m) for m in vocabulary.METHODS)
TEMPERATURE_TOPIC = vocabulary.IMU_TEMPERATURE_TOPIC
START_DTYPE = pl.Datetime("us", "UTC")

_TEXT = ("input", "sha256", "status", "error", "serial", "unit", "site")
_PATHS = ("passport_method", "processed", "rrd", "passport", "software_version")


def estimate_columns() -> list[str]:
    """``<method>_<axis>_dph`` and ``<method>_sigma_<axis>_dph``, method by method."""
    cols = []
    for m in METHODS:
        for axis in AXIS_KEYS:
            cols += [f"{m}_{axis}_dph", f"{m}_sigma_{axis}_dph"]
    return cols


def base_schema() -> dict[str, Any]:
    """The fixed columns in order, with their polars types (noise columns come after)."""
    schema: dict[str, Any] = {c: pl.String for c in _TEXT}
    schema["start_utc"] = START_DTYPE
    schema["duration_s"] = pl.Float64
    schema["temperature_mean_c"] = pl.Float64
    schema.update({c: pl.Float64 for c in estimate_columns()})
    schema.update({c: pl.Int64 for c in (*FAULT_COUNTERS, "faults")})
    schema.update({c: pl.String for c in _PATHS})
    return schema


def column_unit(name: str) -> str:
    """The unit of a column, read from its name's suffix (the naming scheme of :mod:`pipeline`)."""
    if name == "start_utc":
        return "UTC"
    if name in (*FAULT_COUNTERS, "faults"):
        return "count"
    if name.endswith("_sigma"):  # an error_model coefficient's 1 sigma: the value's unit
        return column_unit(name[: -len("_sigma")])
    for suffix, unit in (
        ("_ppm", "ppm"),
        ("_dph", "deg/h"),
        ("_dpsh", "deg/sqrt(h)"),
        ("_dphpsh", "deg/h/sqrt(h)"),
        ("_dphph", "deg/h/h"),
        ("_urad", "urad"),
        ("_mps", "m/s"),
        ("_mpsh", "m/s/sqrt(h)"),
        ("_mpsph", "m/s/sqrt(h)"),
        ("_ug", "micro-g"),
        ("_ugpsh", "micro-g/sqrt(h)"),
        ("_ugph", "micro-g/h"),
        ("_ugpg2", "micro-g/g^2"),
        ("_mps2", "m/s^2"),
        ("_s", "s"),
        ("_c", "deg C"),
        ("_deg", "deg"),
    ):
        if name.endswith(suffix):
            return unit
    return ""


def parse_start_utc(text: str | None) -> dt.datetime | None:
    """A session's ``start_utc`` (ISO 8601) as an aware UTC datetime; None if absent or bad.

    A time without a zone is taken as UTC (the session record's convention).
    """
    if not text:
        return None
    try:
        value = dt.datetime.fromisoformat(text.strip())
    except ValueError:
        return None
    if value.tzinfo is None:
        return value.replace(tzinfo=dt.UTC)
    return value.astimezone(dt.UTC)


def error_row(source: Path, sha256: str | None, error: str) -> dict[str, Any]:
    """The row of an input that failed: its path, identity and the error message."""
    row: dict[str, Any] = {c: None for c in base_schema()}
    row.update(input=str(source), sha256=sha256, status="error", error=error,
               software_version=__version__)
    return row


def result_row(source: Path, sha256: str | None, result: Any) -> dict[str, Any]:
    """The row of a successful :class:`pipeline.run.RunResult`.

    Reads the processed archive's ``noise`` metadata record and ``/imu/temperature`` channel.
    """
    row = error_row(source, sha256, "")
    row.update(status="ok", error=None)
    session = result.processed.session
    row["serial"] = session.serial
    row["unit"] = session.unit
    row["site"] = getattr(session, "site", None)
    row["start_utc"] = parse_start_utc(session.start_utc)
    row["duration_s"] = result.ingest_counters.get("samples", 0) / (session.rate_hz or 100.0)
    static = hasattr(result.processed, "estimates")  # else a multi-position error model
    for m, est in (result.processed.estimates() if static else {}).items():
        for i, axis in enumerate(AXIS_KEYS):
            row[f"{m}_{axis}_dph"] = float(est.bias_dph[i])
            row[f"{m}_sigma_{axis}_dph"] = float(est.sigma_dph[i])
    counts = {key: result.ingest_counters.get(key) for key in FAULT_COUNTERS}
    row.update(counts)
    row["faults"] = sum(int(v) for v in counts.values() if v is not None)
    row["passport_method"] = result.processed.passport_method if static else None
    row["processed"] = str(result.paths.processed)
    row["rrd"] = str(result.paths.rrd)
    row["passport"] = str(result.paths.passport)
    reader = ArchiveReader(result.paths.processed)
    row["temperature_mean_c"] = _temperature_mean_c(reader)
    meta = reader.metadata()
    row.update(noise_terms(meta.get(NOISE_RECORD, {}), str(reader.path)))
    row.update(error_model_terms(meta.get(ERROR_MODEL_RECORD, {}), str(reader.path)))
    return row


def _read(read: Callable[[dict[str, str], str], T], record: dict[str, str], archive: str
          ) -> T | None:
    """``read(record, archive)``, None for an absent (empty) or malformed record: a fleet row
    leaves out what it cannot read."""
    if not record:
        return None
    try:
        return read(record, archive)
    except ArchiveError:
        return None


def error_model_terms(record: dict[str, str], archive: str = "archive"
                      ) -> dict[str, float | None]:
    """The 24 coefficients of an ``error_model`` record and the accelerometers' quadratic term,
    each with its 1 sigma, under the record's keys (``gyro_bias_x_dph``,
    ``gyro_bias_x_dph_sigma``, ..., ``accel_quadratic_z_ugpg2``; None where not observable);
    none of them without a (well-formed) record."""
    model = _read(ErrorModelRecord.from_record, record, archive)
    if model is None:
        return {}
    out: dict[str, float | None] = {}
    held = model.keys()  # a record written before the quadratic term's keys has none of it
    for key in (*coefficient_keys(), *nuisance_keys()):
        value, sigma, observable = model.value(key) if key in held else (0.0, 0.0, False)
        out[key] = value if observable else None
        out[f"{key}_sigma"] = sigma if observable else None
    return out


def noise_terms(record: dict[str, str], archive: str = "archive") -> dict[str, float]:
    """The terms of a ``noise`` metadata record
    (:class:`pipeline.archive.metadata.noise.NoiseRecord`): each ``<stem>_<axis>_<unit>`` value
    and ``max_tau_s``; their ``_lo``/``_hi`` intervals and ``_resolved`` flags stay in the
    processed archive. None of them when the archive has no (or a malformed) record."""
    noise = _read(NoiseRecord.from_record, record, archive)
    if noise is None:
        return {}
    out = {key: term.value for key, term in noise.terms.items()}
    out[MAX_TAU_KEY] = noise.max_tau_s
    return out


def _temperature_mean_c(reader: ArchiveReader) -> float | None:
    if TEMPERATURE_TOPIC not in reader.topics():
        return None
    temps = np.asarray(reader.read_topic(TEMPERATURE_TOPIC)["temperature"], dtype=np.float64)
    return float(temps.mean()) if temps.size else None


def rows_to_frame(rows: list[dict[str, Any]]) -> pl.DataFrame:
    """The rows as a table: fixed columns in order, then the noise columns sorted by name."""
    schema = base_schema()
    extra = sorted({k for r in rows for k in r if k not in schema})
    schema.update({k: pl.Float64 for k in extra})
    data = [{c: r.get(c) for c in schema} for r in rows]
    return pl.DataFrame(data, schema=schema, orient="row")


def combine(old: pl.DataFrame | None, new: pl.DataFrame) -> pl.DataFrame:
    """``old`` with every row of the same sha256 as a row of ``new`` replaced, ``new`` appended.

    Columns are the union (a column one side lacks is null there), fixed ones first.
    """
    if old is None or old.height == 0:
        return _ordered(new)
    keep = old.filter(~pl.col("sha256").is_in(new["sha256"].drop_nulls().implode()))
    return _ordered(pl.concat([keep, new], how="diagonal_relaxed"))


def _ordered(table: pl.DataFrame) -> pl.DataFrame:
    schema = base_schema()
    for c, dtype in schema.items():
        if c not in table.columns:
            table = table.with_columns(pl.lit(None, dtype=dtype).alias(c))
    extra = sorted(c for c in table.columns if c not in schema)
    return table.select([pl.col(c).cast(schema[c]) for c in schema] + [pl.col(c) for c in extra])


def parquet_metadata(table: pl.DataFrame) -> dict[str, str]:
    """The Parquet key-value metadata: ``units`` (JSON column -> unit), ``software_version``."""
    units = {c: column_unit(c) for c in table.columns if column_unit(c)}
    return {
        "units": json.dumps(units, sort_keys=True),
        "software_version": __version__,
        "description": "sins-calibration-pipeline fleet table: one row per unit-session; "
                       "body axes X right, Y forward, Z up",
    }


def read_fleet(path: Path) -> pl.DataFrame:
    """An existing fleet table, or PipelineError naming the file when it is not one."""
    path = Path(path)
    if path.is_dir():
        raise PipelineError(f"{path}: is a directory; expected a fleet table (.parquet)")
    try:
        table = pl.read_parquet(path)
    except FileNotFoundError:
        raise PipelineError(f"{path}: no such fleet table") from None
    except (OSError, pl.exceptions.PolarsError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise PipelineError(f"{path}: not a readable Parquet fleet table ({first})") from None
    missing = [c for c in ("sha256", "status", "serial") if c not in table.columns]
    if missing:
        raise PipelineError(f"{path}: not a fleet table: no column {', '.join(missing)}")
    return _ordered(table)


def write_fleet(table: pl.DataFrame, path: Path, *, csv: Path | None = None) -> None:
    """Write the table atomically (temporary file + rename), with its metadata; optionally a
    CSV copy (start times as ISO 8601 UTC)."""
    if csv is not None:
        with atomic_output(csv) as tmp:
            table.write_csv(tmp)
    with atomic_output(Path(path)) as tmp:
        table.write_parquet(tmp, metadata=parquet_metadata(table))
