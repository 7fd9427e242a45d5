"""The ``ingest`` metadata record: what the ingest stage counted, and the software that did.

Keys: the counters of :class:`pipeline.core.vocabulary.IngestCounter` (decimal integers, in that
order) and ``software_version``.
"""

from __future__ import annotations

from collections.abc import Mapping

from pipeline.archive.metadata.fields import RecordFields
from pipeline.core.errors import ArchiveError
from pipeline.core.vocabulary import FAULT_COUNTERS, INGEST_RECORD, IngestCounter

SOFTWARE_VERSION_KEY = "software_version"
#: The counters a report lists as faults: the fleet table's and their sum ``faults``.
REPORTED_FAULTS: tuple[str, ...] = (*(str(c) for c in FAULT_COUNTERS), str(IngestCounter.FAULTS))


def ingest_record(counters: Mapping[str, int], software_version: str) -> dict[str, str]:
    """The record's string map: each counter as a decimal integer, then the version."""
    out = {str(k): str(v) for k, v in counters.items()}
    out[SOFTWARE_VERSION_KEY] = software_version
    return out


def ingest_counts(record: Mapping[str, str], archive: str = "archive") -> dict[str, int]:
    """The counters of :data:`REPORTED_FAULTS` the record holds as integers (a malformed one
    is left out: a report says it is not available)."""
    f = RecordFields(record, INGEST_RECORD, archive)
    out: dict[str, int] = {}
    for key in REPORTED_FAULTS:
        if key in record:
            try:
                out[key] = f.integer(key)
            except ArchiveError:
                continue
    return out


def ingest_counters(record: Mapping[str, str]) -> dict[str, int]:
    """Every counter of :class:`~pipeline.core.vocabulary.IngestCounter` the record holds as an
    integer, in the record's order (a malformed one is left out)."""
    counters = set(IngestCounter)
    out: dict[str, int] = {}
    for key, value in record.items():
        if key in counters:
            try:
                out[key] = int(value)
            except ValueError:
                continue
    return out
