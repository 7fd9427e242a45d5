"""The certificate's figures, drawn in the shared style (:mod:`pipeline.htmldoc.style`).

Each function takes plain arrays from :class:`pipeline.certificate.data.Series` and returns PNG
bytes, or None when the archive has nothing to draw. Long series are thinned to at most
:data:`MAX_POINTS` points per line by min/max envelopes of equal blocks, so a peak is never
lost and a 4250 s record draws as fast as a short one.
"""

from __future__ import annotations

import math
from typing import Any

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator, NullFormatter

from pipeline.certificate.data import CertificateData, NoiseTerm, Series
from pipeline.core import timing
from pipeline.core.palette import (
    AXIS_COLORS,
    SERIES_COLORS,
    TRUTH_COLOR,
    method_color,
    mode_color,
)
from pipeline.core.units import (
    ARCMIN_PER_DEG,
    DPH_PER_RADPS,
    MPS2_PER_UG,
    S_PER_H,
    SQRTS_PER_SQRTH,
)
from pipeline.core.vocabulary import AXES, AXIS_KEYS, MODES
from pipeline.htmldoc.style import RC, new_figure, png_bytes, styled

MAX_POINTS = 2000
#: The StageTimer part of drawing the figures (:mod:`pipeline.core.timing`).
FIGURES_PART = "certificate figures"
#: The figures this process has drawn, by layout, kept for its next certificate
#: (:func:`_kept_figure`).
_FIGURES: dict[tuple[Any, ...], tuple[Figure, Any]] = {}


def _kept_figure(rows: int, cols: int, height_in: float, **kw: Any) -> tuple[Figure, Any]:
    """``new_figure(rows, cols, height_in, **kw)``, or the figure of that layout that an earlier
    certificate of this process drew, its axes cleared but their ticks kept.

    Why: a batch worker makes one certificate per unit, and most of a figure's time went to
    creating its axes and, as it is drawn, its ticks (each two marker lines, a grid line and
    two labels). ``Axes.clear`` makes the axes as a new figure has them and drops the ticks;
    the ticks are put back, and each draw sets every tick's position, label and visibility
    again, so the PNG is byte for byte a new figure's (tests/certificate/test_figures.py;
    figures: benchmarks/README.md, batch.py).
    """
    key = (rows, cols, height_in, repr(sorted(kw.items())))
    kept = _FIGURES.get(key)
    if kept is None:
        kept = _FIGURES[key] = new_figure(rows, cols, height_in=height_in, **kw)
        return kept
    fig, axes = kept
    with matplotlib.rc_context(RC):  # as new_figure made them
        for ax in axes.flat:
            # the tick lists an axis has made (absent until it is first drawn)
            ticks = [(axis, name, axis.__dict__.get(name)) for axis in (ax.xaxis, ax.yaxis)
                     for name in ("majorTicks", "minorTicks")]
            ax.clear()
            for axis, name, made in ticks:
                if made is not None:
                    setattr(axis, name, made)
    return fig, axes


def thin(t: np.ndarray, y: np.ndarray, max_points: int | None = None
         ) -> tuple[np.ndarray, np.ndarray]:
    """Min/max envelope of ``y`` (N,) or (N, k) over equal blocks of ``t``: at most
    ``max_points`` (default :data:`MAX_POINTS`) points, each block's minimum and maximum."""
    max_points = MAX_POINTS if max_points is None else max_points
    n = len(t)
    if n <= max_points:
        return t, y
    per = int(math.ceil(2 * n / max_points))
    m = n // per
    tb = t[: m * per].reshape(m, per)
    yb = y[: m * per].reshape(m, per, *y.shape[1:])
    t_out = np.repeat(tb[:, [0, -1]].mean(axis=1), 2)
    lo, hi = yb.min(axis=1), yb.max(axis=1)
    y_out = np.stack([lo, hi], axis=1).reshape(2 * m, *y.shape[1:])
    return t_out, y_out


