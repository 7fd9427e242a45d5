"""``pipeline noise`` on a multi-position record: the still spans found pose by pose, each
span's Allan variance alone, combined, and the terms against the simulator's truth.

``pipeline simulate --procedure multiposition``: the 18-position sequence (17 rotations of
90 deg, 206 s of turning) in 900 s at 100 Hz, so 18 poses of about 38 s; white noise and a gyro
bias random walk (the accelerometer's walk left out). Against the whole record's medians no
pose's seconds would be quiet (the rotations move the Earth rate's and gravity's projections
by far more than the noise)."""

from __future__ import annotations

import json
import math
import re

import pytest
import yaml

from tests.support.cli_subprocess import pipeline_cli

ARW_DPSH, VRW_MPSH, GYRO_K_DPHPSH = 0.02, 0.05, 10.0
#: Kalibr's units (tests/noise/test_noise_command.py gives the conversions).
NOISE_DENSITY = {"gyro": ARW_DPSH * math.pi / 180.0 / 60.0, "accel": VRW_MPSH / 60.0}
GYRO_RANDOM_WALK = GYRO_K_DPHPSH * math.pi / 180.0 / 3600.0 / 60.0
RECORD_KEY = {"gyro": ("gyro_arw_{}_dpsh", math.pi / 180.0 / 60.0),
              "accel": ("accel_vrw_{}_mpsph", 1.0 / 60.0)}


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[dict, dict, str, str]:
    """The simulated dump through ``pipeline noise --kalibr --json``: Kalibr's file read back
    by the YAML library, the noise record, the page, the summary of a second run."""
    d = tmp_path_factory.mktemp("multiposition")
    dump = d / "turned.bin"
    done = pipeline_cli("simulate", str(dump), "--procedure", "multiposition",
                        "--duration-s", "900", "--arw-dpsh", str(ARW_DPSH),
                        "--vrw-mpsh", str(VRW_MPSH),
                        "--gyro-bias-rw-dph-per-sqrt-h", str(GYRO_K_DPHPSH), "--seed", "5")
    assert done.returncode == 0, done.stderr
    html, imu = d / "noise.html", d / "imu.yaml"
    done = pipeline_cli("noise", str(dump), "-o", str(html), "--kalibr", str(imu), "--json")
    assert done.returncode == 0, done.stderr
    summary = pipeline_cli("noise", str(dump), "-o", str(d / "again.html"))
    assert summary.returncode == 0, summary.stderr
    return (yaml.safe_load(imu.read_text(encoding="utf-8")), json.loads(done.stdout),
            html.read_text(encoding="utf-8"), summary.stdout)


def test_the_poses_still_spans_are_analysed_each_alone_and_the_page_says_so(run) -> None:
    _kalibr, _record, page, summary = run
    # 18 poses of 694 s in all, each less the seconds a rotation touches (a turn starts and
    # stops inside a second, and the static interval drops one more at each end): 600-660 s
    # in 18 spans; nothing disturbed in a still unit's poses
    found = re.search(r"(\d+) s of 900 s analysed in 18 still spans of 18 poses", summary)
    assert found is not None, summary
    assert 600 <= int(found.group(1)) <= 660
    assert " 0 disturbed" in summary
    for text in ("still spans used", "18 spans of 18 poses",
                 "never across a rotation or a disturbance", "weighted by its count of terms"):
        assert text in page, text


def test_the_noise_terms_match_the_truth_within_their_intervals(run) -> None:
    kalibr, record, _page, _summary = run
    for sensor, (stem, factor) in RECORD_KEY.items():
        for axis in "xyz":
            key = stem.format(axis)
            # 63,400 still samples measure N to ~0.4 %: each resolved axis within 3 of its own
            # 68 % half-widths of the truth (the combination's intervals cover as they should:
            # benchmarks/README.md, "noise_real.py")
            assert record[key + "_resolved"], key
            half = (record[key + "_hi"] - record[key + "_lo"]) / 2.0
            truth = NOISE_DENSITY[sensor] / factor
            assert abs(record[key] - truth) < 3.0 * half, (key, record[key], truth, half)
        # the worst axis in Kalibr's file within 2 % (three axes of ~0.4 % scatter each)
        name = ("gyroscope" if sensor == "gyro" else "accelerometer") + "_noise_density"
        assert kalibr[name] == pytest.approx(NOISE_DENSITY[sensor], rel=0.02)
    # the gyro walk: the longest taus (18 s) are the longest span's alone, where the walk
    # (K^2 tau / 3) is twice the white level; resolved it lies within 3 half-widths of the
    # truth, an upper bound covers it
    for axis in "xyz":
        key = f"gyro_rrw_{axis}_dphpsh"
        if record[key + "_resolved"]:
            half = (record[key + "_hi"] - record[key + "_lo"]) / 2.0
            assert abs(record[key] - GYRO_K_DPHPSH) < 3.0 * half, (key, record[key])
        else:
            assert record[key] >= GYRO_K_DPHPSH, (key, record[key])
    assert kalibr["gyroscope_random_walk"] >= 0.8 * GYRO_RANDOM_WALK
