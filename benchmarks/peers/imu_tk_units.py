"""Ours on imu_tk's Xsens counts: physical units first, then our fit, then imu_tk's relative
form (issue 31 §3; figures: benchmarks/README.md, *imu_tk*).

The record (``sample_logs/imu_tk-xsens``) holds raw 16-bit counts with no published scale, and
imu_tk's own start value for the gyros (6258 counts per rad/s) is 24 % from what it ends at. Our
fit works in SI and is linearised about small errors, so the counts get physical units first,
by a closed-form step that uses nothing of imu_tk's result (:func:`count_scale`):

* accelerometers: at every static position |f| = g, so the positions' mean counts lie on a
  sphere of radius g times the counts per m/s^2 about the zero counts: a linear least-squares
  sphere fit (``|c|^2 = 2 c . z + (r^2 - |z|^2)``) gives the zero (3 counts) and the scale;
* gyros: the zero is the static positions' mean counts; the scale is the one whose integrated
  rotation over each turn carries the gravity direction the accelerometers see before the turn
  onto the one after it (``u_(k+1) = R_k^T u_k``), the least squares over all turns, found on
  a grid of candidates integrated in one batched call of the fit's attitude kernel.

The static positions of this step are found by the fit's own detection on provisional units
(accelerometer zero 32768 and the first 50 s's norm as g; gyros at test_imu_calib's 6258 counts
per rad/s): the detection's thresholds are the record's own noise, which no scale changes.
The Earth's turn during a turn (a few seconds at 15 deg/h: 0.01 deg) is left out of this first
step; our fit then refines everything. The result goes back into counts and is put in the
relative form the benchmark uses for imu_tk: each triad relative to its own mean scale, biases
from the 16-bit zero (:func:`relative_form`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.core.site import Site
from pipeline.core.units import DPH_PER_RADPS, RATIO_PER_PPM, UG_PER_MPS2
from pipeline.nav import multiposition as mp
from pipeline.nav.earth import gravity_mps2
from pipeline.nav.sequence_detect import Sequence, detect_sequence

#: 16-bit counts: the zero test_imu_calib starts the accelerometer bias from.
ZERO_COUNT = 32768.0
#: test_imu_calib's start value for the gyro scale [counts per rad/s].
NOMINAL_GYRO_COUNT_PER_RADPS = 6258.0
#: test_imu_calib's gravity [m/s^2] and its initial static interval [s].
IMU_TK_G_MPS2 = 9.81744
INIT_STATIC_S = 50.0
#: Where the unit was recorded is not said; imu_tk's paper is from Padova (45.4 N, 12 m). Only
#: the Earth rate (15 deg/h; the unit's gyro biases are up to 13000 deg/h) and g depend on it,
#: and the relative form does not depend on g at all.
SITE = Site(latitude_deg=45.4, longitude_deg=11.9, height_m=12.0)
#: The gyro scale search: candidates from 0.5 to 1.5 times the nominal, then +-1 % of the best.
COARSE_SPAN, FINE_SPAN, CANDIDATES = 0.5, 0.01, 201


@dataclass(frozen=True)
class Xsens:
    """The record: sample times [s] (N,), accelerometer and gyro counts (N, 3), and the mean
    sample period [s] (the stamps step 9.0-10.4 ms; the fit takes one period)."""

    time_s: np.ndarray
    accel_counts: np.ndarray
    gyro_counts: np.ndarray
    period_s: float

    def head(self, seconds: float) -> Xsens:
        """The record's first ``seconds``."""
        n = int(np.searchsorted(self.time_s, self.time_s[0] + seconds))
        return Xsens(self.time_s[:n], self.accel_counts[:n], self.gyro_counts[:n],
                     self.period_s)


def read_xsens(folder: Path) -> Xsens:
    """``xsens_acc.mat`` and ``xsens_gyro.mat`` (text, ``t x y z`` per line)."""
    acc = np.loadtxt(folder / "xsens_acc.mat")
    gyro = np.loadtxt(folder / "xsens_gyro.mat")
    t = acc[:, 0]
    return Xsens(t, acc[:, 1:4], gyro[:, 1:4], float((t[-1] - t[0]) / (len(t) - 1)))


@dataclass(frozen=True)
class CountScale:
    """Counts to SI, one scale per triad: ``SI = (counts - zero) / count_per_unit``.

    Attributes:
        accel_zero_count, gyro_zero_count: (3,) counts.
        accel_count_per_mps2, gyro_count_per_radps: the scales.
        positions, turns: the static positions and turns the step used.
        sphere_rms_ppm: RMS of |f| / g - 1 over the positions after the sphere fit.
        turn_rms_deg: RMS misclosure of the gravity direction over the turns at the scale.
        gravity_mps2: g of the site.
    """

    accel_zero_count: np.ndarray
    accel_count_per_mps2: float
    gyro_zero_count: np.ndarray
    gyro_count_per_radps: float
    positions: int
    turns: int
    sphere_rms_ppm: float
    turn_rms_deg: float
    gravity_mps2: float

    def increments(self, x: Xsens) -> tuple[np.ndarray, np.ndarray]:
        """(dtheta [rad], dv [m/s]) of each sample."""
        return ((x.gyro_counts - self.gyro_zero_count) / self.gyro_count_per_radps * x.period_s,
                (x.accel_counts - self.accel_zero_count) / self.accel_count_per_mps2
                * x.period_s)


