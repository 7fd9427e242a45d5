"""Read a processed archive into :class:`~pipeline.view.data.ViewData` (record time, SI, deg/h).

Record time of a message: ``log_time - first /imu/data log_time + period`` [ns], so the first
sample interval ends at one period, as in :attr:`pipeline.core.model.ImuRecord.record_time_s`.
Channels other than ``/imu/data`` are optional (an ingest-only archive shows its raw data).
Every channel is read chunk by chunk and reduced as it is read (:mod:`pipeline.view.decimate`),
except the ingest log (a few lines of variable layout).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from pipeline.archive.metadata.gyro_bias import GyroBiasRecord
from pipeline.archive.metadata.truth import TruthRecord
from pipeline.core.errors import ArchiveError, PipelineError
from pipeline.core.fileio import sha256_file
from pipeline.core.session import Session
from pipeline.core.units import ARCSEC_PER_RAD, DPH_PER_RADPS, NS_PER_S, S_PER_NS
from pipeline.core.vocabulary import (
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
from pipeline.view.archive import ArchiveChannels, open_archive
from pipeline.view.data import (
    METHODS,
    MODES,
    Attitude,
    BiasTrack,
    FinalEstimate,
    LogLines,
    ViewData,
)
from pipeline.view.decimate import (
    RAW_POINTS_MAX,
    SHOWN_POINTS_MAX,
    BlockReducer,
    Reduced,
    RowPicker,
    shown_block,
)
from pipeline.view.envelope import ImuEnvelope, ImuReducer, reduce_imu
from pipeline.view.timeseries import raw_block


def final_estimate(meta: dict[str, str], method: str, archive: str) -> FinalEstimate:
    """The ``gyro_bias.<method>`` record of ``archive``
    (:class:`pipeline.archive.metadata.gyro_bias.GyroBiasRecord`).

    Raises:
        ArchiveError: a key is missing or not a finite number.
    """
    record = GyroBiasRecord.from_record(meta, method, archive)
    return FinalEstimate(
        bias_dph=np.array(record.bias_dph),
        sigma_dph=np.array(record.sigma_dph),
        window_start_s=record.window_start_s,
        window_end_s=record.window_end_s,
    )


def truth_bias_dph(meta: dict[str, str]) -> np.ndarray | None:
    """The true effective gyro bias X, Y, Z [deg/h] of a ``truth`` record, if it holds one
    (:attr:`pipeline.archive.metadata.truth.TruthRecord.bias_dph`: the constant one if the
    effective one is absent)."""
    bias = TruthRecord.from_record(meta).bias_dph
    return None if bias is None else np.array(bias)


@dataclass(frozen=True)
class ImuPlan:
    """How ``/imu/data`` of an archive is reduced for the view: record time counts from
    ``t0_ns`` (log time [ns]), ``block`` samples a shown point, ``n_samples`` in all."""

    t0_ns: int
    period_s: float
    block: int
    n_samples: int

    def reducer(self) -> ImuReducer:
        """An empty :class:`~pipeline.view.envelope.ImuReducer` of this plan."""
        return ImuReducer(self.t0_ns, self.block)

    def matches(self, envelope: ImuEnvelope) -> bool:
        """Whether ``envelope`` is this plan's reduction of all ``n_samples`` samples."""
        return (envelope.t0_ns, envelope.block, envelope.n_samples) == (
            self.t0_ns, self.block, self.n_samples)


def _imu_plan(src: ArchiveChannels, session: dict[str, str], path: Path, raw_rate_hz: float,
              raw_points_max: int) -> ImuPlan:
    n = src.imu_count()
    first = src.first_imu() if n else None
    if first is None:
        raise ArchiveError(f"{path}: topic {IMU_DATA_TOPIC}: no messages; expected an "
                           "archive of this pipeline (pipeline ingest / process)")
    t_log = first["log_time_ns"]  # the start time and, without rate_hz, the period
    period_s = _period_s(session, t_log, path)
    t0 = int(t_log[0]) - int(round(period_s * NS_PER_S))
    return ImuPlan(t0, period_s, raw_block(period_s, raw_rate_hz, n, raw_points_max), n)


def imu_plan(path: Path, raw_rate_hz: float,
             raw_points_max: int = RAW_POINTS_MAX) -> ImuPlan | None:
    """The :class:`ImuPlan` of the archive at ``path``, None when it has none (no
    ``/imu/data``, no usable period, no positive rate: :func:`load_view_data` says why)."""
    if not (math.isfinite(raw_rate_hz) and raw_rate_hz > 0.0):
        return None
    try:
        with open_archive(Path(path)) as src:
            session = dict(src.metadata().get(SESSION_RECORD, {}))
            return _imu_plan(src, session, Path(path), raw_rate_hz, raw_points_max)
    except PipelineError:  # the stage that reads it next says what is wrong
        return None


class ImuSink(Protocol):
    """What takes ``/imu/data`` block by block beside the view's envelope, in the reducer's
    thread (:func:`load_archive_view`): told the plan first, then every block in order."""

    def start(self, plan: ImuPlan) -> None:
        """The plan of the record about to be read (its start, period and sample count)."""

    def add(self, cols: dict[str, np.ndarray]) -> None:
        """The next block of ``/imu/data`` (columns of ``iter_imu``; not to be changed)."""


