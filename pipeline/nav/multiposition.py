"""The unit's whole error model (24 coefficients) from a multi-position record.

Model (the seed's equation 1; row i = sensor axis, column j = input axis, body X, Y, Z):

    gyro            w_meas_i = w_i + b_i + sum_j B_ij w_j                [rad/s]
    accelerometer   f_meas_i = f_i + a_i + sum_j A_ij f_j + k_i f_i^2    [m/s^2]

so the compensation is w = (I + B)^-1 (w_meas - b), f = (I + A)^-1 (f_meas - a - k f^2). The
diagonals of B and A are the scale-factor errors, the off-diagonals the cross-couplings; k is
the accelerometers' quadratic term (a nuisance beside the 24: -k_i g^2 along the vertical axis
of every position is otherwise read as bias, and the tilt it leaves in the others as gyro
cross-coupling; PSINS simulates it, docs/method.md §8).

The fit (docs/method.md §8). The record is cut into static positions p = 1..P joined by
rotations (:mod:`pipeline.nav.sequence_detect`). The unknowns are the 24 coefficients and the
attitude C_p (C_b^n, ENU / RFU) of every position. The measurements, each with the white noise
of the record's own samples:

* each position's mean specific force, in body axes: (I + A)^-1 (f_p - a - k f_e^2) = f_e,
  f_e = C_p^T (0, 0, g);
* each position's mean rate: (I + B)^-1 (w_p - b) = C_p^T w_ie^n (gyrocompassing per position);
* each rotation k, from the end of position k to the start of position k + 1: the attitude the
  compensated gyro increments integrate to, R_k = prod exp([phi x]) (the navigator's coning
  form), must carry C_k into C_(k+1) on the rotating Earth: C_(k+1) = exp(-[w_ie^n dt x]) C_k
  R_k, residual rotvec(R_k^T C_k^T exp(-[w_ie^n dt x])^T C_(k+1)) [rad, body].

A scale or cross-coupling error of the gyros turns the integrated attitude away from the one
the accelerometers see at the next position; that is what determines B (the zero-velocity
errors of PSINS's systematic calibration say the same through the velocity). The fit is
Gauss-Newton; its Jacobian is a forward difference, every perturbed configuration integrated
in one batched call of the attitude kernel (:func:`_chain`, the batch axis as the
navigator's). The measurements are weighted by their white noise (ARW and VRW from the static
samples themselves); their covariance also counts the coloured noise across positions and
rotations (bias instability and rate random walk: :class:`ColouredTerms`, the record's own by
REML from what the white fit leaves, :func:`_coloured_shapes`); the estimate is the white one,
its 1 sigma the sandwich J^+ V J^+T of that covariance V (:func:`_sandwich`), times the square
root of the residual's scatter against what V explains when it is larger (docs/method.md §8).

Gauge: a common rotation of both triads against the case changes no measurement; it is fixed
as PSINS and imu_tk do: the accelerometer triad defines the body, A_xy = A_xz = A_yz = 0
(:data:`GAUGE`). :func:`to_accel_gauge` carries any model into it.

Observability: a coefficient whose 1 sigma exceeds :data:`UNOBSERVABLE_SIGMA` (the sequence does
not determine it: no turn about that axis, no position that loads it) is reported as not
observable and held at zero while the others are fitted.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numba
import numpy as np

from pipeline.core.errors import CalibrationError
from pipeline.core.site import Site
from pipeline.core.units import (
    DPH_PER_RADPS,
    MPS2_PER_UG,
    MPSS_PER_MPSH,
    RADPSS_PER_DPSH,
    RATIO_PER_PPM,
    UGPG2_PER_S2PM,
)
from pipeline.nav.coloured import window_mean_shapes
from pipeline.nav.coloured_bounds import TermBounds, position_bounds
from pipeline.nav.compensation import Compensation
from pipeline.nav.earth import earth_rate_enu, gravity_mps2
from pipeline.nav.rotations import dcm_from_rotvec, rotvec_from_dcm
from pipeline.nav.sequence_detect import Sequence, detect_sequence
from pipeline.nav.variance_components import reml_components

#: The gauge of the fit, as the record says it.
GAUGE = "accelerometer triad defines the body: A_xy = A_xz = A_yz = 0"
#: Accelerometer matrix entries the gauge fixes at zero (row, column).
GAUGE_FIXED = ((0, 1), (0, 2), (1, 2))
#: 1 sigma beyond which a coefficient counts as not observable, in the record's units:
#: biases deg/h and micro-g, matrices ppm (1 %, the largest errors a plant sees).
UNOBSERVABLE_SIGMA = {"gyro_bias": 1.0e3, "gyro_matrix": 1.0e4, "accel_bias": 1.0e4,
                      "accel_matrix": 1.0e4, "accel_quadratic": 1.0e4}
#: Block length of the fit's own sequence detection [s]: a quarter second keeps 80 % of the
#: dwell of a turntable's positions where 1-s blocks kept a third (a turn's first quarter
#: second at 20 deg/s^2 is 0.6 deg, 10000 ug of gravity: still seen; docs/method.md §8).
FIT_BLOCK_S = 0.25
#: Fewest static positions the fit takes.
MIN_POSITIONS = 3
#: Floors of the white levels that weight the fit: ARW 1e-5 deg/sqrt(h), VRW 1e-4 m/s/sqrt(h),
#: 50-100 times below the quietest inertial sensors (ring-laser gyros 5e-4 deg/sqrt(h), a
#: 1 micro-g/sqrt(Hz) accelerometer 6e-4 m/s/sqrt(h)), so no real record meets them. A
#: noise-free simulation does: PSINS's static samples differ by float32 rounding alone (3e-6
#: deg/sqrt(h), 6e-8 m/s/sqrt(h); exactly 0 inside a position), which weighted the forces 100
#: times more than any real pair of sensors does (against the gyros) and left 0.1-micro-g
#: inconsistencies (PSINS's gravity model against ours, its time offset's 0.07 micro-g) 0.5 ppm
#: in the cross-couplings; at 0 the fit divided by zero (docs/method.md §8).
ARW_FLOOR_DPSH = 1e-5
VRW_FLOOR_MPSH = 1e-4
#: Gauss-Newton passes at most, and the step (in sigmas) that ends them.
MAX_PASSES = 40
STEP_SIGMAS = 1e-3
#: Damping of a pass whose Gauss-Newton step does not lower the whitened sum of squares: the
#: first value tried (times the largest singular value squared), and the most retries.
FIRST_DAMPING = 1e-6
MAX_RETRIES = 30
#: Shortest correlation time of the flicker the fit's covariance models [s]: the simulator's
#: default; shorter poles average out within a position of seconds and show as white noise.
FLICKER_TAU_MIN_S = 1.0

_N_COEF = 24  # gyro bias 3, B 9 (row-major), accel bias 3, A 9 (row-major)
_N_MODEL = 27  # and the accelerometers' quadratic term k 3; then 3 angles per position
_MATRIX_INDEX = np.r_[3:12, 15:24]
_QUADRATIC_INDEX = np.r_[24:27]


@dataclass(frozen=True)
class Position:
    """One static position: samples [first, end), its mean rate [rad/s] and force [m/s^2]
    (body, raw), and the 1 sigma of those means from the white noise (body axes)."""

    first: int
    end: int
    rate_radps: np.ndarray
    force_mps2: np.ndarray
    rate_sigma_radps: np.ndarray
    force_sigma_mps2: np.ndarray


def _zero3() -> np.ndarray:
    return np.zeros(3)


@dataclass(frozen=True)
class ColouredTerms:
    """The coloured noise the fit's covariance counts beside the white (IEEE 952 terms per
    axis X, Y, Z, SI): bias instability B as flicker between :data:`FLICKER_TAU_MIN_S` and the
    record's span (:func:`pipeline.nav.coloured.window_mean_shapes`) and rate random walk K,
    of the gyros [rad/s], [rad/s/sqrt(s)] and of the accelerometers [m/s^2],
    [m/s^2/sqrt(s)]. All zero: white noise alone."""

    gyro_bi_radps: np.ndarray = field(default_factory=_zero3)
    gyro_rrw_radps_sqrts: np.ndarray = field(default_factory=_zero3)
    accel_bi_mps2: np.ndarray = field(default_factory=_zero3)
    accel_rrw_mps2_sqrts: np.ndarray = field(default_factory=_zero3)

    def any(self) -> bool:
        """True when some term is not zero."""
        return any(np.any(np.asarray(getattr(self, n)) > 0) for n in _TERM_NAMES)

    def capped(self, bounds: TermBounds) -> ColouredTerms:
        """Each term, axis by axis, no larger than the positions' own noise allows
        (:func:`pipeline.nav.coloured_bounds.position_bounds`)."""
        return ColouredTerms(**{n: np.minimum(np.broadcast_to(getattr(self, n), (3,)),
                                              getattr(bounds, n)) for n in _TERM_NAMES})

    def covariance(self, shapes: dict[str, np.ndarray]) -> np.ndarray:
        """(R, R) what these terms add to the whitened residuals' covariance, from the
        per-axis shapes of :func:`_coloured_shapes` (one unit of each coefficient)."""
        return sum((np.einsum("a,ars->rs", np.broadcast_to(np.asarray(getattr(self, n),
                                                                      float), (3,)) ** 2,
                              shapes[n]) for n in _TERM_NAMES),
                   np.zeros(shapes[_TERM_NAMES[0]].shape[1:]))


_TERM_NAMES = tuple(f.name for f in dataclasses.fields(ColouredTerms))


@dataclass(frozen=True)
class ErrorModel:
    """The estimate: values, 1 sigma and observability of the 24 coefficients.

    Attributes:
        gyro_bias_dph, accel_bias_ug: (3,) b and a, body X, Y, Z.
        gyro_matrix_ppm, accel_matrix_ppm: (3, 3) B and A, row i sensor axis, column j input.
        *_sigma: 1 sigma of each, same shapes; *_observable: bool, same shapes (a value that
            is not observable is NaN).
        gauge: :data:`GAUGE`; sequence: the static intervals and rotations used;
        attitudes_c_b_n: (P, 3, 3) the fitted attitude of every position;
        residual_before, residual_after: (P, 6) each position's force [micro-g] and rate
            [deg/h] residual in body axes, raw and compensated (against the fitted attitude);
        chi2_per_dof: the whitened residual's mean square (about 1 for white noise);
        passes: Gauss-Newton passes made; arw_radps_sqrts, vrw_mps_sqrts: (3,) the white
            noise levels used [rad/sqrt(s)], [m/s/sqrt(s)].
        accel_quadratic_ugpg2: (3,) k, micro-g per g^2 (standard gravity), body X, Y, Z: the
            nuisance term beside the 24 (module docstring), with its ``_sigma_`` and
            ``_observable`` (default: none, not observable).
        coloured: the coloured terms the covariance counted (given, or the record's own,
            :func:`calibrate_error_model`).
    """

    gyro_bias_dph: np.ndarray
    gyro_matrix_ppm: np.ndarray
    accel_bias_ug: np.ndarray
    accel_matrix_ppm: np.ndarray
    gyro_bias_sigma_dph: np.ndarray
    gyro_matrix_sigma_ppm: np.ndarray
    accel_bias_sigma_ug: np.ndarray
    accel_matrix_sigma_ppm: np.ndarray
    gyro_bias_observable: np.ndarray
    gyro_matrix_observable: np.ndarray
    accel_bias_observable: np.ndarray
    accel_matrix_observable: np.ndarray
    gauge: str
    sequence: Sequence
    attitudes_c_b_n: np.ndarray
    residual_before: np.ndarray
    residual_after: np.ndarray
    chi2_per_dof: float
    passes: int
    arw_radps_sqrts: np.ndarray
    vrw_mps_sqrts: np.ndarray
    accel_quadratic_ugpg2: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    accel_quadratic_sigma_ugpg2: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    accel_quadratic_observable: np.ndarray = field(default_factory=lambda: np.zeros(3, bool))
    coloured: ColouredTerms = field(default_factory=ColouredTerms)

    def compensation(self) -> Compensation:
        """The whole model in SI, the quadratic term included, what is not observable as
        zero (:class:`pipeline.nav.compensation.Compensation`)."""
        return Compensation.of_record_units(self.gyro_bias_dph, self.gyro_matrix_ppm,
                                            self.accel_bias_ug, self.accel_matrix_ppm,
                                            self.accel_quadratic_ugpg2)

    def theta(self, n_positions: int) -> np.ndarray:
        """The fit's parameter row (SI; the attitudes' angles zero) of this model's
        compensation."""
        c = self.compensation()
        return np.concatenate([c.gyro_bias_radps, c.gyro_matrix.ravel(), c.accel_bias_mps2,
                               c.accel_matrix.ravel(), c.accel_quadratic_s2pm,
                               np.zeros(3 * n_positions)])


def compensate(dtheta_rad: np.ndarray, dv_mps: np.ndarray, period_s: float,
               model: ErrorModel) -> tuple[np.ndarray, np.ndarray]:
    """The increments [rad], [m/s] with the whole model removed: each sample's mean rate and
    force compensated (:meth:`pipeline.nav.compensation.Compensation.rates`, ``.forces``, the
    quadratic term included) times the period."""
    c = model.compensation()
    return (c.rates(np.asarray(dtheta_rad, float) / period_s) * period_s,
            c.forces(np.asarray(dv_mps, float) / period_s) * period_s)


def to_accel_gauge(gyro_matrix: np.ndarray, accel_matrix: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(B', A') of the same unit with the body redefined so that A' has a zero upper triangle
    (:data:`GAUGE`): I + A = L Q^T (L lower-triangular, Q a rotation), A' = L - I,
    B' = (I + B) Q - I. Exact, for comparing a truth with the estimate."""
    m = np.eye(3) + np.asarray(accel_matrix, float)
    q, r = np.linalg.qr(m.T)
    signs = np.sign(np.diag(r))
    q, r = q * signs, (r.T * signs).T
    return (np.eye(3) + np.asarray(gyro_matrix, float)) @ q - np.eye(3), r.T - np.eye(3)


