"""ROS bags in: a simulated record written by ``rosbags`` (not by our writer) as ROS 2 MCAP,
ROS 2 sqlite3 and ROS 1 bags in FLU with jittered header stamps, ingested and processed, gives
the biases of the simulated dump; the axis maps, the time faults and every bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag1 import Writer as Writer1
from support.ros_bags import (
    FORMS,
    TS1,
    bag_path,
    stamp,
    write_bag,
    write_same_messages,
)

from pipeline.archive.inspect import format_inspection, inspect_archive
from pipeline.archive.reader import read_imu_record
from pipeline.core.errors import PipelineError
from pipeline.core.model import ImuRecord
from pipeline.core.session import Session
from pipeline.core.vocabulary import DumpForm, FaultKind
from pipeline.ingest.detect import detect_ros_form
from pipeline.ingest.frames import parse_frame
from pipeline.ingest.rosbag import RosbagSamples, SourceOptions
from pipeline.ingest.stage import ingest
from pipeline.ingest.timestamps import NS_PER_S, examine_stamps
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record
from pipeline.sim.stage import simulate_to_file

SESSION = Session(latitude_deg=55.75, longitude_deg=37.62, height_m=156.0, heading_ref_deg=0.0,
                  serial="SN-17")
#: 600 s at 100 Hz: alignment, control and a free run long enough for the traditional fit.
CFG = SimConfig(duration_s=600.0, gyro_bias_dph=(1.0, -0.8, 1.2), seed=11)


def _jittered(record: ImuRecord, seed: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    jitter_s = rng.normal(0.0, 0.03 * record.period_s, len(record))
    return np.rint((record.time_s + jitter_s) * NS_PER_S).astype(np.int64)


def _biases(processed: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    with open(processed, "rb") as fh:
        meta = {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}
    out = {}
    for method in ("controlled", "traditional", "direct"):
        rec = meta[f"gyro_bias.{method}"]
        out[method] = (np.array([float(rec[f"{a}_dph"]) for a in "xyz"]),
                       np.array([float(rec[f"sigma_{a}_dph"]) for a in "xyz"]))
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, dict]:
    """The simulated dump, ingested and processed: the biases the bags must give."""
    tmp = tmp_path_factory.mktemp("dump")
    dump = tmp / "unit.bin"
    simulate_to_file(CFG, dump)
    dump.with_name(dump.name + ".session.toml").unlink()
    archive = tmp / "unit.mcap"
    ingest(dump, archive, session=SESSION)
    out = tmp / "unit.processed.mcap"
    process(archive, out, ProcessOptions())
    return tmp, _biases(out)


@pytest.fixture(scope="module")
def record() -> ImuRecord:
    return simulate_record(CFG)[0]


@pytest.mark.parametrize("form", FORMS)
def test_bag_gives_the_biases_of_the_simulated_dump(form, reference, record, tmp_path) -> None:
    _, expected = reference
    bag = write_bag(bag_path(tmp_path, form), form, record, stamps_ns=_jittered(record),
                    temperature_topic="/imu/temperature")
    archive = tmp_path / "bag.mcap"
    result = ingest(bag, archive, session=SESSION,
                    source=SourceOptions(temperature_topic="/imu/temperature"))
    assert result.samples == len(record)
    assert {f.kind for f in result.diagnostics.faults} == {FaultKind.JITTER}
    out = tmp_path / "bag.processed.mcap"
    process(archive, out, ProcessOptions())
    got = _biases(out)
    for method, (bias, sigma) in expected.items():
        assert np.all(np.abs(got[method][0] - bias) < sigma), (form, method, got[method], bias)
    with open(archive, "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attached = {a.name for a in reader.iter_attachments()}
    source = meta["source"]
    assert source["topic"] == "/imu/data_raw"
    assert source["frame"] == "flu" and source["axes"] == "-y,x,z"
    assert source["format"] == str(detect_ros_form(bag))
    assert source["sha256"] == meta["session"]["source_sha256"]
    assert attached and all(name.startswith(bag.name) for name in attached)


@pytest.fixture(scope="module")
def short(record) -> ImuRecord:
    return record.slice(slice(0, 500))


@pytest.mark.parametrize("form", FORMS)
def test_samples_map_from_flu_to_rfu_and_sort_by_header_stamp(form, short, tmp_path) -> None:
    stamps = np.rint(short.time_s * NS_PER_S).astype(np.int64)
    stored = np.arange(len(short))
    stored[[10, 11]] = stored[[11, 10]]  # stored out of order: sorted back by header stamps
    bag = write_bag(bag_path(tmp_path, form), form, short.slice(stored),
                    stamps_ns=stamps[stored])
    src = RosbagSamples(bag, detect_ros_form(bag), SourceOptions(), block_samples=64)
    try:
        blocks = list(src.blocks())
        kinds = [f.kind for f in src.diagnostics().faults]
    finally:
        src.close()
    got = ImuRecord.concat(blocks, src.period_s)
    assert kinds == [FaultKind.OUT_OF_ORDER]
    assert src.period_s == pytest.approx(short.period_s, rel=1e-9)
    np.testing.assert_allclose(got.time_s, short.time_s, atol=1e-9)
    np.testing.assert_allclose(got.dtheta_rad, short.dtheta_rad, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(got.dv_mps, short.dv_mps, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(got.sequence, np.arange(len(short)))


def test_ingested_bag_reads_back_in_the_project_frame(short, tmp_path) -> None:
    bag = write_bag(tmp_path / "unit.bag", "ros1", short)
    archive = tmp_path / "unit.mcap"
    ingest(bag, archive, session=SESSION, source=SourceOptions(time="log", attach=False))
    back, _ = read_imu_record(archive)
    np.testing.assert_allclose(back.dtheta_rad, short.dtheta_rad, rtol=1e-6, atol=1e-15)
    with open(archive, "rb") as fh:
        reader = make_reader(fh)
        assert [a.name for a in reader.iter_attachments()] == []
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    assert meta["source"]["time"] == "log" and meta["source"]["attached"] == "false"
    info = inspect_archive(archive)
    assert info["source"] == meta["source"]
    assert "source   format=ros1-bag, name=unit.bag, topic=/imu/data_raw" in format_inspection(info)


# --- axis maps ----------------------------------------------------------------------------


def test_flu_to_rfu_is_the_rotation_of_the_frames() -> None:
    flu = parse_frame("flu")
    # A rotation about the unit's forward axis, right side down (roll right), is about x of
    # FLU and about Y of RFU; a turn to the left about z of both.
    np.testing.assert_array_equal(flu.to_rfu(np.array([[1.0, 0.0, 0.0]])), [[0.0, 1.0, 0.0]])
    np.testing.assert_array_equal(flu.to_rfu(np.array([[0.0, 1.0, 0.0]])), [[-1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(flu.to_rfu(np.array([[0.0, 0.0, 1.0]])), [[0.0, 0.0, 1.0]])
    # a proper rotation (+90 deg about z), the same in explicit form
    assert np.linalg.det(flu.matrix) == pytest.approx(1.0)
    np.testing.assert_array_equal(parse_frame("-y,x,z").matrix, flu.matrix)
    frd = parse_frame("frd")
    # FRD's z down is RFU's -Z; its x forward RFU's Y
    np.testing.assert_array_equal(frd.to_rfu(np.array([[1.0, 2.0, 3.0]])), [[2.0, 1.0, -3.0]])
    np.testing.assert_array_equal(parse_frame("rfu").matrix, np.eye(3))
    # a rotated vector maps to the rotated mapped vector: M R M^T is a rotation in RFU
    rng = np.random.default_rng(0)
    v = rng.normal(size=(5, 3))
    c, s = np.cos(0.3), np.sin(0.3)
    r_flu = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    m = flu.matrix
    np.testing.assert_allclose(flu.to_rfu(v @ r_flu.T), v @ m.T @ (m @ r_flu @ m.T).T)


@pytest.mark.parametrize(("text", "words"), [
    ("ned", "expected rfu, flu, frd"),
    ("x,y", "expected rfu, flu, frd"),
    ("x,x,z", "each of x, y, z once"),
    ("x,w,z", "axis 'w'"),
    ("y,x,z", "mirrors"),
])
def test_bad_frame_is_one_line(text, words) -> None:
    with pytest.raises(PipelineError, match=words) as err:
        parse_frame(text)
    assert "\n" not in str(err.value)


# --- time faults --------------------------------------------------------------------------


def _stamps(n: int = 3000, period_ns: int = 2_500_000) -> np.ndarray:
    return 10**18 + np.arange(n, dtype=np.int64) * period_ns


def test_clean_stamps_have_no_finding() -> None:
    f = examine_stamps(_stamps())
    assert f.faults == [] and f.order is None
    assert f.period_s == pytest.approx(0.0025)


def test_period_is_robust_to_gaps_duplicates_and_outliers() -> None:
    s = _stamps()
    s = np.concatenate([s[:100], s[99:100], s[110:]])  # a duplicate and a gap of 10
    s[2000] += 900_000  # one step far off
    f = examine_stamps(s)
    assert f.period_s == pytest.approx(0.0025, rel=1e-4)
    kinds = [x.kind for x in f.faults]
    assert kinds.count(FaultKind.DUPLICATE) == 1 and kinds.count(FaultKind.GAP) == 1
    gap = next(x for x in f.faults if x.kind == FaultKind.GAP)
    assert gap.count == 10 and f.samples_missing == 10 and f.duplicates_dropped == 1
    assert f.sequence[-1] == 3000 - 1
    assert f.fault_stamps_ns.size == len(f.faults)


def test_out_of_order_jitter_and_rate_change_are_found_with_their_times() -> None:
    rng = np.random.default_rng(1)
    s = _stamps(4000) + rng.normal(0, 100_000, 4000).astype(np.int64)  # 4 % jitter
    s[500], s[501] = s[501], s[500]
    f = examine_stamps(s)
    kinds = {x.kind for x in f.faults}
    assert kinds == {FaultKind.OUT_OF_ORDER, FaultKind.JITTER}
    assert np.all(np.diff(f.stamps_ns) > 0) and f.order is not None
    jitter = next(x for x in f.faults if x.kind == FaultKind.JITTER)
    assert "spread" in jitter.message and "us" in jitter.message
    slow = np.concatenate([_stamps(3000), _stamps(3000)[-1] + np.arange(1, 3001) * 5_000_000])
    f = examine_stamps(slow)
    change = [x for x in f.faults if x.kind == FaultKind.RATE_CHANGE]
    assert len(change) == 1 and "400 Hz to 200 Hz" in change[0].message


def test_examining_stamps_in_place_keeps_four_arrays_a_sample_and_the_same_findings() -> None:
    """With ``overwrite_input`` the stamps are sorted in place: the examination's traced peak
    above its input grows by four 8-byte arrays a sample (the permutation, the steps, the
    whole periods, one float temporary) and a 1-byte mask, 33 B; the sorted copy beside the
    input would make it 41. The slope between two lengths drops numpy's fixed overheads; the
    0.5 B of slack is for the findings' few small objects."""
    import tracemalloc

    def swapped(n: int) -> np.ndarray:
        s = _stamps(n)
        s[1::100], s[0::100] = s[0::100], s[1::100].copy()  # 1 % out of order
        return s

    def peak(n: int) -> int:
        s = swapped(n)
        tracemalloc.start()
        examine_stamps(s, overwrite_input=True)
        top = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return top

    small, large = peak(100_000), peak(300_000)
    assert (large - small) / 200_000 < 33.5, (small, large)
    kept, in_place = examine_stamps(swapped(5000)), examine_stamps(swapped(5000),
                                                                    overwrite_input=True)
    for name in ("stamps_ns", "order", "sequence", "fault_stamps_ns"):
        assert np.array_equal(getattr(kept, name), getattr(in_place, name)), name
    assert (kept.period_s, kept.faults) == (in_place.period_s, in_place.faults)


