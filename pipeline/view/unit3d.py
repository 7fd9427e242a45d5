"""The 3D view: the unit's case (a box with its body axes) turned by the computed attitude.

Scene frame ``/unit`` is ENU (x East, y North, z Up). Each mode's unit sits at its own place
(``/unit/<mode>``, free to the west, controlled to the east) and turns at
``/unit/<mode>/body`` by

    C_shown = exp(-k [Phi x]) C,   C = exp([Phi x]) C_hat

where C_hat is the computed C_b^n, Phi the attitude error (C_hat = exp(-[Phi x]) C) and k the
magnification: the true attitude with the error magnified k times, so arc-seconds become
visible (for a level unit the shown heading is H + k (H_hat - H)).
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from pipeline.core.palette import mode_color, rgb
from pipeline.core.vocabulary import UNIT_ENTITY, Mode, unit_entity
from pipeline.nav.rotations import dcm_from_quat, dcm_from_rotvec, quat_from_dcm
from pipeline.view.data import ViewData
from pipeline.view.timeseries import AXIS_COLORS, time_column

#: Half sizes of the drawn case, body X right, Y forward, Z up [m].
CASE_HALF_SIZES_M = (0.15, 0.25, 0.08)
MODE_OFFSET_M: dict[str, tuple[float, float, float]] = {
    Mode.FREE: (-0.7, 0.0, 0.0), Mode.CONTROLLED: (0.7, 0.0, 0.0)}
#: The automatic factor turns the largest attitude error of the record into about this [rad].
AUTO_SHOWN_RAD = np.radians(20.0)


def auto_magnify(data: ViewData) -> float:
    """A 1-2-5 factor that shows the record's largest attitude error as about 20 deg.

    One factor for both modes, so their units stay comparable; 1000 when no error is known.
    Clipped to 1..1e5.
    """
    largest = data.largest_attitude_error_rad  # of every sample, not only the shown ones
    if not np.isfinite(largest) or largest <= 0.0:
        return 1000.0
    raw = float(np.clip(AUTO_SHOWN_RAD / largest, 1.0, 1e5))
    decade = 10.0 ** np.floor(np.log10(raw))
    return float(max(m * decade for m in (1.0, 2.0, 5.0) if m * decade <= raw * (1 + 1e-12)))


#: Rows of :func:`magnified_attitude` taken at a time: its (rows, 3, 3) temporaries are then a
#: few MB whatever the record (42,500 rows at once made a 20 MB spike at the viewer's peak).
MAGNIFY_BLOCK_ROWS = 8192


def magnified_attitude(quat_wxyz: np.ndarray, attitude_error_rad: np.ndarray,
                       magnify: float) -> np.ndarray:
    """(M, 4) scalar-first quaternions of exp(-k[Phi x]) C from computed C_hat and Phi,
    :data:`MAGNIFY_BLOCK_ROWS` rows at a time."""
    quat_wxyz = np.asarray(quat_wxyz, dtype=np.float64)
    phi = np.asarray(attitude_error_rad, dtype=np.float64)
    out = np.empty((len(quat_wxyz), 4))
    for a in range(0, len(quat_wxyz), MAGNIFY_BLOCK_ROWS):
        b = a + MAGNIFY_BLOCK_ROWS
        c_true = dcm_from_rotvec(phi[a:b]) @ dcm_from_quat(quat_wxyz[a:b])
        out[a:b] = quat_from_dcm(dcm_from_rotvec(-magnify * phi[a:b]) @ c_true)
    return out


def shown_attitudes(data: ViewData, magnify: float) -> dict[str, tuple[np.ndarray, str]]:
    """Per mode, the quaternions (M, 4) scalar-first the 3D view turns the case by (the
    magnified attitude where the error is known, else the computed one) and the case's label."""
    out = {}
    for mode, att in data.attitude.items():  # a long record: every block-th sample
        if att.error_rad is not None:
            out[mode] = (magnified_attitude(att.quat_wxyz, att.error_rad, magnify),
                         f"{mode}, error x{magnify:g}")
        else:
            out[mode] = (np.asarray(att.quat_wxyz, dtype=np.float64), f"{mode}, computed")
    return out


def log_enu_frame(rec: rr.RecordingStream) -> None:
    """The scene ``/unit``: z up, and the E, N, U axes at its origin (static)."""
    rec.log(UNIT_ENTITY, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(f"{UNIT_ENTITY}/enu", rr.Arrows3D(vectors=np.eye(3) * 0.4, colors=list(AXIS_COLORS),
                                     labels=["E", "N", "U"]), static=True)


def log_case(rec: rr.RecordingStream, body: str, color: tuple[int, int, int],
             label: str | None) -> None:
    """The unit's case at ``body`` (``<body>/case``, :data:`CASE_HALF_SIZES_M`) and its body
    axes X, Y, Z (``<body>/axes``, the palette's axis colours), static; ``label`` on the case
    (None: none static, e.g. one that changes along the record)."""
    case = rr.Boxes3D(half_sizes=[CASE_HALF_SIZES_M], colors=[color],
                      labels=[label] if label is not None else None,
                      fill_mode=rr.components.FillMode.TransparentFillMajorWireframe)
    rec.log(f"{body}/case", case, static=True)
    rec.log(f"{body}/axes", rr.Arrows3D(
        vectors=np.diag([0.3, 0.4, 0.2]), colors=list(AXIS_COLORS),
        labels=["X", "Y", "Z"]), static=True)


def send_attitude(rec: rr.RecordingStream, body: str, time_ns: np.ndarray,
                  quat_wxyz: np.ndarray) -> None:
    """Turn ``body`` by the (K, 4) scalar-first quaternions at record times ``time_ns`` (K,):
    one ``Transform3D`` column, sent whole."""
    xyzw = np.ascontiguousarray(np.asarray(quat_wxyz, dtype=np.float64)[:, [1, 2, 3, 0]])
    rec.send_columns(body, indexes=[time_column(time_ns)],
                     columns=rr.Transform3D.columns(quaternion=xyzw))


def log_unit_scene(rec: rr.RecordingStream, data: ViewData, magnify: float,
                   shown: dict[str, tuple[np.ndarray, str]] | None = None) -> None:
    """The ENU axes, and per mode a case with its axes turned by the magnified attitude
    (``shown``: :func:`shown_attitudes` of ``data`` and ``magnify``, computed here if None)."""
    if shown is None:
        shown = shown_attitudes(data, magnify)
    log_enu_frame(rec)
    for mode, att in data.attitude.items():
        q, label = shown[mode]
        rec.log(unit_entity(mode), rr.Transform3D(translation=MODE_OFFSET_M.get(mode, (0, 0, 0))),
                static=True)
        body = f"{unit_entity(mode)}/body"
        log_case(rec, body, rgb(mode_color(mode)), label)
        if len(att) == 0:
            continue
        send_attitude(rec, body, att.time_ns, q)
