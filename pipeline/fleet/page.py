"""The fleet page: :class:`~pipeline.fleet.analytics.FleetAnalysis` as one self-contained HTML
file, in the certificate's look (the shared template and plot style of
:mod:`pipeline.htmldoc`).

Sections: the fleet in numbers (and the spec's pass/fail counts), repeatability per serial
(flagged units first) with the per-serial time series (1 sigma bars), day-to-day drift, the
fleet's distributions (histograms), and the robust outliers. A fleet of thousands of serials
shows the :data:`MAX_TABLE_ROWS` most telling rows of each table; ``--json`` has every row.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib.dates as mdates
import numpy as np
import polars as pl

from pipeline.core.vocabulary import AXIS_KEYS
from pipeline.fleet.analytics import (
    CONFIDENCE,
    DRIFT_MIN_DAYS,
    FLAG_P,
    MAD_TO_SIGMA,
    OUTLIER_Z,
    FleetAnalysis,
    noise_columns,
    ok_sessions,
)
from pipeline.fleet.table import METHODS, column_unit
from pipeline.htmldoc.document import (
    Cell,
    Document,
    Figure,
    KeyValues,
    Paragraph,
    Section,
    Table,
)
from pipeline.htmldoc.html import render_html
from pipeline.htmldoc.style import AXIS_COLORS, SERIES_COLORS, new_figure, png_bytes

MAX_TABLE_ROWS = 25
MAX_SERIES_SERIALS = 6
HIST_NOISE_STEMS = ("gyro_arw", "gyro_bias_instability")


def page_method(table: pl.DataFrame) -> str:
    """The method the page shows: the one with the smallest median 1 sigma over the fleet."""
    ok = ok_sessions(table)
    best, best_sigma = METHODS[0], math.inf
    for m in METHODS:
        s = ok.select(pl.mean_horizontal([pl.col(f"{m}_sigma_{a}_dph") for a in AXIS_KEYS])
                      .median()).item()
        if s is not None and s < best_sigma:
            best, best_sigma = m, s
    return best


def _f(v: Any, fmt: str = "{:.4f}") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else fmt.format(v)


def _series_figure(table: pl.DataFrame, serial: str, method: str) -> bytes:
    rows = ok_sessions(table).filter(pl.col("serial") == serial).sort("start_utc")
    fig, axes = new_figure(1, 3, height_in=2.4, sharex=True)
    t = rows["start_utc"].to_list()
    for i, a in enumerate(AXIS_KEYS):
        ax = axes[0][i]
        ax.errorbar(t, rows[f"{method}_{a}_dph"].to_numpy(),
                    yerr=rows[f"{method}_sigma_{a}_dph"].to_numpy(), fmt="o", ms=3,
                    color=AXIS_COLORS[i], capsize=2, lw=1)
        ax.set_title(f"{serial} {a.upper()}")
        ax.set_ylabel("bias [deg/h]" if i == 0 else "")
        locator = mdates.AutoDateLocator(minticks=2, maxticks=4)
        ax.xaxis.set_major_locator(locator)
        ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(locator))
    return png_bytes(fig)


def _histograms(table: pl.DataFrame, quantities: list[str], title: str) -> bytes:
    ok = ok_sessions(table)
    fig, axes = new_figure(1, len(quantities), height_in=2.4)
    for i, q in enumerate(quantities):
        ax = axes[0][i]
        v = ok[q].drop_nulls().to_numpy()
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=min(60, max(5, int(np.sqrt(v.size)))), color=SERIES_COLORS[i % 6],
                    alpha=0.85)
            ax.axvline(float(np.median(v)), color="#222222", lw=1, ls="--")
        ax.set_title(q)
        ax.set_xlabel(f"[{column_unit(q)}]")
        ax.set_ylabel("sessions" if i == 0 else "")
    fig.suptitle(title)
    return png_bytes(fig)


def _summary(table: pl.DataFrame, analysis: FleetAnalysis, source: Path, method: str,
             versions: str) -> tuple[Section, Cell | None]:
    """The fleet in numbers (and the spec's counts), and the page's verdict (None: no spec)."""
    ok = ok_sessions(table)
    first, last = (ok["start_utc"].min(), ok["start_utc"].max()) if ok.height else (None, None)
    summary: list[tuple[str, Cell]] = [
        ("fleet table", Cell(str(source))),
        ("sessions (ok)", Cell(str(analysis.sessions))),
        ("serials", Cell(str(analysis.serials))),
        ("failed rows", Cell(str(analysis.failed_rows), "fail" if analysis.failed_rows else "")),
        ("first / last session", Cell(f"{_f(first, '{:%Y-%m-%d %H:%M}')} / "
                                      f"{_f(last, '{:%Y-%m-%d %H:%M}')} UTC")),
        ("software versions", Cell(versions)),
        ("method shown", Cell(f"{method} (smallest median 1 sigma over the fleet; --json has "
                              "all three)")),
        ("units flagged", Cell(str(analysis.flagged().filter(pl.col("method") == method)
                                   ["serial"].n_unique()),
                               "fail" if analysis.flagged().height else "pass")),
    ]
    verdict = None
    if analysis.spec_name is not None:
        c, latest = analysis.spec_counts, analysis.latest_counts
        summary.append(("spec", Cell(analysis.spec_name)))
        summary.append(("sessions PASS / FAIL / INCOMPLETE",
                        Cell(f"{c['PASS']} / {c['FAIL']} / {c['INCOMPLETE']}",
                             "fail" if c["FAIL"] else "pass")))
        summary.append(("serials (latest session) PASS / FAIL / INCOMPLETE",
                        Cell(f"{latest['PASS']} / {latest['FAIL']} / {latest['INCOMPLETE']}",
                             "fail" if latest["FAIL"] else "pass")))
        verdict = Cell(f"{latest['PASS']} of {sum(latest.values())} serials pass "
                       f"{analysis.spec_name}", "fail" if latest["FAIL"] else "pass")
    return Section("The fleet", [KeyValues(summary)], anchor="fleet"), verdict


def _repeatability(table: pl.DataFrame, shown: pl.DataFrame, method: str) -> Section:
    """Repeatability per serial (flagged first) and the time series of the most telling."""
    rows = []
    for r in shown.head(MAX_TABLE_ROWS).iter_rows(named=True):
        rows.append([
            Cell(r["serial"]), Cell(r["axis"].upper()), Cell(str(r["n"])),
            Cell(_f(r["std_dph"])),
            Cell(f"{_f(r['std_lo_dph'])} .. {_f(r['std_hi_dph'])}"),
            Cell(_f(r["rms_sigma_dph"])),
            Cell(_f(r["chi2"] / max(r["n"] - 1, 1), "{:.2f}") if r["n"] > 1 else "-"),
            Cell(_f(r["chi2_p"], "{:.2g}")),
            Cell("flagged" if r["flagged"] else "ok", "fail" if r["flagged"] else "pass"),
        ])
    blocks: list = [
        Paragraph(
            f"Turn-on-to-turn-on repeatability of the {method} gyro bias: the standard "
            f"deviation across the unit's sessions with its {CONFIDENCE:.0%} chi-square "
            "interval, beside the sessions' own rms 1 sigma. Test: chi-square of the "
            "residuals about the inverse-variance weighted mean against the sessions' 1 "
            f"sigma (n - 1 degrees of freedom); a unit is flagged when p < {FLAG_P} (its "
            "sessions scatter more than their 1 sigma says)."),
        Table(["serial", "axis", "sessions", "std [deg/h]", f"{CONFIDENCE:.0%} interval",
               "rms 1 sigma [deg/h]", "chi2 / dof", "p", "scatter"], rows,
              caption=f"{min(shown.height, MAX_TABLE_ROWS)} of {shown.height} rows, flagged "
                      "first."),
    ]
    order = shown.group_by("serial", maintain_order=True).agg(
        pl.col("flagged").any(), pl.col("n").max())
    picks = order.sort(["flagged", "n"], descending=True).head(MAX_SERIES_SERIALS)["serial"]
    for serial in picks:
        blocks.append(Figure(_series_figure(table, serial, method),
                             f"{serial}: {method} bias of each session with its 1 sigma."))
    return Section("Repeatability per serial", blocks, anchor="repeatability")


def _drift(shown: pl.DataFrame) -> Section:
    """Day-to-day drift per serial, largest |drift| / 1 sigma first."""
    drift = shown.filter(pl.col("drift_dph_per_day").is_not_null())
    drift = drift.with_columns(
        pull=(pl.col("drift_dph_per_day") / pl.col("drift_sigma_dph_per_day")).abs()
    ).sort("pull", descending=True)
    drift_rows = [[Cell(r["serial"]), Cell(r["axis"].upper()), Cell(str(r["n"])),
                   Cell(_f(r["span_days"], "{:.1f}")),
                   Cell(f"{r['drift_dph_per_day']:+.5f} ± {r['drift_sigma_dph_per_day']:.5f}"),
                   Cell(_f(r["pull"], "{:.1f}"), "fail" if r["pull"] > 3 else "")]
                  for r in drift.head(MAX_TABLE_ROWS).iter_rows(named=True)]
    return Section("Day-to-day drift", [
        Paragraph("Weighted least-squares slope of the bias against time (weights 1 / sigma^2), "
                  "its 1 sigma scaled by the Birge ratio sqrt(chi2 / (n - 2)) when that exceeds "
                  f"1; for units whose sessions span at least {DRIFT_MIN_DAYS:g} day."),
        Table(["serial", "axis", "sessions", "span [days]", "drift [deg/h per day]",
               "|drift| / 1 sigma"], drift_rows,
              caption=f"{len(drift_rows)} of {drift.height} rows, largest |drift| / 1 sigma "
                      "first.")
        if drift_rows else Paragraph("No unit's sessions span a day or more.", "missing"),
    ], anchor="drift")



def _distributions(table: pl.DataFrame, analysis: FleetAnalysis, method: str) -> Section:
    """The fleet's histograms and the distribution of every quantity."""
    hist_blocks: list = [Paragraph(
        "Every ok session; the dashed line is the fleet's median.")]
    hist_blocks.append(Figure(_histograms(table, [f"{method}_{a}_dph" for a in AXIS_KEYS],
                                          f"{method} gyro bias"), f"{method} gyro bias."))
    noise = noise_columns(table)
    for stem in HIST_NOISE_STEMS:
        cols = [c for c in noise if c.startswith(stem + "_") and c.split("_")[-2] in AXIS_KEYS]
        cols = [c for c in cols if len(c.split("_")) == len(stem.split("_")) + 2]
        if cols:
            hist_blocks.append(Figure(_histograms(table, cols[:3], stem), f"{stem}."))
    dist = analysis.distributions
    hist_blocks.append(Table(
        ["quantity", "sessions", "median", "MAD", "5 %", "95 %", "unit"],
        [[Cell(r["quantity"]), Cell(str(r["n"])), Cell(_f(r["median"], "{:.4g}")),
          Cell(_f(r["mad"], "{:.3g}")), Cell(_f(r["p05"], "{:.4g}")),
          Cell(_f(r["p95"], "{:.4g}")), Cell(column_unit(r["quantity"]))]
         for r in dist.head(MAX_TABLE_ROWS * 2).iter_rows(named=True)],
    ))
    return Section("Across the fleet", hist_blocks, anchor="distributions")



def _outliers(analysis: FleetAnalysis) -> Section:
    """The robust outliers of each serial's values against the fleet."""
    out_rows = [[Cell(r["serial"]), Cell(r["quantity"]), Cell(_f(r["value"], "{:.4g}")),
                 Cell(_f(r["median"], "{:.4g}")), Cell(f"{r['robust_z']:+.1f}", "fail")]
                for r in analysis.outliers.head(MAX_TABLE_ROWS).iter_rows(named=True)]
    return Section("Outliers", [
        Paragraph(f"Each serial's value (the weighted mean of its sessions) against the fleet: "
                  f"robust z = {MAD_TO_SIGMA} (x - median) / MAD; |z| > {OUTLIER_Z} is an "
                  "outlier."),
        Table(["serial", "quantity", "value", "fleet median", "robust z"], out_rows,
              caption=f"{len(out_rows)} of {analysis.outliers.height} outliers.")
        if out_rows else Paragraph("No outliers.", ""),
    ], anchor="outliers")


def build_document(table: pl.DataFrame, analysis: FleetAnalysis, source: Path) -> Document:
    """The page as a :class:`~pipeline.htmldoc.document.Document`."""
    method = page_method(table)
    versions = ", ".join(sorted(set(table["software_version"].drop_nulls().to_list()))) or "-"
    summary, verdict = _summary(table, analysis, source, method, versions)
    shown = analysis.repeatability.filter(pl.col("method") == method).sort(
        ["flagged", "chi2_p", "serial"], descending=[True, False, False], nulls_last=True)
    sections = [summary, _repeatability(table, shown, method), _drift(shown),
                _distributions(table, analysis, method), _outliers(analysis)]
    return Document(title="Fleet report", subtitle=f"{analysis.serials} serials, "
                    f"{analysis.sessions} sessions", sections=sections, verdict=verdict,
                    footer=f"sins-calibration-pipeline {versions}")


def render_page(table: pl.DataFrame, analysis: FleetAnalysis, source: Path) -> str:
    """The page as HTML text."""
    return render_html(build_document(table, analysis, source))
