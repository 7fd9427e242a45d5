"""The certificate as a :class:`pipeline.htmldoc.document.Document`, section by section.

Each ``*_section`` takes one dataclass of :mod:`pipeline.certificate.data` (or the spec
result) and returns a Section; a missing number shows as "not available in this archive".
:func:`spec_measurements` maps the data onto the spec keys of :mod:`pipeline.core.spec`.
"""

from __future__ import annotations

import math

from pipeline import __version__
from pipeline.archive.metadata.noise import MARKOV_FIELDS, MARKOV_NAMES, markov_keys
from pipeline.certificate import plots
from pipeline.certificate.data import (
    NOISE_TERMS,
    UNIT_TEXT,
    Biases,
    CertificateData,
    Conditions,
    Estimate,
    Identification,
    Noise,
    Series,
    Sufficiency,
    TempSensitivity,
)
from pipeline.core.spec import Measured, Spec, SpecResult, evaluate
from pipeline.core.units import DPH_PER_RADPS
from pipeline.core.vocabulary import AXIS_KEYS
from pipeline.htmldoc.document import (
    Cell,
    Document,
    Figure,
    KeyValues,
    Paragraph,
    Section,
    Table,
    Tone,
    cell,
)
from pipeline.nav.earth import RATE_RADPS

EARTH_RATE_DPH = RATE_RADPS * DPH_PER_RADPS


def fmt(value: float | None, digits: int = 4, unit: str = "", signed: bool = False) -> Cell:
    """A number as a cell ('not available in this archive' for None)."""
    if value is None or not math.isfinite(value):
        return cell(None)
    text = f"{value:+.{digits}f}" if signed else f"{value:.{digits}f}"
    return Cell(f"{text} {unit}".strip())


def sig(value: float | None, digits: int = 3) -> str:
    """A number with ``digits`` significant figures."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:.{digits}g}"


def identification_section(ident: Identification) -> Section:
    procedure = ident.procedure
    if procedure and ident.procedure_revision:
        procedure = f"{procedure} rev. {ident.procedure_revision}"
    return Section("Identification", [KeyValues([
        ("unit", cell(ident.unit)),
        ("serial number", cell(ident.serial)),
        ("record file", cell(ident.record_file)),
        ("record sha256", cell(ident.record_sha256)),
        ("date of record (UTC)", cell(ident.record_date)),
        ("test procedure", cell(procedure)),
        ("operator", cell(ident.operator)),
        ("software", cell(ident.software)),
    ])], anchor="identification")


def heading_sigma_cell(c: Conditions) -> Cell:
    """The reference heading's 1 sigma, or "not given" and the sigmas that leave it out."""
    if c.heading_ref_sigma_given:
        return fmt(c.heading_ref_sigma_deg, 3, "deg")
    per_deg = ("" if c.earth_rate_horizontal_dph is None else
               f" (it moves the east-pointing gyro's bias by "
               f"{math.radians(c.earth_rate_horizontal_dph):.3f} deg/h a degree here)")
    return Cell("not given: the 1 sigma of every estimate (controlled, traditional, direct) "
                f"leaves out the reference heading's error{per_deg}; give it as "
                "heading_ref_sigma_deg in the session file or --heading-sigma-deg", "note")


def accel_sigma_cell(c: Conditions) -> Cell:
    """The accelerometer-bias prior of the levelling floor, or "not given" and what was
    assumed in its place."""
    if c.accel_bias_sigma_given:
        return fmt(c.accel_bias_sigma_ug, 1, "ug per axis")
    return Cell(f"not given: {sig(c.accel_bias_sigma_ug)} ug per axis assumed in the 1 sigma of "
                "every estimate (its levelling term); give it as accel_bias_sigma_ug in the "
                "session file or --accel-bias-sigma-ug", "note")


def motion_cell(c: Conditions) -> Cell:
    """The smallest motion the motion test finds at this record's noise."""
    if c.motion_sensitivity is None:
        return cell(None)
    rate, force, tilt, rotation = c.motion_sensitivity
    return Cell(f"a second is disturbed beyond {rate:.3g} deg/h or {force:.4g} ug off the "
                f"record's medians; moved beyond a {tilt:.3g} deg tilt between quiet seconds or "
                f"a {rotation:.3g} deg net rotation")


