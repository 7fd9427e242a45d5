"""How the metadata records write and read their values (records hold strings only).

Numbers are written as ``repr`` of a float (every digit, so a value read back equals the one
written), flags as ``"true"``/``"false"``. :class:`RecordFields` reads one record's keys with one
error for every record: an :class:`~pipeline.core.errors.ArchiveError` naming the archive, the
record and the key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from pipeline.core.errors import ArchiveError
from pipeline.core.vocabulary import AXIS_KEYS

TRUE = "true"
FALSE = "false"


def number_text(value: float) -> str:
    """A number as a record writes it: ``repr`` of the float."""
    return repr(float(value))


def flag_text(value: bool) -> str:
    """A flag as a record writes it: "true" or "false"."""
    return TRUE if value else FALSE


def axis_keys(pattern: str) -> tuple[str, str, str]:
    """``pattern`` (with ``{axis}``) for body X, Y, Z: ``"sigma_{axis}_dph"`` -> sigma_x_dph..."""
    x, y, z = (pattern.format(axis=a) for a in AXIS_KEYS)
    return x, y, z


@dataclass(frozen=True)
class RecordFields:
    """The keys of one metadata record, read with errors that say where.

    Attributes:
        record: The record's string map.
        name: The record's name (``gyro_bias.direct``).
        archive: The archive it came from (its path or name), for the errors.
    """

    record: Mapping[str, str]
    name: str
    archive: str = "archive"

    def where(self, key: str) -> str:
        """``<archive>: metadata record '<name>': key '<key>'``."""
        return f"{self.archive}: metadata record {self.name!r}: key {key!r}"

    def text(self, key: str) -> str:
        """The text of ``key``.

        Raises:
            ArchiveError: the record lacks the key.
        """
        try:
            return self.record[key]
        except KeyError:
            raise ArchiveError(f"{self.where(key)} missing") from None

    def number(self, key: str) -> float:
        """The finite number of ``key``.

        Raises:
            ArchiveError: the key is missing or its text is not a finite number.
        """
        text = self.text(key)
        try:
            value = float(text)
        except ValueError:
            raise ArchiveError(f"{self.where(key)}: expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise ArchiveError(f"{self.where(key)}: expected a finite number, got {text!r}")
        return value

    def real(self, key: str) -> float:
        """The number of ``key``, infinity allowed (a time constant of a gain that is 0, a
        window no noise budget reaches): not a number is refused.

        Raises:
            ArchiveError: the key is missing or its text is not a number.
        """
        text = self.text(key)
        try:
            value = float(text)
        except ValueError:
            raise ArchiveError(f"{self.where(key)}: expected a number, got {text!r}") from None
        if math.isnan(value):
            raise ArchiveError(f"{self.where(key)}: expected a number, got {text!r}")
        return value

    def number_or_none(self, key: str) -> float | None:
        """The finite number of ``key``, None when the key is missing or not a finite number
        (for a reader that says "not available" rather than refuse, the certificate)."""
        try:
            return self.number(key)
        except ArchiveError:
            return None

    def integer(self, key: str) -> int:
        """The integer of ``key``.

        Raises:
            ArchiveError: the key is missing or its text is not an integer.
        """
        text = self.text(key)
        try:
            return int(text)
        except ValueError:
            raise ArchiveError(f"{self.where(key)}: expected an integer, got {text!r}") from None

    def flag(self, key: str) -> bool:
        """The flag of ``key`` ("true"/"false").

        Raises:
            ArchiveError: the key is missing or holds another text.
        """
        text = self.text(key)
        if text not in (TRUE, FALSE):
            raise ArchiveError(f"{self.where(key)}: expected true or false, got {text!r}")
        return text == TRUE

    def triple(self, pattern: str) -> tuple[float, float, float]:
        """The numbers of ``pattern`` for body X, Y, Z (:func:`axis_keys`)."""
        x, y, z = (self.number(k) for k in axis_keys(pattern))
        return x, y, z
