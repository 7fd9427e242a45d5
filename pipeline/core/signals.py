"""SIGTERM and SIGHUP stop a command as Ctrl-C does.

A process manager stops a program with SIGTERM (systemd, Kubernetes, Dask's nanny,
``timeout``), a closed terminal with SIGHUP. Python's default for both is to die at once, which
skips every ``finally``: the temporary file being written stays, and so do the outputs of the
stages that finished. Here both raise :class:`Stopped`, a KeyboardInterrupt, so they take the
path Ctrl-C takes (the temporary file goes, ``run`` removes what its stages wrote, the CLI removes
the directories it made) and the command exits ``128 + signal number`` (143, 129), as a shell
reports a process killed by that signal.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

#: The signals handled as Ctrl-C is, beside SIGINT itself (SIGHUP does not exist on Windows).
STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))


class Stopped(KeyboardInterrupt):
    """A command stopped by ``signum``; caught wherever Ctrl-C (KeyboardInterrupt) is."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """``128 + signum``: 143 for SIGTERM, 129 for SIGHUP."""
        return 128 + self.signum

    @property
    def name(self) -> str:
        """The signal's name, ``SIGTERM``."""
        return signal.Signals(self.signum).name


#: The first stop signal this process received (None: none yet); a batch worker checks it
#: before it starts a unit (:func:`raise_if_stopped`).
_received: list[int] = []
#: Set in a batch worker (:func:`handle_worker_stop_signals`): between tasks, a stop signal
#: ends the process quietly.
_exit_when_idle: list[bool] = [False]
#: How many tasks this process runs now (:func:`running_task`).
_tasks: list[int] = [0]


def _stop(signum: int, _frame: FrameType | None) -> None:
    if not _received:
        _received.append(signum)
        # Once: a second signal (or Ctrl-C) must not interrupt the clean-up the first started.
        for s in (*STOP_SIGNALS, signal.SIGINT):
            signal.signal(s, signal.SIG_IGN)
        if _exit_when_idle[0] and not _tasks[0]:
            raise SystemExit(128 + signum)  # nothing to clean up, and no traceback
        raise Stopped(signum)


def _install(signals: tuple[signal.Signals, ...]) -> None:
    if threading.current_thread() is not threading.main_thread():
        return
    for s in signals:
        if signal.getsignal(s) is not signal.SIG_IGN:
            signal.signal(s, _stop)


def handle_stop_signals() -> None:
    """Make SIGTERM and SIGHUP raise :class:`Stopped` in this process, from the main thread
    only (elsewhere nothing changes). A signal the process was started with ignored (``nohup``
    ignores SIGHUP) stays ignored. SIGINT stays Python's own, which typer turns into exit
    code 130."""
    _install(STOP_SIGNALS)


def handle_worker_stop_signals() -> None:
    """In a batch worker process: SIGTERM, SIGHUP and SIGINT raise :class:`Stopped` while a
    task runs (:func:`running_task`) and end the process quietly between tasks.

    Ctrl-C reaches the worker and its batch, which then sends it SIGTERM: whichever comes
    first stops it, and the other cannot interrupt its clean-up.
    """
    _exit_when_idle[0] = True
    _install((*STOP_SIGNALS, signal.SIGINT))


@contextlib.contextmanager
def running_task() -> Iterator[None]:
    """Mark a task running in this process: a stop signal now raises :class:`Stopped`, so the
    task removes what it wrote (:func:`handle_worker_stop_signals`)."""
    _tasks[0] += 1
    try:
        yield
    finally:
        _tasks[0] -= 1


def received() -> int | None:
    """The number of the first stop signal this process received, None if none came."""
    return _received[0] if _received else None


def raise_if_stopped() -> None:
    """Raise :class:`Stopped` if a stop signal came already (its handler raised once)."""
    if _received:
        raise Stopped(_received[0])