@numba.njit(cache=True, inline="always")
def _compensated(dth, i, m, bias):  # pragma: no cover - compiled
    """The compensated increment m (dth[i] - bias) [rad] as three scalars (m (3, 3), bias
    (3,)); inlined into :func:`_chain`."""
    x0 = dth[i, 0] - bias[0]
    x1 = dth[i, 1] - bias[1]
    x2 = dth[i, 2] - bias[2]
    return (m[0, 0] * x0 + m[0, 1] * x1 + m[0, 2] * x2,
            m[1, 0] * x0 + m[1, 1] * x1 + m[1, 2] * x2,
            m[2, 0] * x0 + m[2, 1] * x1 + m[2, 2] * x2)


@numba.njit(cache=True, parallel=True)
def _chain(dth, seg_first, seg_end, comp, bias_inc):  # pragma: no cover - compiled
    """(C, K, 3, 3) attitude change over each segment k (samples seg_first[k]..seg_end[k]) for
    each of C compensations (comp (C, 3, 3) = (I + B)^-1, bias_inc (C, 3) = b T): the product
    of exp([phi x]) with phi = a + a_prev x a / 12 (coning), a = comp (dth - bias_inc)."""
    n_c, n_k = comp.shape[0], seg_first.shape[0]
    out = np.empty((n_c, n_k, 3, 3))
    for job in numba.prange(n_c * n_k):
        c, k = job // n_k, job % n_k
        m, bias = comp[c], bias_inc[c]
        p0, p1, p2 = _compensated(dth, max(seg_first[k] - 1, 0), m, bias)
        r = np.eye(3)
        for i in range(seg_first[k], seg_end[k]):
            a0, a1, a2 = _compensated(dth, i, m, bias)
            f0 = a0 + (p1 * a2 - p2 * a1) / 12.0
            f1 = a1 + (p2 * a0 - p0 * a2) / 12.0
            f2 = a2 + (p0 * a1 - p1 * a0) / 12.0
            th2 = f0 * f0 + f1 * f1 + f2 * f2
            if th2 < 1e-12:
                s = 1.0 - th2 / 6.0
                q = 0.5 - th2 / 24.0
            else:
                th = math.sqrt(th2)
                s = math.sin(th) / th
                q = (1.0 - math.cos(th)) / th2
            # e = I + s K + q K^2, K = [f x]; K^2 = f f^T - th2 I
            e00 = 1.0 + q * (f0 * f0 - th2)
            e11 = 1.0 + q * (f1 * f1 - th2)
            e22 = 1.0 + q * (f2 * f2 - th2)
            e01 = -s * f2 + q * f0 * f1
            e10 = s * f2 + q * f0 * f1
            e02 = s * f1 + q * f0 * f2
            e20 = -s * f1 + q * f0 * f2
            e12 = -s * f0 + q * f1 * f2
            e21 = s * f0 + q * f1 * f2
            for row in range(3):
                r0, r1, r2 = r[row, 0], r[row, 1], r[row, 2]
                r[row, 0] = r0 * e00 + r1 * e10 + r2 * e20
                r[row, 1] = r0 * e01 + r1 * e11 + r2 * e21
                r[row, 2] = r0 * e02 + r1 * e12 + r2 * e22
            p0, p1, p2 = a0, a1, a2
        out[c, k] = r
    return out


