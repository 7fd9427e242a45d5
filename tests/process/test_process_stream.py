"""Process reads its record in passes: the same calibration as the whole record in memory.

A 200 s record at 100 Hz written with small chunks (about 110 samples each) has a gap exactly
on a chunk boundary, a gap inside a chunk and a disturbed second (a rotation that comes back);
the chunked record (pipeline.process.passes, with no cache and with all of it cached) gives the
calibration of the whole-record path (read_imu_record, choose_span, assess_motion, calibrate
of the arrays) bit for bit, and process() writes those estimates.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from support.imu_archive import write_imu_archive
from support.oracles import assess_motion, choose_span

from pipeline.archive.reader import ArchiveReader, read_imu_record
from pipeline.core.session import Session
from pipeline.core.site import Site
from pipeline.nav.calibration import Calibration, calibrate
from pipeline.nav.gains import DEFAULT_GAINS
from pipeline.nav.settings import CalibrationSettings
from pipeline.process import passes as recordsource
from pipeline.process.passes import ArchiveRecord, SpanRecord, plan_span
from pipeline.process.spans import assess_motion_sums
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record
from pipeline.view.load import imu_plan, load_view_data

CFG = SimConfig(duration_s=200.0, seed=8, gyro_bias_dph=(0.4, 1.1, -0.9))
DISTURBED_S = 150


def _calibrate(source, quiet, period_s: float) -> Calibration:
    return calibrate(*source, period_s=period_s,
                     site=Site(CFG.latitude_deg, heading_ref_deg=CFG.heading_deg),
                     settings=CalibrationSettings(gains=DEFAULT_GAINS), quiet_blocks=quiet)


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    rec, _ = simulate_record(CFG)
    # a 0.05 deg turn about Z within second 150, turned back within second 151 (180 deg/h
    # of 1-s mean rate in both, against the 7.9 deg/h threshold)
    k = DISTURBED_S * 100
    rec.dtheta_rad[k:k + 100, 2] += math.radians(0.05) / 100
    rec.dtheta_rad[k + 100:k + 200, 2] -= math.radians(0.05) / 100
    session = Session(latitude_deg=CFG.latitude_deg, heading_ref_deg=CFG.heading_deg)
    path = write_imu_archive(tmp_path_factory.mktemp("s") / "whole.mcap", rec,
                             np.ones(len(rec), bool), session)
    per_chunk = len(next(ArchiveReader(path).iter_imu())["log_time_ns"])
    keep = np.ones(len(rec), bool)
    keep[[5 * per_chunk, 9000, 9001]] = False  # on the 5th chunk boundary, inside a chunk
    return write_imu_archive(path.with_name("gaps.mcap"), rec, keep, session)


@pytest.mark.parametrize("cache_bytes, spill", [(0, False), (0, True), (56 * 7000, True),
                                               (1 << 30, False)])
def test_chunked_record_calibrates_as_the_whole_record(archive, tmp_path, cache_bytes,
                                                       spill) -> None:
    full, _ = read_imu_record(archive)
    whole, _ = choose_span(full, "fill", 1.0)
    motion, moved = assess_motion(whole)
    assert moved is None and not motion.quiet[DISTURBED_S] and motion.quiet.sum() == 198
    want = _calibrate((whole.dtheta_rad, whole.dv_mps), motion.quiet, whole.period_s)

    raw = ArchiveRecord(archive, cache_bytes=cache_bytes, spill_dir=tmp_path if spill else None)
    assert raw.spilled_samples == (raw.n_samples - raw.cached_samples if spill else 0)
    plan, _ = plan_span(raw, "fill", 1.0)
    span = SpanRecord(raw, plan)
    th = np.concatenate([a for a, _ in span.blocks()])
    per = 100
    k = len(th) // per
    sums = (th[:k * per].reshape(k, per, 3).sum(axis=1),
            np.concatenate([b for _, b in span.blocks()])[:k * per].reshape(k, per, 3)
            .sum(axis=1))
    motion2, _ = assess_motion_sums(*sums, period_s=span.period_s, n_samples=span.n_samples)
    assert np.array_equal(motion2.quiet, motion.quiet)
    got = _calibrate((span, None), motion2.quiet, span.period_s)
    for m, est in want.estimates.items():
        other = got.estimates[m]
        assert est is not None and other is not None
        assert np.array_equal(est.bias_dph, other.bias_dph), m
        assert np.array_equal(est.sigma_dph, other.sigma_dph), m
        assert np.array_equal(est.running_bias_dph, other.running_bias_dph, equal_nan=True), m
    assert np.array_equal(want.nav.c_b_n, got.nav.c_b_n)
    assert want.verification == got.verification


def test_process_writes_the_whole_record_estimates(archive, tmp_path) -> None:
    full, session = read_imu_record(archive)
    whole, _ = choose_span(full, "fill", 1.0)
    motion, _ = assess_motion(whole)
    result = process(archive, tmp_path / "out.mcap",
                     ProcessOptions(overwrite=True, gains=DEFAULT_GAINS, control_s=60.0))
    assert result.span.filled_samples == 3
    want = calibrate(whole.dtheta_rad, whole.dv_mps, period_s=whole.period_s,
                     site=Site(session.latitude_deg or 0.0,
                               heading_ref_deg=session.heading_ref_deg or 0.0),
                     settings=CalibrationSettings(gains=DEFAULT_GAINS), quiet_blocks=motion.quiet)
    for m, est in want.estimates.items():
        assert est is not None
        got = result.calibration.estimates[m]
        assert got is not None and np.array_equal(est.bias_dph, got.bias_dph), m
        # windows in record seconds of the archive: the span starts at its first sample
        assert got.window_start_s == est.window_start_s


def test_view_envelope_from_the_process_pass_is_the_view_own(archive, tmp_path) -> None:
    """pipeline run reduces /imu/data for the view during process's first pass: the same
    envelope as the view's own read of the processed archive, bit for bit (gaps on a chunk
    boundary and inside one; 7 Hz gives blocks of 14 samples, which straddle the chunks)."""
    raw_rate_hz = 7.0
    plan = imu_plan(archive, raw_rate_hz)
    assert plan is not None and plan.block == 14
    reducer = plan.reducer()
    out = tmp_path / "out.mcap"
    process(archive, out, ProcessOptions(overwrite=True, gains=DEFAULT_GAINS, control_s=60.0),
            imu_blocks=reducer.add)
    tapped = reducer.result()
    own = load_view_data(out, raw_rate_hz).imu_envelope
    assert tapped.n_samples == own.n_samples == len(read_imu_record(archive)[0])
    for name in ("time_ns", "gyro_mean", "gyro_min", "gyro_max", "accel_mean", "accel_min",
                 "accel_max"):
        np.testing.assert_array_equal(getattr(tapped, name), getattr(own, name), err_msg=name)
    assert (tapped.block, tapped.end_ns, tapped.t0_ns) == (own.block, own.end_ns, own.t0_ns)
    # the view takes an envelope of its own plan (a marked one shows it was used) and reads
    # the archive for any other
    marked = dataclasses.replace(tapped, gyro_max=tapped.gyro_max + 1.0)
    used = load_view_data(out, raw_rate_hz, imu_envelope=marked).imu_envelope
    np.testing.assert_array_equal(used.gyro_max, own.gyro_max + 1.0)
    for other in (dataclasses.replace(marked, block=13), dataclasses.replace(marked, t0_ns=0),
                  dataclasses.replace(marked, n_samples=own.n_samples - 1)):
        got = load_view_data(out, raw_rate_hz, imu_envelope=other).imu_envelope
        np.testing.assert_array_equal(got.gyro_max, own.gyro_max)


def test_process_with_the_record_past_the_cache_writes_the_same_estimates(
        archive, tmp_path, monkeypatch) -> None:
    """The whole stage with 5000 of the 19,997 samples cached and the rest spilled (gaps on
    a chunk boundary and inside one): the estimates of the stage with all of it cached."""
    opts = ProcessOptions(overwrite=True, gains=DEFAULT_GAINS, control_s=60.0)
    cached = process(archive, tmp_path / "cached.mcap", opts)
    made: list[recordsource.Spill] = []

    class CountedSpill(recordsource.Spill):
        def __init__(self, directory) -> None:
            super().__init__(directory)
            made.append(self)

    monkeypatch.setattr(recordsource, "CACHE_BYTES", 56 * 5000)
    monkeypatch.setattr(recordsource, "Spill", CountedSpill)
    # into a directory that does not exist yet: the spill goes to its existing parent
    spilled = process(archive, tmp_path / "new" / "spilled.mcap", opts)
    assert (tmp_path / "new" / "spilled.mcap").is_file()
    assert len(made) == 1 and made[0].end == len(read_imu_record(archive)[0])
    assert made[0].start[0] <= 5000
    for m, est in cached.calibration.estimates.items():
        other = spilled.calibration.estimates[m]
        assert est is not None and other is not None
        assert np.array_equal(est.bias_dph, other.bias_dph), m
        assert np.array_equal(est.sigma_dph, other.sigma_dph), m
    assert cached.calibration.verification == spilled.calibration.verification