def site_items(c: Conditions) -> list[tuple[str, Cell]]:
    """The site and the Earth there (every certificate's conditions start with them)."""
    return [
        ("latitude", fmt(c.latitude_deg, 5, "deg")),
        ("longitude", fmt(c.longitude_deg, 5, "deg")),
        ("height above ellipsoid", fmt(c.height_m, 1, "m")),
        ("normal gravity there (WGS-84)", fmt(c.gravity_mps2, 5, "m/s^2")),
        ("Earth rate there: horizontal, vertical",
         cell(None) if c.earth_rate_horizontal_dph is None else Cell(
             f"{c.earth_rate_horizontal_dph:.4f}, {c.earth_rate_vertical_dph:.4f} deg/h "
             f"(total {EARTH_RATE_DPH:.4f})")),
    ]


def faults_cell(c: Conditions) -> Cell:
    """The faults the ingest found (or that the archive does not say)."""
    faults = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in c.faults.items() if v) or "none"
    return Cell(faults if c.faults else "not available in this archive",
                "" if c.faults else "missing")


def conditions_section(c: Conditions, data: CertificateData) -> Section:
    temp = c.temperature
    items = site_items(c) + [
        ("reference heading of body Y", fmt(c.heading_ref_deg, 3, "deg")),
        ("reference heading 1 sigma", heading_sigma_cell(c)),
        ("accelerometer bias 1 sigma (levelling)", accel_sigma_cell(c)),
        ("record length, rate", Cell(f"{c.record_s:.1f} s, {sig(c.rate_hz, 4)} Hz "
                                     f"({c.samples} samples)")),
        ("faults found at ingest", faults_cell(c)),
        ("disturbed seconds", fmt(c.disturbed_s, 0, "s")),
        ("motion test sensitivity", motion_cell(c)),
    ]
    if temp is None:
        items.append(("temperature", cell(None)))
    else:
        items += [
            ("temperature min / max / mean",
             Cell(f"{temp.min_c:.2f} / {temp.max_c:.2f} / {temp.mean_c:.2f} degC")),
            ("temperature drift (linear trend)", Cell(f"{temp.drift_c_per_h:+.3f} degC/h "
                                                      f"(swing {temp.swing_c:.2f} degC)")),
        ]
    items.append(("warm-up (until the gyro output settles)", fmt(c.warmup_s, 0, "s")))
    for method, (w0, w1) in c.windows.items():
        late = c.warmup_s is not None and w0 < c.warmup_s
        text = f"{w0:.1f} .. {w1:.1f} s" + (" (starts before the warm-up ends)" if late else "")
        items.append((f"{method} estimate window", Cell(text, "fail" if late else "")))
    blocks: list = [KeyValues(items)]
    for note in c.notes:
        blocks.append(Paragraph(f"note: {note}", "note"))
    png = plots.temperature_figure(data)
    if png:
        blocks.append(Figure(png, "Sensor temperature over the record; the bars at the bottom "
                                  "are the estimate windows, the dashed line the warm-up end."))
    return Section("Conditions", blocks, anchor="conditions")


def _bias_row(e: Estimate) -> list[Cell]:
    return [Cell(e.method)] + [
        Cell(f"{b:+.4f} ± {s:.4f}") for b, s in zip(e.bias_dph, e.sigma_dph, strict=True)
    ] + [cell(None) if e.window_s is None else Cell(f"{e.window_s[0]:.0f}..{e.window_s[1]:.0f}")]


