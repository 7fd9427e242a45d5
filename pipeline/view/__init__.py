"""Viewer stage: a processed archive on a Rerun timeline (``pipeline view``).

Modules: :mod:`~pipeline.view.data` (what is shown, as numpy columns), :mod:`~.load` (archive ->
data), one module per kind of thing shown (:mod:`~.timeseries`, :mod:`~.unit3d`, :mod:`~.text`),
:mod:`~.blueprint` (default layout), :mod:`~.recording` (ids, sinks), :mod:`~.sinks` (web and
native viewers), :mod:`~.stage` (:func:`view`); a multi-position record's own view
:mod:`~.error_model`, its unit's attitude from the compensated gyros :mod:`~.attitude_track`.
"""

from pipeline.view.stage import DEFAULT_MAGNIFY, DEFAULT_RAW_RATE_HZ, default_rrd_path, view

__all__ = ["DEFAULT_MAGNIFY", "DEFAULT_RAW_RATE_HZ", "default_rrd_path", "view"]