@dataclass(frozen=True)
class _Problem:
    """The fixed inputs of the fit."""

    dth: np.ndarray
    period_s: float
    positions: tuple[Position, ...]
    seg_first: np.ndarray
    seg_end: np.ndarray
    earth_turn: np.ndarray   # (K, 3, 3) exp(-[w_ie dt x]) over each rotation
    rot_sigma_rad: np.ndarray  # (K,)
    w_ie: np.ndarray
    g_n: np.ndarray


def _positions(dth: np.ndarray, dv: np.ndarray, period_s: float, seq: Sequence
               ) -> tuple[tuple[Position, ...], np.ndarray, np.ndarray]:
    """The positions' means and their white-noise 1 sigma, and the per-axis white levels
    [rad/sqrt(s)], [m/s/sqrt(s)] (sample std about each interval's mean, pooled; not below
    :data:`ARW_FLOOR_DPSH`, :data:`VRW_FLOOR_MPSH`)."""
    resid_g, resid_a = [], []
    for iv in seq.static:
        resid_g.append(dth[iv.first:iv.end] - dth[iv.first:iv.end].mean(axis=0))
        resid_a.append(dv[iv.first:iv.end] - dv[iv.first:iv.end].mean(axis=0))
    n_dof = sum(len(r) - 1 for r in resid_g)
    sd_g = np.sqrt(sum((r**2).sum(axis=0) for r in resid_g) / n_dof)
    sd_a = np.sqrt(sum((r**2).sum(axis=0) for r in resid_a) / n_dof)
    sd_g = np.maximum(sd_g, ARW_FLOOR_DPSH * RADPSS_PER_DPSH * math.sqrt(period_s))
    sd_a = np.maximum(sd_a, VRW_FLOOR_MPSH * MPSS_PER_MPSH * math.sqrt(period_s))
    out = []
    for iv in seq.static:
        n = iv.end - iv.first
        span = n * period_s
        out.append(Position(iv.first, iv.end, dth[iv.first:iv.end].sum(axis=0) / span,
                            dv[iv.first:iv.end].sum(axis=0) / span,
                            sd_g * math.sqrt(n) / span, sd_a * math.sqrt(n) / span))
    return tuple(out), sd_g / math.sqrt(period_s), sd_a / math.sqrt(period_s)


