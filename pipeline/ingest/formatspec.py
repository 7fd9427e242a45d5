"""A format file (``--format-spec UNIT.toml``): how to read a unit's own dump.

The file is TOML with one table: ``[binary]`` (fixed-length frames, read by the engine of
:mod:`pipeline.ingest.binary` through a :class:`~pipeline.ingest.binaryspec.FrameLayout`) or
``[text]`` (columns, read by :func:`pipeline.ingest.textspec.open_text_spec`). This
module reads the file, checks the keys common to both tables (``frame``: the source's body
axes, :func:`pipeline.ingest.frames.parse_frame`; ``rate_hz``: the nominal rate), hands the
table to its reader, and gives the stage a :class:`SpecSamples`: the samples, and the
``source`` metadata record (format, the format file's name and sha256, the axis map) with the
format file attached beside the dump. Keys and an example: docs/formats.md §7.

Every mistake in the file is one :class:`~pipeline.core.errors.DumpFormatError` line naming
the file, the table, the key and what was expected.
"""

from __future__ import annotations

import hashlib
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.errors import DumpFormatError, PipelineError
from pipeline.core.model import Diagnostics, ImuRecord
from pipeline.core.session import Session
from pipeline.core.vocabulary import DumpForm
from pipeline.ingest.binary import BLOCK_BYTES, BLOCK_FRAMES
from pipeline.ingest.binaryspec import FrameLayout, parse_binary_table
from pipeline.ingest.dump import BinarySamples, DumpSamples
from pipeline.ingest.frames import AxisMap, parse_frame
from pipeline.ingest.textspec import open_text_spec
from pipeline.ingest.timestamps import TimedSamples

#: The tables a format file may hold, one of them.
TABLES = ("binary", "text")
#: Media type of the attached format file.
SPEC_MEDIA_TYPE = "application/toml"


@dataclass(frozen=True)
class FormatSpec:
    """A format file read and checked.

    Attributes:
        path: the file.
        sha256: its sha256 (hex), for the ``source`` record.
        table_name: ``binary`` or ``text``.
        table: the table as read (its own reader checks the keys beyond the common ones).
        axes: the source's body axes (``frame``; rfu when absent) and the map into RFU.
        rate_hz: ``rate_hz`` [Hz], or None.
        layout: the frame layout of a ``[binary]`` table (None for ``[text]``).
    """

    path: Path
    sha256: str
    table_name: str
    table: Mapping[str, Any]
    axes: AxisMap
    rate_hz: float | None
    layout: FrameLayout | None


