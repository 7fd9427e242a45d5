"""The ingest stage end to end: real dumps in, real MCAP archives out, read back with the mcap
library, mcap-ros2-support, Rerun's checker and our own reader."""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from support.sample_data import PSINS_IMU as PSINS

from pipeline.archive.reader import read_imu_record
from pipeline.core.errors import PipelineError
from pipeline.core.session import Session
from pipeline.core.vocabulary import STATUS_ALL_VALID
from pipeline.ingest.binary import decode_binary
from pipeline.ingest.stage import ingest
from pipeline.sim.config import SimConfig
from pipeline.sim.faults import FaultSpec
from pipeline.sim.stage import simulate_to_file

ROOT = Path(__file__).resolve().parents[2]
START_UTC = "2011-02-03T09:15:00Z"
START_NS = 1296724500 * 10**9  # 2011-02-03T09:15:00Z in ns since the Unix epoch
CFG = SimConfig(duration_s=30.0, sequence_start=2**32 - 1500, seed=9)
SPEC = FaultSpec(corrupt=2, drop=2, duplicate=1, garbage_bytes=11, truncate_last=True,
                 other_type=1, invalid_status=1, nan=1, bit_failed=1, resync=2, seed=3)


@pytest.fixture(scope="module")
def sim_bin(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bin") / "unit.bin"
    simulate_to_file(CFG, path, faults=SPEC)
    return path


@pytest.fixture(scope="module")
def archive(sim_bin: Path, tmp_path_factory) -> tuple[Path, object]:
    out = tmp_path_factory.mktemp("out") / "unit.mcap"
    result = ingest(sim_bin, out, session=Session(latitude_deg=55.75, heading_ref_deg=0.0,
                                                  serial="S-1"), start_utc=START_UTC)
    return out, result


def _messages(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, ros in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message, ros))
    return out


def test_archive_holds_every_valid_sample_decodable_by_mcap_ros2(sim_bin, archive) -> None:
    out, result = archive
    raw = sim_bin.read_bytes()
    rec, diag = decode_binary(raw)
    msgs = _messages(out)
    imu = msgs["/imu/data"]
    assert len(imu) == len(rec) == result.samples
    seq_u32 = np.array([m.sequence for m, _ in imu])
    np.testing.assert_array_equal(seq_u32, rec.sequence % 2**32)  # the unit's counter
    log = np.array([m.log_time for m, _ in imu])
    np.testing.assert_array_equal(log, np.rint(rec.time_s * 1e9).astype(np.int64) + START_NS)
    stamp = np.array([r.header.stamp.sec * 10**9 + r.header.stamp.nanosec for _, r in imu])
    np.testing.assert_array_equal(stamp, log)
    gyro = np.array([[r.angular_velocity.x, r.angular_velocity.y, r.angular_velocity.z]
                     for _, r in imu])
    acc = np.array([[r.linear_acceleration.x, r.linear_acceleration.y, r.linear_acceleration.z]
                    for _, r in imu])
    # float64 on the wire: the mean rate is exactly increment / period
    np.testing.assert_array_equal(gyro, rec.dtheta_rad / 0.01)
    np.testing.assert_array_equal(acc, rec.dv_mps / 0.01)
    assert all(r.orientation_covariance[0] == -1.0 for _, r in imu)

    logs = msgs["/ingest/log"]
    truth = json.loads(sim_bin.with_name(sim_bin.name + ".truth.json").read_text())
    assert [r.function for _, r in logs] == [f["kind"] for f in truth["injected_faults"]]
    assert all(r.name == "ingest" and r.file == "unit.bin" and r.level in (30, 40)
               for _, r in logs)
    for (_, r), f in zip(logs, truth["injected_faults"], strict=True):
        assert f"byte {f['offset']}" in r.msg

    spans = [r for _, r in msgs["/imu/status"]]
    assert sum(s.sample_count for s in spans) == len(rec)
    bad = [s for s in spans if s.status != STATUS_ALL_VALID]
    assert len(bad) == 2  # one invalid_status span, one bit_failed span
    inj = {f["kind"]: f for f in truth["injected_faults"]}
    assert {(s.sequence_first, s.sequence_last) for s in bad} == {
        (inj[k]["seq_first"] % 2**32, inj[k]["seq_last"] % 2**32)
        for k in ("invalid_status", "bit_failed")
    }
    # 30 s of samples -> 30 one-second temperature means, each within the 0.01 deg C LSB
    temps = [r.temperature for _, r in msgs["/imu/temperature"]]
    assert len(temps) == 30
    assert abs(temps[0] - float(np.mean(rec.temperature_c[rec.time_s <= CFG.time_start_s + 1]))
               ) < 1e-9


