"""The viewer stage: a processed archive -> .rrd, read back with Rerun's own reader.

The fixture archive is written with the archive layer's real writer and codec and holds the
channels of a processed archive (docs/design.md §3.1 channel table) built from closed forms of
a level, north-pointing unit (docs/method.md §3): free-mode Schuler velocity errors, a heading error
growing at -eps_U, controlled-mode errors decaying to their steady state, running estimates
converging to the truth. The test reads the archive back independently (ArchiveReader) and
compares the .rrd entity by entity.
"""

from __future__ import annotations

import math
import os
import select
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.reader import ArchiveReader
from pipeline.archive.writer import ArchiveWriter
from pipeline.core.errors import PipelineError
from pipeline.core.vocabulary import LogLevel
from pipeline.nav.rotations import (
    dcm_from_euler,
    dcm_from_quat,
    dcm_from_rotvec,
    euler_from_dcm,
    quat_from_dcm,
)
from pipeline.view import unit3d, view

ROOT = Path(__file__).resolve().parents[2]
RERUN = ROOT / ".venv" / "bin" / "rerun"

RATE_HZ = 100.0
DURATION_S = 120.0
START_NS = 1_700_000_000 * 10**9  # log times are absolute (session start_utc), record time not
OMEGA = 7.292115e-5
LAT_RAD = math.radians(55.75)
G = 9.8155
R_EARTH = 6.371e6
SCHULER = math.sqrt(G / R_EARTH)
DPH = math.pi / 180.0 / 3600.0  # rad/s per deg/h
TRUTH_DPH = np.array([0.1, -0.2, 0.3])
SHA = "5a" * 32
FINAL = {  # method -> (bias_dph, sigma_dph, window)
    "controlled": ([0.112, -0.195, 0.291], [0.044, 0.030, 0.027], (60.0, 120.0)),
    "traditional": ([0.098, -0.203, 0.305], [0.011, 0.012, 0.012], (60.0, 120.0)),
    "direct": ([0.13, -0.18, 0.27], [0.072, 0.060, 0.056], (0.0, 120.0)),
}
MAGNIFY = 1000.0


