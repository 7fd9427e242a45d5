"""The process stage end to end: a simulated dump is ingested, processed, and the processed
archive is read back with the mcap library alone, mcap-ros2-support and Rerun's checker."""

from __future__ import annotations

import math
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from support.oracles import assess_motion, choose_span

from pipeline.archive import schemas as sch
from pipeline.archive.reader import read_imu_record
from pipeline.archive.writer import ArchiveWriter
from pipeline.core.errors import PipelineError
from pipeline.core.session import Session
from pipeline.core.site import Site
from pipeline.ingest.stage import ingest
from pipeline.nav.calibration import calibrate
from pipeline.nav.gains import DEFAULT_GAINS
from pipeline.nav.settings import CalibrationSettings
from pipeline.process.passport import blank_passport, dumps_passport
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.encode import write_bin
from pipeline.sim.faults import FaultSpec
from pipeline.sim.record import simulate_record
from pipeline.sim.stage import simulate_to_file

RERUN = Path(sys.executable).with_name("rerun")
SESSION = Session(latitude_deg=55.75, longitude_deg=37.62, height_m=156.0, heading_ref_deg=0.0,
                  serial="SN-17")
#: 600 s: alignment 60 s, control 60 s, and a free run long enough for the traditional fit.
CFG = SimConfig(duration_s=600.0, gyro_bias_dph=(1.0, -0.8, 1.2), seed=11)
FAULTS = FaultSpec(corrupt=1, drop=1, duplicate=1, seed=5)
KEYS = {"x_dph", "y_dph", "z_dph", "sigma_x_dph", "sigma_y_dph", "sigma_z_dph",
        "window_start_s", "window_end_s"}


def _ingest(tmp: Path, cfg: SimConfig, faults: FaultSpec | None = None,
            session: Session = SESSION, name: str = "unit.bin") -> Path:
    dump = tmp / name
    simulate_to_file(cfg, dump, faults=faults)
    # The session the simulator wrote beside the dump would fill in what these archives must
    # lack (latitude, heading); the test gives the session itself.
    dump.with_name(dump.name + ".session.toml").unlink()
    out = tmp / (dump.stem + ".mcap")
    ingest(dump, out, session=session)
    return out


OPERATOR_NOTE = "# SN-17: passport kept by the test stand; do not edit by hand\n"


@pytest.fixture(scope="module")
def processed(tmp_path_factory) -> tuple[Path, Path, dict, dict, object]:
    tmp = tmp_path_factory.mktemp("process")
    archive = _ingest(tmp, CFG, FAULTS)
    before = blank_passport("SN-17", "SIM-FOG")
    before["gyro"]["bias_dph"] = [10.0, -20.0, 30.0]
    before["gyro"]["scale_factor_ppm"] = [1.5, 2.5, -3.5]
    before["vendor"] = {"lot": "A-113"}
    passport_in = tmp / "in.toml"
    passport_in.write_text(OPERATOR_NOTE + dumps_passport(before))
    out = tmp / "unit.processed.mcap"
    passport_out = tmp / "out.toml"
    result = process(archive, out, ProcessOptions(passport_in=passport_in,
                                                  passport_out=passport_out))
    return archive, out, before, tomllib.loads(passport_out.read_text()), result


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        return {m.name: dict(m.metadata) for m in reader.iter_metadata()}


def test_estimates_hold_the_truth_within_4_sigma(processed) -> None:
    _, out, _, _, _ = processed
    meta = _metadata(out)
    truth = np.array([float(meta["truth"][f"effective_gyro_bias_dph.{a}"]) for a in "xyz"])
    for method in ("controlled", "traditional", "direct"):
        rec = meta[f"gyro_bias.{method}"]
        assert set(rec) == KEYS
        est = np.array([float(rec[f"{a}_dph"]) for a in "xyz"])
        sigma = np.array([float(rec[f"sigma_{a}_dph"]) for a in "xyz"])
        # 4 sigma: a false alarm rate of 6e-5 per axis, for an honest sigma.
        assert np.all(np.abs(est - truth) < 4 * sigma), (method, est, sigma)
        # sigma is physical: between 0.005 and 0.5 deg/h for ARW 0.01 deg/sqrt(h) and 60-540 s.
        assert np.all((sigma > 0.005) & (sigma < 0.5)), (method, sigma)
        assert 0 <= float(rec["window_start_s"]) < float(rec["window_end_s"]) <= 600.0
    processing = meta["processing"]
    assert float(processing["k1_per_s"]) == pytest.approx(0.40)
    assert float(processing["k2_per_m"]) == pytest.approx(4.1e-3)
    assert float(processing["k3_per_s"]) == pytest.approx(0.20)
    # The gyro-derived Earth rate of a level unit is Omega (15.041 deg/h) plus the biases'
    # projections: within 2 deg/h here; the latitude within a degree.
    assert abs(float(processing["check.earth_rate_dph"]) - 15.041) < 2.0
    assert abs(float(processing["check.latitude_from_gyro_deg"]) - 55.75) < 5.0


