"""Ours beside imucal's FerrarisCalibration on imucal's own session, and what explains where
the two differ (issue 31 §3; figures: benchmarks/README.md, *imucal*).

The session (``sample_logs/imucal-ferraris``) is a consumer MEMS unit turned by hand: six holds
(each axis up, then down) and three full turns about the vertical, annotated by imucal's section
list. imucal's model, in SI and the issue's convention (raw = what the unit reports):

    raw_f = M_a f + b_a                  M_a = K_a R_a
    raw_w = M_g w + K_ga f + b_g         M_g = K_g R_g, K_ga the gyros' g-sensitivity

(``a = R_a^-1 K_a^-1 (raw - b_a)``, ``w = R_g^-1 K_g^-1 (raw - K_ga a - b_g)`` in imucal's
words). Ferraris's method takes every hold as one axis exactly along gravity and every turn as
exactly -360 deg about the held axis; ours takes neither (the holds' attitudes are free, the
turns between the holds are integrated and checked against the tilt the accelerometers see), and
models the Earth rate, which Ferraris's method leaves in the gyro terms. The functions here put
numbers on each of these differences. Not a test: nothing is asserted.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.core.site import Site
from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG, RAD_PER_DEG, STANDARD_GRAVITY_MPS2
from pipeline.nav import multiposition as mp
from pipeline.nav.earth import RATE_RADPS, gravity_mps2
from pipeline.nav.rotations import dcm_from_rotvec, rotvec_from_dcm
from pipeline.nav.sequence_detect import Interval, Sequence

#: imucal's examples/basic_ferraris.py
RATE_HZ = 102.4
#: FerrarisCalibration's default ``grav`` [m/s^2] and ``expected_angle`` [deg].
IMUCAL_GRAV_MPS2 = 9.81
IMUCAL_TURN_DEG = -360.0
#: Where the session was recorded is not said; imucal is MaD-Lab Erlangen's (49.6 N, about
#: 280 m). Only the Earth rate (15 deg/h; the unit's gyro biases are 200-2200 deg/h) and gravity
#: (9.8095 m/s^2 here, 9.81 in imucal: 50 ppm) depend on it.
SITE = Site(latitude_deg=49.6, longitude_deg=11.0, height_m=280.0)
HOLDS = ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a")
TURNS = ("x_rot", "y_rot", "z_rot")
#: Seconds of each hold's start and end whose mean forces give the tilt within the hold.
HOLD_EDGE_S = 1.0


@dataclass(frozen=True)
class Session:
    """The record as imucal reads it: rates [rad/s] and specific forces [m/s^2] (N, 3), body
    axes as the CSV's columns; the sections by name, samples [start, end)."""

    rate_radps: np.ndarray
    force_mps2: np.ndarray
    sections: dict[str, tuple[int, int]]
    period_s: float = 1.0 / RATE_HZ

    def increments(self, rate_radps: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(dtheta [rad], dv [m/s]) of each sample, from ``rate_radps`` if given."""
        rate = self.rate_radps if rate_radps is None else rate_radps
        return rate * self.period_s, self.force_mps2 * self.period_s

    def hold(self, name: str) -> slice:
        """The samples of one section."""
        start, end = self.sections[name]
        return slice(start, end)


def read_session(csv: Path, sections_json: Path) -> Session:
    """imucal's CSV (``n_samples, gyr_x..z`` deg/s, ``acc_x..z`` m/s^2) and section list."""
    values = np.loadtxt(csv, delimiter=",", skiprows=1)
    listing = json.loads(sections_json.read_text())
    sections = {k: (int(v["start"]), int(v["end"])) for k, v in listing.items()}
    return Session(values[:, 1:4] * RAD_PER_DEG, values[:, 4:7].copy(), sections)


@dataclass(frozen=True)
class Ferraris:
    """imucal's result in SI (module docstring): matrices (3, 3), biases [rad/s], [m/s^2],
    g-sensitivity [rad/s per m/s^2] (row: gyro, column: specific force axis)."""

    accel_matrix: np.ndarray
    accel_bias_mps2: np.ndarray
    gyro_matrix: np.ndarray
    gyro_bias_radps: np.ndarray
    g_sens: np.ndarray

    def calibrated_force(self, raw_mps2: np.ndarray) -> np.ndarray:
        """imucal's calibrated accelerometer (N, 3) [m/s^2]."""
        return (raw_mps2 - self.accel_bias_mps2) @ np.linalg.inv(self.accel_matrix).T

    def rate_without_g_sens(self, session: Session) -> np.ndarray:
        """The session's rates with imucal's ``K_ga a`` taken out (a: its calibrated force):
        the record in the 24-coefficient model, if imucal's g-sensitivity is right."""
        return session.rate_radps - self.calibrated_force(session.force_mps2) @ self.g_sens.T

    def theta(self) -> np.ndarray:
        """(24,) the coefficients in the fit's order and SI: b, B row-major, a, A row-major."""
        eye = np.eye(3)
        return np.concatenate([self.gyro_bias_radps, (self.gyro_matrix - eye).ravel(),
                               self.accel_bias_mps2, (self.accel_matrix - eye).ravel()])


def run_imucal(csv: Path, sections_json: Path) -> tuple[Ferraris, float, float]:
    """imucal's FerrarisCalibration as its example calls it: (result, wall s, CPU s)."""
    import pandas as pd
    from imucal import FerrarisCalibration, ferraris_regions_from_section_list

    data = pd.read_csv(csv, header=0, index_col=0)
    section_list = pd.read_json(sections_json).T
    cpu0, t0 = time.process_time(), time.perf_counter()
    regions = ferraris_regions_from_section_list(data, section_list)
    cal = FerrarisCalibration().compute(regions, sampling_rate_hz=RATE_HZ,
                                        from_acc_unit="m/s^2", from_gyr_unit="deg/s")
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    result = Ferraris(
        accel_matrix=np.asarray(cal.K_a) @ np.asarray(cal.R_a),
        accel_bias_mps2=np.asarray(cal.b_a, float),
        gyro_matrix=np.asarray(cal.K_g) @ np.asarray(cal.R_g),
        gyro_bias_radps=np.asarray(cal.b_g, float) * RAD_PER_DEG,
        g_sens=np.asarray(cal.K_ga, float) * RAD_PER_DEG)
    return result, wall, cpu


def holds_sequence(session: Session) -> Sequence:
    """imucal's six holds as the fit's sequence (the optional sequence of issue 31 §1), the
    samples between consecutive holds as the rotations."""
    static = tuple(Interval(s, e, s * session.period_s, e * session.period_s)
                   for s, e in (session.sections[h] for h in HOLDS))
    rotations, angles, axes = [], [], []
    for left, right in zip(static[:-1], static[1:], strict=True):
        rotations.append(Interval(left.end, right.first, left.end_s, right.start_s))
        turned = session.rate_radps[left.end:right.first].sum(axis=0) * session.period_s
        angles.append(float(np.linalg.norm(turned) / RAD_PER_DEG))
        axes.append(int(np.argmax(np.abs(turned))))
    return Sequence(static, tuple(rotations), tuple(angles), tuple(axes), 0.0)


def ours(session: Session, rate_radps: np.ndarray | None = None,
         sequence: Sequence | None = None) -> mp.ErrorModel:
    """Our fit on the session (its rates replaced by ``rate_radps`` if given; its own sequence
    detection unless ``sequence`` is given)."""
    dth, dv = session.increments(rate_radps)
    # imucal's model has no quadratic term: ours without it, so that the biases compare
    return mp.calibrate_error_model(dth, dv, session.period_s, SITE, sequence=sequence,
                                    quadratic=False)


@dataclass(frozen=True)
class GSensitivity:
    """imucal's ``K_ga`` beside what explains it, deg/h per g (row gyro, column axis held up):
    ``imucal``; ``earth_dphpg``, the Earth rate's vertical part Omega sin(lat) that Ferraris's
    difference of an axis up and down picks up on the diagonal (off the diagonal the horizontal
    part, up to Omega cos(lat), depends on headings the record does not give); the 1 sigma of
    each entry from the holds' white noise (``white_sigma``) and from the scatter of their
    1-s means (``block_sigma``: hand tremor and coloured noise included)."""

    imucal: np.ndarray
    earth_dphpg: float
    earth_horizontal_dphpg: float
    white_sigma: np.ndarray
    block_sigma: np.ndarray


def g_sensitivity(session: Session, ferraris: Ferraris) -> GSensitivity:
    """:class:`GSensitivity` of imucal's result on the session."""
    per_block = int(round(1.0 / session.period_s))
    white, block = np.zeros((3, 3)), np.zeros((3, 3))
    for j in range(3):
        var_w, var_b = np.zeros(3), np.zeros(3)
        for name in HOLDS[2 * j:2 * j + 2]:
            w = session.rate_radps[session.hold(name)]
            var_w += w.var(axis=0, ddof=1) / len(w)
            k = len(w) // per_block
            means = w[:k * per_block].reshape(k, per_block, 3).mean(axis=1)
            var_b += means.var(axis=0, ddof=1) / k
        scale = DPH_PER_RADPS * STANDARD_GRAVITY_MPS2 / (2.0 * IMUCAL_GRAV_MPS2)
        white[:, j], block[:, j] = np.sqrt(var_w) * scale, np.sqrt(var_b) * scale
    per_g = DPH_PER_RADPS * STANDARD_GRAVITY_MPS2
    omega_dph = RATE_RADPS * DPH_PER_RADPS * STANDARD_GRAVITY_MPS2 / IMUCAL_GRAV_MPS2
    return GSensitivity(ferraris.g_sens * per_g, omega_dph * math.sin(SITE.lat_rad),
                        omega_dph * math.cos(SITE.lat_rad), white, block)


@dataclass(frozen=True)
class HoldStillness:
    """How still one hold is: its length [s]; the tilt between the mean forces of its first
    and last :data:`HOLD_EDGE_S` [deg] (what the accelerometers see, free of any gyro bias);
    the attitude the gyros integrate over it with imucal's compensation [deg]; and the
    specific force's sample standard deviation, largest axis [m/s^2]."""

    name: str
    length_s: float
    tilt_deg: float
    gyro_turn_deg: float
    force_sd_mps2: float


def hold_stillness(session: Session, ferraris: Ferraris) -> list[HoldStillness]:
    """:class:`HoldStillness` of each of imucal's holds."""
    edge = int(round(HOLD_EDGE_S / session.period_s))
    rate = (ferraris.rate_without_g_sens(session) - ferraris.gyro_bias_radps) @ \
        np.linalg.inv(ferraris.gyro_matrix).T
    out = []
    for name in HOLDS:
        span = session.hold(name)
        f = session.force_mps2[span]
        u0, u1 = f[:edge].mean(axis=0), f[-edge:].mean(axis=0)
        cos = float(np.dot(u0, u1) / np.linalg.norm(u0) / np.linalg.norm(u1))
        turn = _chain_angle_deg(rate[span] * session.period_s)
        out.append(HoldStillness(name, len(f) * session.period_s,
                                 math.degrees(math.acos(min(cos, 1.0))), turn,
                                 float(np.max(f.std(axis=0)))))
    return out


def _chain_angle_deg(dtheta_rad: np.ndarray) -> float:
    """Angle [deg] of the rotation that compensated increments (N, 3) integrate to."""
    chain = mp._chain(np.ascontiguousarray(dtheta_rad), np.array([0]),
                      np.array([len(dtheta_rad)]), np.eye(3)[None], np.zeros((1, 3)))
    return float(np.linalg.norm(rotvec_from_dcm(chain[0, 0])) / RAD_PER_DEG)


@dataclass(frozen=True)
class TurnAngles:
    """One of imucal's turns: imucal's assumption (the held axis, :data:`IMUCAL_TURN_DEG`),
    the summed compensated rate [deg] about each body axis with imucal's model (Ferraris's
    W_s column, by construction 360 deg long) and with ours, the angle ours' chain integrates
    to net of whole turns [deg], and the tilt between the mean forces of the second before the
    section and the second after it [deg] (how well the hand came back)."""

    name: str
    imucal_sum_deg: np.ndarray
    ours_sum_deg: np.ndarray
    ours_net_deg: float
    tilt_deg: float


def turn_angles(session: Session, ferraris: Ferraris, model: mp.ErrorModel,
                rate_radps: np.ndarray | None = None) -> list[TurnAngles]:
    """:class:`TurnAngles` of imucal's three turns, ours' compensation applied to
    ``rate_radps`` (default: the session's)."""
    edge = int(round(HOLD_EDGE_S / session.period_s))
    imucal_rate = (ferraris.rate_without_g_sens(session) - ferraris.gyro_bias_radps) @ \
        np.linalg.inv(ferraris.gyro_matrix).T
    dth_ours, _ = mp.compensate(*session.increments(rate_radps), session.period_s, model)
    out = []
    for name in TURNS:
        span = session.hold(name)
        f = session.force_mps2
        u0 = f[span.start - edge:span.start].mean(axis=0)
        u1 = f[span.stop:span.stop + edge].mean(axis=0)
        cos = float(np.dot(u0, u1) / np.linalg.norm(u0) / np.linalg.norm(u1))
        out.append(TurnAngles(
            name, imucal_rate[span].sum(axis=0) * session.period_s / RAD_PER_DEG,
            dth_ours[span].sum(axis=0) / RAD_PER_DEG, _chain_angle_deg(dth_ours[span]),
            math.degrees(math.acos(min(cos, 1.0)))))
    return out


@dataclass(frozen=True)
class ModelResiduals:
    """A model's residuals on the record with only the positions' attitudes fitted (the fit's
    own measurements and whitening): the whitened sum of squares per measurement, and the RMS
    of each kind in its unit: each position's force [micro-g] and rate [deg/h]; each
    rotation's misclosure [deg] (also one by one)."""

    chi2_per_measurement: float
    force_rms_ug: float
    rate_rms_dph: float
    rotation_rms_deg: float
    rotation_deg: np.ndarray


def _damped_attitudes(prob: object, theta: np.ndarray, c0: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt over the attitudes alone (the coefficients in ``theta`` held):
    a step is taken only if it lowers the whitened sum of squares. Returns (residual,
    attitudes)."""
    n_par = len(theta)
    free = np.zeros(n_par, bool)
    free[mp._N_MODEL:] = True  # the attitudes' angles
    none = np.zeros(n_par, bool)
    r, jac = mp._jacobian(prob, theta, c0, free)
    cost, lam = float(r @ r), 1e-3
    for _ in range(60):
        u, sv, vt = np.linalg.svd(jac, full_matrices=False)
        ur = u.T @ r
        for _ in range(40):
            step = -(vt.T @ (sv / (sv**2 + lam * sv[0] ** 2) * ur))
            c_try = dcm_from_rotvec(-step.reshape(-1, 3)) @ c0
            r_try, _ = mp._jacobian(prob, theta, c_try, none)
            if float(r_try @ r_try) < cost:
                lam = max(lam / 3.0, 1e-12)
                break
            lam *= 4.0
        else:
            break
        gain = (cost - float(r_try @ r_try)) / cost
        c0, cost = c_try, float(r_try @ r_try)
        r, jac = mp._jacobian(prob, theta, c0, free)
        if gain < 1e-10:
            break
    return r, c0


def residuals_under(session: Session, theta24: np.ndarray, sequence: Sequence,
                    rate_radps: np.ndarray | None = None,
                    start_c_b_n: np.ndarray | None = None) -> ModelResiduals:
    """:class:`ModelResiduals` of the 24 coefficients ``theta24`` (SI, the fit's order) on the
    session (rates ``rate_radps`` if given) cut by ``sequence``: the fit's measurements and
    whitening, the attitudes alone fitted (damped, :func:`_damped_attitudes`) from
    ``start_c_b_n`` (P, 3, 3), or from the fit's first guesses on the record compensated with
    the model (the compensated gyros carried from position to position)."""
    dth, dv = session.increments(rate_radps)
    prob, _, _ = mp._problem(dth, dv, session.period_s, SITE, sequence)
    if start_c_b_n is None:
        b, bm = theta24[0:3], theta24[3:12].reshape(3, 3)
        a, am = theta24[12:15], theta24[15:24].reshape(3, 3)
        comp, _, _ = mp._problem(
            (dth - b * session.period_s) @ np.linalg.inv(np.eye(3) + bm).T,
            (dv - a * session.period_s) @ np.linalg.inv(np.eye(3) + am).T,
            session.period_s, SITE, sequence)
        start_c_b_n = mp._initial_attitudes(comp, None)
    n_p = len(prob.positions)
    coef = np.zeros(mp._N_MODEL)  # the 24, and the quadratic term where given (else zero)
    coef[:len(theta24)] = theta24
    theta = np.concatenate([coef, np.zeros(3 * n_p)])
    r, _ = _damped_attitudes(prob, theta, np.array(start_c_b_n, float))
    sf = np.stack([p.force_sigma_mps2 for p in prob.positions])
    sw = np.stack([p.rate_sigma_radps for p in prob.positions])
    r_f = r[:3 * n_p].reshape(n_p, 3) * sf / MPS2_PER_UG
    r_w = r[3 * n_p:6 * n_p].reshape(n_p, 3) * sw * DPH_PER_RADPS
    r_r = np.linalg.norm(r[6 * n_p:].reshape(-1, 3) * prob.rot_sigma_rad[:, None],
                         axis=1) / RAD_PER_DEG
    return ModelResiduals(float(np.mean(r**2)), float(np.sqrt(np.mean(np.sum(r_f**2, 1)))),
                          float(np.sqrt(np.mean(np.sum(r_w**2, 1)))),
                          float(np.sqrt(np.mean(r_r**2))), r_r)


def returned_chi2_per_dof(session: Session, model: mp.ErrorModel,
                          rate_radps: np.ndarray | None = None) -> float:
    """:func:`chi2_at_returned` on the session (rates ``rate_radps`` if given)."""
    return chi2_at_returned(*session.increments(rate_radps), session.period_s, SITE, model)


def chi2_at_returned(dth: np.ndarray, dv: np.ndarray, period_s: float, site: Site,
                     model: mp.ErrorModel) -> float:
    """The whitened residual's mean square per degree of freedom at the coefficients and
    attitudes the fit returned for the record (dth [rad], dv [m/s]) (N, 3) (its
    ``chi2_per_dof`` is the linear prediction after its last step; the two agree when it has
    converged)."""
    prob, _, _ = mp._problem(dth, dv, period_s, site, model.sequence)
    n_p = len(prob.positions)
    theta = np.concatenate([ours_theta(model), np.zeros(3 * n_p)])
    r, _ = mp._jacobian(prob, theta, model.attitudes_c_b_n, np.zeros(len(theta), bool))
    n_free = 21 + 3 * n_p - int(np.sum(~np.isfinite(model.gyro_matrix_ppm))) - int(
        np.sum(~np.isfinite(model.accel_matrix_ppm))) + int(
        np.sum(np.isfinite(model.accel_quadratic_ugpg2)))
    return float(r @ r / max(len(r) - n_free, 1))


def integration_spread_deg(session: Session, ferraris: Ferraris,
                           sequence: Sequence) -> np.ndarray:
    """(K,) how uncertain each rotation's integration of the rate samples is [deg]: the angle
    between the chains of the same (imucal-calibrated) samples as increments w_k T (what the
    fit takes) and as trapezoids (w_(k-1) + w_k) T / 2. The CSV holds rate samples, not
    increments; at the hand's up to 900 deg/s (9 deg a sample at 102.4 Hz) the two differ."""
    w = (session.rate_radps - ferraris.gyro_bias_radps) @ np.linalg.inv(ferraris.gyro_matrix).T
    rect = w * session.period_s
    trap = np.vstack([rect[:1], (w[1:] + w[:-1]) * (session.period_s / 2.0)])
    first = np.array([r.first for r in sequence.rotations], dtype=np.int64)
    end = np.array([r.end for r in sequence.rotations], dtype=np.int64)
    chains = [mp._chain(np.ascontiguousarray(d), first, end, np.eye(3)[None],
                        np.zeros((1, 3)))[0] for d in (rect, trap)]
    return np.array([np.linalg.norm(rotvec_from_dcm(a.T @ b)) / RAD_PER_DEG
                     for a, b in zip(chains[0], chains[1], strict=True)])


def rotation_sigma_deg(session: Session, sequence: Sequence) -> np.ndarray:
    """(K,) the fit's white-noise 1 sigma of each rotation's misclosure [deg]."""
    dth, dv = session.increments()
    prob, _, _ = mp._problem(dth, dv, session.period_s, SITE, sequence)
    return prob.rot_sigma_rad / RAD_PER_DEG


def norm_residuals_ug(session: Session, accel_matrix: np.ndarray,
                      accel_bias_mps2: np.ndarray) -> np.ndarray:
    """(6,) |compensated mean force| - g of each of imucal's holds [micro-g] (the site's g;
    free of any attitude, so the same yardstick for both models)."""
    g = float(gravity_mps2(SITE.lat_rad, SITE.height_m))
    out = []
    for name in HOLDS:
        mean = session.force_mps2[session.hold(name)].mean(axis=0)
        f = np.linalg.solve(accel_matrix, mean - accel_bias_mps2)
        out.append((np.linalg.norm(f) - g) / MPS2_PER_UG)
    return np.array(out)


def ours_theta(model: mp.ErrorModel) -> np.ndarray:
    """(27,) ours' coefficients in SI, the fit's order (the 24 and the quadratic term; what is
    not observable as zero)."""
    return model.theta(0)


def ours_accel(model: mp.ErrorModel) -> tuple[np.ndarray, np.ndarray]:
    """(I + A, a [m/s^2]) of ours."""
    c = model.compensation()
    return np.eye(3) + c.accel_matrix, c.accel_bias_mps2
