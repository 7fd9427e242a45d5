"""The process stage for a multi-position record: the 24-coefficient error model.

:func:`record_kind` decides what a record is (``--procedure``, the session's ``procedure`` when
it names a kind, else recognised from the record's 1-s sums by
:func:`pipeline.nav.sequence_detect.detect_sequence_sums`); a static record then takes the
static path of :mod:`pipeline.process.stage` unchanged. :func:`process_error_model` fits
:func:`pipeline.nav.multiposition.calibrate_error_model` over the span the gap policy leaves
and writes a processed archive: the input channels, metadata and attachments, plus the
``error_model`` record (:mod:`pipeline.archive.metadata.error_model`) and ``opts.attach``'s
attachment (``pipeline run``: the certificate), and the passport with
the whole model folded in (:func:`pipeline.process.passport.fold_error_model`, the
accelerometers' quadratic term included where the fit has it). With ``--verify OTHER.mcap``
(another multi-position record of the same unit) the whole compensation, the quadratic term
included, is applied to OTHER's positions and their residuals before and after are noted and
written (:func:`pipeline.nav.multiposition.verify_error_model`). Nothing is written on failure. A
multi-position record needs the latitude (and height); no reference heading.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.archive.metadata.error_model import (
    ErrorModelRecord,
    coefficient_keys,
    verification_keys,
)
from pipeline.archive.writer import ArchiveWriter
from pipeline.core.errors import PipelineError
from pipeline.core.fileio import atomic_output, nearest_dir
from pipeline.core.session import Session, parse_rotations, procedure_kind
from pipeline.core.site import Site
from pipeline.core.vocabulary import ERROR_MODEL_RECORD, Procedure
from pipeline.nav.multiposition import ErrorModel, calibrate_error_model, verify_error_model
from pipeline.nav.sequence_detect import Sequence, commanded_mismatch
from pipeline.process.passes import ArchiveRecord, SpanRecord, plan_span
from pipeline.process.passport import (
    blank_passport,
    dumps_passport,
    fold_error_model,
    load_passport,
)
from pipeline.process.stage import (
    ProcessOptions,
    _calibration_failure,
    _inputs,
    multiposition_sequence,
    open_record,
)
from pipeline.process.stage import _copy_inputs as copy_inputs


def record_kind(raw: ArchiveRecord, opts: ProcessOptions) -> str:
    """"static" or "multiposition" for the record ``raw`` (module docstring; auto looks at
    the 1-s sums of its first pass). The caller then hands ``raw`` to :func:`process` or
    :func:`process_error_model`, so the record is scanned once whatever its kind."""
    kind = procedure_kind(opts.procedure, raw.session.merged(opts.session))
    if kind != Procedure.AUTO:
        return kind
    seq = multiposition_sequence(raw.second_sums, raw.period_s, raw.motion_block_s)
    return (Procedure.STATIC if seq is None else Procedure.MULTIPOSITION).value


@dataclass(frozen=True)
class ErrorModelResult:
    """What the multi-position process did: the output, the model, the session and notes."""

    output: Path
    model: ErrorModel
    record: ErrorModelRecord
    session: Session
    notes: list[str]
    #: The new passport written (the whole model folded in), or None.
    passport_out: Path | None = None
    #: What ``ProcessOptions.attach`` returned (the certificate's ReportResult for ``pipeline
    #: run``), as the static path's ``report``.
    report: Any = None

    def summary(self) -> str:
        """The coefficient table the CLI prints."""
        r = self.record
        lines = [f"processed {self.session.source_name or '?'} -> {self.output}",
                 f"  sequence: {len(r.static_s)} static positions, {len(r.rotations_s)} "
                 f"rotations; gauge: {r.gauge}",
                 f"  fit: {r.passes} Gauss-Newton passes, chi2/dof {r.chi2_per_dof:.2f}", "",
                 f"{'coefficient':24s} {'value':>14s} {'1 sigma':>12s}"]
        for key in r.keys():
            v, s, o = r.value(key)
            lines.append(f"{key:24s} {v:+14.4f} {s:12.4f}" if o else
                         f"{key:24s} {'not observable':>14s}")
        lines += [f"note: {n}" for n in self.notes]
        if self.passport_out is not None:
            lines += ["", f"passport (whole model folded in) -> {self.passport_out}"]
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """Machine-readable summary: the ``error_model`` record's keys and the notes."""
        return {"output": str(self.output), "error_model": self.record.to_record(),
                "notes": self.notes}