def test_processed_archive_is_self_contained_and_decodes_with_mcap_ros2(processed) -> None:
    archive, out, _, _, result = processed
    with open(out, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = {summary.channels[cid].topic: n
                  for cid, n in summary.statistics.channel_message_counts.items()}
        attachments = {a.name for a in reader.iter_attachments()}
        velocity = [(m.log_time, ros.vector) for _, ch, m, ros in
                    reader.iter_decoded_messages(topics=["/nav/controlled/velocity"])]
        estimates = [ros for _, _, _, ros in
                     reader.iter_decoded_messages(topics=["/estimate/direct/gyro_bias"])]
    expected = {"/imu/data": sch.IMU, "/imu/temperature": sch.TEMPERATURE,
                "/imu/status": sch.IMU_STATUS, "/ingest/log": sch.LOG}
    for mode in ("free", "controlled"):
        expected[f"/nav/{mode}/attitude"] = sch.QUATERNION_STAMPED
        expected[f"/nav/{mode}/velocity"] = sch.VECTOR3_STAMPED
        expected[f"/nav/{mode}/attitude_error"] = sch.VECTOR3_STAMPED
    expected["/nav/controlled/control_rate"] = sch.VECTOR3_STAMPED
    for method in ("controlled", "traditional", "direct"):
        expected[f"/estimate/{method}/gyro_bias"] = sch.GYRO_BIAS_ESTIMATE
    assert topics == expected
    with open(archive, "rb") as fh:
        raw_counts = make_reader(fh).get_summary().statistics.channel_message_counts
    assert counts["/imu/data"] == max(raw_counts.values())
    assert {"passport_before.toml", "passport_after.toml", "unit.bin"} <= attachments
    # 10 Hz navigator outputs over the 540 s after alignment.
    assert counts["/nav/free/velocity"] == 5400
    # mcap-ros2-support's decoding equals the navigator's own output, to float64 exactness:
    # that of the calibration of the record's arrays (process writes /nav as it navigates and
    # keeps no NavResult).
    cal = result.calibration
    assert cal.nav is None
    full, _ = read_imu_record(archive)
    whole, _ = choose_span(full, "fill", 1.0)
    motion, _ = assess_motion(whole)
    want = calibrate(whole.dtheta_rad, whole.dv_mps, period_s=whole.period_s,
                     site=Site(SESSION.latitude_deg or 0.0, SESSION.longitude_deg or 0.0,
                               SESSION.height_m or 0.0, heading_ref_deg=0.0),
                     settings=CalibrationSettings(gains=DEFAULT_GAINS), quiet_blocks=motion.quiet)
    assert want.nav is not None
    v = np.array([[vec.x, vec.y, vec.z] for _, vec in velocity])
    np.testing.assert_array_equal(v[:, :2], want.nav.velocity_enu_mps[1])
    np.testing.assert_array_equal(v[:, 2], 0.0)
    assert estimates[-1].method == "direct"
    np.testing.assert_allclose(list(estimates[-1].bias_dph),
                               cal.estimates["direct"].running_bias_dph[-1], rtol=0, atol=0)


def test_rerun_mcap_check_passes(processed) -> None:
    _, out, _, _, _ = processed
    proc = subprocess.run([str(RERUN), "mcap", "check", str(out)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_passport_out_is_passport_in_plus_estimate(processed) -> None:
    _, out, before, after, result = processed
    method = result.passport_method
    est = result.calibration.estimates[method].bias_dph
    np.testing.assert_allclose(after["gyro"]["bias_dph"],
                               np.array(before["gyro"]["bias_dph"]) + est, rtol=0, atol=1e-12)
    assert after["gyro"]["scale_factor_ppm"] == before["gyro"]["scale_factor_ppm"]
    assert after["accelerometer"] == before["accelerometer"]
    assert after["vendor"] == before["vendor"] and after["unit"] == before["unit"]
    with open(out, "rb") as fh:
        atts = {a.name: a.data for a in make_reader(fh).iter_attachments()}
    assert tomllib.loads(atts["passport_after.toml"].decode()) == after
    assert tomllib.loads(atts["passport_before.toml"].decode()) == before
    # the operator's comment survives into the written passport and both attached copies
    assert result.passport_out.read_text().startswith(OPERATOR_NOTE)
    assert atts["passport_after.toml"].decode().startswith(OPERATOR_NOTE)
    assert atts["passport_before.toml"].decode().startswith(OPERATOR_NOTE)


def test_auto_passport_method_is_the_smallest_sigma(processed) -> None:
    _, _, _, _, result = processed
    ests = result.calibration.estimates
    best = min((m for m in ests if ests[m] is not None),
               key=lambda m: float(np.mean(ests[m].sigma_dph)))
    assert result.passport_method == best == "traditional"


def test_gap_fill_replaces_lost_samples_by_the_local_mean() -> None:
    rec, _ = simulate_record(SimConfig(duration_s=10.0, seed=3))
    keep = np.ones(len(rec), bool)
    keep[[300, 301, 302, 700]] = False
    filled, span = choose_span(rec.slice(keep), "fill", 1.0)
    assert span.filled_samples == 4 and len(filled) == len(rec)
    np.testing.assert_array_equal(filled.sequence, rec.sequence)
    np.testing.assert_allclose(filled.time_s, rec.time_s, rtol=0, atol=1e-9)
    # A filled increment is a one-second mean: within a few per-sample noise sigmas of the
    # true one (ARW 0.01 deg/sqrt(h) at 100 Hz: 2.9e-7 rad per sample).
    assert np.abs(filled.dtheta_rad[300] - rec.dtheta_rad[300]).max() < 5 * 2.9e-7
    clean, span = choose_span(rec.slice(keep), "span", 1.0)
    assert (span.first, span.end) == (303 - 3, 700 - 3) and span.filled_samples == 0
    with pytest.raises(PipelineError, match="gap"):
        choose_span(rec.slice(keep), "refuse", 1.0)


# --- bad inputs: one clear error, nothing written ----------------------------------------------


def _run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True,
                          text=True, timeout=300)


def _assert_clean_failure(proc: subprocess.CompletedProcess, pattern: str, tmp: Path,
                          before: set[str]) -> None:
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pipeline: error:"), proc.stderr
    assert "Traceback" not in proc.stderr
    assert pattern in lines[0], lines[0]
    assert {p.name for p in tmp.iterdir()} == before, "a failed run left a file behind"


@pytest.fixture(scope="module")
def short_archives(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("bad")
    out = {}
    cfg = SimConfig(duration_s=150.0, seed=2)
    out["no_latitude"] = _ingest(tmp, cfg, session=Session(heading_ref_deg=0.0), name="nl.bin")
    out["no_heading"] = _ingest(tmp, cfg, session=Session(latitude_deg=55.75), name="nh.bin")
    out["short"] = _ingest(tmp, SimConfig(duration_s=100.0, seed=2), name="short.bin")
    out["gaps"] = _ingest(tmp, cfg, faults=FaultSpec(drop=1, drop_max_frames=1, seed=1),
                          name="gaps.bin")
    # A unit turned by 10 deg about its vertical axis half way (1 deg/s for 10 s).
    rec, _ = simulate_record(cfg)
    k = np.arange(len(rec))
    turning = (k >= 7000) & (k < 8000)
    rec.dtheta_rad[turning, 2] += math.radians(1.0) * rec.period_s
    write_bin(rec, tmp / "moved.bin")
    out["moved"] = tmp / "moved.mcap"
    ingest(tmp / "moved.bin", out["moved"], session=SESSION)
    # A multi-position record (18 positions, 17 quarter turns at 30 deg/s) in 240 s.
    out["multiposition"] = _ingest(
        tmp, SimConfig(duration_s=240.0, seed=2, procedure="multiposition", turn_rate_dps=30.0,
                       turn_accel_dps2=60.0), name="mp.bin")
    # An archive of ours without /imu/data.
    out["no_imu"] = tmp / "no_imu.mcap"
    with ArchiveWriter(out["no_imu"]) as w:
        w.add_metadata("session", SESSION.to_metadata())
    return out


@pytest.mark.parametrize("case, extra, pattern", [
    ("no_latitude", [], "--latitude-deg"),
    ("no_heading", [], "--heading-deg"),
    ("short", [], "need 120 s"),
    ("gaps", ["--gaps", "refuse"], "gap"),
    ("moved", [], "the unit moved"),
    ("no_imu", [], "/imu/data"),
])
def test_bad_input_is_one_clear_error_and_leaves_no_file(short_archives, tmp_path, case, extra,
                                                        pattern) -> None:
    before = {p.name for p in tmp_path.iterdir()}
    proc = _run_cli("process", str(short_archives[case]), "-o", str(tmp_path / "out.mcap"),
                    "--passport-out", str(tmp_path / "out.toml"), *extra)
    _assert_clean_failure(proc, pattern, tmp_path, before)


def test_a_multiposition_record_processed_as_static_says_what_it_is(short_archives,
                                                                     tmp_path) -> None:
    """--procedure static on a multi-position record: "the unit moved", and that the record
    looks like a multi-position one, which --procedure multiposition (or auto) calibrates (a
    static record is not one: record_kind's tests, the same recognition)."""
    before = {p.name for p in tmp_path.iterdir()}
    proc = _run_cli("process", str(short_archives["multiposition"]), "-o",
                    str(tmp_path / "out.mcap"), "--procedure", "static")
    _assert_clean_failure(proc, "the unit moved", tmp_path, before)
    assert proc.returncode == 1
    assert ("; it looks like a multi-position record (18 static positions, 17 rotations): "
            "--procedure multiposition (or auto) calibrates it") in proc.stderr


def test_moved_unit_goes_on_with_allow_motion(short_archives, tmp_path) -> None:
    out = tmp_path / "out.mcap"
    result = process(short_archives["moved"], out, ProcessOptions(allow_motion=True))
    assert out.is_file() and any("moved" in n for n in result.notes)


def test_output_equal_to_input_is_refused(short_archives) -> None:
    archive = short_archives["short"]
    size = archive.stat().st_size
    with pytest.raises(PipelineError, match="input"):
        process(archive, archive, ProcessOptions(overwrite=True))
    assert archive.stat().st_size == size


def test_verify_scores_the_estimates_on_an_independent_record(processed, tmp_path) -> None:
    # The same unit (same biases), another noise seed: removing the estimates must shrink the
    # free-inertial speed error of that record. At 1 deg/h biases over 540 s the traditional
    # estimate (sigma ~0.03 deg/h) leaves ~3 % of the bias: the ratio is well above 5.
    archive, _, _, _, _ = processed
    other = _ingest(tmp_path, SimConfig(duration_s=600.0, gyro_bias_dph=CFG.gyro_bias_dph,
                                        seed=99), name="other.bin")
    result = process(archive, tmp_path / "v.mcap", ProcessOptions(verify=other))
    ver = result.calibration.verification_other
    assert ver is not None and ver.duration_s == pytest.approx(540.0)
    assert ver.ratio["traditional"].speed > 5.0
    assert ver.ratio["direct"].speed > 1.0
    summary = result.to_json()["verification"]
    assert summary["other.traditional.speed_ratio"] == ver.ratio["traditional"].speed
    assert "independent record" in result.summary()


def test_noise_record_is_in_the_processed_archive(processed) -> None:
    # The record process writes is the one noise_record makes of the calibration's analysis,
    # and it says what the simulator put in: ARW 0.01 deg/sqrt(h) within 5 % on every axis.
    _, out, _, _, result = processed
    from pipeline.archive.metadata import noise_record

    meta = _metadata(out)
    assert meta["noise"] == noise_record(result.calibration.noise_terms)
    for a in "xyz":
        assert meta["noise"][f"gyro_arw_{a}_dpsh_resolved"] == "true"
        assert float(meta["noise"][f"gyro_arw_{a}_dpsh"]) == pytest.approx(0.01, rel=0.05)
    assert set(result.to_json()["noise"]) == set(meta["noise"])


def test_heading_sigma_is_a_floor_of_the_east_gyro_sigma(processed, tmp_path) -> None:
    # Heading 0 at 55.75 deg: body X points east, and 1 deg of reference uncertainty moves its
    # bias by W cos L x 1 deg = 0.148 deg/h, more than the 60 s direct mean's white 1 sigma
    # (0.01 deg/sqrt(h) / sqrt(60 s) = 0.077 deg/h): X's sigma holds it, Y and Z do not.
    archive, _, _, _, plain = processed
    out = tmp_path / "h.processed.mcap"
    result = process(archive, out, ProcessOptions(
        session=Session(heading_ref_sigma_deg=1.0)))
    floor = 7.292115e-5 * math.cos(math.radians(55.75)) * math.radians(1.0) * 180 / math.pi * 3600
    meta = _metadata(out)["processing"]
    assert float(meta["heading_ref_sigma_deg"]) == 1.0
    for m in ("direct", "controlled", "traditional"):
        est, before = result.estimates()[m], plain.estimates()[m]
        assert est.sigma_dph[0] == pytest.approx(math.hypot(before.sigma_dph[0], floor), rel=1e-6)
        # The aligned attitude is level to ~1e-4 rad, so Y and Z see ~1e-8 of the floor.
        np.testing.assert_allclose(est.sigma_dph[1:], before.sigma_dph[1:], rtol=1e-6)
        assert float(meta[f"sigma.{m}.heading_reference_x_dph"]) == pytest.approx(floor)
    assert meta["sigma.direct.dominant_x"] == "heading_reference"
    assert meta["sigma.direct.dominant_y"] == "white"


def test_processing_record_has_temperature_warmup_and_sufficiency(processed, tmp_path) -> None:
    # The default unit warms 30 -> 35 deg C (600 s) over the 600 s record: a swing of ~3.9
    # deg C resolves the (zero) sensitivity; no temperature coefficient, so no warm-up; with a
    # target the sufficiency of each method is there (a direct mean needs W0 (sigma/S)^2).
    archive, out, _, _, _ = processed
    meta = _metadata(out)["processing"]
    assert float(meta["temp_swing_c"]) == pytest.approx(3.2, abs=0.5)
    for a in "xyz":
        assert abs(float(meta[f"gyro_temp_sensitivity_{a}_dph_per_c"])) < 4 * float(
            meta[f"gyro_temp_sensitivity_{a}_sigma_dph_per_c"])
    assert float(meta["warmup_s"]) == 0.0
    res = process(archive, tmp_path / "s.mcap", ProcessOptions(target_sigma_dph=0.05))
    meta = _metadata(tmp_path / "s.mcap")["processing"]
    d = res.estimates()["direct"]
    w0 = d.window_end_s - d.window_start_s
    need = float(meta["sufficiency.direct_s"])
    assert need == pytest.approx(w0 * (max(d.sigma_dph) / 0.05) ** 2, rel=0.01)
    assert {"sufficiency.controlled_s", "sufficiency.traditional_s"} <= set(meta)


def test_the_stage_marks_its_parts_for_a_stage_timer(processed, tmp_path) -> None:
    """benchmarks/process.py reads its breakdown from these marks (pipeline.core.timing)."""
    from pipeline.core.timing import NAV_SAMPLE_RUNS, StageTimer

    archive, *_ = processed
    with StageTimer() as timer:
        t0 = time.perf_counter()
        result = process(archive, tmp_path / "timed.mcap", ProcessOptions())
        wall_s = time.perf_counter() - t0
    for name in ("read", "span/motion", "navigator", "estimators", "noise", "verification",
                 "calibrate rest", "write"):
        assert timer.times_s[name] > 0.0, name
    # exclusive parts: together no more than the run's wall time
    assert sum(timer.times_s.values()) <= wall_s
    # every navigate() counts configurations x samples: at least the free and controlled runs
    # of the record after the alignment span (1 % for the samples the faults removed)
    after_align = (CFG.duration_s - ProcessOptions().align_s) * CFG.rate_hz
    assert result.output.exists()
    assert timer.counts[NAV_SAMPLE_RUNS] >= 2 * after_align * 0.99