def load_view_data(path: Path, raw_rate_hz: float,
                   max_points: int = SHOWN_POINTS_MAX,
                   raw_points_max: int = RAW_POINTS_MAX,
                   imu_envelope: ImuEnvelope | None = None) -> ViewData:
    """Everything the viewer shows, from the processed archive at ``path``
    (:func:`load_archive_view` of the archive opened here)."""
    with open_archive(Path(path)) as src:
        return load_archive_view(src, raw_rate_hz, max_points, raw_points_max, imu_envelope)


def load_archive_view(src: ArchiveChannels, raw_rate_hz: float,
                      max_points: int = SHOWN_POINTS_MAX,
                      raw_points_max: int = RAW_POINTS_MAX,
                      imu_envelope: ImuEnvelope | None = None,
                      imu_sink: ImuSink | None = None) -> ViewData:
    """Everything the viewer shows, from the open processed archive ``src``, reduced as it is
    read (:mod:`pipeline.view.decimate`): memory one archive chunk plus the shown points,
    whatever the record's length.

    ``imu_envelope``: ``/imu/data`` already reduced by a pass of another stage over the same
    samples (``pipeline run``: the process stage's first pass, :class:`ImuPlan`); used when it
    is this archive's plan (start, block, sample count) and no ``imu_sink`` wants the
    samples, else ``/imu/data`` is read here. ``imu_sink``: also given every block of that
    read (:class:`ImuSink`), so that what else a view makes of the samples costs no second
    pass.

    ``/imu/data`` becomes blocks of ``raw_rate_hz`` points per second with their min/max
    envelopes (ViewData.imu_envelope; fewer a second for a record that would give more than
    ``raw_points_max`` points, :data:`pipeline.view.decimate.RAW_POINTS_MAX`); every other
    channel of more than ``max_points`` messages (the count in the archive's summary) becomes
    at most that many points, a shorter one is held sample for sample.
    """
    path = src.path
    with ThreadPoolExecutor(1, "view-imu") as pool:
        meta = src.metadata()
        session = dict(meta.get(SESSION_RECORD, {}))
        plan = _imu_plan(src, session, path, raw_rate_hz, raw_points_max)
        t0 = plan.t0_ns
        # /imu/data, most of the archive's bytes, is reduced in a thread of its own while this
        # one reads the other channels (decompression and numpy run without the GIL).
        imu: Future[ImuEnvelope] | None = None
        if imu_sink is not None:
            imu_sink.start(plan)
        if imu_sink is not None or imu_envelope is None or not plan.matches(imu_envelope):
            blocks = src.iter_imu() if imu_sink is None else _teed(src.iter_imu(), imu_sink)
            imu = pool.submit(reduce_imu, blocks, t0, plan.block)
            imu_envelope = plan.reducer().result()  # empty: the thread's result replaces it
        data = ViewData(
            recording_id=Session.text_facts(session).source_sha256 or sha256_file(path),
            period_s=plan.period_s,
            imu_envelope=imu_envelope,
            session=session,
            processing=dict(meta.get(PROCESSING_RECORD, {})),
        )
        reader = _ChannelReader(src, t0, max_points)
        data.temperature_c = reader.reduced(IMU_TEMPERATURE_TOPIC, "temperature",
                                            lambda v: v.reshape(-1, 1))
        for mode in MODES:
            velocity = reader.reduced(velocity_topic(mode), "vector", lambda v: v[:, :2])
            if velocity is not None:
                data.velocity_error_mps[mode] = velocity
            errors, attitude, largest = reader.attitude(mode)
            if errors is not None:
                data.attitude_error_arcsec[mode] = errors
            if attitude is not None:
                data.attitude[mode] = attitude
            data.largest_attitude_error_rad = _largest(data.largest_attitude_error_rad, largest)
        data.control_rate_dph = reader.reduced(CONTROL_RATE_TOPIC, "vector",
                                               lambda v: v[:, :3] * DPH_PER_RADPS)
        for method in METHODS:
            track = reader.bias_track(gyro_bias_topic(method))
            if track is not None:
                data.bias[method] = track
        for name, record in meta.items():
            if name.startswith(GYRO_BIAS_RECORD_PREFIX):
                named = name.removeprefix(GYRO_BIAS_RECORD_PREFIX)
                data.final[named] = final_estimate(record, named, str(path))
        if TRUTH_RECORD in meta:
            data.truth_dph = truth_bias_dph(meta[TRUTH_RECORD])
        log = src.read_topic(INGEST_LOG_TOPIC)  # a few lines (ingest's findings), read whole
        if log is not None:
            data.log = LogLines(np.asarray(log["log_time_ns"], dtype=np.int64) - np.int64(t0),
                                np.asarray(log["level"], dtype=np.int64),
                                list(log["name"]), list(log["msg"]))
        if imu is not None:
            data.imu_envelope = imu.result()
    return data