def provisional_sequence(x: Xsens) -> Sequence:
    """The static positions and turns found on provisional units (module docstring)."""
    first = x.time_s < x.time_s[0] + INIT_STATIC_S
    g = float(gravity_mps2(SITE.lat_rad, SITE.height_m))
    acc_scale = float(np.linalg.norm(x.accel_counts[first].mean(axis=0) - ZERO_COUNT)) / g
    dth = (x.gyro_counts - x.gyro_counts[first].mean(axis=0)) / NOMINAL_GYRO_COUNT_PER_RADPS
    dv = (x.accel_counts - ZERO_COUNT) / acc_scale
    return detect_sequence(dth * x.period_s, dv * x.period_s, period_s=x.period_s,
                           block_s=mp.FIT_BLOCK_S)


def _sphere(means: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (3,) and radius of the sphere through points (P, 3), linear least squares."""
    design = np.column_stack([2.0 * means, np.ones(len(means))])
    sol, *_ = np.linalg.lstsq(design, np.sum(means**2, axis=1), rcond=None)
    centre = sol[:3]
    return centre, float(np.sqrt(sol[3] + centre @ centre))


def _turn_cost(dth_counts: np.ndarray, seq: Sequence, up: np.ndarray,
               scales: np.ndarray) -> np.ndarray:
    """(C,) sum over the turns of |R_k^T u_k - u_(k+1)|^2 for each candidate scale (C,)
    [counts per rad/s]; ``up`` (P, 3) the unit gravity directions of the positions."""
    first = np.array([r.first for r in seq.rotations], dtype=np.int64)
    end = np.array([r.end for r in seq.rotations], dtype=np.int64)
    comp = np.ascontiguousarray(np.eye(3)[None] / scales[:, None, None])
    chains = mp._chain(dth_counts, first, end, comp, np.zeros((len(scales), 3)))
    carried = np.einsum("ckji,kj->cki", chains, up[:-1])
    return np.sum((carried - up[None, 1:]) ** 2, axis=(1, 2))


def count_scale(x: Xsens) -> tuple[CountScale, Sequence]:
    """:class:`CountScale` by the closed-form step of the module docstring, and the sequence
    it used."""
    seq = provisional_sequence(x)
    g = float(gravity_mps2(SITE.lat_rad, SITE.height_m))
    acc = np.stack([x.accel_counts[iv.first:iv.end].mean(axis=0) for iv in seq.static])
    zero_a, radius = _sphere(acc)
    weights = np.array([iv.end - iv.first for iv in seq.static], float)
    gyro = np.stack([x.gyro_counts[iv.first:iv.end].mean(axis=0) for iv in seq.static])
    zero_g = weights @ gyro / weights.sum()
    up = (acc - zero_a) / np.linalg.norm(acc - zero_a, axis=1)[:, None]
    dth_counts = np.ascontiguousarray((x.gyro_counts - zero_g) * x.period_s)
    best = NOMINAL_GYRO_COUNT_PER_RADPS
    for span in (COARSE_SPAN, FINE_SPAN):
        scales = best * np.linspace(1.0 - span, 1.0 + span, CANDIDATES)
        cost = _turn_cost(dth_counts, seq, up, scales)
        best = float(scales[int(np.argmin(cost))])
    cost_best = float(_turn_cost(dth_counts, seq, up, np.array([best]))[0])
    norms = np.linalg.norm(acc - zero_a, axis=1) / radius - 1.0
    return CountScale(zero_a, radius / g, zero_g, best, len(seq.static), len(seq.rotations),
                      float(np.sqrt(np.mean(norms**2)) / RATIO_PER_PPM),
                      float(np.degrees(np.sqrt(cost_best / max(len(seq.rotations), 1)))),
                      g), seq


def ours(x: Xsens, scale: CountScale) -> mp.ErrorModel:
    """Our fit on the record in the units of ``scale``."""
    dth, dv = scale.increments(x)
    # imu_tk's model has no quadratic term: ours without it, so that the two compare
    return mp.calibrate_error_model(dth, dv, x.period_s, SITE, quadratic=False)


@dataclass(frozen=True)
class RelativeForm:
    """A triad in imu_tk's relative form: ``counts = n ((I + M) x + m) + 32768``, n the mean of
    the diagonal of the counts-per-unit matrix; ``matrix_ppm`` M, ``bias`` m (deg/h for the
    gyros, micro-g for the accelerometers), ``count_per_unit`` (3,) that diagonal (counts per
    m/s^2, counts per deg/s)."""

    matrix_ppm: np.ndarray
    bias: np.ndarray
    count_per_unit: np.ndarray


def relative_form(model: mp.ErrorModel, scale: CountScale) -> tuple[RelativeForm, RelativeForm]:
    """(gyro, accelerometer) of ours in imu_tk's relative form: ``counts = s (I + X) x + s m +
    zero`` with our X, m and the step's s, zero."""
    c = model.compensation()
    b, bm, a, am = c.gyro_bias_radps, c.gyro_matrix, c.accel_bias_mps2, c.accel_matrix
    out = []
    for m_si, x_matrix, s, zero, unit, per in (
            (b, bm, scale.gyro_count_per_radps, scale.gyro_zero_count, DPH_PER_RADPS,
             np.pi / 180.0),
            (a, am, scale.accel_count_per_mps2, scale.accel_zero_count, UG_PER_MPS2, 1.0)):
        per_si = s * (np.eye(3) + x_matrix)
        nominal = float(np.mean(np.diag(per_si)))
        out.append(RelativeForm((per_si / nominal - np.eye(3)) / RATIO_PER_PPM,
                                (s * m_si + zero - ZERO_COUNT) / nominal * unit,
                                np.diag(per_si) * per))
    return out[0], out[1]
