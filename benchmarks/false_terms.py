"""False terms: how often the noise fit takes an IEEE 952 Annex C term a record does not have.

    .venv/bin/python benchmarks/false_terms.py [--seeds 60]

The fit adds a sinusoid or a correlated (Markov) term only where its chi-square drop beats the
99 % quantile for its whole search (``pipeline/nav/noise_terms.py``: Bonferroni over the
octaves of periods or the correlation times, and the starts). On records of the five terms
alone each such term is a false one, and the share of axes that take one is the search's
false-alarm rate, which that level is meant to hold below 1 %. Three configurations, every
seed's six axes: SHORT and LONG of ``benchmarks/noise.py`` (600 s at 100 Hz, quantization and
white noise; 200,000 s at 1 Hz, bias instability and rate random walk) and a 50-s record of a
MEMS-grade unit (ARW 0.3 deg/sqrt(h), VRW 0.05 m/s/sqrt(h): the Xsens unit's longest pose).
Figures: ``benchmarks/README.md``. Exit code 0 (informational).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.noise import LONG, SHORT  # noqa: E402
from pipeline.nav.markov_terms import EXTRA_TERMS  # noqa: E402
from pipeline.nav.noise import analyse_noise  # noqa: E402
from pipeline.sim.config import SimConfig  # noqa: E402
from pipeline.sim.record import simulate_record  # noqa: E402

POSE_50S = SimConfig(duration_s=50.0, arw_dpsh=0.3, vrw_mpsh=0.05)
CONFIGS = {"SHORT": SHORT, "LONG": LONG, "50 s MEMS": POSE_50S}


def false_terms(base: SimConfig, n_seeds: int) -> dict[str, int]:
    """Axes analysed and, per extra term, the axes whose fit took it, over ``n_seeds``
    records of ``base`` (seeds 5000 on)."""
    counts = {"axes": 0, **{name: 0 for name in EXTRA_TERMS}}
    for seed in range(n_seeds):
        rec, _ = simulate_record(dataclasses.replace(base, seed=5000 + seed))
        an = analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s)
        for ax in (*an.gyro, *an.accel):
            counts["axes"] += 1
            for term in ax.markov:
                counts[term.name] += 1
    return counts


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=60, help="records per configuration")
    args = ap.parse_args()
    total = {"axes": 0, **{name: 0 for name in EXTRA_TERMS}}
    print(f"{'configuration':14s} {'axes':>5s} " + " ".join(f"{n:>12s}" for n in EXTRA_TERMS))
    for name, base in CONFIGS.items():
        counts = false_terms(base, args.seeds)
        for key, value in counts.items():
            total[key] += value
        print(f"{name:14s} {counts['axes']:5d} "
              + " ".join(f"{counts[n]:5d} ({100 * counts[n] / counts['axes']:3.1f} %)"
                         for n in EXTRA_TERMS), flush=True)
    print(f"{'all':14s} {total['axes']:5d} "
          + " ".join(f"{total[n]:5d} ({100 * total[n] / total['axes']:3.1f} %)"
                     for n in EXTRA_TERMS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
