"""`pipeline view` and `pipeline run` with and without mimalloc's part of pipeline/cli/memory.py.

    .venv/bin/python benchmarks/pages.py [--rounds 3] [--long]

Setup, once, in a temporary directory: ``pipeline simulate --preset paper`` (4250 s at 100 Hz)
and ``pipeline run`` of it, whose processed archive the view runs read. Each run is one
subprocess that calls :func:`pipeline.cli.app.main` as ``python -m pipeline`` does, in one of two
variants: "off" (the baseline) replaces ``prompt_purge`` in :mod:`pipeline.cli.app` with a function
that does nothing, so mimalloc keeps its own purge delay (1000 ms): the same code without the
policy; "on" is the command as shipped (purge delay 0). Each round runs both in an alternating
order (this host's speed drifts within minutes). ``--long`` adds one round of ``pipeline run``
of 8 h at 400 Hz (11.5 M samples, a 600 MB dump written here, as benchmarks/scale.py does).

Printed per run: wall time and peak resident set (``/usr/bin/time``, in MiB and in MB); then the
medians and the ratios off / on. Informational: the exit code is 0 whatever the numbers.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import (  # noqa: E402
    MB_PER_MIB,
    compile_package,
    machine_note,
    make_paper_dump,
    medians,
    rotations,
    run_args,
    run_with_peak,
)

#: The subprocess: the CLI's main with mimalloc's part of the page policy on or off.
DRIVER = """
import sys
policy, *argv = sys.argv[1:]
import pipeline.cli.app as cli
if policy == "off":
    cli.prompt_purge = lambda: False
cli.main(argv)
"""

VARIANTS = ("off", "on")


def one_run(argv: list[str], policy: str, peak_file: Path) -> dict[str, float]:
    """One subprocess of the CLI with ``argv``: wall [s] and peak resident set [MiB]."""
    compile_package()
    wall, peak_mib = run_with_peak([sys.executable, "-c", DRIVER, policy, *argv], peak_file)
    return {"wall_s": wall, "peak_mib": peak_mib}


def compare(label: str, argv: list[str], rounds: int, peak_file: Path) -> None:
    """Run both variants ``rounds`` times in alternating order; print runs, medians, ratios."""
    runs: dict[str, list[dict[str, float]]] = {v: [] for v in VARIANTS}
    for policy in rotations(VARIANTS, rounds):
        r = one_run(argv, policy, peak_file)
        runs[policy].append(r)
        print(f"  {label} {policy:3s} wall {r['wall_s']:6.2f} s  peak {r['peak_mib']:6.1f} "
              f"MiB = {r['peak_mib'] * MB_PER_MIB:6.1f} MB", flush=True)
    med = medians(runs)
    off, on = med["off"], med["on"]
    peaks = ", ".join(f"{p} {med[p]['peak_mib']:.1f} MiB = {med[p]['peak_mib'] * MB_PER_MIB:.1f} MB"
                      for p in VARIANTS)
    print(f"{label}: median wall off {off['wall_s']:.2f} s, on {on['wall_s']:.2f} s "
          f"(off / on {off['wall_s'] / on['wall_s']:.2f}x); peak {peaks} "
          f"(off / on {off['peak_mib'] / on['peak_mib']:.3f}x)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--long", action="store_true", help="add one round of 8 h at 400 Hz")
    args = ap.parse_args()
    print(f"machine: {machine_note()}")
    with tempfile.TemporaryDirectory(prefix="bench-pages-") as tmp:
        work = Path(tmp)
        dump = make_paper_dump(work)
        out = work / "out"
        run_argv = run_args(dump, out)
        peak_file = work / "peak.txt"
        one_run(run_argv, "on", peak_file)  # warm-up (numba cache); leaves the processed archive
        processed = out / "paper.processed.mcap"
        view_argv = ["view", str(processed), "--save", str(work / "view.rrd"), "--overwrite"]
        compare("paper view", view_argv, args.rounds, peak_file)
        compare("paper run ", run_argv, args.rounds, peak_file)
        if args.long:
            from benchmarks.scale import write_long_dump

            long_dump = work / "long.bin"
            write_long_dump(long_dump, 8 * 3600.0, 400.0)
            compare("8 h run   ", run_args(long_dump, work / "long-out"), 1, peak_file)


if __name__ == "__main__":
    main()
