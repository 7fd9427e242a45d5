"""Reader of the vendor software's text export (docs/formats.md §2) with polars.

Layout: leading ``# key: value`` metadata lines, one header row (always present), then one line
per sample. The separator is ``;`` or ``,`` (one per file, taken from the header row); with
``;`` the decimal mark may be ``,``. Sensor columns are mean rates over each interval (gyro
deg/s, accelerometer m/s^2, body RFU); this reader turns them into increments
(rate x period, rad and m/s). Unknown columns are kept in ``ImuRecord.extra``.

Every error names the file, the 1-based line of the file and the column.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import polars as pl

from pipeline.dumpformat import TEXT_COLUMNS
from pipeline.errors import DumpFormatError
from pipeline.model import Diagnostics, Fault, ImuRecord, Session
from pipeline.vocabulary import STATUS_ALL_VALID, FaultKind

#: Columns a text export must have; ``temp_c`` is optional (NaN when absent).
REQUIRED_COLUMNS = TEXT_COLUMNS[:7]
OPTIONAL_COLUMNS = TEXT_COLUMNS[7:]

#: Header keys -> (Session field, parser).
_META_FLOAT = {
    "rate_hz": "rate_hz",
    "latitude_deg": "latitude_deg",
    "longitude_deg": "longitude_deg",
    "height_m": "height_m",
    "heading_deg": "heading_ref_deg",
}
_META_STR = {"unit": "unit", "serial": "serial", "start_utc": "start_utc"}


def _parse_number(text: str) -> float:
    return float(text.strip().replace(",", "."))


def read_header(lines: list[str], name: str) -> tuple[Session, int]:
    """Parse the ``#`` metadata lines; returns (session, index of the header row in ``lines``)."""
    values: dict[str, Any] = {}  # a float or a str per Session field, as its annotation says
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        line = lines[i]
        if line.startswith("#"):
            body = line[1:].strip()
            if body:
                if ":" not in body:
                    raise DumpFormatError(
                        f"{name}: line {i + 1}: metadata line {line.strip()!r}: expected "
                        "'# key: value'"
                    )
                key, _, value = body.partition(":")
                key, value = key.strip().lower(), value.strip()
                if key in _META_FLOAT:
                    try:
                        values[_META_FLOAT[key]] = _parse_number(value)
                    except ValueError:
                        raise DumpFormatError(
                            f"{name}: line {i + 1}: metadata {key}: expected a number, "
                            f"got {value!r}"
                        ) from None
                elif key in _META_STR and value:
                    values[_META_STR[key]] = value
        i += 1
    if i >= len(lines):
        raise DumpFormatError(
            f"{name}: no header row (expected a line naming the columns, e.g. "
            f"{';'.join(REQUIRED_COLUMNS)})"
        )
    return Session(**values), i