def test_metadata_and_attachment(sim_bin, archive) -> None:
    out, _ = archive
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        atts = list(reader.iter_attachments())
    assert len(atts) == 1 and atts[0].name == "unit.bin"
    assert atts[0].data == sim_bin.read_bytes()  # byte for byte
    s = meta["session"]
    assert s["latitude_deg"] == "55.75" and s["heading_ref_deg"] == "0.0"
    assert s["serial"] == "S-1" and s["rate_hz"] == "100.0" and s["source_format"] == "bin"
    assert s["source_name"] == "unit.bin" and s["start_utc"] == START_UTC
    assert s["source_sha256"] == hashlib.sha256(sim_bin.read_bytes()).hexdigest()
    t = meta["truth"]
    truth = json.loads(sim_bin.with_name(sim_bin.name + ".truth.json").read_text())
    for axis, value in zip("xyz", truth["effective_gyro_bias_dph"], strict=True):
        assert float(t[f"effective_gyro_bias_dph.{axis}"]) == value
    assert json.loads(t["injected_faults"]) == truth["injected_faults"]
    c = meta["ingest"]
    assert int(c["frames_corrupted"]) == SPEC.corrupt and int(c["resyncs"]) == SPEC.resync
    assert int(c["duplicates_dropped"]) == SPEC.duplicate and int(c["gaps"]) == SPEC.drop


def test_our_reader_agrees(sim_bin, archive) -> None:
    out, _ = archive
    rec, _ = decode_binary(sim_bin.read_bytes())
    back, session = read_imu_record(out)
    np.testing.assert_array_equal(back.sequence, rec.sequence)
    np.testing.assert_array_equal(back.dtheta_rad, rec.dtheta_rad / 0.01 * 0.01)
    np.testing.assert_array_equal(back.status, rec.status)
    # log time is whole ns of unit time: 1e-9 s rounding, 2e-15 relative float64 error
    np.testing.assert_allclose(back.time_s, rec.time_s, rtol=0, atol=1e-9)
    assert session.latitude_deg == 55.75