# --- bad inputs: one line each ------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny(record) -> ImuRecord:
    return record.slice(slice(0, 50))


def _one_line(call, words: str) -> None:
    with pytest.raises(PipelineError, match=words) as err:
        call()
    assert "\n" not in str(err.value), str(err.value)


@pytest.mark.parametrize("form", FORMS)
def test_bad_bag_inputs_are_one_line_each(form, tiny, tmp_path) -> None:
    two = write_bag(bag_path(tmp_path, form), form, tiny, extra_imu_topic="/imu2",
                    temperature_topic="/temp")
    out = tmp_path / "out.mcap"
    _one_line(lambda: ingest(two, out), r"several sensor_msgs/msg/Imu topics \(/imu/data_raw, "
              r"/imu2\): choose one with --topic")
    _one_line(lambda: ingest(two, out, source=SourceOptions(topic="/nope")),
              "--topic /nope: no such topic")
    _one_line(lambda: ingest(two, out, source=SourceOptions(topic="/temp")),
              "--topic /temp: carries sensor_msgs/msg/Temperature, expected sensor_msgs/msg/Imu")
    _one_line(lambda: ingest(two, out, source=SourceOptions(topic="/imu2",
                                                            temperature_topic="/imu2")),
              "--temperature-topic /imu2: carries sensor_msgs/msg/Imu")
    _one_line(lambda: ingest(two, out, source=SourceOptions(topic="/imu2", time="utc")),
              "--time 'utc': expected header or log")
    _one_line(lambda: ingest(two, out, source=SourceOptions(topic="/imu2", frame="ned")),
              "--frame 'ned'")
    assert not out.exists()


