"""The project's colours by name: body axes, estimator methods and navigator modes.

One palette for every picture of a record: the certificate's figures
(:mod:`pipeline.certificate.plots`), the fleet page and the Rerun recording
(:mod:`pipeline.view`) colour a method, a mode or an axis the same way. Colours are
``#rrggbb`` strings (what matplotlib takes); :func:`rgb` gives the (r, g, b) bytes Rerun takes.

Names only: this module imports nothing but the vocabulary.
"""

from __future__ import annotations

from pipeline.core.vocabulary import Method, Mode

#: Body axes X, Y, Z (and E, N, U in the navigation frame) in this order.
AXIS_COLORS: tuple[str, ...] = ("#c0392b", "#27ae60", "#2c6fbb")
#: Series without a name of their own (histograms, lanes), in order; the methods and modes
#: take the first ones.
SERIES_COLORS: tuple[str, ...] = ("#2c6fbb", "#e67e22", "#8e44ad", "#16a085", "#7f8c8d",
                                  "#c0392b")
#: Each estimator method.
METHOD_COLORS: dict[str, str] = {
    Method.CONTROLLED: SERIES_COLORS[0],
    Method.TRADITIONAL: SERIES_COLORS[1],
    Method.DIRECT: SERIES_COLORS[2],
}
#: Each navigator mode.
MODE_COLORS: dict[str, str] = {Mode.FREE: SERIES_COLORS[0], Mode.CONTROLLED: SERIES_COLORS[1]}
#: A method an archive of a later version carries (not in :data:`METHOD_COLORS`).
OTHER_METHOD_COLOR = "#a064c8"
#: A mode not in :data:`MODE_COLORS`.
OTHER_MODE_COLOR = "#969696"
#: The unit's case in a 3D view of no navigator mode (a multi-position record's attitude).
CASE_COLOR = "#b4b4b4"
#: The simulator's truth on a white page (the certificate) and on the viewer's dark one.
TRUTH_COLOR = "#333333"
TRUTH_COLOR_ON_DARK = "#c8c8c8"


def rgb(color: str) -> tuple[int, int, int]:
    """``#rrggbb`` as its (r, g, b) bytes 0..255."""
    text = color.removeprefix("#")
    if len(text) != 6:
        raise ValueError(f"expected a colour #rrggbb, got {color!r}")
    return int(text[0:2], 16), int(text[2:4], 16), int(text[4:6], 16)


def method_color(method: str) -> str:
    """The colour of ``method`` (:data:`OTHER_METHOD_COLOR` for one this version lacks)."""
    return METHOD_COLORS.get(method, OTHER_METHOD_COLOR)


def mode_color(mode: str) -> str:
    """The colour of ``mode`` (:data:`OTHER_MODE_COLOR` for one this version lacks)."""
    return MODE_COLORS.get(mode, OTHER_MODE_COLOR)
