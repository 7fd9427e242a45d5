"""The IEEE 952 fit on every real record the project ships: worst model / measured deviation.

    .venv/bin/python benchmarks/noise_real.py [--json OUT]

For each record of ``sample_logs/`` (psins-lasergyro, psins-insgpseo, px4-sample,
imucal-ferraris, imu_tk-xsens, psins-sysclbt), the noise stage's analysis of the still seconds
it finds (:func:`pipeline.noise.stage.analyse_input`, what ``pipeline noise`` runs), and per
sensor and axis, over the taus from 1 s to the longest supported: the model / measured Allan
deviation furthest from 1 and whether every such tau passes issue 29's test (within 25 % of
the measured deviation, or inside its 68 % band where that band is wider), with the terms the
fit used. A record the analysis refuses (no still span long enough, no noise) is printed with
its one-line reason. Table: ``benchmarks/README.md``. Exit code 0 (informational).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import ROOT  # noqa: E402
from pipeline.core.errors import PipelineError  # noqa: E402
from pipeline.ingest.rosbag import SourceOptions  # noqa: E402
from pipeline.ingest.stage import ingest  # noqa: E402
from pipeline.nav.noise import NoiseAnalysis  # noqa: E402
from pipeline.noise.stage import (  # noqa: E402
    Chunk,
    NoiseInput,
    analyse_input,
    archive_input,
)

LOGS = ROOT / "sample_logs"
#: The shortest tau of the test [s] and its 25 % tolerance (issue 29).
TAU_MIN_S = 1.0
TOLERANCE = 0.25
#: imu_tk-xsens: its 16-bit counts' zero and the gyro scale test_imu_calib starts from
#: (SOURCE.md); the accelerometer's scale is taken from gravity over the first 50 s, still.
XSENS_ZERO = 32768.0
XSENS_RADPS_PER_COUNT = 1.0 / 6258.0
XSENS_STILL_S = 50.0
XSENS_PERIOD_S = 0.01
GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class AxisResult:
    """One sensor axis: the worst model / measured ratio at tau >= 1 s (furthest from 1),
    whether every such tau passes, how many there were and the terms fitted."""

    sensor: str
    axis: str
    worst_ratio: float
    passes: bool
    n_taus: int
    terms: tuple[str, ...]
    tau_min_s: float


def axis_results(analysis: NoiseAnalysis) -> list[AxisResult]:
    """Issue 29's test on every sensor axis of ``analysis`` (module docstring)."""
    taus = np.asarray(analysis.allan.taus_s, float)
    sel = taus >= TAU_MIN_S
    out = []
    for sensor in ("gyro", "accel"):
        for i, axis in enumerate("xyz"):
            ax = analysis.axes(sensor)[i]
            adev, lo, hi = analysis.adev_band(sensor, i)
            model = np.sqrt(np.maximum(ax.model_avar(taus), 0.0))
            here = sel & np.isfinite(adev)  # an axis analysed attitude by attitude ends sooner
            ratio = model[here] / adev[here]
            ok = (np.abs(ratio - 1.0) <= TOLERANCE) | ((model[here] >= lo[here])
                                                       & (model[here] <= hi[here]))
            worst = float(ratio[np.argmax(np.abs(np.log(ratio)))]) if ratio.size else 1.0
            out.append(AxisResult(sensor, axis, worst, bool(ok.all()), int(here.sum()),
                                  ax.fit.terms, ax.fit.tau_min_s))
    return out


def _archive(path: Path, tmp: Path, format_spec: Path | None = None) -> NoiseInput:
    out = tmp / f"{path.stem}.mcap"
    ingest(path, out, source=SourceOptions(attach=False, format_spec=format_spec))
    return archive_input(out)


def xsens_input() -> NoiseInput:
    """imu_tk's Xsens counts (two text files, one time base) as increments: gyro counts at
    test_imu_calib's scale, accelerometer counts scaled so that the first 50 s read gravity."""
    acc = np.loadtxt(LOGS / "imu_tk-xsens" / "xsens_acc.mat")[:, 1:] - XSENS_ZERO
    gyro = np.loadtxt(LOGS / "imu_tk-xsens" / "xsens_gyro.mat")[:, 1:] - XSENS_ZERO
    still = int(XSENS_STILL_S / XSENS_PERIOD_S)
    accel_scale = GRAVITY_MPS2 / float(np.linalg.norm(acc[:still].mean(axis=0)))

    def chunks() -> Iterator[Chunk]:
        yield Chunk(gyro * XSENS_RADPS_PER_COUNT * XSENS_PERIOD_S,
                    acc * accel_scale * XSENS_PERIOD_S, np.arange(len(acc), dtype=np.int64),
                    XSENS_PERIOD_S)

    return NoiseInput(name="xsens_acc.mat + xsens_gyro.mat", topic="/imu/data", chunks=chunks)


def records(tmp: Path) -> list[tuple[str, NoiseInput]]:
    """(name, input) of every real record, as ``pipeline noise`` reads each."""
    return [
        ("psins-lasergyro", _archive(LOGS / "psins-lasergyro" / "lasergyro.imu", tmp)),
        ("psins-insgpseo", _archive(LOGS / "psins-insgpseo" / "insgpseo_tc.mat", tmp)),
        ("px4-sample", _archive(LOGS / "px4-sample" / "sample_log_small.ulg", tmp)),
        ("imucal-ferraris", _archive(
            LOGS / "imucal-ferraris" / "example_ferraris_session.csv", tmp,
            LOGS / "imucal-ferraris" / "example_ferraris_session.format.toml")),
        ("imu_tk-xsens", xsens_input()),
        ("psins-sysclbt", _archive(LOGS / "psins-sysclbt" / "imusysclbt.bin", tmp,
                                   LOGS / "psins-sysclbt" / "imusysclbt.format.toml")),
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None, help="also write the table as JSON")
    args = ap.parse_args()
    table: dict[str, object] = {}
    print(f"{'record':16s} {'sensor':6s} {'axis':4s} {'taus>=1s':>8s} {'worst m/m':>9s} "
          f"{'passes':>6s}  fitted from, terms")
    with tempfile.TemporaryDirectory() as tmp:
        for name, source in records(Path(tmp)):
            try:
                result = analyse_input(source)
            except PipelineError as exc:
                print(f"{name:16s} not analysed: {exc}")
                table[name] = str(exc)
                continue
            rows = axis_results(result.analysis)
            table[name] = {"span": result.span.summary(), "axes": [r.__dict__ for r in rows]}
            print(f"{name:16s} {result.span.summary()}")
            for r in rows:
                print(f"{'':16s} {r.sensor:6s} {r.axis:4s} {r.n_taus:8d} {r.worst_ratio:9.2f} "
                      f"{'yes' if r.passes else 'NO':>6s}  {r.tau_min_s:.3g} s, "
                      f"{','.join(r.terms)}")
    if args.json is not None:
        args.json.write_text(json.dumps(table, indent=1, default=list))
    return 0


if __name__ == "__main__":
    sys.exit(main())
