"""The multi-position calibration's peers, run here on their public data beside ours (issue 31
§3).

    .venv/bin/python benchmarks/multiposition_peers.py [--psins-root DIR] [--octave octave-cli]
        [--psins-json SAVED] [--imucal-data DIR] [--imu-tk-build DIR]
        [--only psins imucal imu_tk] [--json OUT]

- **PSINS** ``sysclbt`` (Octave, ``benchmarks/peers/psins_sysclbt.m``) on
  ``sample_logs/psins-sysclbt/imusysclbt.bin``, against the file's true errors (the defaults of
  PSINS's ``imuclbt.m``) and the issue's tolerance. Needs a PSINS checkout (``--psins-root`` or
  ``PSINS_ROOT``) and Octave with its signal package, or the driver's saved output
  (``--psins-json``). Ours on the samples the format engine reads.
- **imucal** ``FerrarisCalibration`` on ``example_ferraris_session.csv`` with its section list
  (``--imucal-data``: a folder holding both; default ``sample_logs/imucal-ferraris``, else
  ``IMUCAL_ROOT``/example_data of an imucal checkout). No truth: the unit is real. Ours on the
  same data, and the figures that explain the differences
  (:mod:`benchmarks.peers.imucal_compare`).
- **imu_tk** ``test_imu_calib`` (built by ``benchmarks/peers/imu_tk/CMakeLists.txt``;
  ``--imu-tk-build`` or ``IMU_TK_BUILD``) on ``sample_logs/imu_tk-xsens``. No truth either.
  Ours on the same counts, given physical units by a closed-form first step
  (:mod:`benchmarks.peers.imu_tk_units`), in imu_tk's relative form.

Every result is put in the issue's convention (gyro ``dw_i = b_i + sum_j B_ij w_j``,
accelerometer ``df_i = a_i + sum_j A_ij f_j``, row i column j; deg/h, pipeline micro-g
(1e-6 x 9.80665 m/s^2), ppm) under the keys of the ``error_model`` record
(``gyro_bias_x_dph``, ``gyro_matrix_xy_ppm``, ``accel_bias_x_ug``, ``accel_matrix_xy_ppm``), and
in PSINS's gauge (the accelerometer triad defines the body: ``A_xy = A_xz = A_yz = 0``) so that
the peers line up. A peer whose tool is missing is skipped with the reason (ours still runs).
Every table is printed as Markdown, the README's tables are this output. Not a test: nothing is
asserted. Figures: ``benchmarks/README.md``, *Peers of the multi-position calibration*.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import ROOT  # noqa: E402
from pipeline.core.model import ImuRecord  # noqa: E402
from pipeline.core.units import (  # noqa: E402
    ARCSEC_PER_RAD,
    DEG_PER_RAD,
    DPH_PER_RADPS,
    RAD_PER_DEG,
    STANDARD_GRAVITY_MPS2,
    UG_PER_MPS2,
)
from pipeline.core.vocabulary import STATUS_ALL_VALID  # noqa: E402
from pipeline.nav import multiposition as mp  # noqa: E402

if TYPE_CHECKING:
    from benchmarks.peers.imucal_compare import Ferraris

PEERS = ROOT / "benchmarks" / "peers"
PSINS_RECORD = ROOT / "sample_logs" / "psins-sysclbt" / "imusysclbt.bin"
PSINS_FORMAT = ROOT / "sample_logs" / "psins-sysclbt" / "imusysclbt.format.toml"
IMUCAL_SHIPPED = ROOT / "sample_logs" / "imucal-ferraris"
IMUCAL_CSV = "example_ferraris_session.csv"
IMUCAL_SECTIONS = "example_ferraris_session_list.json"
IMU_TK_DATA = ROOT / "sample_logs" / "imu_tk-xsens"

AXES = "xyz"
PPM_PER_RATIO = 1e6
PPM_PER_ARCSEC = PPM_PER_RATIO / ARCSEC_PER_RAD  # a small angle of 1 arcsec, 4.8481 ppm
PSINS_G0_MPS2 = 9.7803267715  # PSINS's glv.g0: its micro-g is 1e-6 of this
PSINS_LAT_DEG = 34.0  # demos/test_system_calibration_19pos.m: posset(34,0,0)
PSINS_PERIOD_S = 0.01
IMUCAL_RATE_HZ = 102.4  # imucal's examples/basic_ferraris.py
IMU_TK_ZERO_COUNT = 32768.0  # 16-bit counts; test_imu_calib's initial accelerometer bias


@dataclass(frozen=True)
class ErrorModel:
    """The 24 coefficients in the issue's convention: biases and matrices, row i column j.

    Attributes:
        gyro_bias_dph: (3,) b, deg/h.
        gyro_matrix_ppm: (3, 3) B, ppm (off-diagonals small angles in micro-rad).
        accel_bias_ug: (3,) a, pipeline micro-g.
        accel_matrix_ppm: (3, 3) A, ppm.
    """

    gyro_bias_dph: np.ndarray
    gyro_matrix_ppm: np.ndarray
    accel_bias_ug: np.ndarray
    accel_matrix_ppm: np.ndarray

    def keys(self) -> dict[str, float]:
        """The ``error_model`` record's keys and values."""
        out: dict[str, float] = {}
        for name, bias, matrix, unit in (
                ("gyro", self.gyro_bias_dph, self.gyro_matrix_ppm, "dph"),
                ("accel", self.accel_bias_ug, self.accel_matrix_ppm, "ug")):
            out |= {f"{name}_bias_{AXES[i]}_{unit}": float(bias[i]) for i in range(3)}
            out |= {f"{name}_matrix_{AXES[i]}{AXES[j]}_ppm": float(matrix[i, j])
                    for i in range(3) for j in range(3)}
        return out

    def in_accel_gauge(self) -> ErrorModel:
        """The same unit with the body frame turned onto the accelerometer triad (PSINS's gauge).

        ``I + A = L Q`` (L lower triangular with a positive diagonal, Q a rotation: an LQ
        decomposition). In body axes ``Q`` times the case axes the accelerometers read ``L f``
        and the gyros ``(I + B) Q^T w``; the biases are the sensors' own and do not change.
        """
        m_a = np.eye(3) + self.accel_matrix_ppm / PPM_PER_RATIO
        m_g = np.eye(3) + self.gyro_matrix_ppm / PPM_PER_RATIO
        q_t, r = np.linalg.qr(m_a.T)  # m_a^T = q_t r, so m_a = r^T q_t^T
        signs = np.sign(np.diag(r))
        lower, q = (r.T * signs), (q_t * signs).T
        return ErrorModel(self.gyro_bias_dph, (m_g @ q.T - np.eye(3)) * PPM_PER_RATIO,
                          self.accel_bias_ug, (lower - np.eye(3)) * PPM_PER_RATIO)


