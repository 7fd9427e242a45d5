"""Faults injected into a simulated binary dump: :class:`FaultSpec` and where they go.

The events are placed in disjoint slots of the record (never overlapping), drawn from the
spec's seed in a fixed order, so a seed's dump is the same on every run; the list returned
with the bytes says what was put where (:func:`pipeline.sim.encode.encode_bin`). numpy and the
frame layout are imported where faults are injected, so the CLI reads the FaultSpec fields for
its options without them (``pipeline --help`` imports no numpy).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pipeline.core.errors import PipelineError
from pipeline.core.fields import documented
from pipeline.core.vocabulary import STATUS_BIT_FAILED, SYNC, FaultKind

if TYPE_CHECKING:
    import numpy as np

#: The option group of the fault fields.
FAULTS = "Faults (binary form only; positions drawn from --fault-seed, never overlapping)"
#: (frame index, kind, run length) of one event.
Event = tuple[int, str, int]


@dataclass(frozen=True)
class FaultSpec:
    """Faults to inject into a binary dump (all off by default); positions drawn from ``seed``.

    Counts are numbers of events. ``drop``: gaps of 1..``drop_max_frames`` frames each (the unit
    time jumps with the sequence). ``invalid_status``: spans of 1..``invalid_status_max_samples``
    samples with one sensor-valid bit cleared; ``bit_failed``: such spans with status bit 8
    (built-in test failed) set. ``resync``: 1..``resync_max_bytes`` junk bytes
    inserted between two frames. ``garbage_bytes``: junk before the first frame.
    Junk bytes never contain 0xAA, so they cannot start a false sync.
    """

    corrupt: int = documented(0, "Frames with a flipped byte (CRC fails) (count).", panel=FAULTS,
                              lo=0)
    drop: int = documented(0, "Gaps of dropped frames (sequence and unit time jump) (count).",
                           panel=FAULTS, lo=0)
    drop_max_frames: int = documented(5, "Longest gap (frames).", panel=FAULTS, lo=1)
    duplicate: int = documented(0, "Exact repeats of a frame (count).", panel=FAULTS, lo=0)
    garbage_bytes: int = documented(0, "Junk before the first frame (bytes).", panel=FAULTS,
                                    lo=0)
    truncate_last: bool = documented(False, "Cut the last frame short.", panel=FAULTS)
    other_type: int = documented(0, "CRC-valid frames of type 0x02 to be skipped (count).",
                                 panel=FAULTS, lo=0)
    invalid_status: int = documented(
        0, "Spans with one sensor-valid status bit cleared (count).", panel=FAULTS, lo=0)
    invalid_status_max_samples: int = documented(50, "Longest invalid span (samples).",
                                                 panel=FAULTS, lo=1)
    nan: int = documented(0, "Frames with a NaN increment and a valid CRC (count).",
                          panel=FAULTS, lo=0)
    bit_failed: int = documented(
        0, "Spans with status bit 8 (built-in test failed) set (count).", panel=FAULTS, lo=0)
    resync: int = documented(0, "Junk inserted between two frames (count).", panel=FAULTS, lo=0)
    resync_max_bytes: int = documented(30, "Longest inserted junk (bytes).", panel=FAULTS, lo=1)
    seed: int = documented(0, "Seed of the fault positions (default: --seed).", panel=FAULTS,
                           lo=0, flag="fault_seed")

    @property
    def n_events(self) -> int:
        return (self.corrupt + self.drop + self.duplicate + self.other_type
                + self.invalid_status + self.nan + self.bit_failed + self.resync)




def _junk(rng: np.random.Generator, n: int) -> bytes:
    """n random bytes without 0xAA (the first sync byte)."""
    import numpy as np

    b = rng.integers(0, 255, size=n, dtype=np.uint8)
    b[b >= 0xAA] += 1  # 0..254 -> 0..0xA9, 0xAB..0xFF
    return b.tobytes()


def _other_type_frame(rng: np.random.Generator) -> bytes:
    """A CRC-valid 52-byte frame of type 0x02 with random payload."""
    import numpy as np

    from pipeline.ingest.dumpformat import CRC_SPAN, PAYLOAD_VERSION

    payload = rng.integers(0, 256, CRC_SPAN - 4, dtype=np.uint8).tobytes()
    head = SYNC + bytes([0x02, PAYLOAD_VERSION]) + payload
    return head + zlib.crc32(head).to_bytes(4, "little")


def place_events(spec: FaultSpec, n: int, rng: np.random.Generator) -> list[Event]:
    """(frame index, kind, run length) of every event, in disjoint slots, sorted by index."""
    counts = ((FaultKind.CRC_ERROR, spec.corrupt), (FaultKind.GAP, spec.drop),
              (FaultKind.DUPLICATE, spec.duplicate), (FaultKind.OTHER_FRAME_TYPE, spec.other_type),
              (FaultKind.INVALID_STATUS, spec.invalid_status), (FaultKind.BAD_VALUE, spec.nan),
              (FaultKind.BIT_FAILED, spec.bit_failed), (FaultKind.RESYNC, spec.resync))
    kinds = [kind for kind, count in counts for _ in range(count)]
    if not kinds:
        return []
    lo, hi = 10, n - 10  # keep the first and last frames clean (garbage, truncation)
    longest = max(spec.drop_max_frames, spec.invalid_status_max_samples, 1)
    width = (hi - lo) // len(kinds)
    if width < longest + 6:
        raise PipelineError(
            f"simulate: {len(kinds)} fault events of up to {longest} frames do not fit, "
            f"non-overlapping, in a record of {n} frames; expected fewer faults or a longer record"
        )
    rng.shuffle(kinds)
    events = []
    for slot, kind in enumerate(kinds):
        run = 1
        if kind == FaultKind.GAP:
            run = int(rng.integers(1, spec.drop_max_frames + 1))
        elif kind in (FaultKind.INVALID_STATUS, FaultKind.BIT_FAILED):
            run = int(rng.integers(1, spec.invalid_status_max_samples + 1))
        start = lo + slot * width + 3
        events.append((int(rng.integers(start, start + width - run - 5)), kind, run))
    return sorted(events)



def mark_frames(frames: np.ndarray, events: list[Event],
                rng: np.random.Generator) -> dict[int, dict]:
    """Set the status bits and NaN increments of the events in the frames (before their CRC);
    return what each marked event's report adds ("status" or "field"), by frame index."""
    import numpy as np

    extra: dict[int, dict] = {}
    for i, kind, run in events:
        if kind == FaultKind.INVALID_STATUS:
            bit = int(rng.integers(0, 6))
            frames["status"][i:i + run] &= np.uint16(~(1 << bit) & 0xFFFF)
            extra[i] = {"status": int(frames["status"][i])}
        elif kind == FaultKind.BIT_FAILED:
            frames["status"][i:i + run] |= np.uint16(STATUS_BIT_FAILED)
            extra[i] = {"status": int(frames["status"][i])}
        elif kind == FaultKind.BAD_VALUE:
            col, axis = ("dtheta_rad", "dv_mps")[int(rng.integers(0, 2))], int(rng.integers(0, 3))
            frames[col][i, axis] = np.float32("nan")
            extra[i] = {"field": f"{col}[{axis}]"}
    return extra