def biases_section(b: Biases, c: Conditions, data: CertificateData) -> Section:
    blocks: list = []
    rows = [_bias_row(e) for e in b.estimates]
    if b.truth_dph is not None:
        rows.append([Cell("simulated truth", "note")] + [Cell(f"{v:+.4f}", "note")
                                                         for v in b.truth_dph] + [Cell("")])
    blocks.append(Table(["method", "X [deg/h]", "Y [deg/h]", "Z [deg/h]", "window [s]"], rows,
                        "Gyro bias = measured - true, body axes X right, Y forward, Z up; "
                        "± is the 1 sigma each method reports."))
    dom = [e for e in b.estimates if e.dominant_term]
    if dom:
        blocks.append(Table(["method", "X", "Y", "Z"],
                            [[Cell(e.method)] + [Cell(t) for t in e.dominant_term or ()]
                             for e in dom], "The term that dominates each 1 sigma."))
    else:
        blocks.append(Paragraph("dominating term of each 1 sigma: not available in this "
                                "archive", "missing"))
    blocks.append(Table(["passport", "X [deg/h]", "Y [deg/h]", "Z [deg/h]"], [
        [Cell("before")] + ([fmt(v, 4, signed=True) for v in b.passport_before_dph]
                            if b.passport_before_dph else [cell(None)] * 3),
        [Cell(f"after ({b.passport_method or '?'} folded in)")]
        + ([fmt(v, 4, signed=True) for v in b.passport_after_dph]
           if b.passport_after_dph else [cell(None)] * 3),
    ], "The unit's gyro biases in its passport before and after this calibration."))
    if b.verification:
        before = b.verification[0] if b.verification[0][0] == "before" else None
        vrows = []
        for name, speed, heading, pos in b.verification:
            ratio = ""
            if before is not None and name != "before" and speed and heading and pos:
                ratio = " / ".join(f"{x / y:.1f}x" for x, y in zip(before[1:], (speed, heading,
                                                                                  pos),
                                                                     strict=True)
                                   if x is not None)
            vrows.append([Cell("none" if name == "before" else name), fmt(speed, 3),
                          fmt(heading, 4), fmt(pos, 0), Cell(ratio)])
        length = f" over {b.verification_s:.0f} s" if b.verification_s else ""
        blocks.append(Table(["compensation", "max speed [m/s]", "max heading [deg]",
                             "max position [m]", "ratios speed/heading/position"], vrows,
                            f"Verification on this record (in sample), free mode{length}: "
                            "errors before and after removing each estimate."))
    else:
        blocks.append(Paragraph("verification table: not available in this archive", "missing"))
    blocks.append(Table(["self-check", "from the sensors", "expected there", "difference"], [
        [Cell("Earth rate [deg/h]"), fmt(b.earth_rate_dph, 3), fmt(EARTH_RATE_DPH, 3),
         fmt(None if b.earth_rate_dph is None else b.earth_rate_dph - EARTH_RATE_DPH, 3,
             signed=True)],
        [Cell("latitude [deg]"), fmt(b.latitude_from_gyro_deg, 3), fmt(c.latitude_deg, 3),
         fmt(None if b.latitude_from_gyro_deg is None or c.latitude_deg is None
             else b.latitude_from_gyro_deg - c.latitude_deg, 3, signed=True)],
        [Cell("|f| [m/s^2]"), fmt(b.gravity_from_accel_mps2, 5), fmt(c.gravity_mps2, 5),
         fmt(None if b.gravity_from_accel_mps2 is None or c.gravity_mps2 is None
             else b.gravity_from_accel_mps2 - c.gravity_mps2, 5, signed=True)],
    ], "What the raw gyros and accelerometers say the Earth rate, the latitude and gravity "
       "are (uncompensated biases show in them)."))
    png = plots.running_figure(data)
    if png:
        blocks.append(Figure(png, "Running estimate of each method with its 1 sigma band."))
    png = plots.navigation_figure(data)
    if png:
        blocks.append(Figure(png, "Velocity (ENU) and heading errors of the free and the "
                                  "controlled navigation."))
    png = plots.control_figure(data)
    if png:
        blocks.append(Figure(png, "Control angular rates of the controlled mode (ENU)."))
    return Section("Gyro biases", blocks, anchor="biases")


#: Short names of the IEEE 952 terms in the fit table (the record's full names in TERMS order).
_TERM_SHORT = {"quantization": "Q", "white": "N", "bias_instability": "B",
               "rate_random_walk": "K", "rate_ramp": "R", "angle_markov": "bounded angle",
               "markov": "Markov rate", "sine": "sinusoid"}


def _markov_cell(n: Noise, sensor: str, axis: str) -> Cell:
    """The correlated and sinusoidal terms of one axis's fit: sigma or amplitude (68 %
    interval) and correlation time T or period P."""
    parts = []
    for f_sensor, name, stem, unit, _factor in MARKOV_FIELDS:
        if f_sensor != sensor:
            continue
        m = n.markov.get(markov_keys(stem, axis, unit)[0])
        if m is None:
            continue
        t = m.sigma
        value = (f"{sig(t.value)} ({sig(t.lo)} .. {sig(t.hi)})" if t.resolved
                 else f"< {sig(t.value)}")
        time = "P" if name == "sine" else "T"
        parts.append(f"{_TERM_SHORT[name]} {value} {UNIT_TEXT.get(unit, unit)}, "
                     f"{time} {sig(m.tau_s)} s")
    return Cell("; ".join(parts) or "none")


