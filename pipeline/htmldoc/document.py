"""The document model both renderers take: plain dataclasses of strings and PNG bytes.

A section holds blocks in order: :class:`KeyValues` (label, value pairs), :class:`Table`
(header row, body rows of :class:`Cell`), :class:`Paragraph`, :class:`Figure` (PNG bytes).
A cell's ``tone`` ("pass", "fail", "missing", "bound") is what both renderers colour; a number
the record does not give is a cell with tone "missing" and the text :data:`NOT_AVAILABLE`,
never NaN or a made-up value.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

Tone = Literal["", "pass", "fail", "missing", "bound", "note"]

#: What a report says for a number its archive does not hold.
NOT_AVAILABLE = "not available in this archive"


@dataclass(frozen=True)
class Cell:
    """One table cell: its text and how it is marked."""

    text: str
    tone: Tone = ""


def cell(value: str | Cell | None) -> Cell:
    """A Cell from a string (None: not available in this archive)."""
    if isinstance(value, Cell):
        return value
    if value is None:
        return Cell(NOT_AVAILABLE, "missing")
    return Cell(value)


@dataclass
class KeyValues:
    """Label, value pairs shown as a two-column list."""

    items: list[tuple[str, Cell]]


@dataclass
class Table:
    """A table: header labels, rows of cells, an optional caption under it."""

    header: list[str]
    rows: list[list[Cell]]
    caption: str = ""


@dataclass
class Paragraph:
    """Running text; ``tone`` marks a note or a missing item."""

    text: str
    tone: Tone = ""


@dataclass
class Figure:
    """A plot as PNG bytes with its caption; width_px the width it was drawn for."""

    png: bytes
    caption: str
    width_px: int = 900


Block = KeyValues | Table | Paragraph | Figure


@dataclass
class Section:
    """A numbered section of the report."""

    title: str
    blocks: list[Block] = field(default_factory=list)
    anchor: str = ""


@dataclass
class Document:
    """A whole report: title, subtitle, an optional verdict banner and the sections."""

    title: str
    subtitle: str
    sections: list[Section]
    verdict: Cell | None = None
    footer: str = ""
