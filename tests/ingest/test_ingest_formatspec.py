"""Dumps read through a format file (``--format-spec``, docs/formats.md §7).

* the checksum kinds against their published check values (the CRC of "123456789");
* the project's frame written as a ``[binary]`` table in docs/formats.md parses to the built-in
  layout, and decodes the sample dump to the same record and findings;
* an invented layout (tests/support/described_frames.py: big-endian, a 16-bit counter that
  wraps, CRC-16, other field order and scales, FLU, rates) written from a simulated record, with
  the same faults injected as into the project's frames of that record: the same findings and
  counters, and samples equal to the simulator's truth within the quantisation;
* the archive's ``source`` record and the attached format file;
* bad format files: one line naming the file, the table, the key and what was expected.
"""

from __future__ import annotations

import re
import tomllib
import zlib
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from support import described_frames as fog
from support.robust_frames import make_frames, refresh_crc

from pipeline.core.errors import DumpFormatError, PipelineError
from pipeline.core.model import ImuRecord
from pipeline.core.units import RAD_PER_DEG, STANDARD_GRAVITY_MPS2
from pipeline.core.vocabulary import SOURCE_RECORD, STATUS_ALL_VALID, DumpForm
from pipeline.ingest.binary import decode_frames
from pipeline.ingest.binaryspec import OWN_LAYOUT
from pipeline.ingest.crc import CRCS, checksum_rows
from pipeline.ingest.formatspec import load_format_spec
from pipeline.ingest.rosbag import SourceOptions
from pipeline.ingest.stage import ingest
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "sample_logs" / "static-900s-faults.bin"
COUNTER_START = 65_000  # the 16-bit counter wraps 536 samples in


def docs_own_frame(tmp_path: Path) -> Path:
    """The ```toml block of docs/formats.md §7 (the project's frame), as a file."""
    text = (REPO / "docs" / "formats.md").read_text()
    block = re.search(r"```toml\n(# own-frame\.toml.*?)```", text, re.S)
    assert block is not None
    path = tmp_path / "own-frame.toml"
    path.write_text(block.group(1))
    return path


# --- checksums -----------------------------------------------------------------------------


@pytest.mark.parametrize("kind", sorted(CRCS))
def test_crc_check_values(kind: str) -> None:
    """Each CRC of "123456789" is its catalogued check value (CBF43926 crc32, E3069283
    crc32c, 29B1 CCITT-FALSE, 4B37 MODBUS), also inside a longer row."""
    row = np.frombuffer(b"xx123456789yy", dtype=np.uint8).reshape(1, -1)
    assert int(checksum_rows(row, kind, 2, 11)[0]) == CRCS[kind].check
    assert {k: p.check for k, p in CRCS.items()} == {
        "crc32": 0xCBF43926, "crc32c": 0xE3069283, "crc16-ccitt": 0x29B1, "crc16-modbus": 0x4B37}


def test_sums_and_crc32_rows_agree_with_the_standard_library() -> None:
    rng = np.random.default_rng(1)
    rows = rng.integers(0, 256, size=(50, 40), dtype=np.uint8)
    got = checksum_rows(rows, "crc32", 3, 37)
    assert got.tolist() == [zlib.crc32(r[3:37].tobytes()) for r in rows]
    words = checksum_rows(rows, "crc32", 0, 40)  # the word-wise fast path
    assert words.tolist() == [zlib.crc32(r.tobytes()) for r in rows]
    assert checksum_rows(rows, "sum16", 0, 40).tolist() == [int(r.sum()) % 65536 for r in rows]
    assert checksum_rows(rows, "sum8", 0, 40).tolist() == [int(r.sum()) % 256 for r in rows]
    xor = [int(np.bitwise_xor.reduce(r)) for r in rows]
    assert checksum_rows(rows, "xor8", 0, 40).tolist() == xor


# --- the project's frame as a description ---------------------------------------------------


def test_docs_description_is_the_built_in_layout(tmp_path: Path) -> None:
    spec = load_format_spec(docs_own_frame(tmp_path))
    assert spec.layout is not None and spec.layout.same_as(OWN_LAYOUT)


