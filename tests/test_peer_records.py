"""The peers' shipped records (sample_logs/psins-sysclbt, sample_logs/imu_tk-xsens): bytes,
layout and, for PSINS's simulated record, its stated true errors.

PSINS's record is noise-free, so its true errors can be checked without PSINS: at rest the true
rate is the Earth's and the true specific force PSINS's normal gravity, both of known magnitude
whatever the attitude; removing the stated errors from each static position's mean must give
exactly these magnitudes, while the raw means (or the wrong biases) miss them by tens of micro-g.
"""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

import numpy as np
import pytest

from benchmarks.multiposition_peers import (
    IMU_TK_ZERO_COUNT as ZERO_COUNT,
)
from benchmarks.multiposition_peers import (
    PSINS_FORMAT,
    PSINS_G0_MPS2,
    PSINS_LAT_DEG,
    PSINS_RECORD,
    ErrorModel,
    psins_truth,
    read_by_format,
    read_psins_bin,
)
from pipeline.core.units import DPH_PER_RADPS, UG_PER_MPS2

ROOT = Path(__file__).resolve().parents[1]
IMU_TK = ROOT / "sample_logs" / "imu_tk-xsens"
PSINS_WIE_RADPS = 7.2921151467e-5  # PSINS glvf.m
PSINS_UG_MPS2 = 1e-6 * PSINS_G0_MPS2
STATIC_DPH = 20.0  # sysclbt's own static threshold
EDGE_SAMPLES = 100  # 1 s off each end of a static span: the turn's smoothed tail
# Ours beside imucal on its session (deg/h): imucal leaves the Earth rate in its gyro bias; its
# horizontal part, Omega cos(49.6 deg) = 9.75 deg/h, need not cancel over the six holds; plus
# 4 sigma of ours (2.2-2.5 deg/h a bias). Measured: 1-14 deg/h.
TOL_GYRO_DPH = 20.0
# (micro-g): imucal's half sum of an axis up and down is exact for an antiparallel pair; its
# pairs are 0.17-0.48 deg from that (imucal-calibrated means), which with cross-couplings of up
# to 5 % moves a half sum by up to g x 0.05 x 0.0083 / 2 = 200 micro-g; plus 3 sigma of ours
# (30-45 micro-g). Measured: 5-141 micro-g.
TOL_ACCEL_UG = 350.0
# Ours beside imu_tk's gyro bias on the Xsens counts (counts; 1 count = 43 deg/h): imu_tk's is
# the first 50 s, ours one bias for the whole record, and the unit's bias moves by up to
# DRIFT_COUNTS between the first 50 s and the later static poses (checked in the test: 3.8,
# 2.7, 0.1 counts in the first 200 s); plus 4 sigma of ours (0.3 count), the Earth rate's
# projection (0.35 count at most) and the turns' share in ours' bias, rounded up.
DRIFT_COUNTS = 5.0
TOL_GYRO_COUNTS = 8.0
# The test fits the Xsens record's first 200 s (50 s at rest, then 12 poses; the whole 512 s
# with 37 poses is the benchmark's): a few seconds, and imu_tk's bias still comes from it.
XSENS_HEAD_S = 200.0


def _psins_gravity_mps2(lat_deg: float) -> float:
    """PSINS's normal gravity at height 0 (base/base1/earth.m with glvf.m's constants)."""
    re_m, flat, g0 = 6378137.0, 1 / 298.257, PSINS_G0_MPS2
    m = re_m * PSINS_WIE_RADPS**2 / g0
    beta = 5 / 2 * m - flat - 17 / 14 * m * flat
    beta1 = (5 * m * flat - flat**2) / 8
    sl, cl = math.sin(math.radians(lat_deg)), math.cos(math.radians(lat_deg))
    return g0 * (1 + beta * sl**2 - beta1 * (2 * sl * cl) ** 2)


