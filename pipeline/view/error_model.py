"""The Rerun view of a multi-position record: sequence, residuals, the unit's attitude in 3D.

The processed archive of a multi-position record (its ``error_model`` record,
:mod:`pipeline.archive.metadata.error_model`) has no navigation channels; besides the raw gyro
rates, specific force, temperature and ingest log the static view shows
(:mod:`pipeline.view.timeseries`, :mod:`pipeline.view.text`), it gets (record time on the
``time`` timeline):

- ``/sequence/static``        1 inside a static interval the fit used, 0 outside (rotations)
- ``/sequence/rotation_deg``  each rotation's net angle [deg], a point at its end
- ``/residual/force_ug/<before|after>``  each position's mean force residual, body X, Y, Z
                                         [micro-g], raw (lighter) and compensated, a point at
                                         the position's middle
- ``/residual/rate_dph/<before|after>``  the same for the rate [deg/h]
- ``/unit/body``  the unit's attitude C_b^n through the whole sequence in the ENU scene
  ``/unit``: ``Transform3D`` quaternions at 20 Hz integrated from the compensated gyros
  (:mod:`pipeline.view.attitude_track`); ``/unit/body/case`` the case with its RFU axes,
  labelled with the position it stands in (``position k of P``) or the rotation it makes

The archive is opened once (the view stage hands it to :func:`load_sequence_view`), and
``/imu/data`` read once: its blocks feed the raw rates' envelope and the attitude together.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline.archive.metadata.error_model import ErrorModelRecord
from pipeline.core import palette
from pipeline.core.palette import rgb
from pipeline.core.session import Session
from pipeline.core.units import NS_PER_S, S_PER_NS
from pipeline.core.vocabulary import (
    ERROR_MODEL_RECORD,
    GYRO_RATE_ENTITY,
    INGEST_LOG_ENTITY,
    SESSION_RECORD,
    SPECIFIC_FORCE_ENTITY,
    TEMPERATURE_ENTITY,
    UNIT_ENTITY,
)
from pipeline.view.archive import ArchiveChannels
from pipeline.view.attitude_track import AttitudeIntegrator, AttitudeTrack
from pipeline.view.blueprint import series_view
from pipeline.view.data import AXES, ViewData
from pipeline.view.load import load_archive_view
from pipeline.view.recording import new_recording, recording_name
from pipeline.view.text import log_ingest_log
from pipeline.view.timeseries import (
    AXIS_COLORS,
    TIMELINE,
    lighter,
    log_imu_rates,
    time_column,
)
from pipeline.view.unit3d import log_case, log_enu_frame, send_attitude

STATIC_ENTITY = "/sequence/static"
ROTATION_ENTITY = "/sequence/rotation_deg"
FORCE_RESIDUAL_ENTITY = "/residual/force_ug"
RATE_RESIDUAL_ENTITY = "/residual/rate_dph"
BODY_ENTITY = f"{UNIT_ENTITY}/body"


def _ns(seconds: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(seconds, float) * NS_PER_S).astype(np.int64)


def _send(rec: rr.RecordingStream, path: str, time_s: np.ndarray, values: np.ndarray,
          names: list[str], colors: list[tuple[int, int, int]], marker_size: float) -> None:
    """(N, k) ``values`` as k point series on ``path`` at record times ``time_s``."""
    rec.log(path, rr.SeriesPoints(names=names, colors=colors,
                                  marker_sizes=[marker_size] * len(names)), static=True)
    rec.send_columns(path, indexes=[time_column(_ns(time_s))],
                     columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, float)))


def log_sequence(rec: rr.RecordingStream, m: ErrorModelRecord) -> None:
    """The static intervals as a 0/1 step series, the rotations' net angles as points."""
    edges = [(t, v) for a, b in m.static_s for t, v in ((a, 0.0), (a, 1.0), (b, 1.0), (b, 0.0))]
    if edges:
        t, v = np.array(edges).T
        rec.log(STATIC_ENTITY, rr.SeriesLines(names=["static interval (1) / rotation (0)"],
                                              colors=[(180, 180, 180)], widths=[1.5]),
                static=True)
        rec.send_columns(STATIC_ENTITY, indexes=[time_column(_ns(t))],
                         columns=rr.Scalars.columns(scalars=v))
    if m.rotations_s:
        ends = np.array([b for _a, b in m.rotations_s])
        _send(rec, ROTATION_ENTITY, ends, np.array(m.rotation_deg)[:, None],
              ["rotation net angle [deg]"], [(230, 160, 40)], 6.0)


def log_residuals(rec: rr.RecordingStream, m: ErrorModelRecord) -> None:
    """Each position's force [micro-g] and rate [deg/h] residual, raw and compensated."""
    if not m.residual_before:
        return
    mid_s = np.array([(a + b) / 2.0 for a, b in m.static_s])
    for stage, rows, size in (("before", m.residual_before, 4.0),
                              ("after", m.residual_after, 6.0)):
        r = np.array(rows, float)
        colors = [c if stage == "after" else lighter(c) for c in AXIS_COLORS]
        _send(rec, f"{FORCE_RESIDUAL_ENTITY}/{stage}", mid_s, r[:, :3],
              [f"force {a} {stage} [ug]" for a in AXES], colors, size)
        _send(rec, f"{RATE_RESIDUAL_ENTITY}/{stage}", mid_s, r[:, 3:],
              [f"rate {a} {stage} [deg/h]" for a in AXES], colors, size)


