"""/nav written as produced: calibrate's nav_sink and process's streamed /nav channels.

calibrate(..., nav_sink=...) gives the navigator's outputs of both modes block after block
(the blocks the record is read in) and keeps only the control span's; the blocks together
must be the whole NavResult of a calibration without a sink, bit for bit, with the same
estimates, whichever way the record is cut: 2000 and 1500 samples put block boundaries
exactly on the end of alignment (sample 6000, where control switches on: nav time 0) and
the end of control (sample 12,000); 7 cuts an output block (10 samples) and an alignment.
process() writes the /nav channels from the sink: read back with the mcap library, every
message equals the one the whole NavResult gives written in one call per channel (the way
before the sink), and every chunk holds the same messages; a failure after /nav was
written leaves no file.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from mcap.reader import make_reader
from support.imu_archive import write_imu_archive
from support.oracles import assess_motion, choose_span

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.reader import read_imu_record
from pipeline.archive.timebase import log_time_ns
from pipeline.archive.writer import ArchiveWriter
from pipeline.core.errors import CalibrationError
from pipeline.core.session import Session
from pipeline.core.site import Site
from pipeline.core.vocabulary import (
    CONTROL_RATE_TOPIC,
    MODES,
    attitude_error_topic,
    attitude_topic,
    velocity_topic,
)
from pipeline.nav.blocks import as_blocks
from pipeline.nav.calibration import NavBlock, calibrate
from pipeline.nav.gains import DEFAULT_GAINS
from pipeline.nav.rotations import attitude_error, quat_from_dcm
from pipeline.nav.settings import CalibrationSettings
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

CFG = SimConfig(duration_s=200.0, seed=21, gyro_bias_dph=(0.6, -0.9, 1.3))
FIELDS = ("time_s", "c_b_n", "velocity_enu_mps", "lat_rad", "lon_rad", "control_rate_radps",
          "nav_rate_body_radps")


@pytest.fixture(scope="module")
def record():
    rec, _ = simulate_record(CFG)
    return rec


def _calibrate(rec, chunk: int | None, gains=DEFAULT_GAINS, sink=None, control_s=60.0):
    return calibrate(as_blocks(rec.dtheta_rad, rec.dv_mps, rec.period_s, chunk), None,
                     period_s=rec.period_s,
                     site=Site(CFG.latitude_deg, heading_ref_deg=CFG.heading_deg),
                     settings=CalibrationSettings(align_s=60.0, control_s=control_s, gains=gains),
                     nav_sink=sink)


def _assert_same_estimates(want, got) -> None:
    for m, est in want.estimates.items():
        other = got.estimates[m]
        assert est is not None and other is not None, m
        for name in ("bias_dph", "sigma_dph", "running_time_s", "running_bias_dph",
                     "running_sigma_dph"):
            assert np.array_equal(getattr(est, name), getattr(other, name), equal_nan=True), \
                (m, name)
        assert (est.window_start_s, est.window_end_s) == (other.window_start_s,
                                                          other.window_end_s), m
    assert want.verification == got.verification


@pytest.mark.parametrize(("chunk", "gains"), [(2000, DEFAULT_GAINS), (1500, DEFAULT_GAINS),
                                              (7, DEFAULT_GAINS), (2000, None)])
def test_sink_blocks_are_the_whole_nav_result(record, chunk, gains) -> None:
    want = _calibrate(record, None, gains)
    blocks: list[NavBlock] = []
    got = _calibrate(record, chunk, gains, sink=blocks.append)
    assert got.nav is None and want.nav is not None
    # the blocks follow each other from output 0 to the last, as the record was read
    firsts = [b.first for b in blocks]
    sizes = [len(b.nav.time_s) for b in blocks]
    assert firsts == list(np.cumsum([0, *sizes[:-1]]))
    assert sum(sizes) == len(want.nav.time_s) == (200 - 60) * 10
    if chunk in (2000, 1500):  # a block starts where alignment ends and where control ends
        assert 0 in firsts and (60 * 10) in firsts
    for name in FIELDS:
        joined = np.concatenate([getattr(b.nav, name) for b in blocks], axis=-1 if name ==
                                "time_s" else 1)
        assert np.array_equal(joined, getattr(want.nav, name)), name
    assert all(np.array_equal(b.c_ref, want.c_ref) and b.nav_start_s == want.nav_start_s
               for b in blocks)
    _assert_same_estimates(want, got)


@pytest.mark.parametrize("chunk", [2000, 7])
def test_control_over_the_whole_record_gives_the_same_estimates_with_a_sink(record,
                                                                             chunk) -> None:
    # control_s None (--control-s all): the controlled window may lie anywhere, so every
    # output is kept, as the controlled estimate's inputs only (heading error, body nav rate,
    # velocity of the controlled mode, converted feed by feed): the estimates must be those of
    # the whole NavResult bit for bit, and the sink still gets every output of both modes.
    want = _calibrate(record, None, control_s=None)
    blocks: list[NavBlock] = []
    got = _calibrate(record, chunk, sink=blocks.append, control_s=None)
    assert got.nav is None
    assert sum(len(b.nav.time_s) for b in blocks) == len(want.nav.time_s) == (200 - 60) * 10
    _assert_same_estimates(want, got)
    ctl = got.estimates["controlled"]
    assert ctl is not None and ctl.window_end_s > 60.0 + 60.0  # past the default 60 s control


def _nav_old_way(w: ArchiveWriter, cal, t0_unit_s: float) -> None:
    """The /nav channels of the whole NavResult, one write_messages call each (process's
    writing before the sink)."""
    nav = cal.nav
    stamp = log_time_ns(t0_unit_s + cal.nav_start_s + nav.time_s, None)
    phi = attitude_error(nav.c_b_n, cal.c_ref)
    for b, mode in enumerate(MODES):
        q = quat_from_dcm(nav.c_b_n[b])
        w.write_messages(attitude_topic(mode), sch.QUATERNION_STAMPED, stamp,
                         codec.encode_quaternion_stamped(stamp, q[:, [1, 2, 3, 0]]))
        vel = np.zeros((len(stamp), 3))
        vel[:, :2] = nav.velocity_enu_mps[b]
        w.write_messages(velocity_topic(mode), sch.VECTOR3_STAMPED, stamp,
                         codec.encode_vector3_stamped(stamp, vel))
        w.write_messages(attitude_error_topic(mode), sch.VECTOR3_STAMPED, stamp,
                         codec.encode_vector3_stamped(stamp, phi[b]))
    w.write_messages(CONTROL_RATE_TOPIC, sch.VECTOR3_STAMPED, stamp,
                     codec.encode_vector3_stamped(stamp, nav.control_rate_radps[1]))


def _nav_messages(path):
    """topic -> [(log_time, publish_time, sequence, data)] and topic -> sorted
    [(start, end, message count)] of its chunks."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        ids = {c.id: c.topic for c in summary.channels.values() if c.topic.startswith("/nav/")}
        msgs: dict[str, list] = {t: [] for t in ids.values()}
        for _, ch, m in reader.iter_messages(topics=list(ids.values()), log_time_order=True):
            msgs[ch.topic].append((m.log_time, m.publish_time, m.sequence, m.data))
        chunks: dict[str, list] = {t: [] for t in ids.values()}
        for ci in summary.chunk_indexes:
            (cid,) = ci.message_index_offsets
            if cid in ids:
                chunks[ids[cid]].append((ci.message_start_time, ci.message_end_time,
                                         ci.uncompressed_size))
    return msgs, {t: sorted(c) for t, c in chunks.items()}, ids


