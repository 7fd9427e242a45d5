"""Where a written recording goes besides its file: the web viewer on localhost, served by the
``rerun`` binary of the installed rerun-sdk (bound to 127.0.0.1 only)."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from urllib.parse import quote

from pipeline.core.errors import PipelineError

LOOPBACK = "127.0.0.1"
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def rerun_binary() -> Path:
    """The native ``rerun`` executable shipped in the rerun-sdk wheel (package ``rerun_cli``)."""
    import rerun_cli

    path = Path(rerun_cli.__file__).parent / "rerun"
    if not path.exists():
        raise PipelineError(f"{path}: rerun viewer binary not found; reinstall rerun-sdk")
    return path


def web_address(web_port: int, grpc_port: int) -> str:
    """The URL to open: the web viewer, connected to the gRPC server that holds the recording."""
    grpc_url = f"rerun+http://{LOOPBACK}:{grpc_port}/proxy"
    return f"http://{LOOPBACK}:{web_port}/?url={quote(grpc_url, safe='')}"


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex((LOOPBACK, port)) == 0


def serve_web(rrd: Path, *, web_port: int, grpc_port: int,
              announce: Callable[[str], None] = print, startup_timeout_s: float = 20.0) -> None:
    """Serve ``rrd`` in the web viewer on localhost until Ctrl-C (SIGINT), then stop cleanly.

    Prints (through ``announce``) the address once both ports listen. A server that cannot
    start (a port in use, ...) raises PipelineError with the server's last output line.
    """
    for name, port in (("--web-port", web_port), ("--grpc-port", grpc_port)):
        if _listening(port):
            raise PipelineError(f"{name} {port}: port already in use on {LOOPBACK}; choose another")
    with tempfile.TemporaryFile("w+") as log:
        child = subprocess.Popen(
            [str(rerun_binary()), "--serve-web", "--bind", LOOPBACK, "--port", str(grpc_port),
             "--web-viewer-port", str(web_port), str(rrd)],
            stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
        )
        try:
            deadline = time.monotonic() + startup_timeout_s
            while not (_listening(web_port) and _listening(grpc_port)):
                if child.poll() is not None or time.monotonic() > deadline:
                    log.seek(0)
                    lines = [ln.strip() for ln in log.read().splitlines() if ln.strip()]
                    raise PipelineError(f"{rrd}: web viewer did not start: "
                                        f"{lines[-1] if lines else 'no output'}")
                time.sleep(0.05)
            with _stop_signals():
                try:  # a stop that comes as soon as the address is out is a stop too
                    announce(f"web viewer: {web_address(web_port, grpc_port)}  (Ctrl-C to stop)")
                    child.wait()
                except KeyboardInterrupt:
                    pass
        finally:
            _stop(child)
    announce("web viewer stopped")


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def _stop_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt while serving, even where the parent shell
    started us with SIGINT ignored (background jobs); the previous handlers come back after.
    A SIGTERM handler already installed (the command's, :mod:`pipeline.core.signals`, which
    makes the command exit 143) is kept: it raises a KeyboardInterrupt too."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    mine = [signal.SIGINT]
    if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
        mine.append(signal.SIGTERM)
    previous = {s: signal.signal(s, _interrupt) for s in mine}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _stop(child: subprocess.Popen) -> None:
    if child.poll() is None:
        child.terminate()  # SIGTERM: the server may have inherited SIGINT ignored
        try:
            child.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def spawn_viewer(rrd: Path, *, watch_s: float = 3.0) -> None:
    """Open ``rrd`` in a native viewer window of the installed rerun-sdk, detached from this
    process (found without the venv on PATH).

    A viewer that cannot start raises PipelineError within ``watch_s`` seconds: without a
    display (Linux: neither DISPLAY nor WAYLAND_DISPLAY) before it is started, else when it
    exits during the first ``watch_s`` s, with its last error line. The file stays either way.
    """
    keep = f"the recording is in {rrd} (rerun {rrd} opens it where there is a display; "
    keep += "--serve shows it in a browser)"
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise PipelineError(f"spawn: no display (DISPLAY and WAYLAND_DISPLAY are unset), so "
                            f"no viewer window can open; {keep}", field="spawn")
    log = tempfile.TemporaryFile("w+")
    child = subprocess.Popen([str(rerun_binary()), str(rrd)], stdin=subprocess.DEVNULL,
                             stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + watch_s
    while time.monotonic() < deadline:
        code = child.poll()
        if code is not None:
            log.seek(0)
            lines = [_ANSI.sub("", ln).strip() for ln in log.read().splitlines() if ln.strip()]
            errors = [ln for ln in lines if "error" in ln.lower()] or lines
            raise PipelineError(f"spawn: the viewer exited with code {code} "
                                f"({errors[-1] if errors else 'no output'}); {keep}",
                                field="spawn")
        time.sleep(0.05)
    log.close()
