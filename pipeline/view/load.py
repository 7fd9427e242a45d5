"""Read a processed archive into :class:`~pipeline.view.data.ViewData` (record time, SI, deg/h).

Record time of a message: ``log_time - first /imu/data log_time + period`` [ns], so the first
sample interval ends at one period, as in :attr:`pipeline.model.ImuRecord.record_time_s`.
Channels other than ``/imu/data`` are optional (an ingest-only archive shows its raw data).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pipeline.archive.codec import Columns
from pipeline.errors import ArchiveError
from pipeline.fileio import sha256_file
from pipeline.units import NS_PER_S, S_PER_NS
from pipeline.view.data import (
    AXES,
    METHODS,
    MODES,
    BiasTrack,
    FinalEstimate,
    LogLines,
    Series,
    ViewData,
)
from pipeline.view.envelope import reduce_imu
from pipeline.view.source import open_archive
from pipeline.view.timeseries import raw_block
from pipeline.vocabulary import (
    CONTROL_RATE_TOPIC,
    GYRO_BIAS_RECORD_PREFIX,
    IMU_DATA_TOPIC,
    IMU_TEMPERATURE_TOPIC,
    INGEST_LOG_TOPIC,
    PROCESSING_RECORD,
    SESSION_RECORD,
    TRUTH_RECORD,
    attitude_error_topic,
    attitude_topic,
    gyro_bias_topic,
    velocity_topic,
)


def _float(meta: dict[str, str], key: str, where: str) -> float:
    try:
        return float(meta[key])
    except KeyError:
        raise ArchiveError(f"{where}: metadata key {key!r} missing") from None
    except ValueError:
        raise ArchiveError(f"{where}: metadata key {key!r}: expected a number, "
                           f"got {meta[key]!r}") from None


def final_estimate(meta: dict[str, str], where: str) -> FinalEstimate:
    """A ``gyro_bias.<method>`` metadata record (x_dph, ..., sigma_z_dph, window_*_s)."""
    return FinalEstimate(
        bias_dph=np.array([_float(meta, f"{a.lower()}_dph", where) for a in AXES]),
        sigma_dph=np.array([_float(meta, f"sigma_{a.lower()}_dph", where) for a in AXES]),
        window_start_s=_float(meta, "window_start_s", where),
        window_end_s=_float(meta, "window_end_s", where),
    )


def truth_bias_dph(meta: dict[str, str]) -> np.ndarray | None:
    """The true effective gyro bias X, Y, Z [deg/h] of a ``truth`` record, if it holds one.

    Keys as ingest flattens the simulator's truth: ``effective_gyro_bias_dph.x`` (.y, .z);
    the constant ``gyro_bias_dph.x`` ... if the effective one is absent.
    """
    for base in ("effective_gyro_bias_dph", "gyro_bias_dph"):
        keys = [f"{base}.{a.lower()}" for a in AXES]
        if all(k in meta for k in keys):
            try:
                values = np.array([float(meta[k]) for k in keys])
            except ValueError:
                return None
            return values if np.isfinite(values).all() else None
    return None


def load_view_data(path: Path, raw_rate_hz: float | None = None) -> ViewData:
    """Everything the viewer shows, from the processed archive at ``path``.

    ``raw_rate_hz`` None: ``/imu/data`` sample by sample (ViewData.imu_time_ns, gyro_radps,
    accel_mps2). Else it is reduced as it is read to blocks of ``raw_rate_hz`` points per
    second with their min/max envelopes (ViewData.imu_envelope; the per-sample arrays empty):
    memory one archive chunk, whatever the record's length.
    """
    path = Path(path)
    with open_archive(path) as src:
        meta = src.metadata()
        session = dict(meta.get(SESSION_RECORD, {}))
        if src.imu_count() == 0:
            raise ArchiveError(f"{path}: topic {IMU_DATA_TOPIC}: no messages; expected an "
                               "archive of this pipeline (pipeline ingest / process)")
        empty = np.zeros((0, 3))
        if raw_rate_hz is None:
            imu = src.read_topic(IMU_DATA_TOPIC)
            assert imu is not None  # imu_count() > 0: the channel exists
            t_log = np.asarray(imu["log_time_ns"], dtype=np.int64)
            gyro = np.asarray(imu["angular_velocity"], dtype=np.float64)
            accel = np.asarray(imu["linear_acceleration"], dtype=np.float64)
        else:
            first = next(iter(src.iter_imu()))  # one chunk: the start time and, without
            t_log = first["log_time_ns"]       # rate_hz, the period (median step)
            gyro = accel = empty
        period_s = _period_s(session, t_log, path)
        t0 = int(t_log[0]) - int(round(period_s * NS_PER_S))

        def rt(cols: Columns) -> np.ndarray:
            return np.asarray(cols["log_time_ns"], dtype=np.int64) - np.int64(t0)

        def vector_series(topic: str, field: str) -> Series | None:
            cols = src.read_topic(topic)
            if cols is None:
                return None
            return Series(rt(cols), np.asarray(cols[field], dtype=np.float64))

        data = ViewData(
            recording_id=session.get("source_sha256") or sha256_file(path),
            period_s=period_s,
            imu_time_ns=t_log - np.int64(t0) if raw_rate_hz is None else np.zeros(0, np.int64),
            gyro_radps=gyro,
            accel_mps2=accel,
            session=session,
            processing=dict(meta.get(PROCESSING_RECORD, {})),
        )
        if raw_rate_hz is not None:
            data.imu_envelope = reduce_imu(src.iter_imu(), t0, raw_block(period_s, raw_rate_hz))
        temp = src.read_topic(IMU_TEMPERATURE_TOPIC)
        if temp is not None:
            data.temperature_c = Series(rt(temp), np.asarray(temp["temperature"], np.float64))
        for mode in MODES:
            for target, topic, field in (
                (data.velocity_mps, velocity_topic(mode), "vector"),
                (data.attitude_error_rad, attitude_error_topic(mode), "vector"),
                (data.attitude_quat, attitude_topic(mode), "quaternion"),
            ):
                series = vector_series(topic, field)
                if series is not None:
                    if field == "quaternion":  # ROS x, y, z, w -> scalar-first w, x, y, z
                        series = Series(series.time_ns, series.values[:, [3, 0, 1, 2]])
                    target[mode] = series
        data.control_rate_radps = vector_series(CONTROL_RATE_TOPIC, "vector")
        for method in METHODS:
            cols = src.read_topic(gyro_bias_topic(method))
            if cols is not None:
                data.bias[method] = BiasTrack(rt(cols), np.asarray(cols["bias_dph"], np.float64),
                                              np.asarray(cols["sigma_dph"], np.float64))
        for name, record in meta.items():
            if name.startswith(GYRO_BIAS_RECORD_PREFIX):
                data.final[name.removeprefix(GYRO_BIAS_RECORD_PREFIX)] = final_estimate(
                    record, f"{path}: metadata {name}")
        if TRUTH_RECORD in meta:
            data.truth_dph = truth_bias_dph(meta[TRUTH_RECORD])
        log = src.read_topic(INGEST_LOG_TOPIC)
        if log is not None:
            data.log = LogLines(rt(log), np.asarray(log["level"], dtype=np.int64),
                                list(log["name"]), list(log["msg"]))
    return data


def _period_s(session: dict[str, str], t_log: np.ndarray, path: Path) -> float:
    rate = session.get("rate_hz")
    if rate is not None:
        try:
            value = float(rate)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise ArchiveError(f"{path}: metadata session.rate_hz: expected a positive rate, "
                               f"got {rate!r}")
        return 1.0 / value
    if len(t_log) < 2:
        raise ArchiveError(f"{path}: {IMU_DATA_TOPIC}: one message and no session.rate_hz; "
                           "cannot tell the sample period")
    return float(np.median(np.diff(t_log))) * S_PER_NS
