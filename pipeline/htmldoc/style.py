"""The one plot style of the project's reports (matplotlib, Agg backend, no display needed).

``new_figure`` gives a figure in the house style, ``png_bytes`` renders it to PNG bytes that are
the same for the same data (no timestamp in the file), ``AXIS_COLORS`` colours body X, Y, Z (and
``SERIES_COLORS`` other series) the same way on every page (:mod:`pipeline.core.palette`).
"""

from __future__ import annotations

import io
from typing import Any

import matplotlib

matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402  (after choosing the backend)
from matplotlib.typing import RcKeyType  # noqa: E402

from pipeline.core.palette import AXIS_COLORS, SERIES_COLORS  # noqa: E402, F401 - the palette

#: Colours of the verdicts, shared with the HTML/PDF stylesheets.
PASS_COLOR = "#1e8449"
FAIL_COLOR = "#b03a2e"
INK = "#222222"
GRID = "#d5d8dc"

RC: dict[RcKeyType, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.titleweight": "bold",
    # A fixed title height: the automatic one measures every tick label of the axes above the
    # title before drawing (a fifth of the figures' time, measured with benchmarks/report.py).
    "axes.titley": 1.0,
    "axes.labelsize": 9.0,
    "axes.edgecolor": "#555555",
    "axes.linewidth": 0.8,
    "axes.grid": True,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "grid.color": GRID,
    "grid.linewidth": 0.6,
    "legend.fontsize": 8.0,
    "legend.frameon": False,
    "lines.linewidth": 1.2,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "text.color": INK,
    "axes.labelcolor": INK,
    "savefig.dpi": 100,
    "savefig.facecolor": "white",
}

#: Figure margins [inch]: room for tick labels, axis labels and titles at RC's font sizes.
MARGIN_IN = {"left": 0.75, "right": 0.15, "bottom": 0.5, "top": 0.3, "between_rows": 0.75}
#: Figure width [inch] at savefig.dpi: 9 in = 900 px, the width of the page's content column.
WIDTH_IN = 9.0


def new_figure(rows: int = 1, cols: int = 1, height_in: float = 3.0,
               **kw: Any) -> tuple[Figure, Any]:
    """A figure of ``rows`` x ``cols`` axes in the house style (height per row, inches)."""
    with matplotlib.rc_context(RC):
        height = height_in * rows
        fig = Figure(figsize=(WIDTH_IN, height))
        # Fixed margins [inch] instead of constrained layout: the same look for the house
        # labels and ~40 % less drawing time (constrained layout draws every figure twice;
        # measured with benchmarks/report.py).
        fig.subplots_adjust(left=MARGIN_IN["left"] / WIDTH_IN,
                            right=1.0 - MARGIN_IN["right"] / WIDTH_IN,
                            bottom=MARGIN_IN["bottom"] / height,
                            top=1.0 - MARGIN_IN["top"] / height,
                            wspace=0.28, hspace=MARGIN_IN["between_rows"] / height_in)
        axes = fig.subplots(rows, cols, squeeze=False, **kw)
    return fig, axes


def styled(fn: Any) -> Any:
    """Decorator: run a plotting function under the house rc parameters."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with matplotlib.rc_context(RC):
            return fn(*args, **kwargs)

    wrapper.__name__ = fn.__name__
    wrapper.__doc__ = fn.__doc__
    return wrapper


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes, reproducible (no Software/date metadata)."""
    buf = io.BytesIO()
    with matplotlib.rc_context(RC):
        fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()
