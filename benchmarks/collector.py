"""`pipeline run` of the paper's record with and without pipeline/cli/collector.py's policy.

    .venv/bin/python benchmarks/collector.py [--rounds 3]

Setup, once, in a temporary directory: ``pipeline simulate --preset paper``. Each run is one
subprocess that calls :func:`pipeline.cli.app.main` with ``run DUMP -o DIR --session
sample_logs/test-stand.session.toml --quiet`` as ``python -m pipeline`` does, in one of three
variants: "off" (the baseline) replaces both calls of the policy (in :mod:`pipeline.cli.run`
and :mod:`pipeline.cli.app`) with functions that do nothing, so it is the same code without
it; "exit" keeps only ``skip_exit_collections``; "on" is the command as shipped. After one
warm-up run that fills the numba cache, each round runs the three in a rotated order (this
host's speed drifts within minutes).

Printed per run, from inside the subprocess: the time of the cycle collector during the run
(``gc.callbacks``), the time from the end of ``main`` to the end of the process (interpreter
shutdown, measured by this process) and the wall time; then the medians and their ratios
against the baseline (off / exit, off / on), and each run's peak resident set
(``/usr/bin/time``, where it exists).
Informational: the exit code is 0 whatever the numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import (  # noqa: E402
    compile_package,
    machine_note,
    make_paper_dump,
    medians,
    rotations,
    run_args,
    run_with_peak,
)

#: The subprocess: the CLI's main with the policy on or off; it writes, at the end of main,
#: the wall clock and the collector's time during the run to the file in argv[1].
DRIVER = """
import gc, json, sys, time
mark, policy, *argv = sys.argv[1:]
spent = [0.0]
started = []
def watch(phase, info):
    if phase == "start":
        started.append(time.perf_counter())
    else:
        spent[0] += time.perf_counter() - started.pop()
gc.callbacks.append(watch)
import pipeline.cli.app as cli
import pipeline.cli.run as run_cli
if policy in ("off", "exit"):
    run_cli.freeze_imports = lambda: False
if policy == "off":
    cli.skip_exit_collections = lambda: False
try:
    cli.main(argv)
except SystemExit as done:
    with open(mark, "w") as f:
        json.dump({"end_of_main": time.time(), "gc_s": spent[0]}, f)
    raise SystemExit(done.code)
"""


def one_run(dump: Path, outdir: Path, policy: str, mark: Path) -> dict[str, float]:
    """One `pipeline run` subprocess: wall [s], collector during the run [s], shutdown [s],
    peak resident set [MiB]."""
    compile_package()
    wall, peak_mib = run_with_peak(
        [sys.executable, "-c", DRIVER, str(mark), policy, *run_args(dump, outdir)],
        mark.with_suffix(".peak"))
    ended = time.time()
    inside = json.loads(mark.read_text())
    return {"wall_s": wall, "gc_s": inside["gc_s"], "exit_s": ended - inside["end_of_main"],
            "peak_mib": peak_mib}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    print(f"machine: {machine_note()}")
    variants = ["off", "exit", "on"]
    runs: dict[str, list[dict[str, float]]] = {v: [] for v in variants}
    with tempfile.TemporaryDirectory(prefix="bench-collector-") as tmp:
        work = Path(tmp)
        dump = make_paper_dump(work)
        mark = work / "mark.json"
        one_run(dump, work / "out", "on", mark)  # warm-up: numba cache
        for policy in rotations(variants, args.rounds):
            r = one_run(dump, work / "out", policy, mark)
            runs[policy].append(r)
            print(f"  {policy:4s} wall {r['wall_s']:5.2f} s  collector during the run "
                  f"{r['gc_s']:5.3f} s  shutdown {r['exit_s']:5.3f} s", flush=True)
    med = medians(runs)
    for key, label in (("gc_s", "collector during the run"), ("exit_s", "shutdown"),
                       ("wall_s", "pipeline run")):
        off, ex, on = (med[v][key] for v in variants)
        print(f"{label:26s} median off {off:6.3f} s, exit {ex:6.3f} s, on {on:6.3f} s: "
              f"off / exit {off / ex:5.2f}x, off / on {off / on:5.2f}x")
    print("peak resident set [MiB]: " + "; ".join(
        p + " " + ", ".join(f"{r['peak_mib']:.0f}" for r in rs) for p, rs in runs.items()))


if __name__ == "__main__":
    main()
