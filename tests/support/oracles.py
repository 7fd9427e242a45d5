"""Test-only oracles: the whole-record forms of what the process stage does block by block.

:func:`choose_span` picks the span of an in-memory record (gaps filled, bridged or refused) and
:func:`assess_motion` its motion, the way the process stage did before it streamed; the tests
check that :func:`pipeline.process.passes.plan_span` and
:func:`pipeline.process.spans.assess_motion_sums` give the same records and reports.
Conventions: :mod:`pipeline`.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.core.model import ImuRecord
from pipeline.core.runlength import runs
from pipeline.core.units import samples_in
from pipeline.core.vocabulary import IMU_DATA_TOPIC, GapPolicy
from pipeline.nav.motion import MotionReport, detect_motion
from pipeline.process.spans import SpanChoice, moved


def choose_span(record: ImuRecord, gaps: str, max_fill_s: float) -> tuple[ImuRecord, SpanChoice]:
    """The record to calibrate on: gaps filled, bridged or refused as ``gaps`` says.

    A gap is a jump of the unit's sequence counter by more than one. "fill" replaces each run of
    at most ``max_fill_s`` of lost samples by the mean increment of the second of samples
    around it (a stationary unit: the error is about one sample of white noise per lost sample)
    and then, like "span", keeps the longest run without remaining gaps; "refuse" raises.
    """
    if gaps not in tuple(GapPolicy):
        raise PipelineError(f"gaps {gaps!r}: expected fill, span or refuse", field="gaps")
    n = len(record)
    if n == 0:
        raise PipelineError(f"{IMU_DATA_TOPIC} has no samples")
    jumps = np.diff(record.sequence)
    bad = np.flatnonzero(jumps != 1)
    notes: list[str] = []
    if bad.size == 0:
        return record, SpanChoice(0, n, 0, notes)
    missing = jumps[bad] - 1
    if np.any(jumps[bad] < 1):
        i = int(bad[np.argmax(jumps[bad] < 1)])
        raise PipelineError(
            f"{IMU_DATA_TOPIC}: sequence not increasing at sample {i + 1} "
            f"({record.sequence[i]} then {record.sequence[i + 1]}); re-ingest the dump"
        )
    if gaps == GapPolicy.REFUSE:
        i = int(bad[0])
        raise PipelineError(
            f"{IMU_DATA_TOPIC}: {len(bad)} gap(s), first after sequence {record.sequence[i]} "
            f"({int(missing[0])} samples lost at {record.record_time_s[i]:.2f} s); "
            "use --gaps span or --gaps fill to go on"
        )
    max_fill = int(math.floor(max_fill_s * record.rate_hz + 1e-9))
    fillable = (missing <= max_fill) if gaps == GapPolicy.FILL else np.zeros(len(bad), bool)
    if np.any(fillable):
        record = _fill_gaps(record, bad[fillable], missing[fillable])
        filled = int(missing[fillable].sum())
        notes.append(
            f"filled {filled} lost sample(s) in {int(fillable.sum())} gap(s) of at most "
            f"{max_fill_s:g} s with the mean increment of the surrounding second"
        )
    else:
        filled = 0
    # clean spans: runs of consecutive sequence numbers (sequence - index constant)
    starts, last = runs(record.sequence - np.arange(len(record)))
    if starts.size == 1:
        return record, SpanChoice(0, len(record), filled, notes)
    ends = last + 1
    k = int(np.argmax(ends - starts))
    first, end = int(starts[k]), int(ends[k])
    t = record.record_time_s
    notes.append(
        f"{starts.size - 1} gap(s) not filled; using the longest clean span, samples "
        f"{first}..{end} "
        f"({t[first] - record.period_s:.2f}..{t[end - 1]:.2f} s of record time)"
    )
    return record.slice(slice(first, end)), SpanChoice(first, end, filled, notes)


def _fill_gaps(record: ImuRecord, after: np.ndarray, missing: np.ndarray) -> ImuRecord:
    """Insert ``missing[i]`` samples after index ``after[i]``: mean increments of one second."""
    per_s = max(1, samples_in(1.0, record.period_s))  # as recordsource._fill_values
    n = len(record)
    count = np.ones(n, dtype=np.int64)
    count[after] += missing
    src = np.repeat(np.arange(n), count)  # the index each output row comes from
    new_pos = np.cumsum(count) - count  # output index of each original sample
    is_new = np.ones(len(src), bool)
    is_new[new_pos] = False
    seq = np.repeat(record.sequence, count) + (np.arange(len(src)) - new_pos[src])
    time = np.repeat(record.time_s, count) + (np.arange(len(src)) - new_pos[src]) * record.period_s
    dth = record.dtheta_rad[src].copy()
    dv = record.dv_mps[src].copy()
    for i in np.flatnonzero(is_new):
        j = src[i]
        lo, hi = max(0, j - per_s // 2 + 1), min(n, j + per_s // 2 + 1)
        dth[i] = record.dtheta_rad[lo:hi].mean(axis=0)
        dv[i] = record.dv_mps[lo:hi].mean(axis=0)
    return ImuRecord(
        time_s=time,
        dtheta_rad=dth,
        dv_mps=dv,
        period_s=record.period_s,
        temperature_c=record.temperature_c[src],
        status=record.status[src],
        sequence=seq,
        extra={k: v[src] for k, v in record.extra.items()},
    )


def assess_motion(record: ImuRecord) -> tuple[MotionReport, str | None]:
    """Detect disturbed seconds of a whole record; return the report and, if the unit
    *moved*, why (:func:`pipeline.process.spans.moved`)."""
    report = detect_motion(record.dtheta_rad, record.dv_mps, period_s=record.period_s)
    per = samples_in(report.block_s, record.period_s)
    k = len(report.quiet)
    return report, moved(report, record.dtheta_rad[: k * per].reshape(k, per, 3).sum(axis=1),
                          record.dv_mps[: k * per].reshape(k, per, 3).sum(axis=1))
