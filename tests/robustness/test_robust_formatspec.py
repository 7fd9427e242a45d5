"""Property-based tests of format files and of dumps read through one (issue 30).

Properties:

* any bytes as a format file, and any value (TOML's types, nested) in place of any key of a
  valid ``[binary]`` table: reading it either succeeds or raises a DumpFormatError of one line
  starting with the file's name; nothing else escapes;
* a table that was accepted decodes frames (or says in one line why not);
* any bytes as a dump of the invented FOG-40 layout: decoding terminates and raises nothing but
  PipelineError;
* FOG-40 frames embedded in junk that holds no sync are all recovered, bit for bit.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import described_frames as fog
from support.bare_rows import rows_dtype, rows_toml

from pipeline.core.errors import DumpFormatError, PipelineError
from pipeline.ingest.binary import decode_frames
from pipeline.ingest.binaryspec import parse_binary_table
from pipeline.ingest.formatspec import load_format_spec
from pipeline.ingest.frames import parse_frame
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

SETTINGS = settings(max_examples=120, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])
TABLE = tomllib.loads(fog.SPEC_TOML)["binary"]
SPEC = Path("fog40.toml")
LAYOUT = parse_binary_table(TABLE, SPEC, rate_hz=None, axes=parse_frame("flu"))
_RECORD, _ = simulate_record(SimConfig(duration_s=1.0, seed=2))
FRAMES = fog.fog_frames(_RECORD)

_SCALARS = st.one_of(st.integers(-(1 << 40), 1 << 40), st.floats(allow_nan=True),
                     st.booleans(), st.text(max_size=12),
                     st.sampled_from(["u8", "u16", "i32", "f32", "f64", "big", "crc32",
                                      "none", "deg/s", "g", "us", "7E A5", "rfu"]))
_VALUES = st.recursive(_SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.sampled_from(["offset", "type", "scale", "unit", "kind", "span",
                                     "value", "valid_mask", "bits", "endian"]), inner,
                    max_size=5)), max_leaves=8)


def _one_line(err: PipelineError, name: str) -> None:
    text = str(err)
    assert "\n" not in text and text.startswith(f"{name}: "), text


@SETTINGS
@given(data=st.binary(max_size=400))
def test_any_bytes_as_a_format_file(tmp_path_factory, data: bytes) -> None:
    path = tmp_path_factory.mktemp("spec") / "unit.toml"
    path.write_bytes(data)
    try:
        load_format_spec(path)
    except DumpFormatError as err:
        _one_line(err, "unit.toml")


@SETTINGS
@given(key=st.sampled_from(sorted(TABLE) + ["rate_hz", "version", "frame_type"]),
       value=_VALUES, drop=st.booleans())
def test_any_value_for_any_key(key: str, value: object, drop: bool) -> None:
    table = dict(TABLE)
    if drop:
        table.pop(key, None)
    else:
        table[key] = value
    rate = table.get("rate_hz")
    try:
        rate_hz = float(rate) if isinstance(rate, int | float) and not isinstance(rate, bool) \
            and 0 < rate < float("inf") else None
        layout = parse_binary_table(table, SPEC, rate_hz=rate_hz, axes=parse_frame("flu"))
    except DumpFormatError as err:
        _one_line(err, "fog40.toml")
        return
    try:
        out = decode_frames(FRAMES.tobytes(), name="fog.bin", layout=layout)
    except DumpFormatError as err:
        _one_line(err, "fog.bin")
        return
    assert out.record.time_s.size <= FRAMES.size


@SETTINGS
@given(data=st.binary(max_size=600))
def test_any_bytes_as_a_described_dump(data: bytes) -> None:
    try:
        decode_frames(fog.SYNC + data, name="x.bin", layout=LAYOUT, block_bytes=97)
    except PipelineError as err:
        _one_line(err, "x.bin")


_JUNK = st.binary(max_size=30).filter(lambda b: fog.SYNC[0] not in b)


@SETTINGS
@given(junk=st.lists(_JUNK, min_size=FRAMES.size + 1, max_size=FRAMES.size + 1))
def test_frames_in_junk_are_all_recovered(junk: list[bytes]) -> None:
    raw = FRAMES.tobytes()
    parts = [junk[0]]
    for k in range(FRAMES.size):
        parts += [raw[k * fog.FRAME_BYTES:(k + 1) * fog.FRAME_BYTES], junk[k + 1]]
    out = decode_frames(b"".join(parts), name="j.bin", layout=LAYOUT, block_bytes=512)
    assert out.record.time_s.size == FRAMES.size
    np.testing.assert_array_equal(out.record.sequence, np.arange(FRAMES.size))
    got = fog.fog_frames(out.record)  # re-encoded from the decoded samples: bit for bit
    assert got.tobytes() == raw


# --- bare arrays of rows (no sync, no counter, float time) -----------------------------------

ROWS_TOML = rows_toml("f32")
ROWS_LAYOUT = parse_binary_table(tomllib.loads(ROWS_TOML)["binary"], Path("rows.toml"),
                                 rate_hz=100.0, axes=parse_frame("rfu"))
ROWS = np.zeros(len(_RECORD.time_s), rows_dtype("f32"))
ROWS["gyro"], ROWS["accel"] = _RECORD.dtheta_rad, _RECORD.dv_mps
ROWS["time"] = 0.5 + 0.01 * np.arange(ROWS.size)  # float32 stamps, exact to 2e-8 s here


@SETTINGS
@given(data=st.binary(max_size=600), block=st.integers(1, 100))
def test_any_bytes_as_bare_rows(data: bytes, block: int) -> None:
    try:
        out = decode_frames(data, name="r.bin", layout=ROWS_LAYOUT, block_bytes=block)
    except PipelineError as err:
        _one_line(err, "r.bin")
        return
    rec = out.record
    assert (np.diff(rec.sequence) > 0).all() and np.isfinite(rec.time_s).all()
    assert len(rec) <= len(data) // 28


@SETTINGS
@given(order=st.lists(st.integers(0, ROWS.size - 1), min_size=1, max_size=ROWS.size)
       .map(sorted), cut=st.integers(0, 27), block=st.sampled_from([29, 100, 1 << 22]))
def test_bare_rows_missing_and_repeated(order: list[int], cut: int, block: int) -> None:
    """Rows in time order with any missing or repeated (the time column is the only clue):
    every row present once is kept bit for bit at the sample number its time gives, each
    repeat is an exact duplicate, every missing row inside is counted, a cut row truncated."""
    raw = b"".join(ROWS[i].tobytes() for i in order) + ROWS[0].tobytes()[:cut]
    out = decode_frames(raw, name="r.bin", layout=ROWS_LAYOUT, block_bytes=block)
    present = np.unique(order)
    np.testing.assert_array_equal(out.record.sequence + order[0], present)
    np.testing.assert_array_equal(out.record.dtheta_rad, ROWS["gyro"][present])
    np.testing.assert_array_equal(out.record.time_s, ROWS["time"][present].astype(np.float64))
    d = out.diagnostics
    assert d.duplicates_dropped == len(order) - present.size
    assert d.samples_missing == present[-1] - present[0] + 1 - present.size
    assert sum(f.kind == "truncated" for f in d.faults) == (cut > 0)
