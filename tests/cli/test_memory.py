"""The command's memory-page policy (pipeline/cli/memory.py), each case in a fresh interpreter:
numpy's huge-page marking off and mimalloc's purge delay 0, unless the user chose; the
libraries themselves report the setting they run with."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

SWITCHES = ("NUMPY_MADVISE_HUGEPAGE", "MIMALLOC_PURGE_DELAY")


def _python(code: str, *args: str, **env: str) -> subprocess.CompletedProcess:
    """``python -c code args`` with neither switch in its environment, plus ``env``."""
    environ = {k: v for k, v in os.environ.items() if k not in SWITCHES}
    environ.update(env)
    return subprocess.run([sys.executable, "-c", code, *args], env=environ, capture_output=True,
                          text=True, check=True, timeout=120)


# After the policy, numpy's switch reports its previous state when set again; numpy imported
# after the start-up (the console script) or before it (main in a running interpreter).
AFTER = ("from pipeline.cli.memory import small_pages; small_pages(); import numpy as np; "
         "print(np._core.multiarray._set_madvise_hugepage(False))")
BEFORE = ("import numpy as np; from pipeline.cli.memory import small_pages; small_pages(); "
          "print(np._core.multiarray._set_madvise_hugepage(False))")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="numpy marks pages on Linux")
@pytest.mark.parametrize("probe", [AFTER, BEFORE])
@pytest.mark.parametrize(("env", "marked"), [(None, "False"), ("1", "True"), ("0", "False")])
def test_huge_page_marking_off_unless_the_user_set_numpys_switch(probe, env, marked) -> None:
    extra = {} if env is None else {"NUMPY_MADVISE_HUGEPAGE": env}
    assert _python(probe, **extra).stdout.strip() == marked


# Rerun's bindings and Arrow each carry a mimalloc; with MIMALLOC_VERBOSE each prints an option
# when it first reads it ("mimalloc: option 'purge_delay': 0" and "option 'purge_delay': 0").
# mimalloc reads the purge delay only when it has pages to purge: the probe sends a column of
# 200,000 scalars through Rerun to an .rrd file (pyarrow converts it) and flushes.
PURGE_PROBE = """
import os, sys, tempfile
if sys.argv[1] == "policy":
    from pipeline.cli.memory import prompt_purge
    print("set", prompt_purge(), flush=True)
import numpy as np
import rerun as rr
rec = rr.RecordingStream("pages-probe")
with tempfile.TemporaryDirectory() as tmp:
    rec.save(os.path.join(tmp, "probe.rrd"))
    t = np.arange(200_000, dtype=np.int64)
    rec.send_columns("s", indexes=[rr.TimeColumn("t", sequence=t)],
                     columns=rr.Scalars.columns(scalars=np.sin(t * 1e-3)))
    rec.flush()
"""


def _purge_delays_ms(policy: str, **env: str) -> list[int]:
    done = _python(PURGE_PROBE, policy, MIMALLOC_VERBOSE="1", **env)
    return [int(v) for v in re.findall(r"option 'purge_delay': (\d+)", done.stderr)]


@pytest.mark.parametrize(("policy", "env", "expected_ms"), [
    ("none", {}, None),                                    # mimalloc's own default
    ("policy", {}, 0),                                     # the policy's setting
    ("policy", {"MIMALLOC_PURGE_DELAY": "250"}, 250),      # the user's choice wins
])
def test_both_mimallocs_run_with_the_purge_delay_of_the_policy_or_the_users(
        policy, env, expected_ms) -> None:
    delays = _purge_delays_ms(policy, **env)
    assert len(delays) == 2  # Rerun's and Arrow's, each reporting what it runs with
    if expected_ms is None:
        assert all(d > 0 for d in delays)  # keeps freed pages a while (1000 ms in mimalloc 3)
    else:
        assert delays == [expected_ms, expected_ms]


def test_start_up_sets_both_switches_without_importing_numpy_or_rerun() -> None:
    # --help and usage mistakes stay fast; the processes a command starts inherit the switches
    code = ("import os, sys; from pipeline.cli.app import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print('numpy' in sys.modules, 'rerun' in sys.modules, "
            "os.environ['NUMPY_MADVISE_HUGEPAGE'], os.environ['MIMALLOC_PURGE_DELAY'])")
    assert _python(code).stdout.split()[-4:] == ["False", "False", "0", "0"]
