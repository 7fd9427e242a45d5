"""`pipeline inspect` on a real archive, text and --json, and its one-line error."""

from __future__ import annotations

import json
import subprocess
import sys

from support.archive_samples import N_IMU


def _run(*args):
    return subprocess.run(
        [sys.executable, "-m", "pipeline", "inspect", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_inspect_json_counts_and_faults(sample_archive):
    run = _run(sample_archive.path, "--json")
    assert run.returncode == 0, run.stderr
    info = json.loads(run.stdout)
    assert info["channels"]["/imu/data"] == {"schema": "sensor_msgs/msg/Imu", "count": N_IMU}
    assert info["faults"] == {"crc_error": 2, "gap": 1}  # the three /ingest/log entries
    assert info["session"] == sample_archive.metadata["session"]
    assert info["metadata"] == ["session", "truth"]
    assert [(a["name"], a["size_bytes"]) for a in info["attachments"]] == [
        (name, len(data)) for name, (_m, data) in sample_archive.attachments.items()
    ]
    span = (sample_archive.log_time_ns[-1] - sample_archive.log_time_ns[0]) * 1e-9
    assert abs(info["time"]["span_s"] - span) < 1e-9


def test_inspect_text_and_error(sample_archive, tmp_path):
    run = _run(sample_archive.path)
    assert run.returncode == 0
    assert "crc_error: 2, gap: 1" in run.stdout and "/imu/status" in run.stdout
    bad = tmp_path / "bad.mcap"
    bad.write_text("time_s;gyro_x_dps\n")
    run = _run(bad)
    assert run.returncode != 0
    assert run.stderr.strip().splitlines() == [
        f"pipeline: error: {bad} is not an MCAP archive (no MCAP magic at byte 0); a unit "
        "dump goes through pipeline ingest or pipeline run"
    ]
