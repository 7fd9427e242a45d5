"""The command line's memory policy: numpy's huge-page marking off unless the user chose."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

# After the CLI's start-up, numpy's switch reports its previous state when set again; numpy
# imported after the start-up (the console script) or before it (main in a running interpreter).
AFTER = ("from pipeline.cli import _small_pages; _small_pages(); import numpy as np; "
         "print(np._core.multiarray._set_madvise_hugepage(False))")
BEFORE = ("import numpy as np; from pipeline.cli import _small_pages; _small_pages(); "
          "print(np._core.multiarray._set_madvise_hugepage(False))")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="numpy marks pages on Linux")
@pytest.mark.parametrize("probe", [AFTER, BEFORE])
@pytest.mark.parametrize(("env", "marked"), [(None, "False"), ("1", "True"), ("0", "False")])
def test_huge_page_marking_off_unless_the_user_set_numpys_switch(probe, env, marked) -> None:
    environ = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    if env is not None:
        environ["NUMPY_MADVISE_HUGEPAGE"] = env
    out = subprocess.run([sys.executable, "-c", probe], env=environ, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == marked


def test_start_up_does_not_import_numpy() -> None:
    # --help and usage mistakes stay fast: the switch is numpy's environment variable
    code = ("import sys; from pipeline.cli import _small_pages; _small_pages(); "
            "import os; print('numpy' in sys.modules, os.environ['NUMPY_MADVISE_HUGEPAGE'])")
    environ = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    out = subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True,
                         text=True, check=True)
    assert out.stdout.split() == ["False", "0"]