def _write_processed_archive(path: Path) -> None:
    """A small processed archive: 120 s at 100 Hz, navigation at 10 Hz, estimates at 1 Hz."""
    rng = np.random.default_rng(7)
    n = int(DURATION_S * RATE_HZ)
    t_s = 12.345 + np.arange(1, n + 1) / RATE_HZ  # unit time, end of each interval
    log_ns = START_NS + np.rint(t_s * 1e9).astype(np.int64)
    earth_b = np.array([0.0, OMEGA * math.cos(LAT_RAD), OMEGA * math.sin(LAT_RAD)])
    gyro = earth_b + TRUTH_DPH * DPH + rng.normal(0.0, 2e-6, (n, 3))
    accel = np.array([0.0, 0.0, G]) + rng.normal(0.0, 1e-3, (n, 3))

    nav_ns = log_ns[9::10]  # 10 Hz
    tn = (nav_ns - log_ns[0]) * 1e-9 + 0.01
    eps = TRUTH_DPH * DPH  # level north: eps^n = beta^b
    sch_term = 1.0 - np.cos(SCHULER * tn)
    v_free = np.stack([R_EARTH * eps[1] * sch_term, -R_EARTH * eps[0] * sch_term,
                       np.zeros_like(tn)], axis=1)
    # Tilts: small Schuler terms; heading error Phi_U' = -eps_U (tan L dV_E / R neglected).
    phi_free = np.stack([1e-6 * np.sin(SCHULER * tn), -1e-6 * np.sin(SCHULER * tn),
                         -eps[2] * tn], axis=1)
    decay = np.exp(-tn / 10.0)[:, None]
    k2, k3 = 4.1e-3, 0.2
    v_ctrl_ss = np.array([eps[1] / k2, -eps[0] / k2, 0.0])
    v_ctrl = v_ctrl_ss * (1.0 - decay)
    phi_ctrl = np.array([2e-6, -3e-6, -eps[2] / k3]) * (1.0 - decay)
    omega_c = np.stack([-k2 * v_ctrl[:, 1], k2 * v_ctrl[:, 0], -k3 * phi_ctrl[:, 2]], axis=1)
    c_ref = dcm_from_euler(0.0, 0.0, 0.0)

    def attitude(phi: np.ndarray) -> np.ndarray:  # C_hat = exp(-[Phi x]) C, ROS x, y, z, w
        q = quat_from_dcm(dcm_from_rotvec(-phi) @ c_ref)
        return q[:, [1, 2, 3, 0]]

    est_ns = log_ns[99::100]  # 1 Hz
    te = (est_ns - log_ns[0]) * 1e-9 + 0.01
    with ArchiveWriter(path) as w:
        w.write_messages("/imu/data", sch.IMU, log_ns, codec.encode_imu(log_ns, gyro, accel))
        temp_ns = log_ns[99::100]
        w.write_messages("/imu/temperature", sch.TEMPERATURE, temp_ns,
                         codec.encode_temperature(temp_ns, 30.0 + 0.01 * np.arange(len(temp_ns))))
        for mode, v, phi in (("free", v_free, phi_free), ("controlled", v_ctrl, phi_ctrl)):
            w.write_messages(f"/nav/{mode}/velocity", sch.VECTOR3_STAMPED, nav_ns,
                             codec.encode_vector3_stamped(nav_ns, v))
            w.write_messages(f"/nav/{mode}/attitude_error", sch.VECTOR3_STAMPED, nav_ns,
                             codec.encode_vector3_stamped(nav_ns, phi))
            w.write_messages(f"/nav/{mode}/attitude", sch.QUATERNION_STAMPED, nav_ns,
                             codec.encode_quaternion_stamped(nav_ns, attitude(phi)))
        w.write_messages("/nav/controlled/control_rate", sch.VECTOR3_STAMPED, nav_ns,
                         codec.encode_vector3_stamped(nav_ns, omega_c))
        for j, (method, (bias, sigma, window)) in enumerate(FINAL.items()):
            conv = np.exp(-te / (5.0 + 10.0 * j))[:, None]
            b = np.asarray(bias) + (1.0 - np.asarray(bias)) * conv
            s = np.asarray(sigma) * np.sqrt(DURATION_S / te)[:, None]
            if method == "direct":
                s[0] = -1.0  # the process stage's mark of an unknown sigma
            w.write_messages(f"/estimate/{method}/gyro_bias", sch.GYRO_BIAS_ESTIMATE, est_ns,
                             codec.encode_gyro_bias_estimate(est_ns, b, s, method=method,
                                                             window_start_s=window[0],
                                                             window_end_s=te))
            w.add_metadata(f"gyro_bias.{method}", {
                **{f"{a}_dph": repr(v) for a, v in zip("xyz", bias, strict=True)},
                **{f"sigma_{a}_dph": repr(v) for a, v in zip("xyz", sigma, strict=True)},
                "window_start_s": repr(window[0]), "window_end_s": repr(window[1])})
        log_times = [int(log_ns[500]), int(log_ns[7000])]
        w.write_messages("/ingest/log", sch.LOG, np.array(log_times), [
            codec.encode_log(log_times[0], level=LogLevel.WARN, name="ingest",
                             msg="crc_error at byte offset 26052: frame dropped"),
            codec.encode_log(log_times[1], level=LogLevel.ERROR, name="ingest",
                             msg="gap of 3 frames after sequence 7000 (byte offset 364052)"),
        ])
        w.add_metadata("session", {"unit": "BINS-TEK", "serial": "0173", "rate_hz": "100.0",
                                   "latitude_deg": repr(math.degrees(LAT_RAD)),
                                   "heading_ref_deg": "0.0", "source_name": "unit.bin",
                                   "source_sha256": SHA,
                                   "start_utc": "2023-11-14T22:13:20Z"})
        # As ingest flattens the simulator's truth file (archive/metadata/truth.py).
        w.add_metadata("truth", {f"effective_gyro_bias_dph.{a}": repr(float(v))
                                 for a, v in zip("xyz", TRUTH_DPH, strict=True)})