def _unpack(theta: np.ndarray) -> tuple[np.ndarray, ...]:
    """(..., 27 + 3P) -> gyro bias (..., 3), B (..., 3, 3), accel bias, A, k (..., 3),
    psi (..., P, 3)."""
    lead = theta.shape[:-1]
    return (theta[..., 0:3], theta[..., 3:12].reshape(lead + (3, 3)), theta[..., 12:15],
            theta[..., 15:24].reshape(lead + (3, 3)), theta[..., 24:27],
            theta[..., _N_MODEL:].reshape(lead + (-1, 3)))


def _residuals(prob: _Problem, theta: np.ndarray, c0: np.ndarray,
               chains: np.ndarray) -> np.ndarray:
    """(C, R) whitened residuals of C parameter rows ``theta`` (C, 27 + 3P) about the
    attitudes ``c0`` (P, 3, 3) (C_p = exp(-[psi_p x]) c0_p), with the chains (C, K, 3, 3)."""
    bg, bm, ba, am, k2, psi = _unpack(theta)
    c_p = dcm_from_rotvec(-psi) @ c0  # (C, P, 3, 3)
    w = np.stack([p.rate_radps for p in prob.positions])
    f = np.stack([p.force_mps2 for p in prob.positions])
    sw = np.stack([p.rate_sigma_radps for p in prob.positions])
    sf = np.stack([p.force_sigma_mps2 for p in prob.positions])
    inv_g = np.linalg.inv(np.eye(3) + bm)[:, None]
    inv_a = np.linalg.inv(np.eye(3) + am)[:, None]
    w_exp = np.einsum("cpji,j->cpi", c_p, prob.w_ie)
    f_exp = np.einsum("cpji,j->cpi", c_p, prob.g_n)
    w_c = np.einsum("cpij,cpj->cpi", inv_g, w[None] - bg[:, None])
    f_c = np.einsum("cpij,cpj->cpi", inv_a, f[None] - ba[:, None] - k2[:, None] * f_exp**2)
    r_w = (w_c - w_exp) / sw
    r_f = (f_c - f_exp) / sf
    # rotation k: R_k^T C_k^T E_k^T C_(k+1) = I
    ck, ck1 = c_p[:, :-1], c_p[:, 1:]
    lhs = np.einsum("ckji,ckjl->ckil", chains, np.swapaxes(ck, -1, -2) @
                    np.swapaxes(prob.earth_turn, -1, -2)[None] @ ck1)
    r_r = rotvec_from_dcm(lhs) / prob.rot_sigma_rad[None, :, None]
    n_c = theta.shape[0]
    return np.concatenate([r_f.reshape(n_c, -1), r_w.reshape(n_c, -1),
                           r_r.reshape(n_c, -1)], axis=1)


def _steps(n_par: int) -> np.ndarray:
    """Forward-difference step of each parameter (SI): 0.002 deg/h, 0.1 ppm, 0.1 ug,
    0.1 ug/g^2, 0.1 urad."""
    h = np.full(n_par, 1e-7)
    h[0:3] = 1e-8
    h[12:15] = 1e-6
    h[_QUADRATIC_INDEX] = 1e-8
    return h


