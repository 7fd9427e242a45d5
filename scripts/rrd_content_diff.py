"""Compare two Rerun recordings by content, chunking aside: every column of every entity, its
values concatenated in the order written (Rerun's batcher may cut chunks differently from run to
run), without row ids and start time. Colour columns are reported as old -> new colour pairs;
any other difference fails.

    python scripts/rrd_content_diff.py OLD.rrd NEW.rrd [OLD2.rrd NEW2.rrd ...]
"""

from __future__ import annotations

import sys
from collections import defaultdict
from collections.abc import Iterator
from typing import Any

SKIP = ("rerun.controls.RowId", "RecordingInfo:start_time")


def columns(path: str) -> dict[tuple[str, bool, str], list[Any]]:
    """(entity, static, column) -> the column's values over all chunks, in order."""
    from rerun.chunk import RrdReader

    out: dict[tuple[str, bool, str], list[Any]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            if name not in SKIP:
                key = (str(chunk.entity_path), bool(chunk.is_static), name)
                out[key].extend(rb.column(name).to_pylist())
    return out


def _flat(x: Any) -> Iterator[Any]:
    if isinstance(x, list):
        for y in x:
            yield from _flat(y)
    else:
        yield x


def _hex(v: Any) -> Any:
    return f"#{v >> 8:06x}" if isinstance(v, int) else v  # Rerun's colours are 0xRRGGBBAA


def main(paths: list[str]) -> int:
    ok = True
    for old_path, new_path in zip(paths[::2], paths[1::2], strict=True):
        old, new = columns(old_path), columns(new_path)
        print(f"== {old_path} -> {new_path}: {len(old)} / {len(new)} columns")
        if old.keys() != new.keys():
            ok = False
            print("  columns differ:", sorted(old.keys() ^ new.keys()))
        for key in sorted(old.keys() & new.keys()):
            if old[key] == new[key]:
                continue
            if "color" in key[2].lower():
                pairs = sorted({(_hex(a), _hex(b)) for a, b in
                                zip(_flat(old[key]), _flat(new[key]), strict=False) if a != b})
                print(f"  colour {key[0]} {key[2]}: {pairs}")
            else:
                ok = False
                print(f"  differs (not a colour): {key}")
    print("only colours differ" if ok else "more than colours differ")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