def flip_bytes(raw: bytearray, events: list[Event], rng: np.random.Generator) -> None:
    """Flip one byte (16..47) of each crc_error event's frame in place (after its CRC)."""
    from pipeline.ingest.dumpformat import CRC_SPAN, FRAME_SIZE

    for i, kind, _run in events:
        if kind == FaultKind.CRC_ERROR:
            pos = i * FRAME_SIZE + int(rng.integers(16, CRC_SPAN))
            raw[pos] ^= int(rng.integers(1, 256))


def assemble(raw: bytearray, seq: np.ndarray, events: list[Event], extra: dict[int, dict],
             spec: FaultSpec, rng: np.random.Generator) -> tuple[bytes, list[dict]]:
    """The dump's bytes from the frames ``raw`` with the events that add, drop or repeat
    frames or bytes, and the report of every event (entries as in ``encode_bin``)."""
    from pipeline.ingest.dumpformat import FRAME_SIZE

    n = len(seq)
    out = bytearray()
    report: list[dict] = []

    def add(kind: str, offset: int, first: int | None, last: int | None, count: int,
            **more: object) -> None:
        report.append({"kind": kind, "offset": offset, "seq_first": first, "seq_last": last,
                       "count": count, **more})

    if spec.garbage_bytes > 0:
        add(FaultKind.GARBAGE, 0, None, None, spec.garbage_bytes)
        out += _junk(rng, spec.garbage_bytes)
    last_full = n - 1 if spec.truncate_last and n > 0 else n
    cursor = 0  # next frame index to copy
    for i, kind, run in events:
        if kind == FaultKind.DUPLICATE:
            out += raw[cursor * FRAME_SIZE:(i + 1) * FRAME_SIZE]
            add(kind, len(out), int(seq[i]), int(seq[i]), 1)
            out += raw[i * FRAME_SIZE:(i + 1) * FRAME_SIZE]
            cursor = i + 1
            continue
        out += raw[cursor * FRAME_SIZE:i * FRAME_SIZE]
        cursor = i
        if kind == FaultKind.GAP:
            cursor = i + run
            add(kind, len(out), int(seq[i]), int(seq[i + run - 1]), run)
        elif kind == FaultKind.OTHER_FRAME_TYPE:
            add(kind, len(out), None, None, 1)
            out += _other_type_frame(rng)
        elif kind == FaultKind.RESYNC:
            nbytes = int(rng.integers(1, spec.resync_max_bytes + 1))
            add(kind, len(out), int(seq[i]), None, nbytes)
            out += _junk(rng, nbytes)
        else:  # crc_error, invalid_status, bit_failed, bad_value: the frames stay in place
            add(kind, len(out), int(seq[i]), int(seq[i + run - 1]), run, **extra.get(i, {}))
    out += raw[cursor * FRAME_SIZE:last_full * FRAME_SIZE]
    if last_full < n:
        keep = int(rng.integers(8, FRAME_SIZE))
        add(FaultKind.TRUNCATED, len(out), int(seq[-1]), int(seq[-1]), keep)
        out += raw[last_full * FRAME_SIZE:last_full * FRAME_SIZE + keep]
    return bytes(out), report