def test_a_bag_without_imu_or_with_one_message_is_one_line(tiny, tmp_path) -> None:
    bag = tmp_path / "temp-only.bag"
    with Writer1(bag) as w:
        conn = w.add_connection("/t", "sensor_msgs/msg/Temperature", typestore=TS1)
        msg = TS1.types["sensor_msgs/msg/Temperature"](
            header=TS1.types["std_msgs/msg/Header"](seq=0, stamp=stamp(TS1, 5), frame_id=""),
            temperature=20.0, variance=0.0)
        w.write(conn, 5, TS1.serialize_ros1(msg, "sensor_msgs/msg/Temperature"))
    out = tmp_path / "out.mcap"
    _one_line(lambda: ingest(bag, out), r"no sensor_msgs/msg/Imu topic \(topics: /t "
              r"\(sensor_msgs/msg/Temperature\)\)")
    one = write_bag(tmp_path / "one.bag", "ros1", tiny.slice(slice(0, 1)))
    _one_line(lambda: ingest(one, out), "fewer than two distinct stamps")


def test_a_truncated_bag_is_one_line(tiny, tmp_path) -> None:
    bag = write_bag(tmp_path / "unit.bag", "ros1", tiny)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(bag.read_bytes()[:200])
    _one_line(lambda: ingest(cut, tmp_path / "out.mcap"), "cut.bag: not a readable ros1-bag")