@dataclass(frozen=True)
class PeerResult:
    """What one peer tool recovered, in the issue's convention, and what it cost.

    Attributes:
        tool: the peer's name and call.
        model: the 24 coefficients (in the peer's own gauge).
        extra: terms outside the 24-coefficient model, by name with unit.
        wall_s: wall seconds of the calibration (for Octave: of the sysclbt call).
        cpu_s: CPU seconds of the same.
        notes: what the reader needs to read the figures.
    """

    tool: str
    model: ErrorModel
    extra: dict[str, float] = field(default_factory=dict)
    wall_s: float = float("nan")
    cpu_s: float = float("nan")
    notes: tuple[str, ...] = ()


def psins_truth() -> ErrorModel:
    """The true errors of imusysclbt.bin: imuclbt.m's default ``clbt`` applied as an error.

    Raw gyro = ``Kg w - eb``, raw accelerometer = ``Ka f - db`` (+ the quadratic, lever-arm and
    timing terms of :func:`psins_truth_extra`), so ``B = Kg - I``, ``b = -eb``, ``A = Ka - I``,
    ``a = -db`` (sample_logs/psins-sysclbt/README.md). The file holds the defaults from before
    PSINS 2024.08.09 (``db`` = 10, 20, 30 micro-g, ``tGA`` = 1 ms), not the snapshot's (100,
    200, 300 and 5 ms): the static positions close only with those (tests/test_peer_records.py).
    """
    scale_ppm = np.diag([-10.0, -20.0, -30.0])
    gyro_arcsec = np.array([[0.0, 10.0, 20.0], [30.0, 0.0, 40.0], [50.0, 60.0, 0.0]])
    accel_arcsec = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [20.0, 30.0, 0.0]])
    psins_ug = PSINS_G0_MPS2 * 1e-6 * UG_PER_MPS2  # one PSINS micro-g in pipeline micro-g
    return ErrorModel(
        gyro_bias_dph=-np.array([0.1, 0.2, 0.3]),
        gyro_matrix_ppm=scale_ppm + gyro_arcsec * PPM_PER_ARCSEC,
        accel_bias_ug=-np.array([10.0, 20.0, 30.0]) * psins_ug,
        accel_matrix_ppm=scale_ppm + accel_arcsec * PPM_PER_ARCSEC,
    )


def psins_truth_extra() -> dict[str, float]:
    """imuclbt.m's terms outside the 24 coefficients, as errors of the raw output."""
    extra = {f"accel_quadratic_{a}_ugpg2": k for a, k in zip(AXES, (10.0, 20.0, 30.0), strict=True)}
    for name, arm in (("rx", (1.0, 2.0, 3.0)), ("ry", (4.0, 5.0, 6.0)), ("rz", (0.0, 0.0, 0.0))):
        extra |= {f"lever_{name}_{a}_cm": v for a, v in zip(AXES, arm, strict=True)}
    return extra | {"time_offset_ms": 1.0}


def tolerance(key: str, truth: float) -> float:
    """Issue 31 §3: 1 % of the true value, or 1 ppm, 1 arcsec, 0.005 deg/h, 5 ug if larger."""
    if key.endswith("_dph"):
        floor = 0.005
    elif key.endswith("_ug"):
        floor = 5.0
    elif key[-6] == key[-5]:  # a diagonal, gyro_matrix_xx_ppm: 1 ppm
        floor = 1.0
    else:
        floor = max(1.0, PPM_PER_ARCSEC)
    return max(0.01 * abs(truth), floor)


def read_psins_bin(path: Path) -> ImuRecord:
    """imusysclbt.bin with numpy: rows of 7 little-endian float32 (dtheta rad, dv m/s, t s)."""
    rows = np.fromfile(path, dtype="<f4").reshape(-1, 7).astype(np.float64)
    n = len(rows)
    return ImuRecord(time_s=rows[:, 6].copy(), dtheta_rad=rows[:, 0:3].copy(),
                     dv_mps=rows[:, 3:6].copy(), period_s=PSINS_PERIOD_S,
                     temperature_c=np.full(n, np.nan),
                     status=np.full(n, STATUS_ALL_VALID, dtype=np.uint16),
                     sequence=np.arange(n, dtype=np.int64))