def _teed(blocks: Iterator[dict[str, np.ndarray]], sink: ImuSink
          ) -> Iterator[dict[str, np.ndarray]]:
    """``blocks`` as they are, each handed to ``sink`` first."""
    for cols in blocks:
        sink.add(cols)
        yield cols


class _ChannelReader:
    """The channels other than ``/imu/data``, each read once chunk by chunk into what the
    viewer shows of it; record time = log time - ``t0_ns``."""

    def __init__(self, src: ArchiveChannels, t0_ns: int, max_points: int) -> None:
        self.src = src
        self.t0_ns = np.int64(t0_ns)
        self.max_points = max_points

    def _chunks(self, topic: str, columns: tuple[str, ...]
                ) -> Iterator[tuple[np.ndarray, list[np.ndarray]]]:
        """(record time [ns], float64 columns) per chunk; ArchiveError if the messages read
        are not the summary's count (the reduction's block was chosen from it)."""
        read = 0
        for cols in self.src.iter_topic(topic, columns):
            t = np.asarray(cols["log_time_ns"], dtype=np.int64)
            read += len(t)
            yield t - self.t0_ns, [np.asarray(cols[c], dtype=np.float64) for c in columns]
        if read != self.src.count(topic):
            raise ArchiveError(f"{self.src.path}: {topic}: {read} messages, the summary "
                               f"counts {self.src.count(topic)}")

    def block(self, topic: str) -> int:
        """Samples per shown point of ``topic``."""
        return shown_block(self.src.count(topic), self.max_points)

    def reduced(self, topic: str, field: str,
                shown: Callable[[np.ndarray], np.ndarray]) -> Reduced | None:
        """``shown(field)`` of ``topic`` (the values as plotted) reduced over its blocks;
        None if the archive has no such channel."""
        if topic not in self.src.topics:
            return None
        reducer = BlockReducer(self.block(topic))
        for t, (values,) in self._chunks(topic, (field,)):
            reducer.add(t, shown(values))
        return reducer.result()[0]

    def attitude(self, mode: str) -> tuple[Reduced | None, Attitude | None, float]:
        """One mode's attitude error in arcsec reduced over its blocks, the 3D view's samples
        (every block-th attitude and, when the error channel has as many samples, its error),
        and the largest norm of the error over every sample [rad]."""
        err_topic, att_topic = attitude_error_topic(mode), attitude_topic(mode)
        n_att = self.src.count(att_topic) if att_topic in self.src.topics else None
        errors: Reduced | None = None
        largest = 0.0
        err_pick: RowPicker | None = None
        if err_topic in self.src.topics:
            reducer = BlockReducer(self.block(err_topic))
            if n_att == self.src.count(err_topic):
                err_pick = RowPicker(self.block(att_topic))
            for t, (phi,) in self._chunks(err_topic, ("vector",)):
                phi = phi[:, :3]
                reducer.add(t, phi * ARCSEC_PER_RAD)
                if len(phi):
                    largest = _largest(largest, float(np.max(np.linalg.norm(phi, axis=1))))
                if err_pick is not None:
                    err_pick.add(t, phi)
            errors = reducer.result()[0]
        if n_att is None:
            return errors, None, largest
        pick = RowPicker(self.block(att_topic))
        for t, (quat,) in self._chunks(att_topic, ("quaternion",)):
            pick.add(t, quat)
        time_ns, (xyzw,) = pick.result()
        wxyz = xyzw.reshape(-1, 4)[:, [3, 0, 1, 2]]  # ROS x, y, z, w -> scalar-first
        err_rad = None
        if err_pick is not None:
            err_t, (phi,) = err_pick.result()
            if np.array_equal(err_t, time_ns):
                err_rad = phi.reshape(-1, 3)
        return errors, Attitude(time_ns, wxyz, err_rad), largest

    def bias_track(self, topic: str) -> BiasTrack | None:
        """Every block-th row of a running estimate (a fit over a growing window is smooth);
        None if the archive has no such channel."""
        if topic not in self.src.topics:
            return None
        pick = RowPicker(self.block(topic), n_columns=2)
        for t, (bias, sigma) in self._chunks(topic, ("bias_dph", "sigma_dph")):
            pick.add(t, bias, sigma)
        time_ns, (bias, sigma) = pick.result()
        return BiasTrack(time_ns, bias.reshape(-1, 3), sigma.reshape(-1, 3))


def _largest(a: float, b: float) -> float:
    """The larger of two, NaN if either is (as numpy's max of a series holding a NaN)."""
    return math.nan if math.isnan(a) or math.isnan(b) else max(a, b)


def _period_s(session: dict[str, str], t_log: np.ndarray, path: Path) -> float:
    rate = Session.readable(session).rate_hz  # NaN: not a number
    if rate is not None:
        if not (math.isfinite(rate) and rate > 0):
            raise ArchiveError(f"{path}: metadata session.rate_hz: expected a positive rate, "
                               f"got {rate!r}")
        return 1.0 / rate
    if len(t_log) < 2:
        raise ArchiveError(f"{path}: {IMU_DATA_TOPIC}: one message and no session.rate_hz; "
                           "cannot tell the sample period")
    return float(np.median(np.diff(t_log))) * S_PER_NS