def multiposition_site(session: Session, archive: Path) -> Site:
    """The site of a multi-position record: latitude needed, height assumed 0 if none, the
    reference heading optional (the fit gyrocompasses over the sequence)."""
    if session.latitude_deg is None:
        raise PipelineError(
            f"{archive}: no latitude in the session record; give it with --latitude-deg")
    if not -89.0 <= session.latitude_deg <= 89.0:
        raise PipelineError(f"latitude_deg {session.latitude_deg}: expected -89..89 deg",
                            field="latitude_deg")
    return Site(latitude_deg=float(session.latitude_deg),
                longitude_deg=float(session.longitude_deg or 0.0),
                height_m=float(session.height_m or 0.0),
                heading_ref_deg=session.heading_ref_deg)


def _check_commanded(commanded: str, seq: Sequence, archive: Path, notes: list[str]) -> None:
    """The rotations found are the session's ``commanded_rotations`` (a note says so).

    Raises:
        PipelineError: naming the archive, the key and the first rotation that differs.
    """
    where = f"{archive}: session commanded_rotations"
    mismatch = commanded_mismatch(seq, parse_rotations(commanded, where))
    if mismatch is not None:
        raise PipelineError(f"{where}: {mismatch}", field="commanded_rotations")
    notes.append(f"the {len(seq.rotations)} rotations found are the session's commanded ones")


def _increments(raw: ArchiveRecord, opts: ProcessOptions, notes: list[str]
                ) -> tuple[np.ndarray, np.ndarray, float, int]:
    """The span's (N, 3) increments [rad], [m/s] in memory, its period [s] and first sample
    (gaps as ``opts.gaps`` says; the span's notes appended to ``notes``)."""
    span_plan, span = plan_span(raw, opts.gaps, opts.max_fill_s)
    notes += span.notes
    record = SpanRecord(raw, span_plan)
    parts = list(record.blocks())
    return (np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts]),
            record.period_s, span.first)


def process_error_model(archive: Path, output: Path, opts: ProcessOptions,
                        sequence: Sequence | None = None, *,
                        record: ArchiveRecord | None = None) -> ErrorModelResult:
    """Fit the error model of the multi-position ``archive`` into ``output`` (atomic).

    ``record``: the archive already opened by :func:`pipeline.process.stage.open_record`.

    Raises:
        PipelineError: bad archive, no latitude, gaps with ``gaps="refuse"``, fewer than three
            static positions, an output that exists without ``overwrite``.
    """
    archive, output = Path(archive), Path(output)
    raw = record if record is not None else open_record(archive, output, opts)
    inputs = _inputs(archive, opts)
    session = raw.session.merged(opts.session)
    site = multiposition_site(session, archive)
    notes: list[str] = []
    if session.height_m is None:
        notes.append("no height in the session; assumed 0 m (--height-m sets it)")
    with _calibration_failure(archive):
        dth, dv, period_s, first = _increments(raw, opts, notes)
        model = calibrate_error_model(dth, dv, period_s, site, sequence=sequence)
    # the session's commanded rotations are of the whole record: checked against the sequence
    # found in it, not against one a caller gives
    commanded = session.commanded_rotations if sequence is None else None
    if commanded:
        _check_commanded(commanded, model.sequence, archive, notes)
    rec = dataclasses.replace(ErrorModelRecord.of_model(model, first * period_s),
                              commanded_rotations=commanded or "")
    extra: dict[str, str] = {}
    if opts.verify is not None:
        with _calibration_failure(opts.verify):
            v_raw = ArchiveRecord(opts.verify, spill_dir=nearest_dir(output.parent))
            v_notes: list[str] = []
            v_dth, v_dv, v_period, _ = _increments(v_raw, opts, v_notes)
            check = verify_error_model(v_dth, v_dv, v_period, site, model)
        notes += [f"verification record {opts.verify.name}: {n}" for n in v_notes]
        rms = check.rms()
        extra = verification_keys(opts.verify.name, rms)
        notes.append(f"verification on {opts.verify.name} ({len(check.before)} positions): "
                     f"force residual RMS {rms[0]:.1f} -> {rms[1]:.1f} ug, rate residual RMS "
                     f"{rms[2]:.3f} -> {rms[3]:.3f} deg/h (before -> after the compensation)")
    before = (load_passport(opts.passport_in) if opts.passport_in is not None
              else blank_passport(session.serial, session.unit))
    missing = [k for k, o in zip(coefficient_keys(), rec.observable, strict=True) if not o]
    after = fold_error_model(before, model, not_observable=missing,
                             source_sha256=session.source_sha256, record=archive.name)
    report = None
    with ArchiveWriter(output, overwrite=opts.overwrite, inputs=inputs) as w:
        copy_inputs(w, archive)
        w.add_metadata(ERROR_MODEL_RECORD, {**rec.to_record(), **extra})
        if opts.attach is not None:
            report = opts.attach(w, output)
    if opts.passport_out is not None:
        with atomic_output(opts.passport_out) as tmp:
            tmp.write_text(dumps_passport(after), encoding="utf-8")
    return ErrorModelResult(output, model, rec, dataclasses.replace(session), notes,
                            opts.passport_out, report)
