"""Text entities: the ingest log (``/ingest/log``), the final estimates (``/estimates/final``)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from pipeline.core.session import SUMMARY_FIELDS, Session
from pipeline.core.vocabulary import (
    FINAL_ESTIMATES_ENTITY,
    INGEST_LOG_ENTITY,
    LogLevel,
)
from pipeline.view.data import METHODS, ViewData
from pipeline.view.timeseries import time_column

#: rcl_interfaces/msg/Log levels -> Rerun text-log levels.
RCL_LEVELS = {
    LogLevel.DEBUG: "DEBUG",
    LogLevel.INFO: "INFO",
    LogLevel.WARN: "WARN",
    LogLevel.ERROR: "ERROR",
    LogLevel.FATAL: "CRITICAL",
}


def rerun_level(rcl_level: int) -> str:
    """The Rerun level of an rcl log level (the nearest level at or below it)."""
    known = [k for k in sorted(RCL_LEVELS) if k <= int(rcl_level)]
    return RCL_LEVELS[known[-1]] if known else "TRACE"


def log_ingest_log(rec: rr.RecordingStream, data: ViewData) -> None:
    """Every ingest finding as a text-log line at its record time (``/ingest/log``), after a
    summary line at time 0. (Temporal rows only: static rows would shadow them in Rerun.)"""
    log = data.log
    count = 0 if log is None else len(log.text)
    source = Session.text_facts(data.session).source_name or "record"
    times = [0]
    texts = [f"{source}: {count} ingest finding(s)"]
    levels = ["INFO" if count == 0 else "WARN"]
    if log is not None and count:
        order = np.argsort(log.time_ns, kind="stable")
        times += [int(log.time_ns[i]) for i in order]
        texts += [log.text[i] for i in order]
        levels += [rerun_level(int(log.level[i])) for i in order]
    rec.send_columns(INGEST_LOG_ENTITY, indexes=[time_column(np.asarray(times, dtype=np.int64))],
                     columns=rr.TextLog.columns(text=texts, level=levels))


def final_estimates_markdown(data: ViewData) -> str:
    """A markdown table of every method's final estimate +- 1 sigma [deg/h], and the truth."""
    lines = ["# Gyro bias estimates", "",
             "Body axes X right, Y forward, Z up; effective bias at this orientation, deg/h, "
             "+- 1 sigma.", "",
             "| method | X [deg/h] | Y [deg/h] | Z [deg/h] | window [s] |",
             "|---|---:|---:|---:|---:|"]
    for method in [m for m in METHODS if m in data.final] + sorted(set(data.final) - set(METHODS)):
        est = data.final[method]
        cells = [f"{est.bias_dph[i]:+.4f} ± {est.sigma_dph[i]:.4f}" for i in range(3)]
        lines.append(f"| {method} | {' | '.join(cells)} | "
                     f"{est.window_start_s:.1f}–{est.window_end_s:.1f} |")
    if data.truth_dph is not None:
        cells = [f"{v:+.4f}" for v in data.truth_dph]
        lines.append(f"| truth (simulated) | {' | '.join(cells)} | |")
    if not data.final:
        lines.append("| (no estimates in this archive) | | | | |")
    written = Session.readable(data.session).to_metadata()
    facts = [(k, written[k]) for k in SUMMARY_FIELDS if k in written]
    if facts:
        lines += ["", "## Session", ""] + [f"- {k}: `{v}`" for k, v in facts]
    return "\n".join(lines) + "\n"


def log_final_estimates(rec: rr.RecordingStream, data: ViewData) -> None:
    """The final estimates table as a markdown text document (``/estimates/final``)."""
    rec.log(FINAL_ESTIMATES_ENTITY,
            rr.TextDocument(final_estimates_markdown(data), media_type=rr.MediaType.MARKDOWN),
            static=True)


