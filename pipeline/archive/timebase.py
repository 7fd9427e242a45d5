"""Archive time base: MCAP log_time and header stamps from unit time and the session start.

``log_time_ns = round(time_s * 1e9) + start_ns`` where ``time_s`` is unit time (seconds since
power-on, end of each sample interval) and ``start_ns`` the session's ``start_utc`` as
nanoseconds since the Unix epoch (0 when unknown). The header stamp of every message equals its
log time. The inverse needs the same ``start_utc``, which the ``session`` metadata record keeps.
"""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.core.units import NS_PER_S, NS_PER_US, S_PER_DAY, S_PER_NS


def start_ns(start_utc: str | None) -> int:
    """Nanoseconds since the Unix epoch of an ISO-8601 UTC time ('2011-02-03T09:15:00Z'); 0 if
    None or empty."""
    if not start_utc:
        return 0
    text = start_utc.strip()
    if text.endswith(("Z", "z")):
        text = text[:-1] + "+00:00"
    try:
        when = datetime.fromisoformat(text)
    except ValueError:
        raise PipelineError(
            f"start_utc: expected an ISO-8601 UTC time like 2011-02-03T09:15:00Z, got {start_utc!r}"
        ) from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    delta = when - datetime(1970, 1, 1, tzinfo=UTC)
    return (delta.days * S_PER_DAY + delta.seconds) * NS_PER_S + delta.microseconds * NS_PER_US


def log_time_ns(time_s: np.ndarray, start_utc: str | None = None) -> np.ndarray:
    """(N,) int64 MCAP log times [ns] of unit times ``time_s`` [s]."""
    t = np.rint(np.asarray(time_s, dtype=np.float64) * NS_PER_S).astype(np.int64)
    return t + np.int64(start_ns(start_utc))


def unit_time_s(log_time: np.ndarray, start_utc: str | None = None) -> np.ndarray:
    """(N,) float64 unit time [s] of MCAP log times [ns] (inverse of :func:`log_time_ns`)."""
    return (np.asarray(log_time, dtype=np.int64) - np.int64(start_ns(start_utc))) * S_PER_NS