def fit_table(n: Noise) -> Table:
    """Per sensor and axis: the taus the IEEE 952 fit used, its terms and its chi-square."""
    rows = []
    for sensor, name in (("gyro", "gyro"), ("accel", "accelerometer")):
        fits = [n.fits.get((sensor, a)) for a in AXIS_KEYS]
        if all(f is None for f in fits):
            continue
        taus, terms, chi2 = [], [], []
        for f in fits:
            if f is None:
                taus.append(cell(None))
                terms.append(cell(None))
                chi2.append(cell(None))
                continue
            taus.append(Cell(f"{sig(f.tau_min_s)} .. {sig(f.tau_max_s)} s"))
            terms.append(Cell(" ".join(_TERM_SHORT.get(t, t) for t in f.terms) or "none"))
            verdict = "fits" if f.ok else "does not fit"
            chi2.append(Cell(f"{f.chi2_dof:.2f} ({f.dof} dof): {verdict}",
                             "" if f.ok else "bound"))
        rows += [[Cell(name), Cell("taus fitted"), *taus],
                 [Cell(name), Cell("terms fitted"), *terms],
                 [Cell(name), Cell("chi-square / dof"), *chi2]]
        if any(f is not None and set(f.terms) & set(MARKOV_NAMES) for f in fits):
            rows.append([Cell(name), Cell("correlated terms (sigma, T), sinusoid (amplitude, "
                                          "period P)"),
                         *[_markov_cell(n, sensor, a) for a in AXIS_KEYS]])
    return Table(["sensor", "IEEE 952 fit", "X", "Y", "Z"], rows,
                 "The terms are fitted (non-negative least squares) to the octave taus from the "
                 "shortest one at which the five-term model passes a chi-square test at the 95 % "
                 "level against the Allan estimates' covariance; shorter taus, dominated by "
                 "structure the model lacks (dither, filters), are left out. IEEE 952 Annex C's "
                 "correlated terms (a bounded angle, a first-order Markov rate) join only where "
                 "they lower the chi-square significantly (99 %, two parameters each); so does "
                 "its sinusoid (a vibration line, amplitude and period), which may bring back "
                 "shorter taus that the five terms alone could not fit. Where no start passes, "
                 "the intervals are widened by chi-square / dof.")


def noise_section(n: Noise, series: Series) -> Section:
    """The IEEE Std 952 section: the terms with their intervals (upper bounds marked), the
    taus of B, the white levels the processing used, the Allan deviation figure; the
    certificate's and ``pipeline noise``'s page's (:mod:`pipeline.certificate.noise_page`)."""
    blocks: list = []
    if n.terms:
        by = {(t.sensor, t.term, t.axis): t for t in n.terms}
        rows = []
        for sensor, term, label, unit in NOISE_TERMS:
            cells = []
            for a in AXIS_KEYS:
                t = by.get((sensor, term, a))
                if t is None:
                    cells.append(cell(None))
                elif t.resolved:
                    interval = ("" if t.lo is None or t.hi is None
                                else f" ({sig(t.lo)} .. {sig(t.hi)})")
                    cells.append(Cell(f"{sig(t.value)}{interval}"))
                else:
                    cells.append(Cell(f"< {sig(t.value)} (upper bound)", "bound"))
            if all(c.tone == "missing" for c in cells):
                continue
            rows.append([Cell("gyro" if sensor == "gyro" else "accelerometer"), Cell(label),
                         Cell(UNIT_TEXT.get(unit, unit)), *cells])
        blocks.append(Table(["sensor", "IEEE 952 term", "unit", "X", "Y", "Z"], rows,
                            "Value (68 % interval). A term the record cannot resolve (its slope "
                            "never dominates within the taus the record supports) is an upper "
                            "bound, marked <."))
        taus = series.bias_instability_tau_s
        items = [("longest tau the record supports", fmt(n.max_tau_s, 0, "s"))]
        for sensor in ("gyro", "accel"):
            if sensor in taus:
                parts = []
                for a, tau in zip(AXIS_KEYS, taus[sensor], strict=True):
                    b = by.get((sensor, "bias_instability", a))
                    parts.append(f"{tau:.0f} s" if b is not None and b.resolved
                                 else "B not resolved")
                items.append((f"tau of the {'gyro' if sensor == 'gyro' else 'accelerometer'} "
                              "bias instability B (ADEV minimum) X, Y, Z",
                              Cell(", ".join(parts))))
        blocks.append(KeyValues(items))
        if n.fits:
            blocks.append(fit_table(n))
    else:
        blocks.append(Paragraph("IEEE 952 noise terms (Q, N, B, K, R with 68 % intervals): not "
                                "available in this archive (no 'noise' record)", "missing"))
    if n.arw_dpsh is not None or n.vrw_mpsh is not None:
        rows = [[Cell("gyro angle random walk [deg/sqrt(h)]")]
                + ([fmt(v, 4) for v in n.arw_dpsh] if n.arw_dpsh else [cell(None)] * 3),
                [Cell("accelerometer velocity random walk [m/s/sqrt(h)]")]
                + ([fmt(v, 4) for v in n.vrw_mpsh] if n.vrw_mpsh else [cell(None)] * 3)]
        blocks.append(Table(["white noise the processing used", "X", "Y", "Z"], rows,
                            "White-noise levels that set each estimate's 1 sigma: the N of "
                            "the IEEE 952 fit above (its upper bound where N is not "
                            "resolved)."))
    png = plots.allan_figure_of(n.terms, series)
    if png:
        blocks.append(Figure(png, "Overlapping Allan deviation per axis with its 68 % band "
                                  "(chi-square on the equivalent degrees of freedom); thin "
                                  "solid: the fitted model, dashed: its resolved terms."))
    return Section("Noise (IEEE Std 952)", blocks, anchor="noise")


