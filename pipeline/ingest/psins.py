"""Reader of the PSINS compact text IMU file (``*.imu``; docs/formats.md §3).

Layout: ``%`` comment lines (and blank lines), then three header rows of six numbers,

1. ``pitch0 roll0 yaw0 [deg]  VE0 VN0 VU0 [m/s]`` (initial attitude, "maybe inaccurate");
2. ``lat0 lon0 [deg]  h0 [m]  t0 [s]  sampling interval [ms]  g [m/s^2]``;
3. ``gf_x gf_y gf_z [arcsec]  af_x af_y af_z [ug*s]`` (scale factors of the counts);

then one row per sample of six integer increments ``gx gy gz ax ay az`` (body X right,
Y forward, Z up, as ours). Sample k (1-based) ends at t0 + k * interval. PSINS yaw is positive
counter-clockwise from north, so the reference heading (clockwise) is ``-yaw0 mod 360``.
Counts -> SI: gyro count * gf arcsec -> rad; accel count * af * 1e-6 * g -> m/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator

import numpy as np

from pipeline.core.errors import DumpFormatError
from pipeline.core.model import Diagnostics, ImuRecord
from pipeline.core.session import Session
from pipeline.core.units import G_PER_UG, RAD_PER_ARCSEC
from pipeline.core.vocabulary import STATUS_ALL_VALID
from pipeline.ingest.text import line_blocks

HEADER_ROWS = (
    "pitch0 roll0 yaw0 VE0 VN0 VU0",
    "lat0 lon0 h0 t0 interval_ms g",
    "gf_x gf_y gf_z af_x af_y af_z",
)
DATA_COLUMNS = ("gx", "gy", "gz", "ax", "ay", "az")


def _header_row(line: str, line_no: int, what: str, name: str) -> list[float]:
    parts = line.split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise DumpFormatError(
            f"{name}: line {line_no}: PSINS header row: expected six numbers [{what}], "
            f"got {line.strip()!r}"
        )
    return values


def _decode_ascii(part: bytes, *, first: bool, base: int, line0: int, name: str) -> list[str]:
    try:
        return part.decode("ascii").split("\n")
    except UnicodeDecodeError as exc:
        raise DumpFormatError(
            f"{name}: byte {base + exc.start}: not ASCII (expected a PSINS .imu file)"
        ) from None


class PsinsFile:
    """A PSINS text IMU file read block by block of lines (memory: one block).

    ``chunks`` gives the file's bytes in order each time it is called. The comments and the
    three header rows are read at construction (as far as the first data row);
    :meth:`blocks` yields the samples. With several mistakes in a file, the first block's is
    reported.
    """

    def __init__(self, chunks: Callable[[], Iterable[bytes]], *, name: str = "dump") -> None:
        self.name = name
        self._chunks = chunks
        lines: list[str] = []
        i = 0
        for block, _l0 in line_blocks(chunks(), name, _decode_ascii):
            lines += block
            i = 0
            while i < len(lines) and (lines[i].lstrip().startswith("%") or not lines[i].strip()):
                i += 1
            if len(lines) - i >= 3 and any(ln.strip() for ln in lines[i + 3 :]):
                break
        if len(lines) - i < 3 or not any(ln.strip() for ln in lines[i + 3 :]):
            raise DumpFormatError(
                f"{name}: PSINS file: expected three header rows and data rows after the '%' "
                f"comments (line {i + 1} onward)"
            )
        att, pos, scale = (
            _header_row(lines[i + r], i + r + 1, HEADER_ROWS[r], name) for r in range(3)
        )
        lat_deg, lon_deg, height_m, t0_s, interval_ms, g_mps2 = pos
        if not interval_ms > 0:
            raise DumpFormatError(
                f"{name}: line {i + 2}: sampling interval: expected > 0 ms, got {interval_ms!r}"
            )
        if not 9.7 < g_mps2 < 9.9:
            raise DumpFormatError(f"{name}: line {i + 2}: g: expected about 9.78 m/s^2, got "
                                  f"{g_mps2!r}")
        self.period_s = interval_ms * 1e-3
        self._t0_s = t0_s
        self._gf = np.asarray(scale[:3]) * RAD_PER_ARCSEC
        self._af = np.asarray(scale[3:]) * G_PER_UG * g_mps2
        self._first_line = i + 4  # 1-based number of the first data line
        self.session = Session(
            latitude_deg=lat_deg,
            longitude_deg=lon_deg,
            height_m=height_m,
            heading_ref_deg=float((-att[2]) % 360.0),
            rate_hz=1.0 / self.period_s,
        )
        self.diag = Diagnostics()
        self.n_samples = 0

    def blocks(self) -> Iterator[ImuRecord]:
        """The samples, block by block."""
        n = 0
        for lines, l0 in line_blocks(self._chunks(), self.name, _decode_ascii):
            if l0 + len(lines) <= self._first_line:
                continue
            skip = max(0, self._first_line - l0)
            counts = self._counts(lines[skip:], l0 + skip)
            m = counts.shape[0]
            if m == 0:
                continue
            k = np.arange(n + 1, n + m + 1)
            yield ImuRecord(
                time_s=self._t0_s + k * self.period_s,
                dtheta_rad=counts[:, :3] * self._gf,
                dv_mps=counts[:, 3:] * self._af,
                period_s=self.period_s,
                temperature_c=np.full(m, np.nan),
                status=np.full(m, STATUS_ALL_VALID, dtype=np.uint16),
                sequence=k - 1,
            )
            n += m
        self.n_samples = n
        self.diag.frames_read = self.diag.frames_valid = n

    def _counts(self, lines: list[str], line0: int) -> np.ndarray:
        """(M, 6) int64 counts of the non-blank data lines ``lines`` (numbered from ``line0``)."""
        name = self.name
        import polars as pl  # here, not at import: a binary dump never needs it (22 MB, 0.3 s)

        body = pl.Series("line", lines, dtype=pl.String).str.strip_chars()
        line_no = np.arange(line0, line0 + len(body))
        nonblank = (body.str.len_chars() > 0).to_numpy()
        body = body.filter(pl.Series(nonblank))
        line_no = line_no[nonblank]
        fields = body.str.replace_all(r"\s+", " ").str.split(" ")
        n_fields = fields.list.len().to_numpy()
        bad = np.flatnonzero(n_fields != 6)
        if bad.size:
            k = int(bad[0])
            raise DumpFormatError(
                f"{name}: line {int(line_no[k])}: expected six integers "
                f"{' '.join(DATA_COLUMNS)}, got {int(n_fields[k])} field(s)"
            )
        counts = np.empty((len(body), 6), dtype=np.int64)
        for j, col in enumerate(DATA_COLUMNS):
            txt = fields.list.get(j)
            vals = txt.cast(pl.Int64, strict=False)
            failed = vals.is_null().to_numpy()
            if failed.any():
                k = int(np.flatnonzero(failed)[0])
                raise DumpFormatError(
                    f"{name}: line {int(line_no[k])}: column {col}: expected an integer count, "
                    f"got {txt[k]!r}"
                )
            counts[:, j] = vals.to_numpy()
        return counts


def decode_psins(raw: bytes, *, name: str = "dump") -> tuple[ImuRecord, Diagnostics, Session]:
    """Decode a PSINS text IMU file into (ImuRecord, Diagnostics, Session from its header):
    :class:`PsinsFile` over one block.

    Raises:
        DumpFormatError: missing header rows, a bad header value, a data row without six
            integers (the message names the 1-based line and column).
    """
    psins = PsinsFile(lambda: [raw], name=name)
    parts = list(psins.blocks())
    record = ImuRecord.concat(parts, psins.period_s)
    return record, psins.diag, psins.session