def test_our_own_archive_keeps_its_message(short, tmp_path) -> None:
    bag = write_bag(tmp_path / "unit.bag", "ros1", short)
    archive = tmp_path / "unit.mcap"
    ingest(bag, archive, session=SESSION)
    assert detect_ros_form(archive) is None
    assert detect_ros_form(bag) == DumpForm.ROS1_BAG
    _one_line(lambda: ingest(archive, tmp_path / "again.mcap"),
              "is an MCAP archive, not a unit dump")


@pytest.mark.parametrize("form", FORMS)
def test_memory_of_the_blocks_does_not_grow_with_the_bag(form, tmp_path) -> None:
    """Pass 2 holds one block, one chunk of the bag and the messages read ahead of their
    place, not the bag: past the first chunks, the peak of Python allocations grows by the
    per-sample arrays alone (stamps, permutation, sequence, mask: 25 B a sample) and what the
    storage keeps (sqlite3's cursor: about 30 B)."""
    import tracemalloc

    def peak(n: int) -> int:
        stamps = 10**18 + np.arange(n, dtype=np.int64) * 2_500_000
        stamps[1::50], stamps[0::50] = stamps[0::50], stamps[1::50].copy()  # out of order
        folder = tmp_path / str(n)
        folder.mkdir()
        bag = write_same_messages(bag_path(folder, form), form, stamps)
        tracemalloc.start()
        src = RosbagSamples(bag, detect_ros_form(bag), block_samples=512)
        try:
            for _ in src.blocks():
                pass
        finally:
            src.close()
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return top

    small, large = peak(12_000), peak(36_000)
    assert large - small < 24_000 * 64 + 200_000, (small, large)


def test_no_attach_leaves_a_unit_dump_out_and_keeps_its_sha256(tmp_path) -> None:
    dump = tmp_path / "unit.bin"
    simulate_to_file(SimConfig(duration_s=5.0, seed=2), dump)
    out = tmp_path / "unit.mcap"
    result = ingest(dump, out, source=SourceOptions(attach=False))
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        assert [a.name for a in reader.iter_attachments()] == []
    assert len(result.session.source_sha256 or "") == 64
