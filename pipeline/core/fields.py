"""What a configuration field tells its users: help text, unit, accepted range, option group.

A stage's configuration dataclass (the simulator's ``SimConfig`` and ``FaultSpec``) carries
these in each field's ``metadata``, so its command-line options are built from the fields
(:mod:`pipeline.cli.options`) and each option is written once, beside the field it sets.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

#: The key of a field's :class:`FieldDoc` in ``dataclasses.field(metadata=...)``.
DOC_KEY = "doc"


@dataclass(frozen=True)
class FieldDoc:
    """The documentation and bounds of one configuration field.

    Attributes:
        help: The sentence the user reads (``--help``), with the unit where it helps.
        unit: The field's unit as the user writes it ("deg", "micro-g"; "" for none).
        panel: The group the option is listed in.
        lo, hi: Bounds of a number (None: unbounded); ``lo_open``/``hi_open`` exclude them.
        names: For a field of several numbers, their names as typed ("X,Y,Z").
        flag: The option's name when it is not the field's ("fault_seed" for a seed).
    """

    help: str
    unit: str = ""
    panel: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    names: str = ""
    flag: str = ""

    def range_text(self) -> str:
        """The accepted range as the user reads it: "(0, inf) Hz", "[-90, 90] deg"."""
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        return f"{left}{lo}, {hi}{right}{' ' + self.unit if self.unit else ''}"

    def admits(self, value: float) -> bool:
        """Whether ``value`` is a finite number within the bounds."""
        if not math.isfinite(value):
            return False
        below = self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo)
        above = self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi)
        return not (below or above)


def documented(default: Any, help: str, unit: str = "", **bounds: Any) -> Any:
    """A dataclass field with ``default`` and its :class:`FieldDoc` (``bounds``: the other
    FieldDoc attributes). Typed Any, as ``dataclasses.field`` is, so it stands for the default."""
    return dataclasses.field(default=default,
                             metadata={DOC_KEY: FieldDoc(help=help, unit=unit, **bounds)})


def field_doc(field: dataclasses.Field[Any]) -> FieldDoc | None:
    """The field's :class:`FieldDoc`, or None for an undocumented field."""
    doc = field.metadata.get(DOC_KEY)
    return doc if isinstance(doc, FieldDoc) else None