def decode_text(raw: bytes, *, name: str = "dump") -> tuple[ImuRecord, Diagnostics, Session]:
    """Decode a vendor text export into (ImuRecord, Diagnostics, Session from its header).

    ``time_s`` must increase strictly; the period is 1 / ``rate_hz`` of the header, else the
    median time step. Sequence numbers are 0..N-1 advanced over gaps in time; a gap in time is
    a ``gap`` fault (with its line), a step that is not a whole number of periods a
    ``time_jump``.

    Raises:
        DumpFormatError: bad encoding, missing required column, wrong field count, a bad
            number, a non-monotonic time column; the message names line and column.
    """
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise DumpFormatError(
            f"{name}: line {line}: byte {exc.start}: not UTF-8 text (expected the vendor text "
            "export)"
        ) from None
    lines = text.split("\n")
    session, h = read_header(lines, name)
    header_line = lines[h].strip("\r").strip()
    sep = ";" if ";" in header_line else ","
    columns = [c.strip() for c in header_line.split(sep)]
    missing = [c for c in REQUIRED_COLUMNS if c not in columns]
    if missing:
        raise DumpFormatError(
            f"{name}: line {h + 1}: header row lacks column(s) {', '.join(missing)} "
            f"(expected {sep.join(REQUIRED_COLUMNS)}[{sep}temp_c]; found {sep.join(columns)})"
        )
    dupes = sorted({c for c in columns if columns.count(c) > 1})
    if dupes:
        raise DumpFormatError(f"{name}: line {h + 1}: duplicate column(s) {', '.join(dupes)}")

    body = pl.Series("line", lines[h + 1 :], dtype=pl.String).str.strip_chars_end("\r")
    line_no = np.arange(h + 2, h + 2 + len(body))
    nonblank = (body.str.strip_chars().str.len_chars() > 0).to_numpy()
    body = body.filter(pl.Series(nonblank))
    line_no = line_no[nonblank]
    if len(body) == 0:
        raise DumpFormatError(f"{name}: no data lines after the header row (line {h + 1})")

    fields = body.str.split(sep)
    n_fields = fields.list.len().to_numpy()
    bad = np.flatnonzero(n_fields != len(columns))
    if bad.size:
        k = int(bad[0])
        got = int(n_fields[k])
        col = columns[got] if got < len(columns) else f"after {columns[-1]}"
        raise DumpFormatError(
            f"{name}: line {int(line_no[k])}: expected {len(columns)} fields separated by "
            f"{sep!r}, got {got} (column {col})"
        )

    numeric: dict[str, np.ndarray] = {}
    extra: dict[str, np.ndarray] = {}
    for j, col in enumerate(columns):
        raw_col = fields.list.get(j).str.strip_chars()
        txt = raw_col.str.replace_all(",", ".", literal=True) if sep == ";" else raw_col
        vals = txt.cast(pl.Float64, strict=False)
        failed = vals.is_null().to_numpy()
        if col in REQUIRED_COLUMNS or col in OPTIONAL_COLUMNS:
            arr = vals.to_numpy().astype(np.float64)
            bad_mask = failed | (~np.isfinite(arr) if col in REQUIRED_COLUMNS else failed)
            if bad_mask.any():
                k = int(np.flatnonzero(bad_mask)[0])
                raise DumpFormatError(
                    f"{name}: line {int(line_no[k])}: column {col}: expected a number, "
                    f"got {raw_col[k]!r}"
                )
            numeric[col] = arr
        elif (failed & (raw_col.str.len_chars() > 0).to_numpy()).any():
            extra[col] = raw_col.to_numpy()  # not numeric: kept as text
        else:
            extra[col] = vals.fill_null(np.nan).to_numpy().astype(np.float64)

    t = numeric["time_s"]
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0]) + 1
        raise DumpFormatError(
            f"{name}: line {int(line_no[k])}: column time_s: expected a time after "
            f"{float(t[k - 1])!r} s (line {int(line_no[k - 1])}), got {float(t[k])!r} s "
            "(not increasing)"
        )
    if session.rate_hz is not None:
        if not session.rate_hz > 0:
            raise DumpFormatError(f"{name}: metadata rate_hz: expected > 0, got {session.rate_hz}")
        period = 1.0 / session.rate_hz
    elif dt.size:
        period = float(np.median(dt))
        session.rate_hz = 1.0 / period
    else:
        raise DumpFormatError(f"{name}: one sample and no '# rate_hz:' header: unknown period")

    diag = Diagnostics()
    steps = dt / period
    whole = np.rint(steps).astype(np.int64)
    sequence = np.concatenate([[0], np.cumsum(whole)]).astype(np.int64)
    for k in np.flatnonzero(whole > 1).tolist():
        first, last = int(sequence[k]) + 1, int(sequence[k + 1]) - 1
        line = int(line_no[k + 1])
        count = last - first + 1
        diag.gaps += 1
        diag.samples_missing += count
        diag.faults.append(Fault(
            FaultKind.GAP,
            f"line {line}: {count} sample(s) missing before time {float(t[k + 1])!r} s",
            line=line, seq_first=first, seq_last=last, count=count))
    for k in np.flatnonzero((np.abs(steps - whole) > 0.25) | (whole < 1)).tolist():
        line = int(line_no[k + 1])
        diag.faults.append(Fault(
            FaultKind.TIME_JUMP,
            f"line {line}: time step {float(dt[k])!r} s is not a whole number of "
            f"periods ({period!r} s)",
            line=line, seq_first=int(sequence[k]), seq_last=int(sequence[k + 1])))
    diag.faults.sort(key=lambda f: f.line or 0)

    n = len(t)
    diag.frames_read = n
    diag.frames_valid = n
    gyro = np.column_stack([numeric[f"gyro_{a}_dps"] for a in "xyz"])
    acc = np.column_stack([numeric[f"acc_{a}_mps2"] for a in "xyz"])
    record = ImuRecord(
        time_s=t,
        dtheta_rad=np.deg2rad(gyro) * period,
        dv_mps=acc * period,
        period_s=period,
        temperature_c=numeric.get("temp_c", np.full(n, np.nan)),
        status=np.full(n, STATUS_ALL_VALID, dtype=np.uint16),
        sequence=sequence,
        extra=extra,
    )
    return record, diag, session