def _static_means(period_s: float = 0.01) -> list[tuple[np.ndarray, np.ndarray]]:
    record = read_psins_bin(PSINS_RECORD)
    w = record.dtheta_rad / period_s
    f = record.dv_mps / period_s
    static = np.linalg.norm(w, axis=1) * DPH_PER_RADPS < STATIC_DPH
    edges = np.flatnonzero(np.diff(static.astype(np.int8))) + 1
    bounds = np.r_[0, edges, len(static)]
    spans = [slice(s + EDGE_SAMPLES, e - EDGE_SAMPLES)
             for s, e in zip(bounds[:-1], bounds[1:], strict=True) if static[s]]
    return [(w[span].mean(0), f[span].mean(0)) for span in spans]


def _misclosure(model: ErrorModel, quadratic_ugpg2: np.ndarray) -> tuple[float, float]:
    """Largest | |true w| - Earth rate | (deg/h) and | |true f| - g | (PSINS micro-g) over the
    static positions, the errors ``model`` (and the quadratic term) removed from the means."""
    m_g = np.eye(3) + model.gyro_matrix_ppm * 1e-6
    m_a = np.eye(3) + model.accel_matrix_ppm * 1e-6
    b = model.gyro_bias_dph / DPH_PER_RADPS
    a = model.accel_bias_ug / UG_PER_MPS2
    k2 = quadratic_ugpg2 * PSINS_UG_MPS2 / PSINS_G0_MPS2**2  # per m/s^2
    g = _psins_gravity_mps2(PSINS_LAT_DEG)
    dw, df = 0.0, 0.0
    for w_raw, f_raw in _static_means():
        w = np.linalg.solve(m_g, w_raw - b)
        y = np.linalg.solve(m_a, f_raw - a)  # = f - k2 f^2
        f = y + k2 * y * y
        dw = max(dw, abs(np.linalg.norm(w) - PSINS_WIE_RADPS) * DPH_PER_RADPS)
        df = max(df, abs(np.linalg.norm(f) - g) / PSINS_UG_MPS2)
    return dw, df


def test_psins_record_is_the_shipped_file_byte_for_byte() -> None:
    readme = (PSINS_RECORD.parent / "README.md").read_text()
    quoted = re.search(r"sha256\s+`([0-9a-f]{64})`", readme).group(1)
    assert hashlib.sha256(PSINS_RECORD.read_bytes()).hexdigest() == quoted
    assert PSINS_RECORD.stat().st_size == 98_200 * 28


def test_psins_format_file_decodes_what_numpy_reads() -> None:
    record = read_psins_bin(PSINS_RECORD)
    time_s, dtheta, dv = read_by_format(PSINS_RECORD, PSINS_FORMAT)
    assert np.array_equal(time_s, record.time_s)
    assert np.array_equal(dtheta, record.dtheta_rad)
    assert np.array_equal(dv, record.dv_mps)
    # t is the end of each 10 ms sample: 0.02 ... 982.01 s, float32-rounded
    assert time_s[0] == pytest.approx(0.02, abs=1e-6)
    assert time_s[-1] == pytest.approx(982.01, abs=1e-4)
    assert np.median(np.diff(time_s)) == pytest.approx(0.01, abs=1e-4)


def test_psins_record_has_the_demos_19_positions() -> None:
    means = _static_means()
    assert len(means) == 19
    # the axis up per position (README's table): +X, +Z, -X, -Z, -X, +Z, +X, -Y, +Z, +Y, -Z,
    # +Y, +Z, -Y, -X, +Y, -X, -Y, +X
    up = "+X +Z -X -Z -X +Z +X -Y +Z +Y -Z +Y +Z -Y -X +Y -X -Y +X".split()
    for (_w, f), axis in zip(means, up, strict=True):
        k = "XYZ".index(axis[1])
        assert np.sign(f[k]) == (1 if axis[0] == "+" else -1)
        assert abs(f[k]) > 0.99 * np.linalg.norm(f)