def _jacobian(prob: _Problem, theta: np.ndarray, c0: np.ndarray, free: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """The whitened residual (R,) at ``theta`` and its Jacobian (R, F) over the ``free``
    parameters. The nominal and the gyro-perturbed configurations are integrated in one
    batched call of :func:`_chain`; the others share the nominal chains."""
    h = _steps(len(theta))
    idx = np.flatnonzero(free)
    rows = np.repeat(theta[None], len(idx) + 1, axis=0)
    rows[np.arange(1, len(idx) + 1), idx] += h[idx]
    gyro = np.concatenate([[0], 1 + np.flatnonzero(idx < 12)])
    bg, bm = rows[gyro, 0:3], rows[gyro, 3:12].reshape(-1, 3, 3)
    comp = np.ascontiguousarray(np.linalg.inv(np.eye(3) + bm))
    made = _chain(prob.dth, prob.seg_first, prob.seg_end, comp,
                  np.ascontiguousarray(bg * prob.period_s))
    chains = np.repeat(made[:1], len(rows), axis=0)
    chains[gyro] = made
    res = _residuals(prob, rows, c0, chains)
    return res[0], ((res[1:] - res[0]) / h[idx][:, None]).T


def _levelled(c: np.ndarray, force_b: np.ndarray) -> np.ndarray:
    """``c`` turned (in body) by the smallest rotation that makes C^T Up along ``force_b``."""
    u = c[2, :]
    f = force_b / np.linalg.norm(force_b)
    axis = np.cross(f, u)
    s, cos = np.linalg.norm(axis), float(np.dot(f, u))
    if s < 1e-15:
        return c
    return c @ dcm_from_rotvec(axis / s * math.atan2(s, cos))


def _initial_attitudes(prob: _Problem, heading_rad: float | None) -> np.ndarray:
    """First guesses: the first position levelled with its heading (the reference, else the
    multi-position gyrocompass), then each next one carried by the raw gyro and levelled."""
    from pipeline.nav.alignment import level

    comp = np.eye(3)[None]
    chains = _chain(prob.dth, prob.seg_first, prob.seg_end, comp, np.zeros((1, 3)))[0]

    def chain_from(c_first: np.ndarray) -> np.ndarray:
        out = [c_first]
        for k, p in enumerate(prob.positions[1:]):
            out.append(_levelled(prob.earth_turn[k] @ out[-1] @ chains[k], p.force_mps2))
        return np.stack(out)

    first = prob.positions[0]
    if heading_rad is not None:
        return chain_from(level(first.force_mps2[None], heading_ref_rad=heading_rad))
    best, best_cost = None, math.inf
    w = np.stack([p.rate_radps for p in prob.positions])
    for h_deg in range(0, 360, 2):
        cs = chain_from(level(first.force_mps2[None], heading_ref_rad=math.radians(h_deg)))
        expected = np.einsum("pji,j->pi", cs, prob.w_ie)
        bias = (w - expected).mean(axis=0)
        cost = float(np.sum((w - expected - bias) ** 2))
        if cost < best_cost:
            best, best_cost = cs, cost
    assert best is not None
    return best


def _problem(dth: np.ndarray, dv: np.ndarray, period_s: float, site: Site,
             seq: Sequence) -> tuple[_Problem, np.ndarray, np.ndarray]:
    positions, arw, vrw = _positions(dth, dv, period_s, seq)
    w_ie = earth_rate_enu(site.lat_rad)
    seg_first = np.array([r.first for r in seq.rotations], dtype=np.int64)
    seg_end = np.array([r.end for r in seq.rotations], dtype=np.int64)
    dt = (seg_end - seg_first) * period_s
    earth_turn = dcm_from_rotvec(-w_ie[None] * dt[:, None])
    sd_sample = float(np.sqrt(np.mean(arw**2) * period_s))
    rot_sigma = sd_sample * np.sqrt(np.maximum(seg_end - seg_first, 1))
    g = float(gravity_mps2(site.lat_rad, site.height_m))
    prob = _Problem(np.ascontiguousarray(dth), period_s, positions, seg_first, seg_end,
                    earth_turn, rot_sigma, w_ie, np.array([0.0, 0.0, g]))
    return prob, arw, vrw


def _kinds() -> list[str]:
    """The kind of each of the 27 model parameters (the keys of :data:`UNOBSERVABLE_SIGMA`)."""
    return (["gyro_bias"] * 3 + ["gyro_matrix"] * 9 + ["accel_bias"] * 3
            + ["accel_matrix"] * 9 + ["accel_quadratic"] * 3)


def _to_record_units(x: np.ndarray) -> np.ndarray:
    """(27,) SI -> deg/h, ppm, micro-g, ppm, micro-g/g^2."""
    scale = np.concatenate([np.full(3, DPH_PER_RADPS), np.full(9, 1 / RATIO_PER_PPM),
                            np.full(3, 1 / MPS2_PER_UG), np.full(9, 1 / RATIO_PER_PPM),
                            np.full(3, UGPG2_PER_S2PM)])
    return x * scale


def _normalised_svd(jac: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(column norms, U, s, V^T, kept singular values) of the column-normalised Jacobian:
    singular values under 1e-10 of the largest count as zero."""
    norm = np.linalg.norm(jac, axis=0)
    norm = np.where(norm > 0.0, norm, 1.0)
    u, s, vt = np.linalg.svd(jac / norm, full_matrices=False)
    return norm, u, s, vt, s > s[0] * 1e-10


def _solve(jac: np.ndarray, r: np.ndarray, damping: float = 0.0
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The least-squares step -J^+ r, its covariance (J^T J)^+ and which parameters touch the
    null space (True: not determined), by the SVD of the column-normalised Jacobian (singular
    values under 1e-10 of the largest count as zero). ``damping`` > 0: the Levenberg-Marquardt
    step instead, each singular value's 1/s replaced by s / (s^2 + damping s_max^2) (the
    covariance stays the undamped one)."""
    norm, u, s, vt, keep = _normalised_svd(jac)
    gain = s[keep] / (s[keep] ** 2 + damping * s[0] ** 2)
    step = -(vt[keep].T @ ((u[:, keep].T @ r) * gain)) / norm
    cov = ((vt[keep].T / s[keep] ** 2) @ vt[keep]) / np.outer(norm, norm)
    null = np.sum(vt[~keep] ** 2, axis=0) > 1e-8
    return step, cov, null


def _moved(theta: np.ndarray, c0: np.ndarray, free: np.ndarray, step: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """``theta`` with ``step`` added to its free part, the attitude angles folded into the
    attitudes (C_p <- exp(-[psi_p x]) C_p) and zeroed."""
    theta = theta.copy()
    theta[free] += step
    c = dcm_from_rotvec(-theta[_N_MODEL:].reshape(-1, 3)) @ c0
    theta[_N_MODEL:] = 0.0
    return theta, c


def _fit(prob: _Problem, c0: np.ndarray, free: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, int, float, np.ndarray, np.ndarray]:
    """Gauss-Newton over the ``free`` parameters, each step kept only if it lowers the whitened
    sum of squares, else damped (Levenberg-Marquardt) until it does: (theta, the attitudes,
    passes, chi2 per degree of freedom at the returned state, the last Jacobian (R, F) and
    residual (R,); the covariance is the caller's, :func:`_sandwich`). An undamped step that
    lowers the sum is taken as before, so a well-posed record takes the same steps; a
    hand-turned one (large errors, fast turns) no longer oscillates away (benchmarks/README.md,
    imucal's session)."""
    theta = np.zeros(len(free))
    residual_only = np.zeros(len(free), bool)
    r, jac = _jacobian(prob, theta, c0, free)
    cost, damping, passes = float(r @ r), 0.0, 0
    while passes < MAX_PASSES:
        passes += 1
        step, cov, _ = _solve(jac, r, damping)
        for _ in range(MAX_RETRIES):
            moved, c_moved = _moved(theta, c0, free, step)
            r_moved, _ = _jacobian(prob, moved, c_moved, residual_only)
            if float(r_moved @ r_moved) <= cost:
                break
            damping = max(4.0 * damping, FIRST_DAMPING)
            step, _, _ = _solve(jac, r, damping)
        else:
            break  # no step lowers the sum: at its minimum to round-off
        theta, c0, cost = moved, c_moved, float(r_moved @ r_moved)
        damping = damping / 3.0 if damping > FIRST_DAMPING else 0.0
        r, jac = _jacobian(prob, theta, c0, free)
        if np.all(np.abs(step) <= STEP_SIGMAS * np.sqrt(np.diag(cov))):
            break
    chi2 = cost / max(len(r) - int(free.sum()), 1)
    return theta, c0, passes, chi2, jac, r


def _unobservable(jac: np.ndarray, free: np.ndarray) -> np.ndarray:
    """(27,) True for the parameters the sequence does not determine: drop the one whose 1
    sigma (from the whitened Jacobian ``jac`` over the ``free`` parameters) is furthest beyond
    :data:`UNOBSERVABLE_SIGMA`, recompute, until every kept one is within it. One at a time:
    a single degenerate direction inflates every coefficient it touches, and dropping one of
    them often determines the rest."""
    limit = np.array([UNOBSERVABLE_SIGMA[k] for k in _kinds()])
    idx = np.flatnonzero(free)
    keep = np.ones(len(idx), bool)
    scale = _to_record_units(np.ones(_N_MODEL))
    while True:
        _, cov, null = _solve(jac[:, keep], np.zeros(len(jac)))
        sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))
        kept = idx[keep]
        coef = kept < _N_MODEL
        ratio = np.zeros(len(kept))
        ratio[coef] = sigma[coef] * scale[kept[coef]] / limit[kept[coef]]
        # a null direction: drop the quadratic term first (a nuisance), then a matrix entry,
        # then a bias (a bias is what every position loads; a matrix entry needs the sequence
        # to)
        rank = np.where(np.isin(kept, _QUADRATIC_INDEX), np.inf,
                        np.where(np.isin(kept, _MATRIX_INDEX), 1e301, 1e300))
        ratio[coef & null] = rank[coef & null]
        worst = int(np.argmax(ratio))
        if ratio[worst] <= 1.0:
            break
        keep[np.flatnonzero(keep)[worst]] = False
    out = np.zeros(_N_MODEL, bool)
    dropped = idx[~keep]
    out[dropped[dropped < _N_MODEL]] = True
    return out


def calibrate_error_model(dtheta_rad: np.ndarray, dv_mps: np.ndarray, period_s: float,
                          site: Site, *, sequence: Sequence | None = None,
                          quadratic: bool = True,
                          coloured: ColouredTerms | None = None) -> ErrorModel:
    """Estimate the 24 coefficients of a multi-position record (module docstring).

    Args:
        dtheta_rad, dv_mps: (N, 3) raw body increments [rad], [m/s].
        period_s: sample period [s].
        site: latitude and height (the Earth rate and gravity); its reference heading, when
            given, is the first position's heading guess (the fit determines it).
        sequence: the static intervals and rotations (None: :func:`detect_sequence` with
            blocks of :data:`FIT_BLOCK_S`).
        quadratic: fit the accelerometers' quadratic term beside the 24 (False: held at zero
            and reported not observable, the model of a peer that has none, e.g. imucal's).
        coloured: the coloured noise terms the 1 sigma counts (None: the record's own, from
            what the white fit leaves, :func:`_estimated_terms`; ``ColouredTerms()``: white
            noise alone, the 1 sigma of before). Their covariance across positions and
            rotations (:func:`_coloured_shapes`) sets the 1 sigma; the estimate is the same.

    Returns:
        ErrorModel with each coefficient's value, 1 sigma and observability.

    Raises:
        CalibrationError: fewer than :data:`MIN_POSITIONS` static positions.
    """
    dth = np.asarray(dtheta_rad, float)
    dv = np.asarray(dv_mps, float)
    seq = sequence or detect_sequence(dth, dv, period_s=period_s, block_s=FIT_BLOCK_S)
    if len(seq.static) < MIN_POSITIONS:
        raise CalibrationError(f"multi-position fit: {len(seq.static)} static position(s) "
                               f"found; expected at least {MIN_POSITIONS}")
    prob, arw, vrw = _problem(dth, dv, period_s, site, seq)
    c_init = _initial_attitudes(prob, site.heading_ref_rad)
    n_pos = len(prob.positions)
    free = np.ones(_N_MODEL + 3 * n_pos, bool)
    for i, j in GAUGE_FIXED:
        free[15 + 3 * i + j] = False
    free[_QUADRATIC_INDEX] = quadratic
    _, jac = _jacobian(prob, np.zeros(len(free)), c_init, free)
    bad = _unobservable(jac, free)
    free[:_N_MODEL] &= ~bad
    theta, c_fit, passes, chi2, jac, r = _fit(prob, c_init, free)
    cov_v = np.eye(len(r))
    if coloured is None or coloured.any():  # no shapes for white noise alone: V = I
        shapes = _coloured_shapes(prob, jac, free)
        if coloured is None:  # the record's own, no larger than its still positions allow
            bounds = position_bounds(dth, dv, period_s,
                                     [(p.first, p.end) for p in prob.positions],
                                     FLICKER_TAU_MIN_S, _flicker_tau_max_s(prob))
            coloured = _estimated_terms(jac, r, shapes).capped(bounds)
        cov_v = cov_v + coloured.covariance(shapes)
    cov, scatter = _sandwich(jac, r, cov_v)
    sigma = np.zeros(len(free))
    # the residuals, not the noise terms, set the 1 sigma when they scatter more than the
    # terms explain (what they do not model)
    sigma[free] = np.sqrt(np.maximum(np.diag(cov), 0.0) * max(1.0, scatter))
    return _model(prob, seq, theta, sigma, free, c_fit, passes, chi2, arw, vrw, coloured)


def _sandwich(jac: np.ndarray, r: np.ndarray, cov_v: np.ndarray) -> tuple[np.ndarray, float]:
    """The covariance of the white-weighted estimate when the whitened residuals have
    covariance V: J^+ V J^+T (the sandwich; J^+ by the SVD of the column-normalised Jacobian,
    as :func:`_solve`), and the residual's scatter against what V explains, r^T r / tr(M V)
    with M = I - J J^+ (V = I: chi2 per dof). The estimate stays the white fit's: weighting
    by V (generalised least squares) moved the estimates of hand-turned records, whose
    residuals are mostly model error, by more than their 1 sigma (imucal's session)."""
    norm, u, s, vt, keep = _normalised_svd(jac)
    pinv = (vt[keep].T / s[keep]) @ u[:, keep].T / norm[:, None]  # (F, R)
    left = np.eye(len(r)) - u[:, keep] @ u[:, keep].T
    explained = float(np.sum(left * cov_v))  # tr(M V), M symmetric
    return pinv @ cov_v @ pinv.T, float(r @ r) / max(explained, 1e-300)


def _model(prob: _Problem, seq: Sequence, theta: np.ndarray, sigma: np.ndarray,
           free: np.ndarray, c_fit: np.ndarray, passes: int, chi2: float,
           arw: np.ndarray, vrw: np.ndarray, terms: ColouredTerms) -> ErrorModel:
    gauge = np.zeros(_N_COEF, bool)
    for i, j in GAUGE_FIXED:
        gauge[15 + 3 * i + j] = True
    observable = free[:_N_MODEL] | np.concatenate([gauge, np.zeros(_N_MODEL - _N_COEF, bool)])
    value = np.where(observable, _to_record_units(theta[:_N_MODEL]), np.nan)
    sig = np.where(observable, _to_record_units(sigma[:_N_MODEL]), np.nan)
    before = _position_residuals(prob, np.zeros_like(theta), c_fit)
    after = _position_residuals(prob, theta, c_fit)
    return ErrorModel(
        gyro_bias_dph=value[0:3], gyro_matrix_ppm=value[3:12].reshape(3, 3),
        accel_bias_ug=value[12:15], accel_matrix_ppm=value[15:24].reshape(3, 3),
        gyro_bias_sigma_dph=sig[0:3], gyro_matrix_sigma_ppm=sig[3:12].reshape(3, 3),
        accel_bias_sigma_ug=sig[12:15], accel_matrix_sigma_ppm=sig[15:24].reshape(3, 3),
        gyro_bias_observable=observable[0:3],
        gyro_matrix_observable=observable[3:12].reshape(3, 3),
        accel_bias_observable=observable[12:15],
        accel_matrix_observable=observable[15:24].reshape(3, 3),
        accel_quadratic_ugpg2=value[24:27], accel_quadratic_sigma_ugpg2=sig[24:27],
        accel_quadratic_observable=observable[24:27], gauge=GAUGE, sequence=seq,
        attitudes_c_b_n=c_fit, residual_before=before, residual_after=after,
        chi2_per_dof=chi2, passes=passes, arw_radps_sqrts=arw, vrw_mps_sqrts=vrw,
        coloured=terms)


def _flicker_tau_max_s(prob: _Problem) -> float:
    """The flicker's longest correlation time: the span of the positions and rotations [s]."""
    first = min([p.first for p in prob.positions] + list(prob.seg_first))
    end = max([p.end for p in prob.positions] + list(prob.seg_end))
    return max(float(end - first) * prob.period_s, FLICKER_TAU_MIN_S)


def _coloured_shapes(prob: _Problem, jac: np.ndarray, free: np.ndarray
                     ) -> dict[str, np.ndarray]:
    """Per term of :class:`ColouredTerms`, (3, R, R): the covariance of the white-whitened
    residuals that one unit of its coefficient on axis a adds.

    The coloured rate is a bias that wanders: over each window w (a position, or a rotation)
    its mean u_w moves that window's residuals as a change of the bias would, by -J_w (the
    Jacobian's rows of w, column of that axis's bias; for a rotation the constant-over-the-turn
    part, its first order). The means' covariance is the closed form of
    :func:`pipeline.nav.coloured.window_mean_shapes`, taken about their mean over the static
    samples: the bias the fit estimates, and the one it is scored against, is the unit's bias
    averaged over the positions (as a static estimate's is over its own window).
    """
    n_pos, n_rot = len(prob.positions), len(prob.seg_first)
    t = prob.period_s
    first = np.concatenate([[p.first for p in prob.positions], prob.seg_first]) * t
    end = np.concatenate([[p.end for p in prob.positions], prob.seg_end]) * t
    flick, walk = window_mean_shapes(first, end, FLICKER_TAU_MIN_S, _flicker_tau_max_s(prob))
    dwell = np.concatenate([[p.end - p.first for p in prob.positions], np.zeros(n_rot)])
    about_mean = np.eye(len(dwell)) - dwell[None, :] / dwell.sum()
    flick, walk = (about_mean @ m @ about_mean.T for m in (flick, walk))
    column = {int(k): i for i, k in enumerate(np.flatnonzero(free))}
    gyro_rows = ([np.arange(3 * n_pos + 3 * p, 3 * n_pos + 3 * p + 3) for p in range(n_pos)]
                 + [np.arange(6 * n_pos + 3 * k, 6 * n_pos + 3 * k + 3) for k in range(n_rot)])
    accel_rows = [np.arange(3 * p, 3 * p + 3) for p in range(n_pos)]
    out = {}
    for sensor, bias_index, rows in (("gyro", 0, gyro_rows), ("accel", 12, accel_rows)):
        sens = np.zeros((3, jac.shape[0], len(dwell)))
        for a in range(3):
            if bias_index + a in column:
                for w, r in enumerate(rows):
                    sens[a, r, w] = -jac[r, column[bias_index + a]]
        unit = "radps" if sensor == "gyro" else "mps2"
        for term, shape in (("bi", flick), ("rrw", walk)):
            name = f"{sensor}_{term}_{unit}" + ("_sqrts" if term == "rrw" else "")
            out[name] = np.einsum("arw,wv,asv->ars", sens, shape, sens)
    return out


def _estimated_terms(jac: np.ndarray, r: np.ndarray, shapes: dict[str, np.ndarray]
                     ) -> ColouredTerms:
    """The record's own coloured terms: the four coefficients (B and K of each triad, the
    same on its three axes) that the white fit's residual ``r`` shows, by REML
    (:func:`pipeline.nav.variance_components.reml_components`)."""
    comp = reml_components(jac, r, [shapes[n].sum(axis=0) for n in _TERM_NAMES])
    return ColouredTerms(**{n: np.full(3, math.sqrt(c)) for n, c
                            in zip(_TERM_NAMES, comp, strict=True)})


def _position_residuals(prob: _Problem, theta: np.ndarray, c_p: np.ndarray) -> np.ndarray:
    """(P, 6) body force [micro-g] and rate [deg/h] residual of each position against the
    attitudes ``c_p`` with the coefficients of ``theta`` removed."""
    bg, bm, ba, am, k2, _ = _unpack(theta)
    out = []
    for p, c in zip(prob.positions, c_p, strict=True):
        f_e = c.T @ prob.g_n
        f = np.linalg.solve(np.eye(3) + am, p.force_mps2 - ba - k2 * f_e**2) - f_e
        w = np.linalg.solve(np.eye(3) + bm, p.rate_radps - bg) - c.T @ prob.w_ie
        out.append(np.concatenate([f / MPS2_PER_UG, w * DPH_PER_RADPS]))
    return np.array(out)




@dataclass(frozen=True)
class Verification:
    """Each position of an independent record with a model's compensation: (P, 6) body force
    [micro-g] and rate [deg/h] residual raw (``before``) and compensated (``after``), both
    against the attitudes that record's own fit finds; and its own model (``own``)."""

    before: np.ndarray
    after: np.ndarray
    own: ErrorModel

    def rms(self) -> tuple[float, float, float, float]:
        """RMS force [micro-g] and rate [deg/h] residual, before and after."""
        def r(x: np.ndarray) -> float:
            return float(np.sqrt(np.mean(x**2)))
        return (r(self.before[:, :3]), r(self.after[:, :3]), r(self.before[:, 3:]),
                r(self.after[:, 3:]))


def verify_error_model(dtheta_rad: np.ndarray, dv_mps: np.ndarray, period_s: float,
                       site: Site, model: ErrorModel) -> Verification:
    """Score ``model`` on another multi-position record of the same unit: fit that record
    (its attitudes), then each position's residual with no compensation and with ``model``'s
    (what is not observable in ``model`` left at zero). Arguments as
    :func:`calibrate_error_model`."""
    # only its sequence and attitudes are used: no noise terms for a 1 sigma nobody reads
    own = calibrate_error_model(dtheta_rad, dv_mps, period_s, site, coloured=ColouredTerms())
    prob, _, _ = _problem(np.asarray(dtheta_rad, float), np.asarray(dv_mps, float), period_s,
                          site, own.sequence)
    theta = model.theta(len(prob.positions))
    return Verification(_position_residuals(prob, np.zeros_like(theta), own.attitudes_c_b_n),
                        _position_residuals(prob, theta, own.attitudes_c_b_n), own)


__all__ = ["ColouredTerms", "ErrorModel", "Verification", "calibrate_error_model", "compensate",
           "to_accel_gauge", "verify_error_model"]