def read_by_format(path: Path, spec_path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time_s, dtheta_rad, dv_mps) decoded with numpy from a format file's ``[binary]`` table
    (offsets, f32/f64, endianness, frame length), a check of the format file itself."""
    table = tomllib.loads(spec_path.read_text())["binary"]
    endian = {"little": "<", "big": ">"}[table["endian"]]
    raw = np.fromfile(path, dtype=np.uint8).reshape(-1, table["frame_bytes"])

    def field_values(entry: dict) -> np.ndarray:
        offsets = entry["offset"] if isinstance(entry["offset"], list) else [entry["offset"]]
        dtype = np.dtype(endian + {"f32": "f4", "f64": "f8"}[entry["type"]])
        return np.stack([raw[:, o:o + dtype.itemsize].copy().view(dtype)[:, 0]
                         for o in offsets], axis=1).astype(np.float64)

    return (field_values(table["time"])[:, 0], field_values(table["gyro"]),
            field_values(table["accel"]))


def engine_record() -> ImuRecord:
    """imusysclbt.bin through its format file and the binary format engine (the reader
    ``pipeline run --format-spec`` uses)."""
    from pipeline.ingest.binary import decode_frames
    from pipeline.ingest.formatspec import load_format_spec

    layout = load_format_spec(PSINS_FORMAT).layout
    return decode_frames(PSINS_RECORD.read_bytes(), name=PSINS_RECORD.name,
                         layout=layout).record


def check_format_engine(record: ImuRecord) -> str:
    """The format engine's samples of the PSINS file against the numpy reader's (one line):
    value for value, as decoded, and after ``pipeline ingest --format-spec`` to MCAP."""
    helptext = subprocess.run([sys.executable, "-m", "pipeline", "ingest", "--help"],
                              capture_output=True, text=True, cwd=ROOT).stdout
    if "--format-spec" not in helptext:
        return "format engine: not on this branch (no `ingest --format-spec`): not compared"
    from pipeline.archive.reader import read_imu_record

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "psins.mcap"
        run = subprocess.run([sys.executable, "-m", "pipeline", "ingest", str(PSINS_RECORD),
                              "--format-spec", str(PSINS_FORMAT), "-o", str(out), "--quiet",
                              "--latitude-deg", str(PSINS_LAT_DEG)],
                             capture_output=True, text=True, cwd=ROOT)
        if run.returncode != 0:
            return f"format engine: ingest failed: {run.stderr.strip().splitlines()[-1:]}"
        theirs, _session = read_imu_record(out)
    engine = engine_record()
    same = all(np.array_equal(getattr(engine, k), getattr(record, k))
               for k in ("time_s", "dtheta_rad", "dv_mps"))
    if theirs.dtheta_rad.shape != record.dtheta_rad.shape:
        return f"format engine: {len(theirs.dtheta_rad)} samples, numpy {len(record.dtheta_rad)}"
    d_theta = float(np.max(np.abs(theirs.dtheta_rad - record.dtheta_rad)))
    d_v = float(np.max(np.abs(theirs.dv_mps - record.dv_mps)))
    return (f"format engine vs numpy reader: {len(record.dtheta_rad)} samples, identical as "
            f"decoded: {same}; through the archive, largest difference {d_theta:.3g} rad, "
            f"{d_v:.3g} m/s")


def run_octave_json(octave: str, script: Path, *args: str) -> tuple[dict, float, float]:
    """Run an Octave driver; its JSON (last stdout line), wall and children's CPU seconds."""
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    run = subprocess.run([octave, "--norc", str(script), *args],
                         capture_output=True, text=True)
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if run.returncode != 0:
        raise RuntimeError(f"{script.name}: exit {run.returncode}: "
                           f"{run.stderr.strip().splitlines()[-3:]}")
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith("{")]
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    return json.loads(lines[-1]), wall, cpu


def psins_peer(psins_root: Path, octave: str) -> PeerResult:
    """PSINS's sysclbt on imusysclbt.bin, its compensation turned into the issue's convention.

    sysclbt returns the compensation ``w = Kg w_raw - eb``, ``f = Ka f_raw - db - Ka2 f^2 - fL -
    tGA w x f``; so ``w_raw = Kg^-1 (w + eb)``: ``B = Kg^-1 - I``, ``b = Kg^-1 eb``, and the same
    for ``A``, ``a``. Its quadratic, lever-arm and timing terms compensate the simulated errors,
    so the errors they stand for are their negatives.
    """
    out, wall, cpu = run_octave_json(octave, PEERS / "psins_sysclbt.m", str(psins_root),
                                     str(PSINS_RECORD), str(PSINS_LAT_DEG))
    return psins_result(out, f"whole Octave run {wall:.1f} s wall, {cpu:.1f} s CPU")