def _rrd_entities(path: Path) -> dict[str, dict[str, object]]:
    """entity -> {"time_ns": (N,) int64 sorted, component: list of per-row values}."""
    rows: dict[str, dict[str, list]] = {}
    static: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(path).stream():
        rb = chunk.to_record_batch()
        names = [n for n in rb.schema.names if n not in ("rerun.controls.RowId",)]
        if chunk.is_static:
            target = static.setdefault(chunk.entity_path, {})
            for name in names:
                target[name] = rb.column(name).to_pylist()[-1]
            continue
        target = rows.setdefault(chunk.entity_path, {})
        for name in names:
            col = rb.column(name)
            if name == "time":
                col = col.cast(pa.int64())
            target.setdefault(name, []).extend(col.to_pylist())
    out: dict[str, dict[str, object]] = {}
    for entity, cols in rows.items():
        order = np.argsort(np.asarray(cols["time"], dtype=np.int64), kind="stable")
        out[entity] = {"time_ns": np.asarray(cols["time"], dtype=np.int64)[order],
                       **{k: [v[i] for i in order] for k, v in cols.items() if k != "time"}}
    for entity, cols in static.items():
        out.setdefault(entity, {}).update({f"static:{k}": v for k, v in cols.items()})
    return out


def _scalars(entity: dict[str, object]) -> np.ndarray:
    return np.asarray(entity["Scalars:scalars"], dtype=np.float64)


@pytest.fixture(scope="module")
def archive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("view") / "unit.processed.mcap"
    _write_processed_archive(path)
    return path


@pytest.fixture(scope="module")
def viewed(archive: Path) -> tuple[Path, dict[str, dict[str, object]]]:
    out = view(archive, magnify=MAGNIFY, announce=lambda _line: None)
    assert out == archive.with_name("unit.processed.rrd")
    return out, _rrd_entities(out)


@pytest.fixture(scope="module")
def channels(archive: Path) -> dict[str, dict[str, object]]:
    reader = ArchiveReader(archive)
    return {topic: reader.read_topic(topic) for topic in reader.topics()}


def _record_time_ns(channels: dict, topic: str) -> np.ndarray:
    """log_time - first /imu/data log_time + one period (10 ms at 100 Hz), integer ns."""
    t0 = int(channels["/imu/data"]["log_time_ns"][0])
    return np.asarray(channels[topic]["log_time_ns"], dtype=np.int64) - t0 + 10_000_000


def test_rrd_verifies_and_carries_the_ids_and_a_blueprint(viewed) -> None:
    path, _ = viewed
    proc = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    reader = RrdReader(path)
    [recording] = reader.recordings()
    assert recording.application_id == "sins_calibration"
    assert recording.recording_id == SHA
    assert [b.application_id for b in reader.blueprints()] == ["sins_calibration"]


@pytest.mark.parametrize("mode", ["free", "controlled"])
def test_navigation_errors_equal_the_archive(viewed, channels, mode: str) -> None:
    _, ent = viewed
    topic_v, topic_a = f"/nav/{mode}/velocity", f"/nav/{mode}/attitude_error"
    vel = ent[f"/nav/{mode}/velocity_error_mps"]
    att = ent[f"/nav/{mode}/attitude_error_arcsec"]
    expect_t = _record_time_ns(channels, topic_v)
    np.testing.assert_array_equal(vel["time_ns"], expect_t)
    np.testing.assert_array_equal(att["time_ns"], expect_t)
    # First nav sample is the 10th IMU sample: record time 0.1 s exactly.
    assert vel["time_ns"][0] == 100_000_000
    rows = np.r_[0, 1, 357, len(expect_t) - 1]
    v_arch = np.asarray(channels[topic_v]["vector"])
    a_arch = np.asarray(channels[topic_a]["vector"])
    # Sampled rows exactly: the viewer passes float64 through (arcsec = rad * 648000/pi).
    np.testing.assert_array_equal(_scalars(vel)[rows], v_arch[rows, :2])
    np.testing.assert_array_equal(_scalars(att)[rows],
                                  a_arch[rows] * (180.0 * 3600.0 / math.pi))
    assert vel["static:SeriesLines:names"] == [f"V_E {mode} [m/s]", f"V_N {mode} [m/s]"]
    assert "[arcsec]" in att["static:SeriesLines:names"][2]


