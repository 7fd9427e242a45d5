"""Reader of the vendor software's text export (docs/formats.md §2) with polars, block by block.

Layout: leading ``# key: value`` metadata lines, one header row (always present), then one line
per sample. The separator is ``;`` or ``,`` (one per file, taken from the header row); with
``;`` the decimal mark may be ``,``. Sensor columns are mean rates over each interval (gyro
deg/s, accelerometer m/s^2, body RFU); this reader turns them into increments
(rate x period, rad and m/s). Unknown columns are kept in ``ImuRecord.extra``.

Every error names the file, the 1-based line of the file and the column.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np

from pipeline.core.errors import DumpFormatError
from pipeline.core.model import Diagnostics, Fault, ImuRecord
from pipeline.core.session import Session
from pipeline.core.vocabulary import STATUS_ALL_VALID, FaultKind
from pipeline.ingest.binary import mean_near_median
from pipeline.ingest.dumpformat import TEXT_COLUMNS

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


def _decode(part: bytes, *, first: bool, base: int, line0: int, name: str) -> list[str]:
    """Lines of one block of whole lines (``base``: its byte offset, ``line0``: the number of
    its first line); the first block may start with a UTF-8 byte-order mark."""
    try:
        return part.decode("utf-8-sig" if first else "utf-8").split("\n")
    except UnicodeDecodeError as exc:
        line = line0 + part.count(b"\n", 0, exc.start)
        raise DumpFormatError(
            f"{name}: line {line}: byte {base + exc.start}: not UTF-8 text (expected the vendor "
            "text export)"
        ) from None


def line_blocks(chunks: Iterable[bytes], name: str, decode: Callable[..., list[str]] | None = None
                ) -> Iterator[tuple[list[str], int]]:
    """The file's lines in blocks of whole lines: (lines, 1-based number of the first). The
    last block holds the text after the last newline too, so one chunk gives one block.
    ``decode(part, first=, base=, line0=, name=)`` turns a block's bytes into its lines (UTF-8
    by default, naming the line and byte of a bad one)."""
    decode = decode or _decode
    carry = b""
    base = 0
    line0 = 1
    first = True
    pending: tuple[list[str], int] | None = None
    for chunk in chunks:
        data = carry + chunk if carry else bytes(chunk)
        cut = data.rfind(b"\n")
        if cut < 0:
            carry = data
            continue
        part, carry = data[: cut + 1], data[cut + 1 :]
        if pending is not None:
            yield pending
        pending = (decode(part, first=first, base=base, line0=line0, name=name)[:-1], line0)
        first = False
        line0 += part.count(b"\n")
        base += len(part)
    rest = decode(carry, first=first, base=base, line0=line0, name=name)
    if pending is None:
        yield rest, line0
    else:
        yield pending[0] + rest, pending[1]


def _columns(header_line: str, line_no: int, name: str) -> tuple[list[str], str]:
    header_line = header_line.strip("\r").strip()
    sep = ";" if ";" in header_line else ","
    columns = [c.strip() for c in header_line.split(sep)]
    missing = [c for c in REQUIRED_COLUMNS if c not in columns]
    if missing:
        raise DumpFormatError(
            f"{name}: line {line_no}: header row lacks column(s) {', '.join(missing)} "
            f"(expected {sep.join(REQUIRED_COLUMNS)}[{sep}temp_c]; found {sep.join(columns)})"
        )
    dupes = sorted({c for c in columns if columns.count(c) > 1})
    if dupes:
        raise DumpFormatError(f"{name}: line {line_no}: duplicate column(s) {', '.join(dupes)}")
    return columns, sep


def _parse_body(lines: list[str], line0: int, columns: list[str], sep: str, name: str
                ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray] | None:
    """Numeric and extra columns of the data lines ``lines`` (numbered from ``line0``), and
    the numbers of the non-blank ones; None when every line is blank."""
    import polars as pl  # here, not at import: a binary dump never needs it (22 MB, 0.3 s)

    body = pl.Series("line", lines, dtype=pl.String).str.strip_chars_end("\r")
    line_no = np.arange(line0, line0 + len(body))
    nonblank = (body.str.strip_chars().str.len_chars() > 0).to_numpy()
    body = body.filter(pl.Series(nonblank))
    line_no = line_no[nonblank]
    if len(body) == 0:
        return None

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
    return numeric, extra, line_no


class TextExport:
    """A vendor text export read block by block (memory: one block of lines).

    ``chunks`` gives the file's bytes in order each time it is called. The header is read at
    construction; without a ``# rate_hz:`` line a first pass over the body finds the period
    (the mean time step within a quarter period of the median step). :meth:`blocks` then reads
    the body again and yields the samples.
    With several mistakes in a file, the first block's is reported (whole, the field counts are
    checked before the numbers).
    """

    def __init__(self, chunks: Callable[[], Iterable[bytes]], *, name: str = "dump") -> None:
        self.name = name
        self._chunks = chunks
        head: list[str] = []
        line0 = 1
        self._body_line = 0
        for lines, l0 in line_blocks(chunks(), name):
            if not head:
                line0 = l0
            head += lines
            i = 0
            while i < len(head) and (head[i].startswith("#") or not head[i].strip()):
                i += 1
            if i < len(head):
                break
        session, h = read_header(head, name)
        self.session = session
        self.columns, self.sep = _columns(head[h], line0 + h, name)
        self._header_line = line0 + h
        self._body_line = line0 + h + 1
        self.n_samples = 0
        if session.rate_hz is not None:
            if not session.rate_hz > 0:
                raise DumpFormatError(f"{name}: metadata rate_hz: expected > 0, got "
                                      f"{session.rate_hz}")
            self.period_s = 1.0 / session.rate_hz
        else:
            steps: Counter = Counter()
            for dt, _line_no, _cols in self._bodies():
                v, c = np.unique(dt, return_counts=True)
                steps.update(dict(zip(v.tolist(), c.tolist(), strict=True)))
            if not steps:
                raise DumpFormatError(f"{name}: one sample and no '# rate_hz:' header: unknown "
                                      "period")
            # The mean of the steps that are one period by this stage's own rule (within a
            # quarter period of it): exact for any rounding of the time column (at 75 Hz and
            # 6 decimals, 0.013333 and 0.013334 s), where the median alone is off by up
            # to half the column's resolution; gaps and time jumps stay out of it.
            self.period_s = mean_near_median(steps, relative=0.25)
            session.rate_hz = 1.0 / self.period_s
        self.diag = Diagnostics()
        self._faults: list[tuple[int, int, Fault, float]] = []  # line, rank, fault, stamp time

    def _bodies(self) -> Iterator[tuple[np.ndarray, np.ndarray, tuple]]:
        """(time steps into each line, line numbers, parsed block) per block of data lines;
        checks that time increases (across blocks too)."""
        prev: tuple[float, int] | None = None  # time and line of the last sample
        total = 0
        for lines, l0 in line_blocks(self._chunks(), self.name):
            end = l0 + len(lines)
            if end <= self._body_line:
                continue
            skip = max(0, self._body_line - l0)
            parsed = _parse_body(lines[skip:], l0 + skip, self.columns, self.sep, self.name)
            if parsed is None:
                continue
            numeric, _extra, line_no = parsed
            t = numeric["time_s"]
            t_all = t if prev is None else np.concatenate([[prev[0]], t])
            l_all = line_no if prev is None else np.concatenate([[prev[1]], line_no])
            dt = np.diff(t_all)
            if np.any(dt <= 0):
                k = int(np.flatnonzero(dt <= 0)[0]) + 1
                raise DumpFormatError(
                    f"{self.name}: line {int(l_all[k])}: column time_s: expected a time after "
                    f"{float(t_all[k - 1])!r} s (line {int(l_all[k - 1])}), got "
                    f"{float(t_all[k])!r} s (not increasing)"
                )
            prev = (float(t[-1]), int(line_no[-1]))
            total += t.size
            yield dt, line_no, parsed
        if total == 0:
            raise DumpFormatError(f"{self.name}: no data lines after the header row (line "
                                  f"{self._header_line})")

    def blocks(self) -> Iterator[ImuRecord]:
        """The samples, block by block; the findings are complete after the last."""
        period = self.period_s
        seq_last = -1  # the sequence number of the last sample (none yet)
        first_of_last = (0, 0.0)  # index and time of the first sample holding seq_last
        n = 0
        for dt, line_no, (numeric, extra, _ln) in self._bodies():
            t = numeric["time_s"]
            m = t.size
            first = seq_last < 0
            steps = dt / period
            whole = np.rint(steps).astype(np.int64)
            base = np.zeros(1, np.int64) if first else np.array([seq_last], np.int64)
            seq_all = np.concatenate([base, base[0] + np.cumsum(whole)]).astype(np.int64)
            seq = seq_all if first else seq_all[1:]
            # pair k joins sample k-1+first.. of this block: index of its earlier sample
            lead = 0 if first else 1
            for k in np.flatnonzero(whole > 1).tolist():
                s0, s1 = int(seq_all[k]) + 1, int(seq_all[k + 1]) - 1
                j = k + 1 - lead  # the later sample, in this block
                line = int(line_no[j])
                count = s1 - s0 + 1
                self.diag.gaps += 1
                self.diag.samples_missing += count
                self._faults.append((line, 0, Fault(
                    FaultKind.GAP,
                    f"line {line}: {count} sample(s) missing before time {float(t[j])!r} s",
                    line=line, seq_first=s0, seq_last=s1, count=count), float(t[j])))
            for k in np.flatnonzero((np.abs(steps - whole) > 0.25) | (whole < 1)).tolist():
                j = k + 1 - lead
                line = int(line_no[j])
                s = int(seq_all[k])
                # stamped at the first sample numbered s (several share it after zero steps)
                i_first = int(np.searchsorted(seq_all, s))
                if not first and i_first == 0:
                    stamp = first_of_last[1]
                else:
                    stamp = float(t[i_first - lead])
                self._faults.append((line, 1, Fault(
                    FaultKind.TIME_JUMP,
                    f"line {line}: time step {float(dt[k])!r} s is not a whole number of "
                    f"periods ({period!r} s)",
                    line=line, seq_first=s, seq_last=int(seq_all[k + 1])), stamp))
            if seq[-1] != seq_last:
                i = int(np.searchsorted(seq, seq[-1]))
                first_of_last = (n + i, float(t[i]))
            seq_last = int(seq[-1])
            n += m
            gyro = np.column_stack([numeric[f"gyro_{a}_dps"] for a in "xyz"])
            acc = np.column_stack([numeric[f"acc_{a}_mps2"] for a in "xyz"])
            yield ImuRecord(
                time_s=t,
                dtheta_rad=np.deg2rad(gyro) * period,
                dv_mps=acc * period,
                period_s=period,
                temperature_c=numeric.get("temp_c", np.full(m, np.nan)),
                status=np.full(m, STATUS_ALL_VALID, dtype=np.uint16),
                sequence=seq,
                extra=extra,
            )
        self.n_samples = n
        self.diag.frames_read = n
        self.diag.frames_valid = n
        self._faults.sort(key=lambda x: (x[0], x[1]))
        self.diag.faults = [f for _, _, f, _ in self._faults]

    def fault_times_s(self) -> np.ndarray:
        """Unit time [s] of the sample each finding is stamped at (after :meth:`blocks`)."""
        return np.array([stamp for *_, stamp in self._faults], dtype=np.float64)


def decode_text(raw: bytes, *, name: str = "dump") -> tuple[ImuRecord, Diagnostics, Session]:
    """Decode a vendor text export into (ImuRecord, Diagnostics, Session from its header).

    ``time_s`` must increase strictly; the period is 1 / ``rate_hz`` of the header, else the
    mean time step near the median (:class:`TextExport`). Sequence numbers are 0..N-1
    advanced over gaps in time; a gap in time is a ``gap`` fault (with its line), a step that
    is not a whole number of periods a ``time_jump``.

    Raises:
        DumpFormatError: bad encoding, missing required column, wrong field count, a bad
            number, a non-monotonic time column; the message names line and column.
    """
    export = TextExport(lambda: [raw], name=name)
    parts = list(export.blocks())
    record = ImuRecord.concat(parts, export.period_s)
    return record, export.diag, export.session