def psins_result(out: dict, run_note: str) -> PeerResult:
    """The driver's JSON (psins_sysclbt.m's last line) as a :class:`PeerResult`."""
    kg_inv = np.linalg.inv(np.array(out["Kg"]))
    ka_inv = np.linalg.inv(np.array(out["Ka"]))
    psins_ug = PSINS_G0_MPS2 * 1e-6 * UG_PER_MPS2
    model = ErrorModel(
        gyro_bias_dph=kg_inv @ np.array(out["eb_dph"]),
        gyro_matrix_ppm=(kg_inv - np.eye(3)) * PPM_PER_RATIO,
        accel_bias_ug=ka_inv @ np.array(out["db_ug_psins"]) * psins_ug,
        accel_matrix_ppm=(ka_inv - np.eye(3)) * PPM_PER_RATIO,
    )
    extra = {f"accel_quadratic_{a}_ugpg2": -v
             for a, v in zip(AXES, out["Ka2_ugpg2_psins"], strict=True)}
    for name in ("rx", "ry", "rz"):
        extra |= {f"lever_{name}_{a}_cm": -100.0 * v
                  for a, v in zip(AXES, out[f"{name}_m"], strict=True)}
    extra["time_offset_ms"] = -1000.0 * out["tGA_s"]
    notes = (f"Octave {out['octave_version']}; sysclbt call {out['wall_s']:.1f} s wall, "
             f"{out['cpu_s']:.1f} s CPU; {run_note}",)
    return PeerResult("PSINS sysclbt (Octave)", model, extra, out["wall_s"], out["cpu_s"], notes)



def _imucal_files(folder: Path | None) -> tuple[Path, Path] | None:
    candidates = [folder] if folder else [IMUCAL_SHIPPED]
    if folder is None and os.environ.get("IMUCAL_ROOT"):
        candidates.append(Path(os.environ["IMUCAL_ROOT"]) / "example_data")
    for c in candidates:
        if (c / IMUCAL_CSV).is_file() and (c / IMUCAL_SECTIONS).is_file():
            return c / IMUCAL_CSV, c / IMUCAL_SECTIONS
    return None


def imucal_peer(ferraris: Ferraris, wall: float, cpu: float) -> PeerResult:
    """imucal's FerrarisCalibration (:func:`benchmarks.peers.imucal_compare.run_imucal`) in the
    issue's convention: ``A = K_a R_a - I``, ``a = b_a``; ``B = K_g R_g - I``, ``b = b_g``;
    ``K_ga`` (a g-sensitivity of the gyros) is outside the 24 coefficients. Its frame is the one
    its six positions define (not a sensor's), so ``A`` is full."""
    eye = np.eye(3)
    model = ErrorModel(
        gyro_bias_dph=ferraris.gyro_bias_radps * DPH_PER_RADPS,
        gyro_matrix_ppm=(ferraris.gyro_matrix - eye) * PPM_PER_RATIO,
        accel_bias_ug=ferraris.accel_bias_mps2 * UG_PER_MPS2,
        accel_matrix_ppm=(ferraris.accel_matrix - eye) * PPM_PER_RATIO)
    k_ga = ferraris.g_sens * DPH_PER_RADPS * STANDARD_GRAVITY_MPS2  # deg/h per g
    extra = {f"gyro_gsens_{AXES[i]}{AXES[j]}_dphpg": float(k_ga[i, j])
             for i in range(3) for j in range(3)}
    notes = (f"6 static holds + 3 rotations from {IMUCAL_SECTIONS}, {IMUCAL_RATE_HZ} Hz",)
    return PeerResult("imucal FerrarisCalibration", model, extra, wall, cpu, notes)


