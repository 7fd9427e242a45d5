"""The stage timer: exclusive times of nested parts, work counts, nothing without a timer."""

from __future__ import annotations

import time

import pytest

from pipeline.core import timing
from pipeline.core.timing import StageTimer

SLEEP_S = 0.02


@timing.timed("inner")
def _inner() -> str:
    time.sleep(SLEEP_S)
    timing.count("items", 3)
    return "done"


def test_nested_parts_are_exclusive_and_add_up():
    with StageTimer() as timer:
        t0 = time.perf_counter()
        with timing.part("outer"):
            time.sleep(SLEEP_S)
            assert _inner() == "done"
            assert _inner() == "done"
        wall = time.perf_counter() - t0
    # sleep() sleeps at least its time; the parts add up to the outer block's wall time
    assert timer.times_s["inner"] >= 2 * SLEEP_S
    assert timer.times_s["outer"] >= SLEEP_S
    assert timer.times_s["outer"] < timer.times_s["inner"] + SLEEP_S  # inner not counted twice
    assert sum(timer.times_s.values()) == pytest.approx(wall, abs=2e-3)
    assert timer.calls == {"outer": 1, "inner": 2}
    assert timer.counts == {"items": 6}


def test_without_a_timer_marks_do_nothing_and_timers_do_not_nest():
    assert _inner() == "done"  # no timer active: runs, records nowhere
    with StageTimer() as timer:
        with pytest.raises(RuntimeError, match="already active"), StageTimer():
            pass
        _inner()
    assert timer.calls == {"inner": 1}
    with StageTimer() as again:  # the first one is no longer active
        pass
    assert again.calls == {}