def _term_lines(terms: list[NoiseTerm], sensor: str, axis: str, taus: np.ndarray
                ) -> list[tuple[str, np.ndarray, bool]]:
    """Allan-deviation lines of the fitted IEEE 952 terms (deg/h for gyros, ug for accels):
    Q sqrt(3)/tau, N/sqrt(tau), 0.664 B, K sqrt(tau/3), R tau/sqrt(2) (IEEE 952 Annex C)."""
    out = []
    for term in terms:
        if term.sensor != sensor or term.axis != axis or term.value <= 0:
            continue
        v = term.value
        if sensor == "gyro":
            if term.term == "quantization":  # urad -> deg/h * s
                line = math.sqrt(3) * v * 1e-6 * DPH_PER_RADPS / taus
            elif term.term == "arw":  # deg/sqrt(h) -> deg/h * sqrt(s)
                line = v * S_PER_H / SQRTS_PER_SQRTH / np.sqrt(taus)
            elif term.term == "bias_instability":
                line = np.full_like(taus, math.sqrt(2 * math.log(2) / math.pi) * v)
            elif term.term == "rrw":  # deg/h/sqrt(h) -> deg/h/sqrt(s)
                line = v / SQRTS_PER_SQRTH * np.sqrt(taus / 3.0)
            elif term.term == "rate_ramp":  # deg/h/h -> deg/h/s
                line = v / S_PER_H * taus / math.sqrt(2)
            else:
                continue
        else:
            if term.term == "quantization":  # m/s -> ug * s
                line = math.sqrt(3) * v / MPS2_PER_UG / taus
            elif term.term == "vrw":  # m/s/sqrt(h) -> ug * sqrt(s)
                line = v / SQRTS_PER_SQRTH / MPS2_PER_UG / np.sqrt(taus)
            elif term.term == "bias_instability":
                line = np.full_like(taus, math.sqrt(2 * math.log(2) / math.pi) * v)
            elif term.term == "rrw":  # ug/sqrt(h) -> ug/sqrt(s)
                line = v / SQRTS_PER_SQRTH * np.sqrt(taus / 3.0)
            elif term.term == "rate_ramp":  # ug/h -> ug/s
                line = v / S_PER_H * taus / math.sqrt(2)
            else:
                continue
        out.append((term.label.split()[-1], line, term.resolved))
    return out


@timing.timed(FIGURES_PART)
def allan_figure(data: CertificateData) -> bytes | None:
    """:func:`allan_figure_of` the certificate's noise terms and series."""
    return allan_figure_of(data.noise.terms, data.series)


@styled
def allan_figure_of(terms: list[NoiseTerm], s: Series) -> bytes | None:
    """Allan deviation of every gyro and accelerometer axis, log-log, with its 68 % band, the
    fitted model (solid thin) and the resolved IEEE 952 ``terms`` of the noise record (dashed);
    the certificate's and ``pipeline noise``'s page's figure."""
    if s.allan_taus_s is None or s.allan_gyro_dph is None or s.allan_accel_ug is None:
        return None
    taus = s.allan_taus_s
    fig, axes = _kept_figure(1, 2, height_in=3.6)
    for ax, sensor, bands, model, unit in (
        (axes[0, 0], "gyro", s.allan_gyro_dph, s.allan_model_gyro_dph, "deg/h"),
        (axes[0, 1], "accel", s.allan_accel_ug, s.allan_model_accel_ug, "ug"),
    ):
        for i, axis in enumerate(AXIS_KEYS):
            color = AXIS_COLORS[i]
            adev, lo, hi = bands[0][:, i], bands[1][:, i], bands[2][:, i]
            ax.fill_between(taus, lo, hi, color=color, alpha=0.2, linewidth=0)
            ax.loglog(taus, adev, color=color, label=axis.upper(), marker="o", markersize=2.5)
            if model is not None:
                ax.loglog(taus, model[:, i], color=color, linewidth=0.7, alpha=0.8)
            for _name, line, resolved in _term_lines(terms, sensor, axis, taus):
                if resolved:
                    ax.loglog(taus, line, color=color, linewidth=0.8, linestyle="--")
        # the measured curves set the scale; term lines beyond it are clipped
        ax.set_ylim(float(np.min(bands[1][bands[1] > 0])) / 2.0, float(np.nanmax(bands[2])) * 2.0)
        ax.set_xlabel("averaging time tau [s]")
        ax.set_ylabel(f"Allan deviation [{unit}]")
        ax.set_title(f"{'gyros' if sensor == 'gyro' else 'accelerometers'}")
        ax.legend(loc="upper right", ncols=3)
        ax.grid(True, which="both", linewidth=0.4)
        # Minor grid at 2 and 5 of each decade, unlabelled: the 1-2-5 lines a reader reads
        # off; matplotlib's default 2..9 made 4x the ticks, each a set of artists (the
        # figure's time went mostly to creating them, measured with benchmarks/report.py).
        for scale in (ax.xaxis, ax.yaxis):
            scale.set_minor_locator(LogLocator(base=10.0, subs=(2.0, 5.0)))
            scale.set_minor_formatter(NullFormatter())
    return png_bytes(fig)


@timing.timed(FIGURES_PART)
@styled
def navigation_figure(data: CertificateData) -> bytes | None:
    """Velocity errors (E, N) and heading error, free and controlled modes."""
    s = data.series
    if not s.velocity:
        return None
    fig, axes = _kept_figure(2, 2, height_in=2.5, sharex=True)
    for col, mode in enumerate(MODES):
        if mode in s.velocity:
            t, v = s.velocity[mode]
            tt, vv = thin(t, v)
            for i, name in enumerate(("V_E", "V_N")):
                axes[0, col].plot(tt, vv[:, i], color=AXIS_COLORS[i], label=name)
            axes[0, col].legend(loc="lower left", ncols=2)
        axes[0, col].set_title(f"{mode} mode: velocity error")
        axes[0, col].set_ylabel("m/s")
        if mode in s.heading_deg:
            t, h = s.heading_deg[mode]
            tt, hh = thin(t, h)
            axes[1, col].plot(tt, hh * ARCMIN_PER_DEG, color=mode_color(mode))
        axes[1, col].set_title(f"{mode} mode: heading error")
        axes[1, col].set_ylabel("arcmin")
        axes[1, col].set_xlabel("record time [s]")
    return png_bytes(fig)


