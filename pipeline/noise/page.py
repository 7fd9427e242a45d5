"""The sections of ``pipeline noise``'s page that are its own: the input and its still seconds,
the terms in SI (Kalibr's units), Kalibr's values at each bound. The IEEE 952 section in the
datasheet units is the certificate's (:mod:`pipeline.certificate.noise_page` puts them
together)."""

from __future__ import annotations

from pipeline.core.vocabulary import KalibrBound
from pipeline.htmldoc.document import Cell, KeyValues, Section, Table
from pipeline.nav.noise_terms import FLICKER_FLOOR
from pipeline.noise.kalibr import KALIBR_KEYS, kalibr_file
from pipeline.noise.stage import NoiseResult

#: The terms in SI: (term, label, gyro unit, accelerometer unit); N and K in Kalibr's names.
SI_TERMS = (
    ("quantization", "quantization Q", "rad", "m/s"),
    ("white", "white noise N (Kalibr's noise_density)", "rad/s/sqrt(Hz)", "m/s^2/sqrt(Hz)"),
    ("bias_instability", "bias instability B", "rad/s", "m/s^2"),
    ("rate_random_walk", "rate random walk K (Kalibr's random_walk)", "rad/s^2/sqrt(Hz)",
     "m/s^3/sqrt(Hz)"),
    ("rate_ramp", "rate ramp R", "rad/s^2", "m/s^3"),
)
#: The Allan deviation's minimum over B for flicker noise: sqrt(2 ln 2 / pi) = 0.664.
ADEV_MIN_PER_B = FLICKER_FLOOR ** 0.5


def _sig(value: float) -> str:
    return f"{value:.3g}"


def input_section(result: NoiseResult) -> Section:
    """The input, its rate and topic, and the still seconds analysed."""
    items = [("input", Cell(result.name)), ("ROS topic (Kalibr's rostopic)", Cell(result.topic)),
             ("rate", Cell(f"{result.rate_hz:g} Hz")),
             ("samples analysed", Cell(f"{result.span.used_samples}")),
             ("still seconds", Cell(result.span.summary())),
             ("still spans used", Cell(result.span.spans_used())),
             ("longest tau the still seconds support", Cell(f"{result.analysis.max_tau_s:.0f} s"))]
    return Section("Input and its still seconds", [KeyValues(items)], anchor="input")


def si_section(result: NoiseResult) -> Section:
    """Every term of every axis in SI, where N and K are Kalibr's densities."""
    rows = []
    for sensor in ("gyro", "accel"):
        axes = result.analysis.axes(sensor)
        for term, label, gyro_unit, accel_unit in SI_TERMS:
            cells = []
            for ax in axes:
                t = ax.term(term)
                cells.append(Cell(f"{_sig(t.value)} ({_sig(t.lo)} .. {_sig(t.hi)})")
                             if t.resolved else Cell(f"< {_sig(t.value)} (upper bound)",
                                                     "bound"))
            rows.append([Cell("gyro" if sensor == "gyro" else "accelerometer"), Cell(label),
                         Cell(gyro_unit if sensor == "gyro" else accel_unit), *cells])
    caption = ("Value (68 % interval); < marks an upper bound (a term the record does not "
               "resolve). N in rad/sqrt(s) is rad/s/sqrt(Hz) and K in rad/s/sqrt(s) is "
               "rad/s^2/sqrt(Hz): the SI values are Kalibr's continuous-time densities as they "
               "are. B is the flicker coefficient of IEEE Std 952 Annex C: the Allan deviation's "
               f"minimum is {ADEV_MIN_PER_B:.3f} B, so B is that minimum divided by "
               f"{ADEV_MIN_PER_B:.3f} (allan_variance_ros writes the minimum undivided).")
    return Section("Terms in SI and Kalibr's units", [Table(
        ["sensor", "IEEE 952 term", "unit", "X", "Y", "Z"], rows, caption)], anchor="si")


def kalibr_section(result: NoiseResult, written: KalibrBound | None) -> Section:
    """Kalibr's four values at each bound (the worst axis), the one written marked."""
    files = {b: kalibr_file(result.analysis, rate_hz=result.rate_hz, topic=result.topic,
                            bound=b) for b in KalibrBound}
    rows = []
    for i, (key, _sensor, _term, unit) in enumerate(KALIBR_KEYS):
        cells = []
        for b in KalibrBound:
            v = files[b].values[i]
            axis = "XYZ"[v.worst_axis]
            bounded = " (upper bound)" if v.bounded[v.worst_axis] else ""
            cells.append(Cell(f"{v.value:.4g} ({axis}){bounded}",
                              "note" if b == written else ("bound" if bounded else "")))
        rows.append([Cell(key), Cell(unit), *cells])
    rows.append([Cell("update_rate"), Cell("Hz"), *[Cell(f"{result.rate_hz:g}")] * 3])
    rows.append([Cell("rostopic"), Cell(""), *[Cell(result.topic)] * 3])
    caption = ("Each value is the worst (largest) of the three axes, the axis in brackets, as "
               "allan_variance_ros writes it; --kalibr-bound chooses the column written "
               + (f"(here {written.value}, marked)" if written is not None else "(none written)")
               + ". An upper bound is written as such: the record is too short or too quiet to "
               "resolve the term, the true value lies below it.")
    return Section("Kalibr imu.yaml", [Table(
        ["key", "unit", *[b.value for b in KalibrBound]], rows, caption)], anchor="kalibr")