def test_free_mode_values_are_the_schuler_closed_form(viewed) -> None:
    """dV_E = R eps_N (1 - cos nu t) peaks at 2 R eps_N at half a Schuler period (42 min);
    at t = 60 s it is R eps_N nu^2 t^2 / 2 to 1e-3 relative (next term nu^2 t^2 / 12 ~ 4e-4)."""
    _, ent = viewed
    vel = ent["/nav/free/velocity_error_mps"]
    i = int(np.flatnonzero(vel["time_ns"] == 60_000_000_000)[0])
    expected = R_EARTH * TRUTH_DPH[1] * DPH * 0.5 * (SCHULER * 60.0) ** 2
    assert _scalars(vel)[i, 0] == pytest.approx(expected, rel=1e-3)


def test_control_rates_in_deg_per_hour_balance_the_biases(viewed, channels) -> None:
    """Steady state (docs/method.md §7): omega_c = (-K2 V_N, K2 V_E, -K3 dH) = -eps... here
    the fixture's loop settles to omega_c = (eps_E, eps_N, eps_U) = truth in deg/h; at 120 s
    (12 time constants of 10 s) it is within exp(-12) = 6e-6 relative of it."""
    _, ent = viewed
    rate = ent["/nav/controlled/control_rate_dph"]
    arch = np.asarray(channels["/nav/controlled/control_rate"]["vector"])
    np.testing.assert_array_equal(_scalars(rate)[[0, -1]],
                                  arch[[0, -1]] * (180.0 * 3600.0 / math.pi))
    np.testing.assert_allclose(_scalars(rate)[-1], TRUTH_DPH, rtol=1e-5)


@pytest.mark.parametrize("method", list(FINAL))
def test_bias_estimates_with_sigma_band_and_truth(viewed, channels, method: str) -> None:
    _, ent = viewed
    cols = channels[f"/estimate/{method}/gyro_bias"]
    bias, sigma = np.asarray(cols["bias_dph"]), np.asarray(cols["sigma_dph"])
    expect_t = _record_time_ns(channels, f"/estimate/{method}/gyro_bias")
    for i, axis in enumerate("XYZ"):
        est = ent[f"/estimate/{axis}/{method}"]
        np.testing.assert_array_equal(est["time_ns"], expect_t)
        got = _scalars(est)
        np.testing.assert_array_equal(got[:, 0], bias[:, i])
        known = sigma[:, i] >= 0.0  # -1 = unknown: no band at that row (NaN)
        np.testing.assert_array_equal(got[:, 1], np.where(known, bias[:, i] + sigma[:, i], np.nan))
        np.testing.assert_array_equal(got[:, 2], np.where(known, bias[:, i] - sigma[:, i], np.nan))
        assert known.sum() == len(known) - (method == "direct")
        # The estimate settles: the last row is the final value to exp(-120/25) = 0.8 %.
        assert got[-1, 0] == pytest.approx(FINAL[method][0][i], abs=0.01)
        truth = ent[f"/estimate/{axis}/truth"]
        np.testing.assert_array_equal(_scalars(truth)[:, 0], [TRUTH_DPH[i]] * 2)
        assert truth["time_ns"][0] == 0 and truth["time_ns"][-1] == 120_000_000_000


def test_raw_rates_are_block_means_of_imu_data(viewed, channels) -> None:
    _, ent = viewed
    imu = channels["/imu/data"]
    gyro = ent["/imu/gyro_rate_dph"]
    accel = ent["/imu/specific_force_mps2"]
    # 10 Hz of a 100 Hz record: 1200 blocks of 10, stamped at each block's last sample.
    assert len(gyro["time_ns"]) == 1200
    np.testing.assert_array_equal(gyro["time_ns"], _record_time_ns(channels, "/imu/data")[9::10])
    w = np.asarray(imu["angular_velocity"])
    f = np.asarray(imu["linear_acceleration"])
    for k in (0, 555, 1199):
        # A 10-term mean: summation order may differ in the last bits (~1e-16 relative).
        np.testing.assert_allclose(_scalars(gyro)[k], w[10 * k: 10 * k + 10].mean(axis=0)
                                   * (180.0 * 3600.0 / math.pi), rtol=1e-13)
        np.testing.assert_allclose(_scalars(accel)[k], f[10 * k: 10 * k + 10].mean(axis=0),
                                   rtol=1e-13)
    # Physical check: the Y (north) gyro reads Omega cos L + bias = 8.457 - 0.2 deg/h; the
    # mean over 1200 blocks has noise 2e-6 rad/s / sqrt(12000) = 0.004 deg/h (5 sigma: 0.02).
    mean_y = _scalars(gyro)[:, 1].mean()
    assert mean_y == pytest.approx(OMEGA * math.cos(LAT_RAD) / DPH + TRUTH_DPH[1], abs=0.02)