def load_format_spec(path: Path, *, frame: str | None = None) -> FormatSpec:
    """Read and check the format file ``path``.

    Args:
        path: the TOML format file.
        frame: ``--frame`` as given, which wins over the file's ``frame``; None: the file's.

    Raises:
        PipelineError: the file cannot be read; DumpFormatError: not TOML, not one table of
            :data:`TABLES`, a bad ``frame`` or ``rate_hz``, a bad ``[binary]`` key.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise PipelineError(f"{path}: is a directory, expected a format file (TOML)") from None
    except OSError as exc:
        raise PipelineError(f"--format-spec {path}: cannot read: {exc.strerror}") from None
    name = path.name
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise DumpFormatError(f"{name}: byte {exc.start}: not UTF-8 text (expected a TOML "
                              "format file)") from None
    except tomllib.TOMLDecodeError as exc:
        raise DumpFormatError(f"{name}: not TOML: {exc}") from None
    tables = [t for t in TABLES if t in doc]
    other = sorted(set(doc) - set(TABLES))
    if other:
        raise DumpFormatError(f"{name}: {other[0]}: expected only a [binary] or a [text] table")
    if len(tables) != 1:
        raise DumpFormatError(f"{name}: expected one table, [binary] or [text], got "
                              f"{len(tables)}")
    table_name = tables[0]
    table = doc[table_name]
    if not isinstance(table, Mapping):
        raise DumpFormatError(f"{name}: {table_name}: expected a table [{table_name}]")
    rate_hz = _rate_hz(name, table_name, table.get("rate_hz"))
    given = frame if frame is not None else table.get("frame", "rfu")
    if not isinstance(given, str):
        raise DumpFormatError(f"{name}: [{table_name}] frame: expected rfu, flu, frd or a map "
                              f"such as y,-x,z, got {given!r}")
    option = "--frame" if frame is not None else f"{name}: [{table_name}] frame:"
    axes = parse_frame(given, option=option)
    layout = (parse_binary_table(table, path, rate_hz=rate_hz, axes=axes)
              if table_name == "binary" else None)
    return FormatSpec(path, hashlib.sha256(data).hexdigest(), table_name, table, axes,
                      rate_hz, layout)


def _rate_hz(name: str, table: str, value: Any) -> float | None:
    if value is None:
        return None
    if (isinstance(value, bool) or not isinstance(value, int | float)
            or not 0 < value < float("inf")):
        raise DumpFormatError(f"{name}: [{table}] rate_hz: expected a positive number [Hz], "
                              f"got {value!r}")
    return float(value)


class SpecSamples(TimedSamples):
    """A dump read as its format file says: the reader's samples, plus the ``source`` record
    and the attachments (the dump and the format file)."""

    def __init__(self, inner: DumpSamples, dump: Path, spec: FormatSpec, attach: bool) -> None:
        self.inner = inner
        self.path = Path(dump)
        self.spec = spec
        self.attach = attach
        self.form: DumpForm = inner.form
        self.header: Session = inner.header
        self.sha256 = inner.sha256

    @property
    def timing(self) -> DumpSamples:
        return self.inner

    def blocks(self) -> Iterator[ImuRecord]:
        return self.inner.blocks()

    def diagnostics(self) -> Diagnostics:
        return self.inner.diagnostics()

    def fault_times_s(self) -> np.ndarray:
        return self.inner.fault_times_s()

    def close(self) -> None:
        self.inner.close()

    def source_record(self) -> dict[str, str]:
        """The ``source`` metadata record: format, dump name and sha256, the format file's
        name and sha256, the source's frame and its axis map, whether attached."""
        spec = self.spec
        inner = getattr(self.inner, "source_record", None)  # the [text] reader's: its units
        rec = {
            **(inner() if inner is not None else {}),
            "format": str(self.form),
            "name": self.path.name,
            "sha256": self.sha256,
            "format_spec": spec.path.name,
            "format_spec_sha256": spec.sha256,
            "frame": spec.axes.frame,
            "axes": spec.axes.axes,
            "attached": "true" if self.attach else "false",
        }
        if spec.layout is not None:
            lay = spec.layout
            rec["frame_bytes"] = str(lay.frame_bytes)
            rec["sync"] = lay.sync_text
            rec["checksum"] = lay.checksum.kind
        return rec

    def attachments(self) -> list[tuple[str, Path, str]]:
        """(name, path, media type) of the dump and, beside it, the format file."""
        if not self.attach:
            return []
        spec_name = self.spec.path.name
        if spec_name == self.path.name:
            spec_name = f"format-spec/{spec_name}"
        return [(self.path.name, self.path, "application/octet-stream"),
                (spec_name, self.spec.path, SPEC_MEDIA_TYPE)]


def open_spec_dump(dump: Path, spec: FormatSpec, options: Any = None, *, attach: bool = True,
                   block_bytes: int = BLOCK_BYTES, block_frames: int = BLOCK_FRAMES
                   ) -> SpecSamples:
    """Decode the dump ``dump`` as ``spec`` says (pass 1 of the binary engine).

    ``options``: the source options, handed to the ``[text]`` reader.

    Raises:
        PipelineError: unreadable dump, a ``[text]`` table in a build without its reader;
            DumpFormatError for a bad dump.
    """
    dump = Path(dump)
    if spec.layout is not None:
        try:
            inner: DumpSamples = BinarySamples(dump, block_bytes=block_bytes,
                                               block_frames=block_frames, layout=spec.layout)
        except OSError as exc:
            raise PipelineError(f"{dump}: cannot read: {exc.strerror}") from None
        return SpecSamples(inner, dump, spec, attach)
    inner = open_text_spec(spec.table, dump, spec.path, options, block_samples=block_frames)
    return SpecSamples(inner, dump, spec, attach)
