"""Where the tests find the dumps the repository carries: paths from this file, never from the
working directory or anything beside the clone (a user's clone has nothing beside it)."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
SAMPLE_LOGS = REPO_ROOT / "sample_logs"
# The real PSINS laser-gyro record (BSD 2-clause; sample_logs/psins-lasergyro/README.md).
PSINS_IMU = SAMPLE_LOGS / "psins-lasergyro" / "lasergyro.imu"
