"""The collector policy (pipeline/cli/collector.py), each case in a fresh interpreter: the policy is
once per process, and what it changes shows at interpreter exit.

A cycle of objects whose ``__del__`` writes a line is the probe: Python runs that ``__del__`` only
when the cycle collector frees the cycle (reference counting cannot), so the line says whether a
collection ran. It writes with ``os.write`` kept on the object, which works while the interpreter
shuts down (``print`` may not by then).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

PROBE = """
import gc, os, sys
class Node:
    def __init__(self, name):
        self.name, self.other, self.write = name, None, os.write
    def __del__(self):
        self.write(1, f"freed {self.name}\\n".encode())
def cycle(name):
    a, b = Node(name), Node(name + "'")
    a.other, b.other = b, a
"""


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", PROBE + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=120)


def test_freeze_imports_collects_first_then_freezes_once_and_later_garbage_is_collected():
    done = _python("""
        from pipeline.cli.collector import freeze_imports
        gc.disable()            # only the calls below collect
        cycle("before")         # garbage already when the command freezes
        print("first", freeze_imports(), "second", freeze_imports(), flush=True)
        print("frozen", gc.get_freeze_count() > 0, flush=True)
        cycle("after")          # the command's own garbage
        gc.collect()
        print("end", flush=True)
        """)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    # the garbage made before the freeze is freed by its collection, not kept frozen
    assert lines.index("freed before") < lines.index("first True second False")
    assert "frozen True" in lines
    # garbage made after the freeze is collected as before
    assert lines.index("freed after") < lines.index("end")


def test_exit_handler_freezes_so_the_shutdown_collects_nothing_and_other_handlers_run():
    base = """
        import atexit
        from pipeline.cli import collector
        gc.disable()
        cycle("left")           # unreachable garbage at exit
        gc.enable()
        atexit.register(lambda: print("handler registered before ran", flush=True))
        {policy}
        atexit.register(lambda: print("handler registered after ran", flush=True))
        """
    plain = _python(base.format(policy="pass"))
    policy = _python(base.format(policy="print('first', collector.skip_exit_collections(), "
                                        "'second', collector.skip_exit_collections())"))
    assert plain.returncode == 0 and policy.returncode == 0, plain.stderr + policy.stderr
    # without the policy, the interpreter's shutdown collection frees the cycle
    assert "freed left" in plain.stdout
    # with it (registered once), the shutdown collects nothing; the other handlers ran
    assert "first True second False" in policy.stdout
    assert "freed left" not in policy.stdout
    assert "handler registered before ran" in policy.stdout
    assert "handler registered after ran" in policy.stdout


def test_the_command_line_ends_without_the_shutdown_collection():
    # The collector stays off through the command (--help collects nothing itself), so only
    # the shutdown could free the cycle, as the test above shows it does without the policy.
    done = _python("""
        from pipeline.cli.app import main
        gc.disable()
        cycle("left")
        main(["--help"])
        """)
    assert done.returncode == 0, done.stderr
    assert "ingest" in done.stdout  # the help was printed
    assert "freed left" not in done.stdout