def temperature_section(t: TempSensitivity) -> Section:
    if t.dph_per_c is None:
        if t.note:
            text = t.note
        elif t.swing_c is not None:
            text = (f"temperature sensitivity of the gyro biases: not available in this archive "
                    f"(temperature swing {t.swing_c:.2f} degC)")
        else:
            text = "temperature sensitivity of the gyro biases: not available in this archive"
        return Section("Temperature sensitivity", [Paragraph(text, "missing")],
                       anchor="temperature")
    row = [Cell("gyro bias [deg/h/degC]")] + [
        fmt(v, 5, signed=True) if v is not None else Cell(
            f"not resolvable: swing {sig(t.swing_c)} degC", "missing")
        for v in t.dph_per_c]
    return Section("Temperature sensitivity", [Table(["", "X", "Y", "Z"], [row], t.note or "")],
                   anchor="temperature")


def sufficiency_section(s: Sufficiency) -> Section:
    if s.target_sigma_dph is None:
        return Section("Data sufficiency", [Paragraph(
            "no target given (pipeline report --target-sigma-dph S gives the record length "
            "each method needs to reach S)", "note")], anchor="sufficiency")
    rows = [[Cell(m), fmt(need, 0, "s"),
             cell(None) if ok is None else Cell("yes" if ok else "no", "pass" if ok else "fail")]
            for m, need, ok in s.rows]
    return Section("Data sufficiency", [Table(
        ["method", f"window needed for 1 sigma <= {s.target_sigma_dph:g} deg/h (every axis)",
         "reached in this record"], rows, s.model)], anchor="sufficiency")


def spec_section(result: SpecResult | None) -> Section:
    if result is None:
        return Section("Pass / fail", [Paragraph(
            "no specification given (--spec SPEC.toml; keys in docs/spec.md)", "note")],
            anchor="spec")
    rows = []
    for r in result.rows:
        value = cell(None) if r.value is None else Cell(
            ("< " if r.upper_bound else "") + sig(r.value, 4), "bound" if r.upper_bound else "")
        margin = cell(None) if r.margin is None else Cell(f"{r.margin:+.4g}")
        tone: Tone = "pass" if r.verdict == "pass" else "fail" if r.verdict == "fail" else "missing"
        rows.append([Cell(r.label), Cell(r.axis.upper()), Cell(r.unit), Cell(f"{r.limit:g}"),
                     value, margin, Cell(r.verdict, tone)])
    title = f"Specification {result.spec_name}" if result.spec_name else "Specification"
    return Section("Pass / fail", [
        Paragraph(f"{title}; estimate judged: {result.method}."),
        Table(["limit", "axis", "unit", "limit", "value", "margin", "verdict"], rows,
              "margin = limit - |value|; a value marked < is an upper bound: it passes only "
              "when the bound is within the limit."),
        KeyValues([("overall verdict", Cell(result.verdict,
                                            "pass" if result.passed else "fail"))]),
    ], anchor="spec")