def test_psins_truth_closes_every_static_position() -> None:
    """The stated errors remove the misclosure to float32 rounding; the errors left out at rest
    (the 1 ms time offset's w x f, 0.07 micro-g; lever arms, w^2 r ~ 1e-9 micro-g) are below the
    0.5 micro-g bound, float32's step in a mean of >= 1800 samples far below it. The raw means,
    and the snapshot's own defaults (biases 100, 200, 300 micro-g), miss by tens of micro-g."""
    truth = psins_truth()
    k2 = np.array([10.0, 20.0, 30.0])
    dw, df = _misclosure(truth, k2)
    assert dw < 1e-4  # deg/h; Earth rate 15.04 deg/h
    assert df < 0.5  # PSINS micro-g
    zero = ErrorModel(np.zeros(3), np.zeros((3, 3)), np.zeros(3), np.zeros((3, 3)))
    assert _misclosure(zero, np.zeros(3))[1] > 50.0
    snapshot = ErrorModel(truth.gyro_bias_dph, truth.gyro_matrix_ppm,
                          truth.accel_bias_ug * 10.0, truth.accel_matrix_ppm)
    assert _misclosure(snapshot, k2)[1] > 100.0


def test_imu_tk_xsens_files_are_text_counts_on_one_time_base() -> None:
    acc = np.loadtxt(IMU_TK / "xsens_acc.mat")
    gyro = np.loadtxt(IMU_TK / "xsens_gyro.mat")
    assert acc.shape == gyro.shape == (51_175, 4)
    assert np.array_equal(acc[:, 0], gyro[:, 0])
    assert np.median(np.diff(acc[:, 0])) == pytest.approx(0.01, abs=1e-4)
    for counts in (acc[:, 1:], gyro[:, 1:]):
        assert np.array_equal(counts, np.round(counts))
        assert counts.min() >= 0 and counts.max() <= 65535


def test_accel_gauge_undoes_a_common_rotation_of_both_triads() -> None:
    """The benchmark lines the peers up in PSINS's gauge: a unit whose case is turned by a small
    rotation (both triads together, 1-3 mrad) must come back to the same 24 coefficients
    within 1e-6 ppm (a 3x3 QR's round-off is ~1e-10 ppm); a model already in that gauge is
    unchanged."""
    truth = psins_truth()
    turn = _rotation([1e-3, -2e-3, 3e-3])
    m_g = np.eye(3) + truth.gyro_matrix_ppm * 1e-6
    m_a = np.eye(3) + truth.accel_matrix_ppm * 1e-6
    turned = ErrorModel(truth.gyro_bias_dph, (m_g @ turn - np.eye(3)) * 1e6,
                        truth.accel_bias_ug, (m_a @ turn - np.eye(3)) * 1e6)
    assert np.max(np.abs(turned.accel_matrix_ppm - truth.accel_matrix_ppm)) > 1000.0
    for model in (truth, turned):
        back = model.in_accel_gauge()
        assert np.allclose(back.accel_matrix_ppm, truth.accel_matrix_ppm, rtol=0, atol=1e-6)
        assert np.allclose(back.gyro_matrix_ppm, truth.gyro_matrix_ppm, rtol=0, atol=1e-6)
        assert np.array_equal(back.accel_bias_ug, truth.accel_bias_ug)