def test_docs_description_decodes_the_sample_dump_as_the_built_in(tmp_path: Path) -> None:
    spec = load_format_spec(docs_own_frame(tmp_path))
    assert spec.layout is not None
    raw = SAMPLE.read_bytes()
    built_in = decode_frames(raw, name=SAMPLE.name)
    described = decode_frames(raw, name=SAMPLE.name, layout=spec.layout)
    a, b = built_in.record, described.record
    for name in ("time_s", "dtheta_rad", "dv_mps", "temperature_c", "status", "sequence"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.period_s == b.period_s
    assert built_in.diagnostics == described.diagnostics
    assert len(built_in.diagnostics.faults) == 9  # the sample's nine (sample_logs/README.md)


# --- an invented layout against the project's frames ----------------------------------------


def _faulty_stream(frames: list[bytes]) -> bytes:
    """The frames with one fault of each line kind: 7 bytes of garbage first, an exact
    duplicate of frame 100, frames 200..202 dropped, frame 300 corrupted (a bit of byte 12),
    3 junk bytes before frame 400, and the first 20 bytes of a frame at the end."""
    out = [b"\x00" * 7]
    for k, f in enumerate(frames):
        if 200 <= k <= 202:
            continue
        if k == 300:
            f = f[:12] + bytes([f[12] ^ 0x10]) + f[13:]
        if k == 400:
            out.append(b"\x01\x02\x03")
        out.append(f)
        if k == 100:
            out.append(f)
    out.append(frames[-1][:20])
    return b"".join(out)


@pytest.fixture(scope="module")
def simulated() -> ImuRecord:
    record, _ = simulate_record(SimConfig(duration_s=12.0, seed=5,
                                          sequence_start=COUNTER_START))
    return record


BAD_STATUS = [500, 501, 502]
FAILED_BIT = [700]


def _own_stream(record: ImuRecord) -> bytes:
    status = np.full(len(record.time_s), 0b111111, dtype=np.uint16)
    status[BAD_STATUS] &= ~np.uint16(0b000001)  # gyro X not valid
    status[FAILED_BIT] |= np.uint16(1 << 8)
    fr = make_frames(record.sequence, record.dtheta_rad, record.dv_mps, status=status)
    refresh_crc(fr)
    raw = fr.tobytes()
    frames = [raw[i:i + 52] for i in range(0, len(raw), 52)]
    return _faulty_stream(frames)


def _fog_stream(record: ImuRecord) -> bytes:
    fr = fog.fog_frames(record, counter_start=COUNTER_START)
    fr["status"][BAD_STATUS] &= ~np.uint8(0x01)
    fr["status"][FAILED_BIT] |= np.uint8(fog.STATUS_FAILED)
    fog.fill_crc(fr)
    raw = fr.tobytes()
    frames = [raw[i:i + fog.FRAME_BYTES] for i in range(0, len(raw), fog.FRAME_BYTES)]
    return _faulty_stream(frames)


def _findings(diag) -> list[tuple]:
    return [(f.kind, f.seq_first, f.seq_last, f.count) for f in diag.faults]


def test_invented_layout_same_findings_as_our_frames(tmp_path: Path,
                                                     simulated: ImuRecord) -> None:
    spec = load_format_spec(fog.write_spec(tmp_path))
    assert spec.layout is not None and spec.layout.counter_modulus == 1 << 16
    ours = decode_frames(_own_stream(simulated), name="own.bin")
    theirs = decode_frames(_fog_stream(simulated), name="fog.bin", layout=spec.layout,
                           block_bytes=4096)  # many blocks: findings across block edges
    kinds = [f.kind for f in ours.diagnostics.faults]
    assert kinds == ["garbage", "duplicate", "gap", "crc_error", "resync", "invalid_status",
                     "bit_failed", "truncated"], kinds
    assert _findings(theirs.diagnostics) == _findings(ours.diagnostics)
    for counter in ("frames_read", "frames_valid", "frames_corrupted", "resyncs", "gaps",
                    "samples_missing", "duplicates_dropped"):
        assert getattr(theirs.diagnostics, counter) == getattr(ours.diagnostics, counter)
    # the counter unwrapped past 2^16 as ours is (ours is a u32 that does not wrap here)
    np.testing.assert_array_equal(theirs.record.sequence, ours.record.sequence)
    assert theirs.record.sequence[-1] > 1 << 16


def test_invented_layout_samples_equal_truth_within_quantisation(
        tmp_path: Path, simulated: ImuRecord) -> None:
    spec = load_format_spec(fog.write_spec(tmp_path))
    assert spec.layout is not None
    out = decode_frames(_fog_stream(simulated), name="fog.bin", layout=spec.layout)
    rec = out.record
    idx = rec.sequence - COUNTER_START
    period = simulated.period_s
    # the clock counts 10 us ticks and every step is 1000 of them: the period is exact
    assert rec.period_s == pytest.approx(period, rel=1e-12)
    # half an LSB of the rate (1e-6 deg/s, 1e-6 g) over one period, plus float64 rounding
    gyro_tol = 0.5 * fog.GYRO_LSB_DPS * RAD_PER_DEG * period * (1 + 1e-9)
    accel_tol = 0.5 * fog.ACCEL_LSB_G * STANDARD_GRAVITY_MPS2 * period * (1 + 1e-9)
    assert np.abs(rec.dtheta_rad - simulated.dtheta_rad[idx]).max() <= gyro_tol
    assert np.abs(rec.dv_mps - simulated.dv_mps[idx]).max() <= accel_tol
    # FLU mapped into RFU: Z up stays, gravity's specific force is +Z
    assert rec.dv_mps[:, 2].mean() / period == pytest.approx(9.8, abs=0.05)
    np.testing.assert_allclose(rec.time_s, simulated.time_s[idx], atol=1e-9)
    assert np.abs(rec.temperature_c - simulated.temperature_c[idx]).max() <= 1 / 32 + 1e-12
    bad = np.isin(idx, BAD_STATUS + FAILED_BIT)
    assert np.all(rec.status[~bad] == STATUS_ALL_VALID)
    assert np.all(rec.status[np.isin(idx, BAD_STATUS)] & STATUS_ALL_VALID != STATUS_ALL_VALID)


def test_no_time_field_takes_time_from_the_counter(tmp_path: Path,
                                                   simulated: ImuRecord) -> None:
    text = fog.SPEC_TOML.replace('time = { offset = 32, type = "u32", scale = 10, unit = "us" }',
                                 "rate_hz = 100")
    path = tmp_path / "notime.toml"
    path.write_text(text)
    spec = load_format_spec(path)
    assert spec.layout is not None and spec.layout.time is None
    out = decode_frames(_fog_stream(simulated), name="fog.bin", layout=spec.layout)
    assert out.record.period_s == pytest.approx(0.01, rel=1e-12)
    np.testing.assert_allclose(np.diff(out.record.time_s),
                               np.diff(out.record.sequence) * 0.01, rtol=1e-9)


# --- the archive ---------------------------------------------------------------------------


def test_ingest_records_the_format_file_and_attaches_it(tmp_path: Path,
                                                        simulated: ImuRecord) -> None:
    dump = tmp_path / "fog.bin"
    dump.write_bytes(_fog_stream(simulated))
    spec_path = fog.write_spec(tmp_path)
    out = tmp_path / "fog.mcap"
    res = ingest(dump, out, source=SourceOptions(format_spec=spec_path))
    assert res.source_format == DumpForm.BINARY_SPEC
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attached = {a.name: a.data for a in reader.iter_attachments()}
    import hashlib

    src = meta[SOURCE_RECORD]
    assert src["format"] == "binary-spec" and src["format_spec"] == "fog40.toml"
    assert src["format_spec_sha256"] == hashlib.sha256(spec_path.read_bytes()).hexdigest()
    assert src["sha256"] == hashlib.sha256(dump.read_bytes()).hexdigest()
    assert (src["frame"], src["axes"]) == ("flu", "-y,x,z")
    assert attached["fog40.toml"] == spec_path.read_bytes()
    assert attached["fog.bin"] == dump.read_bytes()


# --- bad format files ------------------------------------------------------------------------

#: The bad format files, one [[bad]] table each (old, new and, but for one, message).
BAD_FORMAT_FILES = Path(__file__).with_name("bad_format_files.toml")


def load_bad_edits(path: Path) -> list[tuple[str, str, str | None]]:
    """The [[bad]] tables of ``path`` in file order as (old, new, message or None)."""

    def edit(old: str, new: str, message: str | None = None) -> tuple[str, str, str | None]:
        return old, new, message

    with path.open("rb") as fh:
        return [edit(**table) for table in tomllib.load(fh)["bad"]]


BAD = load_bad_edits(BAD_FORMAT_FILES)


@pytest.mark.parametrize(("old", "new", "message"), BAD)
def test_bad_format_file_one_clear_line(tmp_path: Path, old: str, new: str,
                                        message: str | None) -> None:
    assert old in fog.SPEC_TOML
    path = tmp_path / "bad.toml"
    path.write_text(fog.SPEC_TOML.replace(old, new, 1))
    with pytest.raises(PipelineError) as err:
        load_format_spec(path)
    text = str(err.value)
    assert text.startswith("bad.toml: ") and "\n" not in text, text
    assert (message or "[binary] rate_hz: expected the sample rate") in text, text


def test_a_text_table_goes_to_the_column_map_reader(tmp_path: Path) -> None:
    """A [text] format file reaches the text reader through the same loader: rates in deg/s
    and g at 100 Hz become increments over 10 ms in rad and m/s, and the source record holds
    both the reader's units and the format file's name."""
    path = tmp_path / "csv.toml"
    path.write_text('[text]\ndelimiter = ","\nrate_hz = 100\ngyro = [0, 1, 2]\n'
                    'gyro_unit = "deg/s"\naccel = [3, 4, 5]\naccel_unit = "g"\n'
                    'frame = "rfu"\n')
    spec = load_format_spec(path)
    from pipeline.ingest.formatspec import open_spec_dump

    dump = tmp_path / "u.csv"
    dump.write_text("".join(f"{0.5 * k},0,-2,0,0,1\n" for k in range(300)))
    src = open_spec_dump(dump, spec)
    try:
        blocks = list(src.blocks())
        record = src.source_record()
    finally:
        src.close()
    dtheta = np.concatenate([b.dtheta_rad for b in blocks])
    dv = np.concatenate([b.dv_mps for b in blocks])
    assert dtheta.shape == (300, 3) and src.period_s == pytest.approx(0.01)
    k = np.arange(300)
    np.testing.assert_allclose(dtheta[:, 0], 0.5 * k * RAD_PER_DEG * 0.01, rtol=1e-12)
    np.testing.assert_allclose(dtheta[:, 2], -2 * RAD_PER_DEG * 0.01, rtol=1e-12)
    np.testing.assert_allclose(dv[:, 2], STANDARD_GRAVITY_MPS2 * 0.01, rtol=1e-12)
    assert record["format_spec"] == "csv.toml" and record["gyro_unit"] == "deg/s"


def test_dump_without_a_valid_frame_names_the_layout(tmp_path: Path) -> None:
    spec = load_format_spec(fog.write_spec(tmp_path))
    assert spec.layout is not None
    with pytest.raises(DumpFormatError) as err:
        decode_frames(b"\x7e\xa5" + bytes(100), name="x.bin", layout=spec.layout)
    assert str(err.value) == ("x.bin: no valid frame in 102 bytes (expected sync 7E A5 and a "
                              "matching CRC-16/CCITT at bytes 38..39); 1 frame(s) failed the CRC")


# --- every checksum kind through the engine ------------------------------------------------


def _crc_bitwise(data: bytes, width: int, poly: int, init: int, reflected: bool,
                 xorout: int) -> int:
    """The textbook bit-at-a-time CRC (Williams 1993), independent of the table kernels."""
    mask = (1 << width) - 1
    crc = init
    for byte in data:
        if reflected:
            crc ^= byte
            for _ in range(8):
                rpoly = int(f"{poly:0{width}b}"[::-1], 2)
                crc = (crc >> 1) ^ rpoly if crc & 1 else crc >> 1
        else:
            crc ^= byte << (width - 8)
            for _ in range(8):
                crc = ((crc << 1) ^ poly) & mask if crc & (1 << (width - 1)) else (crc << 1) & mask
    return (crc ^ xorout) & mask


REFERENCE = {
    "crc32": lambda b: zlib.crc32(b),
    "crc32c": lambda b: _crc_bitwise(b, 32, 0x1EDC6F41, 0xFFFFFFFF, True, 0xFFFFFFFF),
    "crc16-ccitt": lambda b: __import__("binascii").crc_hqx(b, 0xFFFF),
    "crc16-modbus": lambda b: _crc_bitwise(b, 16, 0x8005, 0xFFFF, True, 0),
    "xor8": lambda b: __import__("functools").reduce(lambda x, y: x ^ y, b, 0),
    "sum8": lambda b: sum(b) % 256,
    "sum16": lambda b: sum(b) % 65536,
}
WIDTH = {"crc32": 4, "crc32c": 4, "crc16-ccitt": 2, "crc16-modbus": 2, "xor8": 1, "sum8": 1,
         "sum16": 2}


def test_reference_crcs_give_the_check_values() -> None:
    for kind, ref in REFERENCE.items():
        if kind in CRCS:
            assert ref(b"123456789") == CRCS[kind].check, kind


@pytest.mark.parametrize("kind", sorted(REFERENCE))
@pytest.mark.parametrize("order", ["little", "big"])
def test_every_checksum_kind_finds_a_corrupted_frame(tmp_path: Path, simulated: ImuRecord,
                                                     kind: str, order: str) -> None:
    """FOG-40 frames with the checksum ``kind`` over bytes 2..35 stored at 36 in byte order
    ``order`` (the frame stays big-endian), written by the reference: all decode; a frame with
    one byte changed is a ``crc_error`` and its sample is not in the record (xor8 and the sums
    miss some changes, so the change is one that every kind sees: +1 on one byte)."""
    width = WIDTH[kind]
    text = fog.SPEC_TOML.replace(
        'checksum = { kind = "crc16-ccitt", span = [0, 38], offset = 38 }',
        f'checksum = {{ kind = "{kind}", span = [2, 36], offset = 36, endian = "{order}" }}')
    path = tmp_path / "k.toml"
    path.write_text(text)
    spec = load_format_spec(path)
    assert spec.layout is not None
    fr = fog.fog_frames(simulated.slice(slice(0, 300)))
    raw = bytearray(fr.tobytes())
    n = len(raw) // fog.FRAME_BYTES
    for k in range(n):
        a = k * fog.FRAME_BYTES
        value = REFERENCE[kind](bytes(raw[a + 2:a + 36]))
        raw[a + 36:a + 36 + width] = value.to_bytes(width, order)
        raw[a + 36 + width:a + 40] = bytes(4 - width)
    clean = decode_frames(bytes(raw), name="k.bin", layout=spec.layout)
    assert clean.record.time_s.size == n and clean.diagnostics.faults == []
    hit = 50 * fog.FRAME_BYTES + 20
    raw[hit] = (raw[hit] + 1) % 256
    bad = decode_frames(bytes(raw), name="k.bin", layout=spec.layout)
    assert [f.kind for f in bad.diagnostics.faults] == ["crc_error"]
    assert bad.diagnostics.faults[0].seq_first == 50
    assert bad.record.time_s.size == n - 1 and 50 not in bad.record.sequence.tolist()


def test_frame_option_wins_over_the_file(tmp_path: Path) -> None:
    spec = load_format_spec(fog.write_spec(tmp_path), frame="frd")
    assert spec.layout is not None
    assert (spec.axes.frame, spec.layout.axes_text) == ("frd", "y,x,-z")


def test_a_narrow_clock_that_wraps_is_unwrapped(tmp_path: Path, simulated: ImuRecord) -> None:
    """A u16 clock of 0.1 ms ticks wraps every 6.5536 s (twice in the 12 s record): unwrapped,
    its steps are one period (no ``time_jump``), the findings are those of our frames, and the
    stamps of findings (read back frame by frame) carry the wraps too."""
    text = fog.SPEC_TOML.replace(
        'time = { offset = 32, type = "u32", scale = 10, unit = "us" }',
        'time = { offset = 36, type = "u16", scale = 100, unit = "us" }')
    path = tmp_path / "u16clock.toml"
    path.write_text(text)
    spec = load_format_spec(path)
    assert spec.layout is not None
    fr = fog.fog_frames(simulated, counter_start=COUNTER_START)
    fr["pad2"] = np.round(simulated.time_s * 1e4).astype(np.int64) % (1 << 16)
    fr["status"][BAD_STATUS] &= ~np.uint8(0x01)
    fr["status"][FAILED_BIT] |= np.uint8(fog.STATUS_FAILED)
    fog.fill_crc(fr)
    raw = fr.tobytes()
    stream = _faulty_stream([raw[i:i + fog.FRAME_BYTES] for i in range(0, len(raw),
                                                                       fog.FRAME_BYTES)])
    out = decode_frames(stream, name="u16.bin", layout=spec.layout, block_bytes=4096)
    ours = decode_frames(_own_stream(simulated), name="own.bin")
    assert _findings(out.diagnostics) == _findings(ours.diagnostics)
    rec = out.record
    assert rec.period_s == pytest.approx(0.01, rel=1e-12)
    # 0.1 ms ticks: the unwrapped clock is the truth less a whole number of wraps
    offset = simulated.time_s[rec.sequence - COUNTER_START] - rec.time_s
    assert np.ptp(offset) < 1e-9 and rec.time_s[-1] > 2 * 6.5536  # raw values stay below one
    np.testing.assert_allclose(np.diff(rec.time_s), np.diff(rec.sequence) * 0.01, atol=1e-9)
    from pipeline.ingest.dump import BinarySamples

    dump = tmp_path / "u16.bin"
    dump.write_bytes(stream)
    samples = BinarySamples(dump, layout=spec.layout, block_bytes=4096)
    try:
        list(samples.blocks())
        stamps = samples.fault_times_s()
        faults = samples.diagnostics().faults
    finally:
        samples.close()
    for f, t in zip(faults, stamps, strict=True):
        i = samples.plan.sample_index(f)
        assert t == pytest.approx(rec.time_s[i], abs=1e-9), f
