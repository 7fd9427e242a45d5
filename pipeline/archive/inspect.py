"""What ``pipeline inspect`` shows of an archive: channels, time span, session, faults, records."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import TypedDict

from pipeline.archive.metadata.processing import SITE_KEYS, ProcessingView
from pipeline.archive.reader import ArchiveReader
from pipeline.core.units import S_PER_NS
from pipeline.core.vocabulary import (
    INGEST_LOG_TOPIC,
    PROCESSING_RECORD,
    SESSION_RECORD,
    SESSION_SOURCE_RECORD,
    SOURCE_RECORD,
)

_LAT, _HEADING, _HEADING_SIGMA, _HEIGHT, _LON = SITE_KEYS
#: Session facts the processing uses, as (processing record key, label, unit).
USED_FACTS = ((_LAT, "latitude", "deg"), (_HEADING, "heading_ref", "deg"),
              (_HEIGHT, "height", "m"), (_LON, "longitude", "deg"))


class ChannelSummary(TypedDict):
    schema: str
    count: int


class TimeSpan(TypedDict):
    first_ns: int
    last_ns: int
    span_s: float


class AttachmentSummary(TypedDict):
    name: str
    media_type: str
    size_bytes: int


class UsedFact(TypedDict):
    value: str
    source: str


class Inspection(TypedDict):
    """What :func:`inspect_archive` returns (JSON-ready)."""

    path: str
    channels: dict[str, ChannelSummary]
    time: TimeSpan
    session: dict[str, str]
    session_source: dict[str, str]
    source: dict[str, str]
    used: dict[str, UsedFact]
    faults: dict[str, int]
    metadata: list[str]
    attachments: list[AttachmentSummary]


def inspect_archive(path: Path | str) -> Inspection:
    """A JSON-ready summary of an archive of ours (ArchiveError for a damaged or foreign one).

    Keys: ``path``, ``channels`` (topic -> {schema, count}), ``time`` (first/last log time in
    ns and the span in s), ``session`` (the metadata record), ``faults`` (kind -> count from
    ``/ingest/log``, where ``function`` holds the kind), ``session_source`` (field -> where
    ingest took it from), ``source`` (a ROS bag's ``source`` record, else empty), ``used``
    (processed archives: the latitude, heading, height and longitude the processing used,
    each {value, source}), ``metadata`` (record names) and
    ``attachments`` (name, media type, size in bytes).
    """
    reader = ArchiveReader(path)
    # Only our archives are described: /imu/data must be there, of our type and encoding, in
    # time order (ArchiveError otherwise, one line from the CLI). Reading it costs ~0.5 s for a
    # 4250 s record.
    reader.read_imu()
    topics = reader.topics()
    first, last = reader.time_span_ns()
    faults: Counter[str] = Counter()
    if INGEST_LOG_TOPIC in topics and topics[INGEST_LOG_TOPIC].message_count:
        log = reader.read_topic(INGEST_LOG_TOPIC)
        faults.update(log["function"])
    metadata = reader.metadata_records()
    by_name = dict(metadata)
    processing = ProcessingView.of(by_name.get(PROCESSING_RECORD, {}))
    used: dict[str, UsedFact] = {}
    for key, _, _ in USED_FACTS:
        value, source = processing.text(key), processing.source(key)
        if value is not None:
            used[key] = {"value": value, "source": "not recorded" if source is None else source}
    return {
        "path": str(reader.path),
        "channels": {
            t: {"schema": i.schema_name, "count": i.message_count} for t, i in topics.items()
        },
        "time": {"first_ns": first, "last_ns": last, "span_s": (last - first) * S_PER_NS},
        "session": dict(next((d for n, d in metadata if n == SESSION_RECORD), {})),
        "session_source": dict(by_name.get(SESSION_SOURCE_RECORD, {})),
        "source": dict(by_name.get(SOURCE_RECORD, {})),
        "used": used,
        "faults": dict(sorted(faults.items())),
        "metadata": [name for name, _ in metadata],
        "attachments": [
            {"name": a.name, "media_type": a.media_type, "size_bytes": len(a.data)}
            for a in reader.attachments()
        ],
    }


def format_inspection(info: Inspection) -> str:
    """The summary of :func:`inspect_archive` as a short text table."""
    channels = info["channels"]
    time = info["time"]
    width = max((len(t) for t in channels), default=5)
    lines = [f"archive  {info['path']}", "", f"{'topic':<{width}}  {'messages':>9}  schema"]
    for topic, ch in channels.items():
        lines.append(f"{topic:<{width}}  {ch['count']:>9}  {ch['schema']}")
    lines += [
        "",
        f"time     {time['first_ns'] * S_PER_NS:.3f} .. {time['last_ns'] * S_PER_NS:.3f} s of log "
        "time "
        f"({time['span_s']:.3f} s)",
    ]
    session = info["session"]
    lines.append("session  " + (", ".join(f"{k}={v}" for k, v in session.items()) or "(none)"))
    sources = info["session_source"]
    if sources:
        by_source: dict[str, list[str]] = {}
        for name, where in sources.items():
            by_source.setdefault(where, []).append(name)
        lines.append("         from " + "; ".join(
            f"{where}: {', '.join(names)}" for where, names in by_source.items()))
    if info["source"]:  # a ROS bag's format, topic, frame, axis map and sha256
        lines.append("source   " + ", ".join(f"{k}={v}" for k, v in info["source"].items()))
    used = info["used"]
    if used:
        lines.append("used     " + ", ".join(
            f"{label} {used[key]['value']} {unit} ({used[key]['source']})"
            for key, label, unit in USED_FACTS if key in used))
    faults = info["faults"]
    lines.append(
        "faults   " + (", ".join(f"{k}: {v}" for k, v in faults.items()) or "none reported")
    )
    lines.append("metadata " + (", ".join(info["metadata"]) or "(none)"))
    atts = info["attachments"]
    lines.append(
        "attached " + (", ".join(f"{a['name']} ({a['size_bytes']} B)" for a in atts) or "(none)")
    )
    return "\n".join(lines)
