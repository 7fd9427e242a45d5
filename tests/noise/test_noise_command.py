"""``pipeline noise``: Kalibr's imu.yaml against the simulator's truth, the page, the mistakes.

One simulated record (1200 s at 100 Hz, white noise and a bias random walk large enough to be
resolved within the record: with seed 8 every axis's K is but the gyro Z's, an upper bound 1.02
times the truth; with seed 7 two gyro axes stay upper bounds at this length and the walk makes
the motion detection call 47 seconds disturbed)
serves every case. The truth is converted to
Kalibr's continuous-time SI units here, by hand:

* noise density [rad/s/sqrt(Hz)] = ARW [deg/sqrt(h)] x pi/180 [rad/deg] / 60 [sqrt(s)/sqrt(h)]
  (rad/sqrt(s) = rad/s x sqrt(s) = rad/s/sqrt(Hz));
* gyro random walk [rad/s^2/sqrt(Hz)] = K [deg/h/sqrt(h)] x pi/180 / 3600 [s/h] / 60;
* accelerometer noise density [m/s^2/sqrt(Hz)] = VRW [m/s/sqrt(h)] / 60;
* accelerometer random walk [m/s^3/sqrt(Hz)] = K [ug/sqrt(h)] x 9.80665e-6 [m/s^2/ug] / 60.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from pipeline.core.vocabulary import KalibrBound
from pipeline.ingest.stage import ingest
from pipeline.noise.kalibr import KALIBR_KEYS, kalibr_file
from pipeline.noise.stage import analyse_input, archive_input
from pipeline.sim.config import SimConfig
from pipeline.sim.stage import simulate_to_file
from tests.support.cli_subprocess import pipeline_cli

ARW_DPSH, VRW_MPSH = 0.02, 0.05
GYRO_K_DPHPSH, ACCEL_K_UGPSH = 10.0, 2000.0
CFG = SimConfig(duration_s=1200.0, rate_hz=100.0, arw_dpsh=ARW_DPSH, vrw_mpsh=VRW_MPSH,
                gyro_bias_rw_dph_per_sqrt_h=GYRO_K_DPHPSH,
                accel_bias_rw_ug_per_sqrt_h=ACCEL_K_UGPSH, seed=8)
#: The truth in Kalibr's units (module docstring).
TRUTH = {
    "gyroscope_noise_density": ARW_DPSH * math.pi / 180.0 / 60.0,
    "gyroscope_random_walk": GYRO_K_DPHPSH * math.pi / 180.0 / 3600.0 / 60.0,
    "accelerometer_noise_density": VRW_MPSH / 60.0,
    "accelerometer_random_walk": ACCEL_K_UGPSH * 9.80665e-6 / 60.0,
}
#: The record's key of each Kalibr value (gyro_arw_x_dpsh ...) and the factor from it to
#: Kalibr's unit (the same conversions).
RECORD_KEY = {
    "gyroscope_noise_density": ("gyro_arw_{}_dpsh", math.pi / 180.0 / 60.0),
    "gyroscope_random_walk": ("gyro_rrw_{}_dphpsh", math.pi / 180.0 / 3600.0 / 60.0),
    "accelerometer_noise_density": ("accel_vrw_{}_mpsph", 1.0 / 60.0),
    "accelerometer_random_walk": ("accel_rrw_{}_ugpsh", 9.80665e-6 / 60.0),
}


@pytest.fixture(scope="module")
def dump(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("noise") / "unit.bin"
    simulate_to_file(CFG, out)
    return out


@pytest.fixture(scope="module")
def run(dump: Path) -> tuple[dict, dict, str]:
    """``pipeline noise DUMP -o P.html --kalibr IMU.yaml --json``: the YAML read back by the
    YAML library, the JSON noise record, the page."""
    html, imu = dump.with_name("noise.html"), dump.with_name("imu.yaml")
    done = pipeline_cli("noise", str(dump), "-o", str(html), "--kalibr", str(imu), "--json")
    assert done.returncode == 0, done.stderr
    return (yaml.safe_load(imu.read_text(encoding="utf-8")), json.loads(done.stdout),
            html.read_text(encoding="utf-8"))


def test_imu_yaml_holds_kalibrs_keys_and_the_worst_axis_near_the_truth(run) -> None:
    kalibr, record, _page = run
    assert set(kalibr) == {"rostopic", "update_rate", *TRUTH}
    assert kalibr["rostopic"] == "/imu/data"
    assert kalibr["update_rate"] == pytest.approx(100.0)
    for key, truth in TRUTH.items():
        stem, factor = RECORD_KEY[key]
        axes = [stem.format(a) for a in "xyz"]
        # the file holds the largest of the three axes of the record, converted
        assert kalibr[key] == pytest.approx(max(record[k] for k in axes) * factor, rel=1e-9)
        # each resolved axis within 4 of its own 68 % half-widths of the truth (the estimate
        # scatters by about one half-width, so the largest of three stays inside with room); an
        # axis whose fit left its short taus out (the chi-square test's 5 % false alarms, or a
        # long-tau misfit: here gyro Z at this seed) may give its term only as an upper bound,
        # which must still cover the truth within the 4 % that 120,000 samples allow
        resolved = [k for k in axes if record[k + "_resolved"]]
        assert len(resolved) >= 2, (key, resolved)
        for k in axes:
            half = (record[k + "_hi"] - record[k + "_lo"]) / 2.0 * factor
            if k in resolved:
                assert abs(record[k] * factor - truth) < 4.0 * half, (k, record[k] * factor, truth)
            else:
                assert record[k] * factor > truth * 0.96, (k, record[k] * factor, truth)
    # white noise is measured to ~1 % on 120,000 samples: the worst axis within 5 %
    assert kalibr["gyroscope_noise_density"] == pytest.approx(TRUTH["gyroscope_noise_density"],
                                                              rel=0.05)
    assert kalibr["accelerometer_noise_density"] == pytest.approx(
        TRUTH["accelerometer_noise_density"], rel=0.05)


def test_the_bounds_order_estimate_upper68_upper95_and_upper95_covers_the_truth(dump) -> None:
    archive = dump.with_name("unit.mcap")
    ingest(dump, archive)
    result = analyse_input(archive_input(archive))
    files = {b: kalibr_file(result.analysis, rate_hz=result.rate_hz, topic=result.topic,
                            bound=b) for b in KalibrBound}
    for i, (key, *_rest) in enumerate(KALIBR_KEYS):
        est, u68, u95 = (files[b].values[i] for b in KalibrBound)
        for a in range(3):
            if est.bounded[a]:  # an upper bound is written as it is; the 95 % one not below it
                assert est.per_axis[a] == u68.per_axis[a] <= u95.per_axis[a], key
            else:
                assert est.per_axis[a] < u68.per_axis[a] < u95.per_axis[a], key
        # the worst axis's 95 % upper end lies above the truth (each axis's does with 97.5 %)
        assert u95.value > TRUTH[key], key


def test_the_page_is_the_certificates_noise_section_with_kalibrs_units(run) -> None:
    _kalibr, _record, page = run
    for text in ("Noise (IEEE Std 952)", "angle random walk N", "Kalibr imu.yaml",
                 "rad/s/sqrt(Hz)", "0.664 B", "upper95", "still seconds"):
        assert text in page, text


@pytest.mark.parametrize("args, names", [
    (["missing.bin", "-o", "{d}/n.html"], "missing.bin"),
    (["{dump}", "-o", "{d}/n.html", "--kalibr-bound", "upper99"], "--kalibr-bound"),
    (["{dump}", "-o", "{d}/n.html", "--kalibr", "{d}/imu.txt"], "imu.txt"),
    (["{dump}", "-o", "{d}/n.txt"], "n.txt"),
    (["{d}/garbage.bin", "-o", "{d}/n.html"], "garbage.bin"),
])
def test_bad_inputs_give_one_line_and_exit_2(dump, tmp_path, args, names) -> None:
    (tmp_path / "garbage.bin").write_bytes(b"\x00\x01" * 500)
    given = [a.format(d=tmp_path, dump=dump) for a in args]
    done = pipeline_cli("noise", *given)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pipeline: error:"), done.stderr
    assert names in lines[0]
    assert not (tmp_path / "n.html").exists() and not (tmp_path / "imu.txt").exists()


def test_short_gaps_are_filled_as_process_fills_them_and_the_whole_record_is_used() -> None:
    # the shipped dump: 900 s with 7 samples lost in 4 short gaps (README's walkthrough) and a
    # resync; ARW 0.01 deg/sqrt(h) and VRW 0.03 m/s/sqrt(h) simulated
    from pipeline.cli.noise import noise_input
    from pipeline.cli.options import Values

    dump = Path(__file__).resolve().parents[2] / "sample_logs" / "static-900s-faults.bin"
    result = analyse_input(noise_input(dump, Values({})))
    assert (result.span.filled_samples, result.span.filled_gaps) == (7, 4)
    assert result.span.broken_blocks == 0
    assert result.span.used_s == 899.0  # every whole second, the fillers counted
    # 90,000 samples measure N to ~0.5 %: each axis within 3 %
    for ax in result.analysis.gyro:
        assert ax.white.value * 180.0 / math.pi * 60.0 == pytest.approx(0.01, rel=0.03)
    for ax in result.analysis.accel:
        assert ax.white.value * 60.0 == pytest.approx(0.03, rel=0.03)


def test_a_ros_bag_is_read_as_ingest_reads_it_and_its_topic_is_kalibrs_rostopic(tmp_path) -> None:
    from pipeline.sim.record import simulate_record
    from tests.support.ros_bags import bag_path, write_bag

    record, _truth = simulate_record(SimConfig(duration_s=120.0, arw_dpsh=0.05, seed=3))
    bag = write_bag(bag_path(tmp_path, "ros2-mcap"), "ros2-mcap", record, topic="/imu0")
    imu = tmp_path / "imu.yaml"
    done = pipeline_cli("noise", str(bag), "-o", str(tmp_path / "n.html"), "--kalibr", str(imu))
    assert done.returncode == 0, done.stderr
    kalibr = yaml.safe_load(imu.read_text(encoding="utf-8"))
    assert kalibr["rostopic"] == "/imu0"
    # 12,000 samples: N to ~1.5 % an axis, the worst of three within 6 %
    assert kalibr["gyroscope_noise_density"] == pytest.approx(0.05 * math.pi / 180.0 / 60.0,
                                                              rel=0.06)