def position_labels(m: ErrorModelRecord) -> tuple[np.ndarray, list[str]]:
    """Record times [s] and texts of the case's label: ``position k of P`` from each static
    interval's start, ``rotation k: <angle> deg about <axis>`` from each rotation's."""
    marks = [(a, f"position {k} of {len(m.static_s)}") for k, (a, _b) in
             enumerate(m.static_s, start=1)]
    marks += [(a, f"rotation {k}: {deg:.0f} deg about {axis}") for k, ((a, _b), deg, axis) in
              enumerate(zip(m.rotations_s, m.rotation_deg, m.rotation_axis, strict=True),
                        start=1)]
    marks.sort(key=lambda mark: mark[0])
    return np.array([t for t, _ in marks], float), [text for _, text in marks]


def log_unit_attitude(rec: rr.RecordingStream, track: AttitudeTrack,
                      m: ErrorModelRecord) -> None:
    """The ENU scene, the case turned by ``track`` and labelled by :func:`position_labels`."""
    log_enu_frame(rec)
    log_case(rec, BODY_ENTITY, rgb(palette.CASE_COLOR), None)
    if len(track):
        send_attitude(rec, BODY_ENTITY, track.time_ns, track.quat_wxyz)
    times_s, labels = position_labels(m)
    if labels:
        rec.send_columns(f"{BODY_ENTITY}/case", indexes=[time_column(_ns(times_s))],
                         columns=rr.Boxes3D.columns(labels=labels))


def error_model_blueprint(data: ViewData) -> rrb.Blueprint:
    """The raw rates, the sequence and the unit in 3D on top, the residuals below, the raw
    data in tabs."""
    whole = (0.0, data.end_ns * S_PER_NS)
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                series_view(GYRO_RATE_ENTITY, "gyro rates [deg/h]", whole),
                series_view("/sequence", "sequence: static intervals, rotations", whole),
                rrb.Spatial3DView(origin=UNIT_ENTITY, name="unit attitude (compensated gyros, "
                                                           "levelled at position 1)")),
            rrb.Horizontal(
                series_view(FORCE_RESIDUAL_ENTITY, "force residual per position, before and after "
                                               "the compensation [ug]", whole),
                series_view(RATE_RESIDUAL_ENTITY, "rate residual per position, before and after "
                                              "the compensation [deg/h]", whole)),
            rrb.Tabs(rrb.TextLogView(origin=INGEST_LOG_ENTITY, name="ingest log"),
                     series_view(SPECIFIC_FORCE_ENTITY, "specific force [m/s^2]", whole),
                     series_view(TEMPERATURE_ENTITY, "temperature [deg C]", whole),
                     name="raw data"),
            row_shares=[2.0, 2.0, 1.5]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"),
    )


@dataclass(frozen=True)
class SequenceView:
    """What the recording of a multi-position record shows: the view's data, the archive's
    ``error_model`` record and the unit's attitude."""

    data: ViewData
    model: ErrorModelRecord
    attitude: AttitudeTrack


def _finite(value: float | None) -> float | None:
    """``value`` when it is a finite number, else None (the view goes on without it)."""
    return value if value is not None and np.isfinite(value) else None


def load_sequence_view(src: ArchiveChannels, raw_rate_hz: float) -> SequenceView:
    """The :class:`SequenceView` of the open multi-position archive ``src``: its metadata
    read once, ``/imu/data`` read once for the raw rates and the attitude.

    Raises:
        ArchiveError: the archive has no ``error_model`` record, or a malformed one.
    """
    meta = src.metadata()
    model = ErrorModelRecord.from_record(meta.get(ERROR_MODEL_RECORD, {}), str(src.path))
    session = Session.readable(meta.get(SESSION_RECORD, {}))
    integrator = AttitudeIntegrator(model, _finite(session.latitude_deg),
                                    _finite(session.heading_ref_deg))
    # the integrator reads /imu/data as it streams by, so no envelope made before is used
    data = load_archive_view(src, raw_rate_hz=raw_rate_hz, imu_sink=integrator)
    return SequenceView(data, model, integrator.result())


def write_sequence_rrd(shown: SequenceView, path: Path) -> None:
    """Write the recording of ``shown`` and its blueprint to ``path`` (.rrd)."""
    rec = new_recording(shown.data)
    rec.set_sinks(rr.FileSink(str(path)), default_blueprint=error_model_blueprint(shown.data))
    rec.send_recording_name(recording_name(shown.data))
    log_imu_rates(rec, shown.data)
    log_ingest_log(rec, shown.data)
    log_sequence(rec, shown.model)
    log_residuals(rec, shown.model)
    log_unit_attitude(rec, shown.attitude, shown.model)
    rec.flush()
    rec.disconnect()