def _read_calib(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """imu_tk's CalibratedTriad::save file: misalignment T (3x3), scale K (3x3), bias (3)."""
    values = np.array(path.read_text().split(), dtype=np.float64)
    return values[0:9].reshape(3, 3), values[9:18].reshape(3, 3), values[18:21]


def _counts_model(t: np.ndarray, k: np.ndarray, bias: np.ndarray,
                  si_per_unit: float) -> tuple[np.ndarray, np.ndarray, float]:
    """imu_tk's ``X' = T K (X - B)`` (X counts, X' SI) as ``raw = (I + M) x + m`` in counts
    scaled by the triad's mean nominal count (the mean of diag((T K)^-1)): (M in ppm, m in
    the unit ``si_per_unit`` converts SI to, that mean in counts per SI unit)."""
    counts_per_si = np.linalg.inv(t @ k)
    nominal = float(np.mean(np.diag(counts_per_si)))
    matrix_ppm = (counts_per_si / nominal - np.eye(3)) * PPM_PER_RATIO
    return matrix_ppm, (bias - IMU_TK_ZERO_COUNT) / nominal * si_per_unit, nominal


def imu_tk_peer(build: Path) -> PeerResult:
    """imu_tk's test_imu_calib, unchanged, on the shipped Xsens counts.

    The counts have no published scale; each triad is put in the issue's form relative to its
    own mean scale (so only the relative scale errors, the couplings and the biases from the
    16-bit zero 32768 are comparable). imu_tk's accelerometer gauge is upper triangular in
    ``T`` (``A_yx = A_zx = A_zy = 0`` in raw = (I + A) f): the triad's z axis is the body's.
    """
    app = build / "test_imu_calib"
    with tempfile.TemporaryDirectory() as tmp:
        cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        run = subprocess.run([str(app), str(IMU_TK_DATA / "xsens_acc.mat"),
                              str(IMU_TK_DATA / "xsens_gyro.mat")],
                             capture_output=True, text=True, cwd=tmp)
        wall = time.perf_counter() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if run.returncode != 0:
            raise RuntimeError(f"test_imu_calib: exit {run.returncode}")
        acc = _read_calib(Path(tmp) / "test_imu_acc.calib")
        gyro = _read_calib(Path(tmp) / "test_imu_gyro.calib")
    a_ppm, a_ug, a_nominal = _counts_model(*acc, si_per_unit=UG_PER_MPS2)
    g_ppm, g_dph, g_nominal = _counts_model(*gyro, si_per_unit=DPH_PER_RADPS)
    model = ErrorModel(g_dph, g_ppm, a_ug, a_ppm)
    extra = {"accel_nominal_count_per_mps2": a_nominal,
             "gyro_nominal_count_per_dps": g_nominal / DEG_PER_RAD}
    intervals = [ln for ln in run.stdout.splitlines() if "Better calibration" in ln]
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    return PeerResult("imu_tk test_imu_calib", model, extra, wall, cpu, tuple(intervals))


def our_error_model(record: ImuRecord, latitude_deg: float) -> dict[str, tuple[float, float]]:
    """Ours: ``pipeline.nav.multiposition`` on the record, the one call the benchmark makes.

    :func:`pipeline.nav.multiposition.calibrate_error_model` on the record's increments at
    the latitude (height 0), its keys as the ``error_model`` record writes them (each key and
    ``<key>_sigma``; a coefficient it does not observe is left out).
    """
    from pipeline.archive.metadata.error_model import ErrorModelRecord
    from pipeline.core.site import Site
    from pipeline.nav.multiposition import calibrate_error_model

    model = calibrate_error_model(record.dtheta_rad, record.dv_mps, record.period_s,
                                  Site(latitude_deg=latitude_deg, longitude_deg=0.0,
                                       height_m=0.0))
    rec = ErrorModelRecord.of_model(model).to_record()
    out = {}
    for k in psins_truth().keys():
        value, sigma = rec.get(k, ""), rec.get(f"{k}_sigma", "")
        if value and sigma:
            out[k] = (float(value), float(sigma))
    return out




def from_ours(model: mp.ErrorModel) -> tuple[ErrorModel, ErrorModel]:
    """Ours (``pipeline.nav.multiposition.ErrorModel``) as values and 1 sigma (not observable:
    NaN)."""
    return (ErrorModel(model.gyro_bias_dph, model.gyro_matrix_ppm, model.accel_bias_ug,
                       model.accel_matrix_ppm),
            ErrorModel(model.gyro_bias_sigma_dph, model.gyro_matrix_sigma_ppm,
                       model.accel_bias_sigma_ug, model.accel_matrix_sigma_ppm))


def markdown(headers: list[str], rows: list[list[str]]) -> None:
    """Print a Markdown table (the README's tables are this output)."""
    print("| " + " | ".join(headers) + " |")
    print("|" + "|".join("---" for _ in headers) + "|")
    for row in rows:
        print("| " + " | ".join(row) + " |")


def fmt(x: float, digits: int = 1) -> str:
    """A figure, or "n/o" (not observable, not given)."""
    return f"{x:.{digits}f}" if np.isfinite(x) else "n/o"


def _mark(value: float, truth: float, key: str) -> str:
    ok = abs(value - truth) <= tolerance(key, truth)
    return f"{value - truth:.4f}" + ("" if ok else " (out)")


def print_psins(peer: PeerResult | None, ours: dict[str, tuple[float, float]],
                ours_cpu_s: float) -> None:
    """coefficient x truth x PSINS x ours x sigma, each against the issue's tolerance."""
    truth = psins_truth().keys()
    theirs = peer.model.keys() if peer is not None else {}
    print(f"\n#### PSINS sysclbt and ours on imusysclbt.bin (ours: {ours_cpu_s:.1f} s CPU)")
    for note in peer.notes if peer is not None else ("PSINS skipped",):
        print(f"\n{note}")
    print()
    rows, inside_p, inside_o = [], 0, 0
    for key, t in truth.items():
        p = theirs.get(key, float("nan"))
        o, s = ours.get(key, (float("nan"), float("nan")))
        tol = tolerance(key, t)
        inside_p += abs(p - t) <= tol
        inside_o += abs(o - t) <= tol
        rows.append([f"`{key}`", f"{t:.4f}", fmt(p, 4) if peer else "-",
                     _mark(p, t, key) if peer else "-",
                     fmt(o, 4), fmt(s, 4), _mark(o, t, key), f"{tol:.3f}"])
    markdown(["coefficient", "truth", "PSINS", "PSINS - truth", "ours", "ours 1σ",
              "ours - truth", "tolerance"], rows)
    print(f"\nWithin the issue's tolerance: PSINS {inside_p if peer else '-'}/{len(truth)}, "
          f"ours {inside_o}/{len(truth)}.")
    if peer is not None:
        print()
        extra_truth = psins_truth_extra()
        markdown(["term outside the model (as an error)", "truth", "PSINS"],
                 [[f"`{k}`", f"{extra_truth.get(k, float('nan')):.2f}", f"{v:.3f}"]
                  for k, v in peer.extra.items()])


def _run_peer(name: str, make: Callable[[], PeerResult | str]) -> PeerResult | None:
    try:
        result = make()
    except (RuntimeError, OSError, ImportError, KeyError, ValueError) as exc:
        print(f"\n{name}: failed: {exc}")
        return None
    if isinstance(result, str):
        print(f"\n{name}: skipped: {result}")
        return None
    return result


def psins_section(args: argparse.Namespace, results: dict[str, dict]) -> None:
    """PSINS's record: the readers checked, PSINS (run or read back) and ours."""
    record = read_psins_bin(PSINS_RECORD)
    t_f, g_f, a_f = read_by_format(PSINS_RECORD, PSINS_FORMAT)
    same = (np.array_equal(t_f, record.time_s) and np.array_equal(g_f, record.dtheta_rad)
            and np.array_equal(a_f, record.dv_mps))
    print(f"imusysclbt.bin: {len(record.time_s)} samples; format file decodes the same "
          f"values as np.fromfile: {same}")
    print(check_format_engine(record))

    def make_psins() -> PeerResult | str:
        if args.psins_json is not None:
            lines = [ln for ln in args.psins_json.read_text().splitlines()
                     if ln.startswith("{")]
            return psins_result(json.loads(lines[-1]), f"read from {args.psins_json.name}")
        if args.psins_root is None:
            return "no PSINS checkout (--psins-root or PSINS_ROOT)"
        if shutil.which(args.octave) is None:
            return f"{args.octave} not found (Octave with octave-signal)"
        return psins_peer(args.psins_root, args.octave)

    peer = _run_peer("PSINS", make_psins)
    cpu0 = time.process_time()
    ours = our_error_model(engine_record(), PSINS_LAT_DEG)
    print_psins(peer, ours, time.process_time() - cpu0)
    results["psins"] = {"ours": ours, **(_as_json(peer, psins_truth()) if peer else {})}


def coefficient_table(columns: dict[str, ErrorModel]) -> None:
    """coefficient x each column's model (key order of the ``error_model`` record)."""
    keyed = {name: m.keys() for name, m in columns.items()}
    keys = next(iter(keyed.values())).keys()
    markdown(["coefficient", *columns], [[f"`{k}`", *(fmt(v[k]) for v in keyed.values())]
                                         for k in keys])


def _ours_line(name: str, model: mp.ErrorModel, cpu_s: float,
               returned_chi2: float | None = None) -> str:
    seq = model.sequence
    at = f" ({returned_chi2:.1f} at the returned model)" if returned_chi2 is not None else ""
    return (f"{name}: {len(seq.static)} static positions, {len(seq.rotations)} rotations, "
            f"chi2/dof {model.chi2_per_dof:.1f}{at}, {model.passes} passes of at most "
            f"{mp.MAX_PASSES}" + (f", {cpu_s:.1f} s CPU" if cpu_s else ""))


def imucal_section(folder: Path | None, results: dict[str, dict]) -> None:
    """imucal's session: imucal's FerrarisCalibration and ours, and what explains the
    differences (:mod:`benchmarks.peers.imucal_compare`)."""
    from benchmarks.peers import imucal_compare as ic

    files = _imucal_files(folder)
    if files is None:
        print(f"\nimucal: skipped: no {IMUCAL_CSV} with {IMUCAL_SECTIONS} (--imucal-data, "
              "sample_logs/imucal-ferraris or IMUCAL_ROOT)")
        return
    session = ic.read_session(*files)
    print(f"\n#### imucal FerrarisCalibration and ours on {IMUCAL_CSV}\n")
    cpu0 = time.process_time()
    mine = ic.ours(session)
    cpu_ours = time.process_time() - cpu0
    print(_ours_line("ours", mine, cpu_ours, ic.returned_chi2_per_dof(session, mine)))
    try:
        ferraris, wall, cpu = ic.run_imucal(*files)
    except ImportError as exc:
        print(f"\nimucal: skipped: {exc}; ours alone\n")
        coefficient_table({"ours": from_ours(mine)[0], "ours 1σ": from_ours(mine)[1]})
        return
    peer = imucal_peer(ferraris, wall, cpu)
    print(f"imucal: {wall:.2f} s wall, {cpu:.2f} s CPU; {peer.notes[0]}")
    rate_ng = ferraris.rate_without_g_sens(session)
    no_gsens = ic.ours(session, rate_ng)
    print(_ours_line("ours, imucal's K_ga removed from the gyros first", no_gsens, 0.0,
                     ic.returned_chi2_per_dof(session, no_gsens, rate_ng)))
    on_holds = ic.ours(session, sequence=ic.holds_sequence(session))
    print(_ours_line("ours, imucal's six holds as the sequence", on_holds, 0.0,
                     ic.returned_chi2_per_dof(session, on_holds)))
    print("ours' static positions (s): " + ", ".join(
        f"{iv.start_s:.1f}-{iv.end_s:.1f}" for iv in mine.sequence.static))
    print("imucal's sections (s): " + ", ".join(
        f"{k} {s * session.period_s:.1f}-{e * session.period_s:.1f}"
        for k, (s, e) in session.sections.items()))
    print("\nAll in the accelerometer gauge but the first column:\n")
    coefficient_table({"imucal, own frame": peer.model,
                       "imucal": peer.model.in_accel_gauge(),
                       "ours": from_ours(mine)[0], "ours 1σ": from_ours(mine)[1],
                       "ours, K_ga removed": from_ours(no_gsens)[0],
                       "ours, imucal's holds": from_ours(on_holds)[0],
                       "1σ": from_ours(on_holds)[1]})
    _imucal_explained(ic, session, ferraris, mine, no_gsens, rate_ng)
    results["imucal"] = {**_as_json(peer, None), "ours": from_ours(mine)[0].keys(),
                         "ours_sigma": from_ours(mine)[1].keys(),
                         "ours_chi2_per_dof": mine.chi2_per_dof,
                         "ours_no_gsens": from_ours(no_gsens)[0].keys(),
                         "ours_on_holds": from_ours(on_holds)[0].keys()}


def _imucal_explained(ic: Any, session: Any, ferraris: Any, mine: mp.ErrorModel,
                      no_gsens: mp.ErrorModel, rate_ng: np.ndarray) -> None:
    """The tables that explain the differences (README, imucal)."""
    gs = ic.g_sensitivity(session, ferraris)
    print(f"\nimucal's K_ga (deg/h per g; row gyro, column the axis held up and down), the "
          f"Earth rate's vertical part {gs.earth_dphpg:.2f} (diagonal; off it up to "
          f"±{gs.earth_horizontal_dphpg:.2f}), and the 1 sigma of each entry:\n")
    markdown(["entry", "imucal K_ga", "K_ga - Earth (diagonal)", "1σ white", "1σ 1-s means"],
             [[f"`{AXES[i]}{AXES[j]}`", f"{gs.imucal[i, j]:.2f}",
               f"{gs.imucal[i, j] - gs.earth_dphpg:.2f}" if i == j else "",
               f"{gs.white_sigma[i, j]:.2f}", f"{gs.block_sigma[i, j]:.2f}"]
              for i in range(3) for j in range(3)])
    print("\nimucal's holds: how still they are\n")
    markdown(["hold", "length (s)", "tilt, first to last second (deg)",
              "gyro-integrated turn (deg)", "force sd (m/s²)"],
             [[h.name, f"{h.length_s:.2f}", f"{h.tilt_deg:.3f}", f"{h.gyro_turn_deg:.3f}",
               f"{h.force_sd_mps2:.3f}"] for h in ic.hold_stillness(session, ferraris)])
    print("\nimucal's turns: the summed compensated rate (deg, body x y z) under imucal's "
          "model (its W_s column, 360 deg long by construction) and ours, ours' integrated "
          "rotation net of one whole turn, and the tilt from the second before to the second "
          "after\n")
    markdown(["turn", "imucal (x, y, z)", "ours (x, y, z)", "ours: |turn| - 360", "tilt (deg)"],
             [[t.name, ", ".join(f"{v:.2f}" for v in t.imucal_sum_deg),
               ", ".join(f"{v:.2f}" for v in t.ours_sum_deg),
               f"{float(np.linalg.norm(t.ours_sum_deg)) - 360.0:.2f}", f"{t.tilt_deg:.3f}"]
              for t in ic.turn_angles(session, ferraris, mine)])
    seq = mine.sequence
    cases = [("ours", ic.ours_theta(mine), None),
             ("imucal (its K_ga removed from the data)", ferraris.theta(), rate_ng),
             ("imucal without its K_ga", ferraris.theta(), None),
             ("ours fitted with K_ga removed", ic.ours_theta(no_gsens), rate_ng)]
    print(f"\nEach model on ours' {len(seq.static)} positions and {len(seq.rotations)} "
          "rotations, only the attitudes fitted (the fit's whitened residuals; chi2 per "
          "measurement) and each rotation's misclosure (deg):\n")
    rows = []
    for name, theta, rate in cases:
        r = ic.residuals_under(session, theta, seq, rate)
        rows.append([name, f"{r.chi2_per_measurement:.1f}", f"{r.force_rms_ug:.0f}",
                     f"{r.rate_rms_dph:.1f}", ", ".join(f"{v:.3f}" for v in r.rotation_deg)])
    rows.append(["1σ of the rotation (white noise)", "", "", "", ", ".join(
        f"{v:.3f}" for v in ic.rotation_sigma_deg(session, seq))])
    rows.append(["spread of the integration (rectangles vs trapezoids)", "", "", "", ", ".join(
        f"{v:.3f}" for v in ic.integration_spread_deg(session, ferraris, seq))])
    markdown(["model", "chi2", "force RMS (µg)", "rate RMS (deg/h)",
              "rotations (deg): " + ", ".join(f"{a:.0f}" for a in seq.angle_deg)], rows)
    peaks = [float(np.max(np.abs(session.rate_radps[r.first:r.end]))) / RAD_PER_DEG
             for r in seq.rotations]
    print("\nlargest rate in each rotation (deg/s): " + ", ".join(f"{v:.0f}" for v in peaks))
    print("\n|compensated mean force| - g at imucal's holds (µg):\n")
    ours_m, ours_a = ic.ours_accel(mine)
    imu_n = ic.norm_residuals_ug(session, ferraris.accel_matrix, ferraris.accel_bias_mps2)
    our_n = ic.norm_residuals_ug(session, ours_m, ours_a)
    markdown(["model", *ic.HOLDS, "RMS"],
             [[name, *(f"{v:.0f}" for v in n), f"{float(np.sqrt(np.mean(n**2))):.0f}"]
              for name, n in (("imucal", imu_n), ("ours", our_n))])


def imu_tk_section(build: Path | None, results: dict[str, dict]) -> None:
    """imu_tk's Xsens record: imu_tk's test_imu_calib and ours in physical units
    (:mod:`benchmarks.peers.imu_tk_units`), both in imu_tk's relative form."""
    from benchmarks.peers import imu_tk_units as tk
    from benchmarks.peers import imucal_compare as ic

    print("\n#### imu_tk test_imu_calib and ours on xsens_acc.mat / xsens_gyro.mat\n")
    x = tk.read_xsens(IMU_TK_DATA)
    cpu0 = time.process_time()
    scale, _seq = tk.count_scale(x)
    cpu_step = time.process_time() - cpu0
    print(f"physical units, the closed-form step ({cpu_step:.1f} s CPU; {scale.positions} "
          f"positions, {scale.turns} turns): accelerometer zero "
          + ", ".join(f"{v:.1f}" for v in scale.accel_zero_count)
          + f" counts, {scale.accel_count_per_mps2:.3f} counts per m/s² (|f|/g - 1 RMS "
          f"{scale.sphere_rms_ppm:.0f} ppm); gyro zero "
          + ", ".join(f"{v:.1f}" for v in scale.gyro_zero_count)
          + f" counts, {scale.gyro_count_per_radps / DEG_PER_RAD:.3f} counts per deg/s "
          f"(turn misclosure RMS {scale.turn_rms_deg:.3f} deg)")
    cpu0 = time.process_time()
    mine = tk.ours(x, scale)
    cpu_ours = time.process_time() - cpu0
    print(_ours_line("ours", mine, cpu_ours, ic.chi2_at_returned(
        *scale.increments(x), x.period_s, tk.SITE, mine)))
    gyro, accel = tk.relative_form(mine, scale)
    ours_rel = ErrorModel(gyro.bias, gyro.matrix_ppm, accel.bias, accel.matrix_ppm)

    def make() -> PeerResult | str:
        if build is None or not (build / "test_imu_calib").is_file():
            return "no test_imu_calib build (--imu-tk-build or IMU_TK_BUILD)"
        return imu_tk_peer(build)

    peer = _run_peer("imu_tk", make)
    columns: dict[str, ErrorModel] = {}
    if peer is not None:
        print(f"imu_tk: {peer.wall_s:.2f} s wall, {peer.cpu_s:.2f} s CPU; "
              + "; ".join(peer.notes))
        columns = {"imu_tk, own frame": peer.model, "imu_tk": peer.model.in_accel_gauge()}
    print("\nRelative form (each triad relative to its own mean scale, biases from the 16-bit "
          "zero), all in the accelerometer gauge but the first column:\n")
    coefficient_table(columns | {"ours": ours_rel.in_accel_gauge(),
                                 "ours 1σ (SI fit)": from_ours(mine)[1]})
    print("\nMean scale of each triad (counts per m/s², counts per deg/s):\n")
    rows = [["closed-form step", f"{scale.accel_count_per_mps2:.3f}",
             f"{scale.gyro_count_per_radps / DEG_PER_RAD:.3f}"],
            ["ours", f"{float(np.mean(accel.count_per_unit)):.3f}",
             f"{float(np.mean(gyro.count_per_unit)):.3f}"]]
    if peer is not None:
        rows.append(["imu_tk", f"{peer.extra['accel_nominal_count_per_mps2']:.3f}",
                     f"{peer.extra['gyro_nominal_count_per_dps']:.3f}"])
        at_our_g = (peer.extra["accel_nominal_count_per_mps2"] * tk.IMU_TK_G_MPS2
                    / scale.gravity_mps2)
        rows.append([f"imu_tk at our g ({scale.gravity_mps2:.5f} for its {tk.IMU_TK_G_MPS2})",
                     f"{at_our_g:.3f}", ""])
    markdown(["", "accelerometers", "gyros"], rows)
    results["imu_tk"] = {**(_as_json(peer, None) if peer else {}),
                         "ours_relative": ours_rel.in_accel_gauge().keys(),
                         "ours_sigma": from_ours(mine)[1].keys(),
                         "ours_chi2_per_dof": mine.chi2_per_dof,
                         "count_scale": {k: getattr(scale, k) for k in (
                             "accel_count_per_mps2", "gyro_count_per_radps", "positions",
                             "turns", "sphere_rms_ppm", "turn_rms_deg")}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--psins-root", type=Path, default=os.environ.get("PSINS_ROOT"))
    ap.add_argument("--octave", default="octave-cli")
    ap.add_argument("--psins-json", type=Path,
                    help="psins_sysclbt.m's output saved from an earlier run, used instead of "
                         "running Octave (sysclbt takes minutes)")
    ap.add_argument("--imucal-data", type=Path, default=None)
    ap.add_argument("--imu-tk-build", type=Path, default=os.environ.get("IMU_TK_BUILD"))
    ap.add_argument("--only", nargs="+", choices=("psins", "imucal", "imu_tk"),
                    default=("psins", "imucal", "imu_tk"))
    ap.add_argument("--json", type=Path, help="also write every figure to this JSON file")
    args = ap.parse_args()
    results: dict[str, dict] = {}
    if "psins" in args.only:
        psins_section(args, results)
    if "imucal" in args.only:
        imucal_section(args.imucal_data, results)
    if "imu_tk" in args.only:
        imu_tk_section(args.imu_tk_build, results)
    if args.json:
        tmp = args.json.with_name(args.json.name + ".tmp")
        tmp.write_text(json.dumps(results, indent=1, default=_jsonable))
        tmp.replace(args.json)


def _jsonable(x: object) -> object:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(type(x).__name__)


def _as_json(peer: PeerResult, truth: ErrorModel | None) -> dict:
    return {"tool": peer.tool, "own_gauge": peer.model.keys(),
            "accel_gauge": peer.model.in_accel_gauge().keys(),
            "truth": truth.keys() if truth is not None else None, "extra": peer.extra,
            "wall_s": peer.wall_s, "cpu_s": peer.cpu_s, "notes": list(peer.notes)}


if __name__ == "__main__":
    main()
