"""The certificate of a multi-position record: its 24-coefficient error model (issue 31 §2).

The archive :func:`pipeline.process.error_model.process_error_model` writes holds no
``processing`` record, only the ``error_model`` one (:mod:`pipeline.archive.metadata.error_model`);
:func:`load_error_model_data` reads it with the identification and conditions the static
certificate shows (:func:`pipeline.certificate.data.record_facts`), :func:`check_error_model_spec`
maps its coefficients onto the spec keys of :mod:`pipeline.core.spec` and
:func:`build_error_model_document` lays the page out with the static certificate's builders.
A coefficient the sequence cannot observe is "not observable", never a number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from pipeline.archive.metadata.error_model import (
    NOISE_TERMS,
    ErrorModelRecord,
    noise_keys,
    verification_from_record,
)
from pipeline.archive.reader import ArchiveReader
from pipeline.certificate.build import (
    certificate,
    faults_cell,
    fmt,
    identification_section,
    site_items,
    spec_section,
)
from pipeline.certificate.data import Conditions, Identification, record_facts
from pipeline.core.errors import ArchiveError
from pipeline.core.spec import LIMITS, Measured, Spec, SpecResult, evaluate
from pipeline.core.vocabulary import ERROR_MODEL_RECORD
from pipeline.htmldoc.document import Cell, Document, KeyValues, Paragraph, Section, Table, cell

#: What each coefficient group of the record is, its unit as the page writes it.
_GROUPS = (("gyro_bias_", "gyro bias b", "deg/h"),
           ("gyro_matrix_", "gyro matrix B", "ppm"),
           ("accel_bias_", "accelerometer bias a", "ug"),
           ("accel_matrix_", "accelerometer matrix A", "ppm"),
           ("accel_quadratic_", "accelerometer quadratic k", "ug/g^2"))


@dataclass(frozen=True)
class Verification:
    """The independent record's RMS residual over its positions before and after the model's
    compensation (``pipeline process --verify``): force [micro-g], rate [deg/h]."""

    record: str
    force_rms_ug: tuple[float, float]
    rate_rms_dph: tuple[float, float]


@dataclass(frozen=True)
class ErrorModelData:
    """Everything the multi-position certificate shows."""

    identification: Identification
    conditions: Conditions
    model: ErrorModelRecord
    verification: Verification | None
    #: The ``error_model`` record as written (its keys for ``pipeline report --json``).
    record: dict[str, str]


def is_error_model_archive(meta: dict[str, dict[str, str]]) -> bool:
    """True for the processed archive of a multi-position record (``error_model`` record)."""
    return ERROR_MODEL_RECORD in meta


def load_error_model_data(archive: Path, archive_name: str | None = None) -> ErrorModelData:
    """Read the certificate data of a multi-position processed archive.

    Raises:
        ArchiveError: no ``error_model`` record, or one with a missing or malformed key.
    """
    reader = ArchiveReader(archive)
    meta = reader.metadata()
    if ERROR_MODEL_RECORD not in meta:
        raise ArchiveError(f"{reader.path}: no {ERROR_MODEL_RECORD!r} record")
    record = dict(meta[ERROR_MODEL_RECORD])
    model = ErrorModelRecord.from_record(record, str(reader.path))
    ident, cond = record_facts(reader, archive_name)
    return ErrorModelData(ident, cond, model, _verification(record), record)


def _verification(record: dict[str, str]) -> Verification | None:
    read = verification_from_record(record)
    if read is None:
        return None
    name, (f_b, f_a, r_b, r_a) = read
    return Verification(name, (f_b, f_a), (r_b, r_a))


def spec_measurements(data: ErrorModelData) -> dict[str, list[Measured | None]]:
    """The model's coefficients under the spec keys that name one
    (:attr:`pipeline.core.spec.LimitKind.coefficient`; None: not observable). Judged as every
    limit is (:func:`pipeline.core.spec.evaluate`): |value| (or the 1 sigma) against it."""
    out: dict[str, list[Measured | None]] = {}
    for kind in LIMITS:
        if not kind.coefficient:
            continue
        values: list[Measured | None] = []
        for axis in kind.axes:
            key = kind.coefficient.format(a=axis)
            value, sigma, observable = data.model.value(key.removesuffix("_sigma"))
            values.append(None if not observable else
                          Measured(sigma if key.endswith("_sigma") else value))
        out[kind.key] = values
    return out


def check_error_model_spec(data: ErrorModelData, spec: Spec) -> SpecResult:
    """The spec's verdicts on a multi-position record's model (limits it does not hold, such as
    the noise terms, are "not available")."""
    result = evaluate(spec, spec_measurements(data))
    return SpecResult(result.spec_name, "error model (multi-position fit)", result.rows)


def conditions_section(c: Conditions) -> Section:
    """The site, the Earth there and the record (what a multi-position record has)."""
    items = site_items(c) + [
        ("record length, rate", Cell(f"{c.record_s:.1f} s, {fmt(c.rate_hz, 2).text} Hz "
                                     f"({c.samples} samples)")),
        ("faults found at ingest", faults_cell(c)),
    ]
    t = c.temperature
    items.append(("temperature min / max / mean", cell(None) if t is None else Cell(
        f"{t.min_c:.2f} / {t.max_c:.2f} / {t.mean_c:.2f} degC")))
    return Section("Conditions", [KeyValues(items)], anchor="conditions")


def sequence_section(m: ErrorModelRecord) -> Section:
    """The static intervals and rotations the fit used, in record seconds."""
    rows = []
    for i, (a, b) in enumerate(m.static_s):
        rows.append([Cell(f"position {i + 1}"), Cell(f"{a:.1f} .. {b:.1f}"),
                     Cell(f"{b - a:.1f}"), Cell("")])
        if i < len(m.rotations_s):
            (r0, r1), deg, axis = m.rotations_s[i], m.rotation_deg[i], m.rotation_axis[i]
            rows.append([Cell(f"rotation {i + 1}", "note"), Cell(f"{r0:.1f} .. {r1:.1f}", "note"),
                         Cell(f"{r1 - r0:.1f}", "note"),
                         Cell(f"{deg:+.2f} deg about {axis}", "note")])
    commanded = (f" They are the session's commanded rotations ({m.commanded_rotations}), each "
                 "on its axis and within its tolerance of the commanded angle."
                 if m.commanded_rotations else " No commanded sequence was given.")
    return Section("Sequence", [
        Paragraph(f"{len(m.static_s)} static positions joined by {len(m.rotations_s)} "
                  f"rotations, found from the record itself.{commanded}"),
        Table(["interval", "record time [s]", "length [s]", "rotation"], rows,
              "Static intervals (the fit's zero-velocity spans) and the rotations between them; "
              "a rotation's angle is its net angle, its axis the body axis it turns about most."),
    ], anchor="sequence")


def _value_cells(m: ErrorModelRecord, key: str) -> list[Cell]:
    value, sigma, observable = m.value(key)
    if not observable:
        return [Cell("not observable", "missing"), Cell("not observable", "missing"),
                Cell("no", "fail")]
    if sigma == 0.0:
        return [Cell(f"{value:+.4f}", "note"), Cell("0 (fixed by the gauge)", "note"),
                Cell("gauge", "note")]
    return [Cell(f"{value:+.4f}"), Cell(f"{sigma:.4f}"), Cell("yes")]


def model_section(m: ErrorModelRecord) -> Section:
    """The 24 coefficients with their 1 sigma and whether the sequence observes them."""
    rows = []
    for key in m.keys():
        prefix, label, unit = next(g for g in _GROUPS if key.startswith(g[0]))
        index = key[len(prefix):].split("_")[0].upper()
        rows.append([Cell(f"{label} {index}"), Cell(key), Cell(unit), *_value_cells(m, key)])
    return Section("Error model", [
        Paragraph("dw_i = b_i + sum_j B_ij w_j (gyros), df_i = a_i + sum_j A_ij f_j "
                  "(accelerometers): row i the sensor axis, column j the input axis; the "
                  "diagonal of B and A is the scale-factor error, the off-diagonals the "
                  "cross-couplings. Beside the 24, the accelerometers' quadratic term k "
                  "(df_i += k_i f_i^2) is estimated with them where the record holds it."),
        KeyValues([("gauge", Cell(m.gauge)),
                   ("fit", Cell(f"{m.passes} Gauss-Newton passes, chi-square / dof "
                                f"{m.chi2_per_dof:.2f}"))]),
        Table(["coefficient", "record key", "unit", "value", "1 sigma", "observable"], rows,
              "1 sigma from the record's own noise; a coefficient the sequence cannot determine "
              "is not observable (no number), one fixed by the gauge has no 1 sigma."),
        noise_table(m),
    ], anchor="error-model")


def noise_table(m: ErrorModelRecord) -> Table | Paragraph:
    """The noise the 1 sigma counts, per axis (the record's ``noise_*`` keys)."""
    if not m.noise_levels:
        return Paragraph("the noise the 1 sigma counts: not stated in this archive (written "
                         "before the record held it)", "missing")
    keys = noise_keys()
    rows = []
    for n, (sensor, term) in enumerate(NOISE_TERMS):
        values = m.noise_levels[3 * n:3 * n + 3]
        unit = keys[3 * n].rsplit("_", 1)[1]
        rows.append([Cell(f"{sensor} {term.replace('_', ' ')}"),
                     Cell(keys[3 * n].replace("_x_", "_<i>_")), Cell(unit),
                     *(Cell(f"{v:.4g}") if math.isfinite(v) else Cell("not known", "missing")
                       for v in values)])
    return Table(["noise term", "record key", "unit", "X", "Y", "Z"], rows,
                 "The noise the 1 sigma counts: the white levels from the scatter of the static "
                 "samples, and the coloured terms (bias instability as flicker, rate random "
                 "walk) the record's own, estimated from what the white fit leaves; units as "
                 "the noise record's (dpsh deg/sqrt(h), mpsph m/s/sqrt(h), ug micro-g, dphpsh "
                 "deg/h/sqrt(h), ugpsh micro-g/sqrt(h)).")


def _norm(row: tuple[float, ...]) -> float:
    return math.sqrt(sum(v * v for v in row))


def positions_table(m: ErrorModelRecord) -> Table | Paragraph:
    """Each static position's residual before and after the compensation (this record)."""
    if not m.residual_before:
        return Paragraph("each position's residual before and after the compensation: not "
                         "available in this archive (written before the record held it)",
                         "missing")
    rows = []
    for i, (b, a) in enumerate(zip(m.residual_before, m.residual_after, strict=True)):
        rows.append([Cell(f"position {i + 1}"), fmt(_norm(b[:3]), 1), fmt(_norm(a[:3]), 1),
                     fmt(_norm(b[3:]), 4), fmt(_norm(a[3:]), 4)])
    return Table(["static position", "|force residual| before [ug]", "after [ug]",
                  "|rate residual| before [deg/h]", "after [deg/h]"], rows,
                 "In sample: each position's mean body force and rate against its fitted "
                 "attitude (gravity and the Earth rate there), raw and with the model's "
                 "compensation (what is not observable left at zero); after is what the model "
                 "leaves, noise and unmodelled terms.")


def verification_section(m: ErrorModelRecord, v: Verification | None) -> Section:
    """The residuals before and after the compensation: this record's positions, and the
    independent record's RMS where ``--verify`` gave one."""
    blocks: list = [positions_table(m)]
    if v is None:
        blocks.append(Paragraph(
            "verification on an independent record: not available in this archive (pipeline "
            "process --verify OTHER.mcap scores the model on another multi-position record of "
            "the unit)", "note"))
    else:
        rows = [[Cell("body force [ug]"), fmt(v.force_rms_ug[0], 1), fmt(v.force_rms_ug[1], 1)],
                [Cell("body rate [deg/h]"), fmt(v.rate_rms_dph[0], 4),
                 fmt(v.rate_rms_dph[1], 4)]]
        blocks.append(Table(
            ["RMS residual over the positions", "before compensation", "after compensation"],
            rows, f"On the independent record {v.record}: every position's residual against "
            "the attitudes that record's own fit finds, raw and with this model's "
            "compensation."))
    return Section("Verification", blocks, anchor="verification")


def build_error_model_document(data: ErrorModelData,
                               spec_result: SpecResult | None = None) -> Document:
    """The multi-position record's whole certificate."""
    ident = data.identification
    return certificate(
        ident, "multi-position calibration of the 24-coefficient error model",
        [
            identification_section(ident),
            conditions_section(data.conditions),
            sequence_section(data.model),
            model_section(data.model),
            verification_section(data.model, data.verification),
            spec_section(spec_result),
        ],
        spec_result, "error")