@timing.timed(FIGURES_PART)
@styled
def control_figure(data: CertificateData) -> bytes | None:
    """The control angular rates of the controlled mode (ENU, deg/h), over the span where
    control acts (outside it they are zero)."""
    s = data.series
    if s.control_rate_dph is None:
        return None
    t, w = s.control_rate_dph
    active = np.flatnonzero(np.abs(w).max(axis=1) > 0)
    if active.size:
        pad = max(5.0, 0.05 * (t[active[-1]] - t[active[0]]))
        keep = (t >= t[active[0]] - pad) & (t <= t[active[-1]] + pad)
        t, w = t[keep], w[keep]
    tt, ww = thin(t, w)
    fig, axes = _kept_figure(1, 1, height_in=2.6)
    ax = axes[0, 0]
    for i, name in enumerate(("omega_E", "omega_N", "omega_U")):
        ax.plot(tt, ww[:, i], color=AXIS_COLORS[i], label=name)
    ax.set_xlabel("record time [s]")
    ax.set_ylabel("deg/h")
    ax.set_title("control angular rates (while control acts)")
    ax.legend(loc="upper right", ncols=3)
    return png_bytes(fig)


@timing.timed(FIGURES_PART)
@styled
def running_figure(data: CertificateData) -> bytes | None:
    """Each method's running estimate per axis with its 1 sigma band (and the truth)."""
    s = data.series
    if not s.running:
        return None
    fig, axes = _kept_figure(1, 3, height_in=3.0)
    truth = data.biases.truth_dph
    for i, axis in enumerate(AXES):
        ax = axes[0, i]
        for method, (t, b, sig) in s.running.items():
            color = method_color(method)
            tt, bb = thin(t, b[:, i])
            ax.plot(tt, bb, color=color, label=method)
            ok = np.isfinite(sig[:, i])
            if ok.any():
                ts, lo = thin(t[ok], b[ok, i] - sig[ok, i])
                _, hi = thin(t[ok], b[ok, i] + sig[ok, i])
                ax.fill_between(ts, lo, hi, color=color, alpha=0.15, linewidth=0)
        if truth is not None:
            ax.axhline(truth[i], color=TRUTH_COLOR, linestyle="--", linewidth=0.8, label="truth")
        # Keep the early transients from flattening the picture: limits from the final values.
        finals = [e.bias_dph[i] for e in data.biases.estimates]
        sigmas = [e.sigma_dph[i] for e in data.biases.estimates]
        if finals:
            span = max(4.0 * max(sigmas), 0.1)
            ax.set_ylim(min(finals) - span, max(finals) + span)
        ax.set_title(f"gyro bias {axis}")
        ax.set_xlabel("record time [s]")
        if i == 0:
            ax.set_ylabel("deg/h")
            ax.legend(loc="lower right")
    return png_bytes(fig)


@timing.timed(FIGURES_PART)
@styled
def temperature_figure(data: CertificateData) -> bytes | None:
    """Sensor temperature over the record; under it the estimate windows and the warm-up."""
    s = data.series
    if s.temperature is None:
        return None
    t, c = s.temperature
    fig, axes = _kept_figure(2, 1, height_in=1.35, sharex=True,
                           gridspec_kw={"height_ratios": [2.2, 1.0]})
    ax, lanes = axes[0, 0], axes[1, 0]
    ax.plot(t, c, color=SERIES_COLORS[1])
    ax.set_ylabel("degC")
    ax.set_title("sensor temperature and estimate windows")
    windows = list(data.conditions.windows.items())
    for k, (method, (w0, w1)) in enumerate(windows):  # colours as in running_figure
        lanes.broken_barh([(w0, w1 - w0)], (k - 0.35, 0.7), color=method_color(method))
    warm = data.conditions.warmup_s
    for axis in (ax, lanes):
        if warm is not None:
            axis.axvline(warm, color="#333333", linestyle="--", linewidth=0.9)
    if warm is not None:
        ax.text(warm, ax.get_ylim()[0], " warm-up end", va="bottom", fontsize=7.5)
    lanes.set_yticks(range(len(windows)), [m for m, _ in windows])
    lanes.set_ylim(-0.6, len(windows) - 0.4)
    lanes.invert_yaxis()
    lanes.grid(False, axis="y")
    lanes.set_xlabel("record time [s]")
    return png_bytes(fig)