def _rotation(rotvec: list[float]) -> np.ndarray:
    """Rodrigues: the rotation matrix of a rotation vector (rad)."""
    v = np.asarray(rotvec)
    angle = float(np.linalg.norm(v))
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / angle
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def test_ours_on_imucals_session_gives_imucals_biases() -> None:
    """Ours and imucal's FerrarisCalibration on imucal's own session (a MEMS unit turned by
    hand), run here. Only the biases are compared, the one part both estimate from the same
    facts: the gyro biases are the holds' mean rates in both (imucal's plain mean over the six
    holds; ours fits them with the Earth rate of each position, which imucal leaves in: its
    horizontal part, up to 9.7 deg/h at 49.6 N, need not cancel over the holds), the
    accelerometer biases the centre of the six holds' mean forces (imucal's half sum of each axis
    up and down). The matrices are not compared: imucal takes every hold as exactly along an
    axis and every turn as exactly 360 deg, ours measures both (benchmarks/README.md, imucal).
    Ours does not converge on this record within its passes (the README says why); its biases
    move by under 6 deg/h and 200 micro-g between its last pass and a damped solution, inside
    the tolerances TOL_GYRO_DPH, TOL_ACCEL_UG above (why there)."""
    from benchmarks.peers import imucal_compare as ic

    folder = ROOT / "sample_logs" / "imucal-ferraris"
    csv = folder / "example_ferraris_session.csv"
    sections = folder / "example_ferraris_session_list.json"
    session = ic.read_session(csv, sections)
    theirs, _, _ = ic.run_imucal(csv, sections)
    ours = ic.ours(session)
    gyro_dph = theirs.gyro_bias_radps * DPH_PER_RADPS
    accel_ug = theirs.accel_bias_mps2 * UG_PER_MPS2
    assert np.all(np.abs(gyro_dph) > 200.0)  # a MEMS unit: the comparison is not of zeros
    assert np.max(np.abs(ours.gyro_bias_dph - gyro_dph)) < TOL_GYRO_DPH
    assert np.max(np.abs(ours.accel_bias_ug - accel_ug)) < TOL_ACCEL_UG
    # the 1 sigma is honest and of use: it covers the two tools' difference (3 sigma), and the
    # coloured terms it counts are no larger than the holds' own noise allows, so it stays
    # within 10x the white 1 sigma of a hold's mean (force sd 0.017 m/s^2 at 102.4 Hz over
    # ~5 s: ~76 micro-g); the residual's REML alone read 2.6 mg of bias instability into
    # what the model lacks and gave 1.1-1.5 mg
    assert np.all(np.abs(ours.accel_bias_ug - accel_ug) < 3.0 * ours.accel_bias_sigma_ug)
    assert np.all(ours.accel_bias_sigma_ug < 800.0), ours.accel_bias_sigma_ug


def test_ours_on_imu_tks_xsens_counts_gives_imu_tks_gyro_biases() -> None:
    """Ours on imu_tk's Xsens counts (their first XSENS_HEAD_S), given physical units by the
    closed-form step
    (benchmarks/peers/imu_tk_units.py). imu_tk's gyro bias is by its code the mean count of the
    first 50 s (calibration.cpp, calibrateAccGyro: dataMean over the initial interval; not
    refined unless asked), so it is computed here from the data, no build needed; ours fits the
    biases from all positions and turns. Compared in counts, free of any scale. Tolerance
    TOL_GYRO_COUNTS above. imu_tk's accelerometer biases come from its Ceres fit and need its
    build: the benchmark compares them."""
    from benchmarks.peers import imu_tk_units as tk

    x = tk.read_xsens(IMU_TK).head(XSENS_HEAD_S)
    scale, _ = tk.count_scale(x)
    ours = tk.ours(x, scale)
    first = x.time_s < x.time_s[0] + tk.INIT_STATIC_S
    theirs = x.gyro_counts[first].mean(axis=0)
    b = ours.compensation().gyro_bias_radps
    ours_counts = scale.gyro_zero_count + b * scale.gyro_count_per_radps
    drift = np.abs(scale.gyro_zero_count - theirs)  # the static poses' mean, less theirs
    assert np.max(drift) < DRIFT_COUNTS  # the tolerance's premise
    assert np.max(np.abs(scale.gyro_zero_count - ZERO_COUNT)) > 250.0  # biases, not zeros
    assert np.max(np.abs(ours_counts - theirs)) < TOL_GYRO_COUNTS
