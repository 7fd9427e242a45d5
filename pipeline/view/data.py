"""What the viewer shows, as plain numpy columns: the archive's channels in record time.

Every time column is ``time_ns`` (int64, nanoseconds of record time: 0 at the start of the first
``/imu/data`` sample interval, i.e. ``log_time - first_imu_log_time + period_ns``). Values are
SI as in the archive (rad, rad/s, m/s, m/s^2), except bias estimates, which the archive already
carries in deg/h (``_dph``). Frames as in :mod:`pipeline`: body RFU, navigation ENU.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.view.envelope import ImuEnvelope
from pipeline.vocabulary import AXES, METHODS, MODES  # noqa: F401 - the vocabulary's names


@dataclass
class Series:
    """A sampled channel: ``values[i]`` holds at ``time_ns[i]``; ``values`` is (N, k)."""

    time_ns: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        self.time_ns = np.asarray(self.time_ns, dtype=np.int64)
        values = np.asarray(self.values, dtype=np.float64)
        self.values = values.reshape(len(self.time_ns), -1)

    def __len__(self) -> int:
        return len(self.time_ns)


@dataclass
class BiasTrack:
    """The running estimate of one method: bias and 1 sigma per body axis X, Y, Z [deg/h]."""

    time_ns: np.ndarray
    bias_dph: np.ndarray
    sigma_dph: np.ndarray


@dataclass
class FinalEstimate:
    """One method's final estimate (``gyro_bias.<method>`` metadata): body X, Y, Z [deg/h]."""

    bias_dph: np.ndarray
    sigma_dph: np.ndarray
    window_start_s: float
    window_end_s: float


@dataclass
class LogLines:
    """Diagnostic log lines (``/ingest/log``): time, rcl level (10..50), node name, text."""

    time_ns: np.ndarray
    level: np.ndarray
    name: list[str]
    text: list[str]


@dataclass
class ViewData:
    """Everything one recording shows, read from one processed archive.

    Attributes:
        recording_id: the recording id (the source dump's sha256 hex).
        period_s: sample interval of ``/imu/data`` [s].
        imu_time_ns: (N,) record time of each sample [ns].
        gyro_radps: (N, 3) mean angular rate over each sample, body X, Y, Z [rad/s].
        accel_mps2: (N, 3) mean specific force over each sample, body [m/s^2].
        temperature_c: (M, 1) sensor-block temperature [deg C], if recorded.
        velocity_mps: per mode, (M, 2 or 3) ENU velocity error [m/s] (E, N first).
        attitude_quat: per mode, (M, 4) C_b^n as scalar-first quaternion (w, x, y, z).
        attitude_error_rad: per mode, (M, 3) (Phi_E, Phi_N, heading error) [rad].
        control_rate_radps: (M, 3) omega_c ENU of the controlled mode [rad/s], if any.
        bias: per method, the running estimate.
        final: per method, the final estimate.
        truth_dph: (3,) true effective gyro bias X, Y, Z [deg/h] of a simulated record.
        log: the ingest log.
        session: the archive's ``session`` metadata record.
        processing: the archive's ``processing`` metadata record (align_s, control_s, ...).
        imu_envelope: ``/imu/data`` reduced to block means and min/max envelopes as it was
            read (:mod:`pipeline.view.envelope`); the per-sample arrays are then empty.
    """

    recording_id: str
    period_s: float
    imu_time_ns: np.ndarray
    gyro_radps: np.ndarray
    accel_mps2: np.ndarray
    temperature_c: Series | None = None
    velocity_mps: dict[str, Series] = field(default_factory=dict)
    attitude_quat: dict[str, Series] = field(default_factory=dict)
    attitude_error_rad: dict[str, Series] = field(default_factory=dict)
    control_rate_radps: Series | None = None
    bias: dict[str, BiasTrack] = field(default_factory=dict)
    final: dict[str, FinalEstimate] = field(default_factory=dict)
    truth_dph: np.ndarray | None = None
    log: LogLines | None = None
    session: dict[str, str] = field(default_factory=dict)
    processing: dict[str, str] = field(default_factory=dict)
    imu_envelope: ImuEnvelope | None = None

    @property
    def end_ns(self) -> int:
        """Record time of the end of the last sample [ns] (0 for an empty record)."""
        if self.imu_envelope is not None:
            return self.imu_envelope.end_ns
        return int(self.imu_time_ns[-1]) if len(self.imu_time_ns) else 0

    def control_end_s(self) -> float | None:
        """Record time where control ends (align_s + control_s of ``processing``), if known."""
        try:
            align = float(self.processing["align_s"])
            control = float(self.processing["control_s"])
        except (KeyError, ValueError):
            return None
        return align + control