def judged_estimate(data: CertificateData, method: str) -> Estimate | None:
    """The estimate a spec judges: its method, or with 'auto' the one folded into the
    passport (else the one with the smallest mean 1 sigma)."""
    ests = {e.method: e for e in data.biases.estimates}
    if method != "auto":
        return ests.get(method)
    if data.biases.passport_method in ests:
        return ests[data.biases.passport_method]
    return min(ests.values(), key=lambda e: sum(e.sigma_dph)) if ests else None


def spec_measurements(data: CertificateData, method: str) -> dict[str, list[Measured | None]]:
    """The certificate's values under the spec keys (per axis, or one for axis-free checks)."""
    out: dict[str, list[Measured | None]] = {}
    est = judged_estimate(data, method)
    if est is not None:
        out["gyro_bias_abs_dph"] = [Measured(v) for v in est.bias_dph]
        out["gyro_bias_sigma_dph"] = [Measured(v) for v in est.sigma_dph]
    terms = {(t.sensor, t.term, t.axis): t for t in data.noise.terms}
    # Spec keys are the noise record's keys without the axis (docs/spec.md).
    for sensor, term, _label, unit in NOISE_TERMS:
        key = f"{sensor}_{term}_{unit}"
        vals: list[Measured | None] = []
        for a in AXIS_KEYS:
            t = terms.get((sensor, term, a))
            vals.append(None if t is None else Measured(t.value, not t.resolved))
        out[key] = vals
    # Without a noise record the white levels of the processing stand in for N.
    if all(v is None for v in out["gyro_arw_dpsh"]) and data.noise.arw_dpsh is not None:
        out["gyro_arw_dpsh"] = [Measured(v) for v in data.noise.arw_dpsh]
    if all(v is None for v in out["accel_vrw_mpsph"]) and data.noise.vrw_mpsh is not None:
        out["accel_vrw_mpsph"] = [Measured(v) for v in data.noise.vrw_mpsh]
    ts = data.temperature.dph_per_c
    out["gyro_temp_sensitivity_dph_per_c"] = (
        [None if v is None else Measured(v) for v in ts] if ts else [None, None, None])
    b, c = data.biases, data.conditions
    out["earth_rate_error_dph"] = [None if b.earth_rate_dph is None
                                   else Measured(b.earth_rate_dph - EARTH_RATE_DPH)]
    out["latitude_error_deg"] = [None if b.latitude_from_gyro_deg is None or c.latitude_deg is None
                                 else Measured(b.latitude_from_gyro_deg - c.latitude_deg)]
    out["gravity_error_mps2"] = [None if b.gravity_from_accel_mps2 is None or c.gravity_mps2 is None
                                 else Measured(b.gravity_from_accel_mps2 - c.gravity_mps2)]
    return out


def check_spec(data: CertificateData, spec: Spec) -> SpecResult:
    """The spec's verdicts on this certificate's data."""
    est = judged_estimate(data, spec.method)
    result = evaluate(spec, spec_measurements(data, spec.method))
    return SpecResult(result.spec_name, est.method if est else spec.method, result.rows)


def certificate(ident: Identification, what: str, sections: list[Section],
                spec_result: SpecResult | None, error_word: str) -> Document:
    """A certificate's document: the title naming the unit, the subtitle the record and
    ``what`` was calibrated, the ``sections``, the spec's verdict, the footer (the axes and
    the sign of an error: ``error_word`` = measured - true)."""
    who = " ".join(x for x in (ident.unit, f"s/n {ident.serial}" if ident.serial else None)
                   if x) or "unknown unit"
    verdict = None
    if spec_result is not None:
        verdict = Cell(f"{spec_result.verdict} against {spec_result.spec_name or 'the spec'}",
                       "pass" if spec_result.passed else "fail")
    return Document(
        title=f"Calibration certificate: {who}",
        subtitle=(f"record {ident.record_file or '?'} of {ident.record_date or 'unknown date'}; "
                  f"{what}"),
        sections=sections,
        verdict=verdict,
        footer=f"sins-calibration-pipeline {__version__}; body axes X right, Y forward, Z up; "
               f"{error_word} = measured - true",
    )


def build_document(data: CertificateData, spec_result: SpecResult | None = None) -> Document:
    """The whole certificate."""
    return certificate(
        data.identification,
        "static gyro-bias calibration, free and controlled inertial navigation",
        [
            identification_section(data.identification),
            conditions_section(data.conditions, data),
            biases_section(data.biases, data.conditions, data),
            noise_section(data.noise, data.series),
            temperature_section(data.temperature),
            sufficiency_section(data.sufficiency),
            spec_section(spec_result),
        ],
        spec_result, "gyro bias")
