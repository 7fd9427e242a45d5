"""What a calibration says, for people and for records: tables, summary lines, flat maps.

The estimates table (method, X, Y, Z [deg/h] with 1 sigma, window), the verification table,
the one-line checks and gains (the metadata records are :mod:`pipeline.archive.metadata`'s).
Body axes X right, Y forward, Z up; deg/h at this edge (:mod:`pipeline`).
"""

from __future__ import annotations

import math

from pipeline.core.session import Session
from pipeline.core.units import DPH_PER_RADPS
from pipeline.core.vocabulary import METHODS
from pipeline.nav.calibration import Calibration
from pipeline.nav.earth import RATE_RADPS, gravity_mps2
from pipeline.nav.estimators import BiasEstimate


def available_estimates(cal: Calibration) -> dict[str, BiasEstimate]:
    """The estimates calibrate() could make (traditional needs a long enough record)."""
    return {m: e for m, e in cal.estimates.items() if e is not None}

def gains_line(cal: Calibration) -> str:
    """The loop used and the controlled estimate's predicted 1 sigma for this record's noise."""
    g = cal.gains
    omega0, zeta, tau = cal.loop
    pred = ", ".join(f"{v:.3f}" for v in cal.prediction.total_dph)
    return (
        f"  gains: K1 {g.k1_per_s:.3g} 1/s, K2 {g.k2_per_m:.3g} 1/m, K3 {g.k3_per_s:.3g} 1/s "
        f"(omega0 {omega0:.3f} rad/s, zeta {zeta:.2f}, tau {tau:.1f} s; "
        f"{'chosen automatically' if cal.gains_auto else 'as given'}); predicted controlled "
        f"1 sigma X, Y, Z = {pred} deg/h"
    )

def checks_line(cal: Calibration, session: Session) -> str:
    """The record's self-consistency in one line: Earth rate, latitude and gravity as the
    sensors see them, beside what the site says."""
    if session.latitude_deg is None:  # process() refuses such a session: a bug if seen here
        raise ValueError("checks_line: the session has no latitude")
    lat = float(session.latitude_deg)
    g = float(gravity_mps2(math.radians(lat), float(session.height_m or 0.0)))
    return (
        f"  checks: gyro-derived Earth rate {cal.earth_rate_dph:.3f} deg/h "
        f"(Earth {RATE_RADPS * DPH_PER_RADPS:.3f}), latitude {cal.latitude_from_gyro_deg:.2f} deg "
        f"(session {lat:.2f}), |f| {cal.gravity_from_accel_mps2:.5f} m/s^2 "
        f"(normal gravity {g:.5f})"
    )

def estimates_table(cal: Calibration) -> str:
    """Method, X, Y, Z [deg/h] with +-1 sigma, window [s]."""
    head = f"{'method':<12} {'X [deg/h]':>18} {'Y [deg/h]':>18} {'Z [deg/h]':>18}  window [s]"
    rows = [head, "-" * len(head)]
    ests = available_estimates(cal)
    for m in METHODS:
        e = ests.get(m)
        if e is None:
            continue
        cells = [f"{e.bias_dph[i]:+8.4f} ± {e.sigma_dph[i]:.4f}" for i in range(3)]
        rows.append(
            f"{m:<12} {cells[0]:>18} {cells[1]:>18} {cells[2]:>18}  "
            f"{e.window_start_s:.0f}..{e.window_end_s:.0f}"
        )
    return "\n".join(rows)

def calibration_lines(cal: Calibration, session: Session, notes: list[str]) -> list[str]:
    """The part of the ``process`` and ``run`` summaries about the calibration: the notes, the
    checks and gains lines, the estimates table and the verification tables."""
    lines = [f"  note: {n}" for n in notes]
    lines.append(checks_line(cal, session))
    lines.append(gains_line(cal))
    lines += ["", estimates_table(cal)]
    ver = verification_lines(cal)
    if ver:
        lines += ["", *ver]
    return lines


def verification_lines(cal: Calibration) -> list[str]:
    """Before/after table of the free-mode verification: maxima and before/after ratios."""
    lines: list[str] = []
    for title, ver in (
        ("verification on this record (in sample)", cal.verification),
        ("verification on the independent record", cal.verification_other),
    ):
        if ver is None:
            continue
        lines.append(f"{title}, free mode over {ver.duration_s:.0f} s:")
        lines.append(
            f"  {'compensation':<12} {'speed [m/s]':>12} {'heading [deg]':>14} "
            f"{'position [m]':>13}   ratios speed/heading/position"
        )
        b = ver.before
        lines.append(
            f"  {'none':<12} {b.max_speed_mps:12.3f} {b.max_heading_deg:14.4f} "
            f"{b.max_position_m:13.0f}"
        )
        for m in METHODS:
            if m not in ver.after:
                continue
            a, r = ver.after[m], ver.ratio[m]
            lines.append(
                f"  {m:<12} {a.max_speed_mps:12.3f} {a.max_heading_deg:14.4f} "
                f"{a.max_position_m:13.0f}   {r.speed:.1f}x / {r.heading:.1f}x"
                f" / {r.position:.1f}x"
            )
    return lines