def test_full_raw_rate_passes_every_sample_exactly(archive: Path, channels, tmp_path) -> None:
    out = view(archive, save=tmp_path / "full.rrd", raw_rate_hz=100.0, announce=lambda _l: None)
    ent = _rrd_entities(out)
    gyro = ent["/imu/gyro_rate_dph"]
    w = np.asarray(channels["/imu/data"]["angular_velocity"])
    assert len(gyro["time_ns"]) == len(w)
    rows = np.r_[0, 4321, len(w) - 1]
    np.testing.assert_array_equal(_scalars(gyro)[rows], w[rows] * (180.0 * 3600.0 / math.pi))
    assert gyro["time_ns"][0] == 10_000_000  # first interval ends at one period


@pytest.mark.parametrize("mode", ["free", "controlled"])
def test_unit_3d_turned_by_magnified_attitude(viewed, channels, mode: str) -> None:
    """Level north unit (H = pitch = 0): C_shown = exp(-k[Phi x]) C, so the shown heading is
    +k Phi_U (Phi_U = H_hat - H) and the shown pitch -k Phi_E (a rotation by -Phi_E about
    East tips the nose down). Second-order terms of the Euler decomposition are at most
    (1 - cos a)/a^2 |r_i r_j| <= k^2 |Phi_i Phi_j| / 2 for r = -k Phi; quaternions are float32
    in the file (1e-7)."""
    _, ent = viewed
    body = ent[f"/unit/{mode}/body"]
    q_xyzw = np.asarray(body["Transform3D:quaternion"], dtype=np.float64).reshape(-1, 4)
    phi = np.asarray(channels[f"/nav/{mode}/attitude_error"]["vector"])
    heading, pitch, _roll = euler_from_dcm(dcm_from_quat(q_xyzw[:, [3, 0, 1, 2]]))
    heading = np.where(heading > np.pi, heading - 2 * np.pi, heading)
    rows = [len(phi) // 2, len(phi) - 1]
    second_order = 0.5 * MAGNIFY**2 * float(np.max(np.abs(phi[rows][:, [0, 0, 1]]
                                                          * phi[rows][:, [1, 2, 2]]))) + 1e-6
    np.testing.assert_allclose(heading[rows], MAGNIFY * phi[rows, 2], rtol=0, atol=second_order)
    np.testing.assert_allclose(pitch[rows], -MAGNIFY * phi[rows, 0], rtol=0, atol=second_order)
    assert np.all(np.abs(MAGNIFY * phi[rows, 0]) > 4 * second_order)  # the check can fail
    assert f"x{MAGNIFY:g}" in ent[f"/unit/{mode}/body/case"]["static:Boxes3D:labels"][0]


def test_magnified_attitude_by_blocks_equals_the_whole(monkeypatch) -> None:
    # Two block boundaries and a short last block: every row is the one-shot product.
    rng = np.random.default_rng(5)
    n = 2 * unit3d.MAGNIFY_BLOCK_ROWS + 5
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    phi = 1e-4 * rng.standard_normal((n, 3))
    blocks = unit3d.magnified_attitude(q, phi, 50.0)
    monkeypatch.setattr(unit3d, "MAGNIFY_BLOCK_ROWS", n)
    whole = unit3d.magnified_attitude(q, phi, 50.0)
    np.testing.assert_array_equal(blocks, whole)
    c_true = dcm_from_rotvec(phi) @ dcm_from_quat(q)
    np.testing.assert_allclose(dcm_from_quat(whole), dcm_from_rotvec(-50.0 * phi) @ c_true,
                               rtol=0, atol=1e-12)


def test_ingest_log_and_final_estimates_document(viewed, channels) -> None:
    _, ent = viewed
    log = ent["/ingest/log"]
    # A summary line at time 0, then every /ingest/log message at its record time.
    np.testing.assert_array_equal(log["time_ns"],
                                  np.r_[0, _record_time_ns(channels, "/ingest/log")])
    assert log["TextLog:text"] == [["unit.bin: 2 ingest finding(s)"]] + [
        [m] for m in channels["/ingest/log"]["msg"]]
    assert log["TextLog:level"] == [["WARN"], ["WARN"], ["ERROR"]]
    doc = ent["/estimates/final"]["static:TextDocument:text"][0]
    assert "| controlled | +0.1120 ± 0.0440 | -0.1950 ± 0.0300 | +0.2910 ± 0.0270 |" in doc
    assert "| truth (simulated) | +0.1000 | -0.2000 | +0.3000 |" in doc
    assert ent["/estimates/final"]["static:TextDocument:media_type"] == ["text/markdown"]


def test_existing_output_needs_overwrite_and_bad_options_are_named(viewed, archive) -> None:
    path, _ = viewed
    with pytest.raises(PipelineError, match="exists; pass --overwrite"):
        view(archive, save=path, announce=lambda _l: None)
    with pytest.raises(PipelineError, match="raw_rate_hz"):
        view(archive, raw_rate_hz=0.0, announce=lambda _l: None)


def test_cli_reports_a_non_archive_in_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "not.mcap"
    bad.write_bytes(b"hello, not an archive")
    proc = subprocess.run([sys.executable, "-m", "pipeline", "view", str(bad)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "MCAP" in lines[0]
    assert not (tmp_path / "not.rrd").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listen_addresses(port: int) -> set[str]:
    """Local addresses (hex, as in /proc/net/tcp) listening on ``port``."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        with open(table) as fh:
            for line in fh.readlines()[1:]:
                fields = line.split()
                addr, hex_port = fields[1].split(":")
                if int(hex_port, 16) == port and fields[3] == "0A":  # 0A = LISTEN
                    found.add(addr)
    return found


@contextmanager
def _serving(cmd: list[str]) -> Iterator[tuple[subprocess.Popen, str]]:
    """Start ``cmd`` (a web-viewer server) and wait for its address line: (process, line);
    the process is killed on leaving if it still runs (a failed assertion)."""
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 40.0
        line = ""
        while time.monotonic() < deadline and "web viewer:" not in line:
            ready, _, _ = select.select([proc.stdout], [], [], 1.0)
            if ready:
                line = proc.stdout.readline()
            if proc.poll() is not None:
                break
        yield proc, line
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _stopped(proc: subprocess.Popen, signum: int) -> tuple[str, str]:
    """Send ``signum`` to the server and wait for it to end: its (stdout, stderr)."""
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=20)
    return out, err


def test_serve_prints_address_listens_on_loopback_and_stops_on_sigint(archive: Path) -> None:
    web, grpc = _free_port(), _free_port()
    # The stage function in a child process (the CLI's --serve calls exactly this).
    script = ("import sys; from pipeline.view import view; "
              "view(sys.argv[1], serve=True, web_port=int(sys.argv[2]), grpc_port=int(sys.argv[3]),"
              " announce=lambda line: print(line, flush=True))")
    with _serving([sys.executable, "-c", script, str(archive), str(web), str(grpc)]) as (
            proc, line):
        assert proc.poll() is None, proc.stderr.read()
        grpc_url = f"rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        assert f"http://127.0.0.1:{web}/?url={grpc_url}" in line
        with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10) as resp:
            assert resp.status == 200
        assert _listen_addresses(web) == {"0100007F"}  # 127.0.0.1 only
        assert _listen_addresses(grpc) == {"0100007F"}
        out, err = _stopped(proc, signal.SIGINT)
    assert proc.returncode == 0, err
    assert "web viewer stopped" in out
    assert _listen_addresses(web) == set() and _listen_addresses(grpc) == set()
    # No --save: the recording lived in a temporary file only.
    assert not archive.with_name("unit.processed.rrd.part").exists()


def test_the_command_serving_stops_on_sigterm_with_143(archive: Path) -> None:
    """``pipeline view --serve`` stopped by SIGTERM (a process manager) stops the server, says
    so in one line and exits 143, as every other command does."""
    web, grpc = _free_port(), _free_port()
    with _serving([str(ROOT / ".venv" / "bin" / "pipeline"), "view", str(archive), "--serve",
                   "--web-port", str(web), "--grpc-port", str(grpc)]) as (proc, line):
        assert "web viewer:" in line, proc.stderr.read() if proc.poll() is not None else line
        out, err = _stopped(proc, signal.SIGTERM)
    assert proc.returncode == 143, err
    assert "web viewer stopped" in out
    assert err.strip().splitlines()[-1] == "pipeline: stopped by SIGTERM"
    assert _listen_addresses(web) == set() and _listen_addresses(grpc) == set()


def test_automatic_magnification_shows_the_largest_error_as_about_20_deg(archive, tmp_path):
    """The fixture's largest error is the free heading error at 120 s, eps_U t = 0.3 deg/h *
    120 s = 1.745e-4 rad (tilts add ~1e-10 rad). The factor is the largest 1-2-5 number that
    keeps it within 20 deg: the next step up must exceed 20 deg."""
    from pipeline.view.load import load_view_data
    from pipeline.view.unit3d import auto_magnify

    data = load_view_data(archive, raw_rate_hz=10.0)
    largest = data.largest_attitude_error_rad
    reader = ArchiveReader(archive)
    assert largest == max(float(np.max(np.linalg.norm(reader.read_topic(
        f"/nav/{mode}/attitude_error")["vector"], axis=1))) for mode in ("free", "controlled"))
    assert largest == pytest.approx(TRUTH_DPH[2] * DPH * 120.0, rel=1e-4)
    factor = auto_magnify(data)
    mantissa, decade = factor / 10 ** math.floor(math.log10(factor)), math.floor(math.log10(factor))
    assert mantissa in (1.0, 2.0, 5.0)
    next_up = {1.0: 2.0, 2.0: 5.0, 5.0: 10.0}[mantissa] * 10**decade
    assert factor * largest <= math.radians(20.0) < next_up * largest
    out = view(archive, save=tmp_path / "auto.rrd", announce=lambda _l: None)
    label = _rrd_entities(out)["/unit/free/body/case"]["static:Boxes3D:labels"][0]
    assert label == f"free, error x{factor:g}"


def test_raw_envelope_keeps_a_one_sample_spike_visible(tmp_path) -> None:
    """An archive of 60 s at 100 Hz with small chunks (so the blocks of 10 samples straddle
    chunk boundaries), quiet except for one gyro sample of 1 rad/s on X at sample 3007. At the
    default 10 Hz display the spike's block mean is 0.1 rad/s, but the envelope's max of that
    block is the spike itself (exact), and every other block's envelope stays within the
    noise; the means are the blocks' means (to the rounding of the deg/h scaling and back)."""
    n, rate = 6000, 100.0
    t = (np.arange(1, n + 1, dtype=np.int64) * 10_000_000) + 5 * 10**9
    rng = np.random.default_rng(2)
    gyro = rng.normal(0.0, 1e-5, (n, 3))
    gyro[3007, 0] = 1.0
    accel = np.tile([0.0, 0.0, 9.81], (n, 1)) + rng.normal(0.0, 1e-3, (n, 3))
    path = tmp_path / "spike.mcap"
    with ArchiveWriter(path, chunk_size=4096) as w:
        w.write_messages("/imu/data", sch.IMU, t, codec.encode_imu(t, gyro, accel))
        w.add_metadata("session", {"rate_hz": repr(rate)})
    assert len(ArchiveReader(path).summary.chunk_indexes) > 50
    ent = _rrd_entities(view(path, save=tmp_path / "spike.rrd", announce=lambda _l: None))
    env = _scalars(ent["/imu/gyro_rate_dph/envelope"]) / (180.0 * 3600.0 / math.pi)
    mean = _scalars(ent["/imu/gyro_rate_dph"]) / (180.0 * 3600.0 / math.pi)
    assert env.shape == (600, 6) and mean.shape == (600, 3)
    assert env[300, 1] == pytest.approx(1.0, rel=1e-12)  # X max of block 300 = samples 3000..3009
    assert mean[300, 0] == pytest.approx(0.1, abs=1e-4)
    others = np.delete(np.abs(env), 300, axis=0)
    assert others.max() < 1e-4  # 1e-5 rad/s noise: 10 sigma
    np.testing.assert_allclose(mean, gyro.reshape(600, 10, 3).mean(axis=1), rtol=1e-12,
                               atol=1e-19)
