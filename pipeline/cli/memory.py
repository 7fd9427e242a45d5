"""The memory-page policy of a ``pipeline`` command's process: what two allocators ask of the
kernel, set once at start-up by :func:`pipeline.cli.app.main` through their own environment
switches.

Each switch is left alone when the user has set it (either way), is read by its library when
that library loads, and is inherited by the processes a command starts (``batch``'s workers).
Pages are the kernel's affair: the outputs are the same either way.

- :func:`small_pages`: numpy's ``NUMPY_MADVISE_HUGEPAGE`` off. numpy marks every array of 4 MiB
  or more ``madvise(MADV_HUGEPAGE)`` on Linux. Where the kernel's THP defrag setting is
  ``madvise`` (a common default, and this machine's), the first touch of such an array may stall
  in direct compaction once the page cache is full of the archives the pipeline streams through
  it (figures: benchmarks/README.md).
- :func:`prompt_purge`: mimalloc's ``MIMALLOC_PURGE_DELAY`` 0 ms. Rerun's bindings and Arrow
  each allocate through a mimalloc of their own, which by default keeps the pages it has freed
  resident for 1000 ms before it returns them to the kernel: longer than the view's sends last,
  so the pages they free stay in the resident set while they ask for more (``benchmarks/pages.py``;
  figures: benchmarks/README.md).
"""

from __future__ import annotations

import os
import sys

#: numpy's switch of its huge-page marking (read when numpy is imported).
NUMPY_HUGEPAGE_ENV = "NUMPY_MADVISE_HUGEPAGE"
#: mimalloc's delay [ms] before it returns freed pages to the kernel (read when it loads).
MIMALLOC_PURGE_DELAY_ENV = "MIMALLOC_PURGE_DELAY"


def _set_unless_chosen(name: str, value: str) -> bool:
    """Set the environment variable ``name`` to ``value`` unless it is set already (the user's
    choice, either way). Returns whether this call set it."""
    if name in os.environ:
        return False
    os.environ[name] = value
    return True


def small_pages() -> bool:
    """Stop numpy marking its large arrays for transparent huge pages, unless the user set
    ``NUMPY_MADVISE_HUGEPAGE`` either way. Start-up does not import numpy for it (``--help`` and
    mistakes stay fast); a numpy imported already (``main`` called in a running interpreter) is
    switched at run time. Returns whether this call set the switch."""
    if not _set_unless_chosen(NUMPY_HUGEPAGE_ENV, "0"):
        return False
    np = sys.modules.get("numpy")
    switch = getattr(getattr(getattr(np, "_core", None), "multiarray", None),
                     "_set_madvise_hugepage", None)
    if switch is not None:
        switch(False)
    return True


def prompt_purge() -> bool:
    """Have mimalloc (Rerun's bindings, Arrow) return freed pages to the kernel at once, unless
    the user set ``MIMALLOC_PURGE_DELAY``. Takes effect for a mimalloc that loads afterwards: a
    command imports Rerun and pyarrow only when it runs. Returns whether this call set it."""
    return _set_unless_chosen(MIMALLOC_PURGE_DELAY_ENV, "0")