def test_process_writes_the_nav_of_the_whole_result(record, tmp_path, monkeypatch) -> None:
    # Chunks of 16 KiB: about 180-230 /nav messages each, so the 1400 outputs of each channel
    # fill several chunks and the sink's writing in multiples of a chunk is exercised.
    monkeypatch.setitem(ArchiveWriter.__init__.__kwdefaults__, "chunk_size", 16 << 10)
    session = Session(latitude_deg=CFG.latitude_deg, heading_ref_deg=CFG.heading_deg)
    archive = write_imu_archive(tmp_path / "raw.mcap", record, np.ones(len(record), bool),
                                session)
    out = tmp_path / "out.mcap"
    result = process(archive, out, ProcessOptions(gains=DEFAULT_GAINS, control_s=60.0))
    assert result.calibration.nav is None
    # the calibration process made, of the arrays, without a sink: its whole NavResult
    full, _ = read_imu_record(archive)
    whole, _ = choose_span(full, "fill", 1.0)
    motion, _ = assess_motion(whole)
    want = calibrate(whole.dtheta_rad, whole.dv_mps, period_s=whole.period_s,
                     site=Site(CFG.latitude_deg, heading_ref_deg=CFG.heading_deg),
                     settings=CalibrationSettings(gains=DEFAULT_GAINS, control_s=60.0),
                     quiet_blocks=motion.quiet)
    ref = tmp_path / "ref.mcap"
    with ArchiveWriter(ref) as w:
        w.copy_from(archive, topics=["/imu/data", "/imu/temperature"], metadata=[],
                    attachments=[])
        _nav_old_way(w, want, float(whole.time_s[0] - whole.period_s))
    got_msgs, got_chunks, got_ids = _nav_messages(out)
    want_msgs, want_chunks, want_ids = _nav_messages(ref)
    assert got_ids == want_ids  # the same channel ids
    assert len(got_msgs) == 7
    for topic, msgs in want_msgs.items():
        assert len(msgs) == 1400, topic
        assert got_msgs[topic] == msgs, topic
        assert len(want_chunks[topic]) >= 4, topic
        assert got_chunks[topic] == want_chunks[topic], topic
    ests = dataclasses.asdict(result.calibration.estimates["controlled"])
    assert np.array_equal(ests["bias_dph"], want.estimates["controlled"].bias_dph)


def test_a_failure_after_the_nav_was_written_leaves_no_file(tmp_path) -> None:
    # 150 s: the /nav channels are written while calibrating (the writer is open), then the
    # traditional estimate the passport asks for is missing (90 s after alignment, under its
    # 120 s): the error leaves neither the output nor its temporary file.
    rec, _ = simulate_record(dataclasses.replace(CFG, duration_s=150.0))
    session = Session(latitude_deg=CFG.latitude_deg, heading_ref_deg=CFG.heading_deg)
    archive = write_imu_archive(tmp_path / "raw.mcap", rec, np.ones(len(rec), bool), session)
    with pytest.raises(CalibrationError, match="no traditional estimate"):
        process(archive, tmp_path / "out.mcap", ProcessOptions(passport_method="traditional"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["raw.mcap"]
