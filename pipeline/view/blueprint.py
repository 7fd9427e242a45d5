"""The default layout: the two modes side by side, where the estimates settle, then the rest.

Top row: free mode (velocity and attitude errors) beside controlled mode (the same, plus its
control rates). Middle row: the running estimate of every method per body axis, the y range
zoomed on where they settle. Bottom row: the unit in 3D, the final estimates table, and tabs
with the ingest log and the raw gyro and accelerometer rates.
"""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb

from pipeline.view.data import AXES, ViewData
from pipeline.view.timeseries import TIMELINE


def settled_range_dph(data: ViewData, axis: int) -> tuple[float, float] | None:
    """A y range [deg/h] around the final estimates (and truth) of one body axis, or None.

    Centred on the final values, wide enough for all of them, the truth and +-4 sigma of the
    best estimate, and at least +-0.05 deg/h, so the settling is visible without the
    start-up transient flattening it.
    """
    values = [float(e.bias_dph[axis]) for e in data.final.values()]
    sigmas = [float(e.sigma_dph[axis]) for e in data.final.values()]
    if data.truth_dph is not None:
        values.append(float(data.truth_dph[axis]))
    if not values:
        return None
    lo, hi = min(values), max(values)
    centre = 0.5 * (lo + hi)
    half = max(0.5 * (hi - lo) * 1.5, 4.0 * min(sigmas) if sigmas else 0.0, 0.05)
    if not np.isfinite(centre) or not np.isfinite(half):
        return None
    return centre - half, centre + half


def _series(origin: str, name: str, contents: str | None = None,
            y_range: tuple[float, float] | None = None) -> rrb.TimeSeriesView:
    axis_y = rrb.ScalarAxis(range=y_range, zoom_lock=False) if y_range is not None else None
    return rrb.TimeSeriesView(origin=origin, contents=contents or "$origin/**", name=name,
                              axis_y=axis_y, plot_legend=rrb.PlotLegend(visible=True))


def default_blueprint(data: ViewData, magnify: float) -> rrb.Blueprint:
    """The layout an engineer sees first (see the module docstring)."""
    free = rrb.Vertical(
        _series("/nav/free/velocity_error_mps", "free: velocity error V_E, V_N [m/s]"),
        _series("/nav/free/attitude_error_arcsec", "free: attitude error [arcsec]"),
        name="free mode",
    )
    controlled_views = [
        _series("/nav/controlled/velocity_error_mps", "controlled: velocity error V_E, V_N [m/s]"),
        _series("/nav/controlled/attitude_error_arcsec", "controlled: attitude error [arcsec]"),
    ]
    if data.control_rate_radps is not None:
        controlled_views.append(
            _series("/nav/controlled/control_rate_dph",
                    "controlled: control rates omega_c [deg/h]"))
    controlled = rrb.Vertical(*controlled_views, name="controlled mode")
    estimates = rrb.Horizontal(
        *[_series(f"/estimate/{axis}", f"gyro bias {axis} [deg/h]: estimates +-1 sigma, truth",
                  y_range=settled_range_dph(data, i)) for i, axis in enumerate(AXES)],
        name="running estimates",
    )
    bottom = rrb.Horizontal(
        rrb.Spatial3DView(origin="/unit", name=f"unit attitude, error magnified x{magnify:g}"),
        rrb.TextDocumentView(origin="/estimates/final", name="final estimates"),
        rrb.Tabs(
            rrb.TextLogView(origin="/ingest/log", name="ingest log"),
            _series("/imu/gyro_rate_dph", "gyro rates [deg/h]"),
            _series("/imu/specific_force_mps2", "specific force [m/s^2]"),
            _series("/imu/temperature_c", "temperature [deg C]"),
            name="raw data",
        ),
        column_shares=[1.0, 1.2, 1.3],
    )
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(free, controlled), estimates, bottom,
                     row_shares=[3.0, 2.0, 2.0]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"),
    )