def test_rerun_mcap_check_passes(archive) -> None:
    out, _ = archive
    rerun = Path(sys.executable).with_name("rerun")
    proc = subprocess.run([str(rerun), "mcap", "check", str(out)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_text_export_ingests_with_header_session_and_option_override(tmp_path) -> None:
    dump = tmp_path / "unit.csv"
    simulate_to_file(SimConfig(duration_s=5.0, latitude_deg=48.0, heading_deg=10.0), dump)
    out = tmp_path / "unit.mcap"
    res = ingest(dump, out, session=Session(latitude_deg=47.0))
    assert res.session.latitude_deg == 47.0  # the option wins over the header's 48.0
    assert res.session.heading_ref_deg == 10.0  # the header fills what options leave open
    assert res.session.start_utc == "2011-02-03T09:15:00Z"
    assert res.samples == 500 and res.source_format == "text"
    back, session = read_imu_record(out)
    assert session.latitude_deg == 47.0 and len(back) == 500


def test_session_file_sits_between_header_and_options(tmp_path) -> None:
    dump = tmp_path / "unit.csv"
    simulate_to_file(SimConfig(duration_s=2.0, latitude_deg=48.0), dump)
    toml = tmp_path / "s.toml"
    toml.write_text('latitude_deg = 40.5\nserial = "T-9"\nheight_m = 12\n')
    res = ingest(dump, tmp_path / "a.mcap", session_file=toml, session=Session(height_m=13.0))
    assert (res.session.latitude_deg, res.session.serial, res.session.height_m) == (40.5, "T-9",
                                                                                    13.0)
    toml.write_text("latitude = 40.5\n")
    with pytest.raises(PipelineError, match=r"s\.toml: unknown key 'latitude'"):
        ingest(dump, tmp_path / "b.mcap", session_file=toml)
    assert not (tmp_path / "b.mcap").exists()


def test_psins_file_ingests(tmp_path) -> None:
    res = ingest(PSINS, tmp_path / "lg.mcap")
    assert res.samples == 184_718 and res.source_format == "psins"
    back, session = read_imu_record(tmp_path / "lg.mcap")
    assert session.latitude_deg == 34.246048 and session.heading_ref_deg == pytest.approx(90.6)
    assert len(back) == 184_718


def _bad_inputs(tmp_path: Path) -> dict[str, tuple[bytes, str]]:
    from pipeline.sim.encode import fill_crc, record_to_frames
    from pipeline.sim.record import simulate_record

    rec, _ = simulate_record(SimConfig(duration_s=1.0))
    frames = record_to_frames(rec)
    fill_crc(frames)
    frames["crc32"] ^= np.uint32(0xFF)
    good_csv = (
        "time_s;gyro_x_dps;gyro_y_dps;gyro_z_dps;acc_x_mps2;acc_y_mps2;acc_z_mps2\n"
        "0,01;0;0;0;0;0;9,8\n0,02;0;0;0;0;0;9,8\n0,03;0;0;0;0;0;9,8\n"
    )
    return {
        "empty.bin": (b"", "empty file"),
        "random.bin": (np.random.default_rng(5).integers(0, 256, 20_000, dtype=np.uint8)
                       .tobytes(), "no valid frame|not a dump"),
        "allcrc.bin": (frames.tobytes(), r"no valid frame .* 100 frame\(s\) failed the CRC"),
        "missing.csv": (good_csv.replace(";acc_z_mps2", "").encode(),
                        r"line 1: header row lacks column\(s\) acc_z_mps2"),
        "badnum.csv": (good_csv.replace("0,02;0;", "0,02;zero;").encode(),
                       r"line 3: column gyro_x_dps: expected a number, got 'zero'"),
        "nonmono.csv": (good_csv.replace("0,03;", "0,015;").encode(),
                        r"line 4: column time_s: expected a time after 0\.02"),
    }


def test_bad_inputs_raise_and_leave_nothing(tmp_path) -> None:
    for name, (data, pattern) in _bad_inputs(tmp_path).items():
        dump = tmp_path / name
        dump.write_bytes(data)
        out = tmp_path / f"{name}.mcap"
        with pytest.raises(PipelineError, match=pattern):
            ingest(dump, out)
        assert not out.exists(), name
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(_bad_inputs(tmp_path))


def test_refuses_existing_output_and_the_input(sim_bin, tmp_path) -> None:
    out = tmp_path / "x.mcap"
    out.write_bytes(b"keep")
    with pytest.raises(PipelineError, match="exists; pass --overwrite"):
        ingest(sim_bin, out)
    assert out.read_bytes() == b"keep"
    with pytest.raises(PipelineError, match="output path is the input"):
        ingest(sim_bin, sim_bin, overwrite=True)
    assert sim_bin.stat().st_size > 0


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline", "ingest", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_cli_bad_inputs_exit_nonzero_with_one_line(tmp_path) -> None:
    for name, (data, pattern) in _bad_inputs(tmp_path).items():
        dump = tmp_path / name
        dump.write_bytes(data)
        proc = _cli(str(dump), "-o", str(tmp_path / "o.mcap"))
        assert proc.returncode != 0, name
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert name in lines[0]
        assert re.search(pattern, lines[0]), lines[0]
        assert not (tmp_path / "o.mcap").exists()


def test_cli_ingest_json(sim_bin, tmp_path) -> None:
    out = tmp_path / "c.mcap"
    proc = _cli(str(sim_bin), "-o", str(out), "--latitude-deg", "55.75", "--serial", "Z", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["counters"]["frames_corrupted"] == SPEC.corrupt
    assert data["session"]["serial"] == "Z" and out.exists()
