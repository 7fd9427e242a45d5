"""The three gyro-bias estimators of docs/method.md §3 with their 1 sigma, and the loop error model.

Body axes X right, Y forward, Z up; biases [rad/s] inside, deg/h (``_dph``) in
:class:`BiasEstimate`. Times: ``nav`` seconds count from the start of navigation (the end of the
alignment span); the estimates report record seconds (``nav_start_s`` added).

Error model (linear, level, used for every sigma; docs/method.md §2 signs). State
x = (V_E, V_N, Phi_E, Phi_N, Phi_U, E_E, E_N, E_U) with E the integral of the gyro noise (ENU):

    V_E' = -g Phi_N - K1 V_E + 2 W sinL V_N + a_E
    V_N' = +g Phi_E - K1 V_N - 2 W sinL V_E + a_N
    Phi' = -w_ie x Phi + dw_in - eps,   dw_in = (-(K2 + 1/R_M) V_N, (K2 + 1/R_N) V_E,
                                                 tanL V_E / R_N - K3 Phi_U)
    E'   = eps

eps (gyro) and a (accelerometer) are white in body axes with densities ARW and VRW, rotated to
ENU by C_ref. The exact controlled estimate averages C_hat^T w_in_hat ~ C^T (w_ie + dw_in +
Phi x w_ie) = C^T (w_ie + Phi' + eps), so its error over a window [t1, t2] is exactly
C^T (z(t2) - z(t1)) / W with z = Phi + E: the gyro noise mean plus the attitude change. This
is evaluated from the model's covariance (no fudge factor): the horizontal part is dominated by
accelerometer noise through the K2 dV loop, VRW sqrt(omega0 / (2 zeta)) / (g W) (docs/method.md §5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.core import timing
from pipeline.core.errors import CalibrationError, PipelineError
from pipeline.core.site import Position
from pipeline.core.units import DPH_PER_RADPS, SQRTS_PER_SQRTH, samples_in
from pipeline.core.vocabulary import Method
from pipeline.nav.blocks import ImuBlocks, as_blocks
from pipeline.nav.coloured import adjoint_gains, coloured_sigma
from pipeline.nav.earth import RATE_RADPS, earth_rate_enu, gravity_mps2, radii_m
from pipeline.nav.rotations import skew
from pipeline.nav.strapdown import NavConfig, Navigator, NavResult, attitude_errors


@dataclass(frozen=True)
class BiasEstimate:
    """A gyro-bias estimate, body axes X right, Y forward, Z up.

    method: a :class:`pipeline.core.vocabulary.Method`; bias_dph, sigma_dph (3,) [deg/h];
    window_start_s, window_end_s: the data used [record s]; running_time_s (K,) [record s, 1 Hz]
    with running_bias_dph, running_sigma_dph (K, 3): the estimate as the window grows (NaN where
    not yet defined); details: what was assumed (gains, passes, noise levels, eq. 14 form ...).
    """

    method: str
    bias_dph: np.ndarray
    sigma_dph: np.ndarray
    window_start_s: float
    window_end_s: float
    running_time_s: np.ndarray
    running_bias_dph: np.ndarray
    running_sigma_dph: np.ndarray
    details: dict[str, Any] = field(default_factory=dict)


# --- the linear error model ---------------------------------------------------------------


def _expm_taylor(a: np.ndarray, order: int = 12) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series ((..., n, n)).

    Kept instead of scipy.linalg.expm for speed on the 16 x 16 Van Loan blocks of
    LoopErrorModel (built for every candidate gain set; figures: benchmarks/README.md);
    tests/nav/test_scipy_oracles.py checks it against scipy's expm.
    """
    norm = float(np.max(np.abs(a).sum(axis=-1)))
    s = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.5 else 0
    x = a / (2.0**s)
    out = np.broadcast_to(np.eye(a.shape[-1]), a.shape).copy()
    term = out.copy()
    for k in range(1, order + 1):
        term = term @ x / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


class LoopErrorModel:
    """The linear error model of the module docstring for one gain set, on a 1-s grid.

    gains: (K1 [1/s], K2 [1/m], K3 [1/s]) (zeros: free mode); lat_rad, height_m: the site;
    c_ref: C_b^n used to rotate the body noise densities arw_radpss, vrw_mpss (3,) to ENU;
    step_s: the grid (1 s); tilt0_sigma_rad: 1 sigma of the initial level error (alignment).
    """

    N_STATE = 8

    def __init__(self, gains: tuple[float, float, float] | np.ndarray, *, lat_rad: float,
                 height_m: float, c_ref: np.ndarray, arw_radpss: np.ndarray,
                 vrw_mpss: np.ndarray, step_s: float = 1.0, tilt0_sigma_rad: float = 0.0) -> None:
        k1, k2, k3 = (float(v) for v in gains)
        g = float(gravity_mps2(lat_rad, height_m))
        r_m, r_n = (float(r) + height_m for r in radii_m(lat_rad))
        w_ie = earth_rate_enu(lat_rad)
        sl = math.sin(lat_rad)
        f = np.zeros((8, 8))
        f[0, 0], f[0, 1], f[0, 3] = -k1, 2 * RATE_RADPS * sl, -g
        f[1, 1], f[1, 0], f[1, 2] = -k1, -2 * RATE_RADPS * sl, g
        f[2:5, 2:5] = -skew(w_ie)
        f[2, 1] += -(k2 + 1.0 / r_m)
        f[3, 0] += k2 + 1.0 / r_n
        f[4, 0] += math.tan(lat_rad) / r_n
        f[4, 4] += -k3
        gmat = np.zeros((8, 6))  # inputs: eps (3, ENU), a (2 horizontal of 3, ENU)
        gmat[2:5, 0:3] = -np.eye(3)
        gmat[5:8, 0:3] = np.eye(3)
        gmat[0, 3], gmat[1, 4] = 1.0, 1.0
        c = np.asarray(c_ref, float)
        qc = np.zeros((6, 6))
        qc[0:3, 0:3] = c @ np.diag(np.asarray(arw_radpss, float) ** 2) @ c.T
        qc[3:6, 3:6] = c @ np.diag(np.asarray(vrw_mpss, float) ** 2) @ c.T
        # Van Loan: exp([[-F, G Qc G^T], [0, F^T]] dt) gives the exact discrete transition
        # and process-noise covariance of one step.
        n = 8
        vl = np.zeros((2 * n, 2 * n))
        vl[:n, :n] = -f
        vl[:n, n:] = gmat @ qc @ gmat.T
        vl[n:, n:] = f.T
        e = _expm_taylor(vl * step_s)
        self.a = e[n:, n:].T
        self.q = self.a @ e[:n, n:]
        self.q = 0.5 * (self.q + self.q.T)
        # Constant-input response: [[F, G], [0, 0]] for the deterministic transient.
        aug = np.zeros((n + 6, n + 6))
        aug[:n, :n], aug[:n, n:] = f, gmat
        self.b = _expm_taylor(aug * step_s)[:n, n:]
        self.f, self.step_s, self.c_ref = f, step_s, c
        self.p0 = np.zeros((8, 8))
        self.p0[2, 2] = self.p0[3, 3] = tilt0_sigma_rad**2

    def covariance(self, n_steps: int) -> np.ndarray:
        """(n_steps + 1, 8, 8) state covariance at t = 0, step, ... from P0 at t = 0."""
        p = np.empty((n_steps + 1, 8, 8))
        p[0] = self.p0
        for k in range(n_steps):
            p[k + 1] = self.a @ p[k] @ self.a.T + self.q
        return p

    def powers(self, n: int) -> np.ndarray:
        """(n + 1, 8, 8) A^0 .. A^n."""
        out = np.empty((n + 1, 8, 8))
        out[0] = np.eye(8)
        for k in range(n):
            out[k + 1] = self.a @ out[k]
        return out

    def window_cov_body(self, p: np.ndarray, a_pow: np.ndarray, i1: np.ndarray,
                        i2: np.ndarray) -> np.ndarray:
        """(P, 3, 3) body covariance [(rad/s)^2] of the window-mean estimate error.

        Windows [i1, i2] in grid steps; error = C^T H (x(i2) - x(i1)) / W, H picks Phi + E;
        Cov = H (P2 + P1 - A^(i2-i1) P1 - P1 A^T^(i2-i1)) H^T / W^2.
        """
        h = np.zeros((3, 8))
        h[:, 2:5] = np.eye(3)
        h[:, 5:8] = np.eye(3)
        i1, i2 = np.asarray(i1, int), np.asarray(i2, int)
        p1, p2 = p[i1], p[i2]
        cross = a_pow[i2 - i1] @ p1
        d = p2 + p1 - cross - np.swapaxes(cross, -1, -2)
        w = ((i2 - i1) * self.step_s)[:, None, None]
        cov_enu = h @ d @ h.T / w**2
        return self.c_ref.T @ cov_enu @ self.c_ref

    def transient(self, eps_enu_radps: np.ndarray, n_steps: int) -> np.ndarray:
        """(n_steps + 1, 8) state response from x = 0 to a constant gyro error eps (ENU)."""
        u = np.concatenate([np.asarray(eps_enu_radps, float), np.zeros(3)])
        x = np.zeros((n_steps + 1, 8))
        bu = self.b @ u
        for k in range(n_steps):
            x[k + 1] = self.a @ x[k] + bu
        return x

    def window_bias_body(self, x_det: np.ndarray, i1: np.ndarray, i2: np.ndarray) -> np.ndarray:
        """(P, 3) body error [rad/s] of the window mean due to the deterministic transient:
        C^T (Phi(i2) - Phi(i1)) / W (the E part is the bias itself)."""
        i1, i2 = np.asarray(i1, int), np.asarray(i2, int)
        dphi = x_det[i2, 2:5] - x_det[i1, 2:5]
        return dphi / ((i2 - i1) * self.step_s)[:, None] @ self.c_ref

    def transient_matrix(self, i1: np.ndarray, i2: np.ndarray) -> np.ndarray:
        """(P, 3, 3) T of the windows [i1, i2] (grid steps): the window mean's error from the
        loop's response to a constant body bias b, started from x = 0 at t = 0, is T b
        (column j: :meth:`window_bias_body` of the response to the unit bias on body axis j).
        The estimate of a bias b is (I + T) b plus noise: linear, so it can be undone."""
        i1, i2 = np.asarray(i1, int), np.asarray(i2, int)
        n = int(i2.max())
        cols = [self.window_bias_body(self.transient(self.c_ref[:, j], n), i1, i2)
                for j in range(3)]
        return np.stack(cols, axis=-1)

    def prefix_sum_covariance(self, m: np.ndarray) -> np.ndarray:
        """(K, J, J) covariance of r_k = sum_(i<=k) M_i x_i, i = 1 .. K, of the noise state
        (x_(i+1) = A x_i + w_i from x_0 ~ P0, Cov w = Q), m (K, J, 8): a forward recursion of
        the joint covariance of (x, r): Cov(x', r') = A P_xr + P' M^T, Cov(r', r') = P_rr
        + M A P_xr + (M A P_xr)^T + M P' M^T with P' = A P A^T + Q. Exact, O(K), where
        realisations cost O(K R) and scatter by 1/sqrt(2 R)."""
        n, j = self.a.shape[0], m.shape[1]
        p = self.p0.copy()
        p_xr = np.zeros((n, j))
        p_rr = np.zeros((j, j))
        out = np.empty((m.shape[0], j, j))
        a, at = self.a, self.a.T
        for i in range(m.shape[0]):
            p = a @ p @ at + self.q
            c = a @ p_xr
            mc = m[i] @ c
            p_rr = p_rr + mc + mc.T + m[i] @ p @ m[i].T
            p_xr = c + p @ m[i].T
            out[i] = p_rr
        return out

    def sample(self, n_steps: int, n_real: int, rng: np.random.Generator) -> np.ndarray:
        """(n_real, n_steps + 1, 8) noise realisations of the state on the grid (x(0) ~ P0)."""
        lq = np.linalg.cholesky(self.q + 1e-30 * np.eye(8))
        l0 = np.linalg.cholesky(self.p0 + 1e-30 * np.eye(8))
        x = np.empty((n_real, n_steps + 1, 8))
        x[:, 0] = rng.standard_normal((n_real, 8)) @ l0.T
        w = rng.standard_normal((n_steps, n_real, 8)) @ lq.T
        for k in range(n_steps):
            x[:, k + 1] = x[:, k] @ self.a.T + w[k]
        return x


# --- direct average ----------------------------------------------------------------------


def _window_index(start_s: float, end_s: float, period_s: float, n: int, what: str
                  ) -> tuple[int, int]:
    i1 = samples_in(start_s, period_s)
    i2 = samples_in(end_s, period_s)
    if not (0 <= i1 < i2 <= n):
        raise PipelineError(
            f"{what}: window {start_s:g}..{end_s:g} s: expected a non-empty span inside the "
            f"record of {n * period_s:g} s")
    return i1, i2


class DirectSums:
    """The sums of :func:`direct_estimate` fed block by block: samples of the window
    ``window_s`` [record s] of a record of ``n_samples`` at ``period_s``, cumulated in record
    order (the running estimate's 1-Hz values bit for bit those of one cumulative sum)."""

    def __init__(self, window_s: tuple[float, float], period_s: float, n_samples: int) -> None:
        self.i1, self.i2 = _window_index(window_s[0], window_s[1], period_s, n_samples,
                                         "direct estimate")
        self.period_s = float(period_s)
        self.per_s = samples_in(1.0, period_s)
        self.cum = np.zeros(3)
        self.run: list[np.ndarray] = []

    def update(self, start: int, dtheta_rad: np.ndarray) -> None:
        """Add the block (n, 3) [rad] of samples start..start + n (any of them may lie outside
        the window)."""
        a = max(start, self.i1)
        b = min(start + len(dtheta_rad), self.i2)
        if a >= b:
            return
        seg = np.asarray(dtheta_rad[a - start:b - start], float)
        cum = np.cumsum(np.concatenate([self.cum[None], seg]), axis=0)[1:]
        pos = np.arange(a - self.i1, b - self.i1)
        self.run.append(cum[(pos + 1) % self.per_s == 0])
        self.cum = cum[-1]

    @timing.timed("estimators")
    def result(self, *, c_ref: np.ndarray, lat_rad: float,
               arw_radpss: np.ndarray) -> BiasEstimate:
        """The estimate of :func:`direct_estimate` from everything fed (the whole window)."""
        period_s, i1, i2 = self.period_s, self.i1, self.i2
        w_ref = np.asarray(c_ref, float).T @ earth_rate_enu(lat_rad)
        w_s = (i2 - i1) * period_s
        bias = self.cum / w_s - w_ref
        run_cum = np.concatenate(self.run) if self.run else np.zeros((0, 3))
        idx = np.arange(1, len(run_cum) + 1) * self.per_s
        run_t = idx * period_s
        run_b = run_cum / run_t[:, None] - w_ref
        arw = np.asarray(arw_radpss, float)
        return BiasEstimate(
            method=Method.DIRECT,
            bias_dph=bias * DPH_PER_RADPS,
            sigma_dph=arw / math.sqrt(w_s) * DPH_PER_RADPS,
            window_start_s=i1 * period_s,
            window_end_s=i2 * period_s,
            running_time_s=i1 * period_s + run_t,
            running_bias_dph=run_b * DPH_PER_RADPS,
            running_sigma_dph=arw[None, :] / np.sqrt(run_t)[:, None] * DPH_PER_RADPS,
            details={"arw_dpsh": (arw * DPH_PER_RADPS / SQRTS_PER_SQRTH).tolist(),
                     "earth_rate_body_dph": (w_ref * DPH_PER_RADPS).tolist()},
        )


def direct_estimate(dtheta_rad: np.ndarray | ImuBlocks, *, period_s: float, c_ref: np.ndarray,
                    lat_rad: float, window_s: tuple[float, float],
                    arw_radpss: np.ndarray) -> BiasEstimate:
    """Direct average: mean(gyro) - C_ref^T w_ie(L) over ``window_s`` (record s).

    dtheta_rad (N, 3) [rad], or an :class:`pipeline.nav.blocks.ImuBlocks` read block by block
    (:class:`DirectSums`; the sums are cumulated in record order). sigma = ARW / sqrt(W) per
    body axis (white gyro noise; ARW [rad/sqrt(s)]). The running estimate at 1 Hz grows the
    window from its start. Every sample of the window counts, the disturbed ones too: a motion
    that comes back integrates to nothing, while leaving its seconds out would keep only the
    slow part of it (on the PSINS record, 0.3 deg/h).
    """
    if isinstance(dtheta_rad, ImuBlocks):
        source = dtheta_rad
    else:
        dth = np.asarray(dtheta_rad, float)
        source = as_blocks(dth, np.zeros_like(dth), period_s, None)
    sums = DirectSums(window_s, period_s, source.n_samples)
    at = sums.i1
    for block, _ in source.blocks(sums.i1, sums.i2):
        sums.update(at, block)
        at += len(block)
    return sums.result(c_ref=c_ref, lat_rad=lat_rad, arw_radpss=arw_radpss)


# --- controlled --------------------------------------------------------------------------


@dataclass(frozen=True)
class ControlledPrediction:
    """Predicted quality of the controlled estimate for a gain set and window (body, deg/h).

    window_nav_s: (start, end) [nav s]; sigma_dph (3,) from noise; transient_dph (3,) the
    residual of the loop's transient for the assumed bias; total_dph = RSS of both per axis.
    """

    window_nav_s: tuple[float, float]
    sigma_dph: np.ndarray
    transient_dph: np.ndarray

    @property
    def total_dph(self) -> np.ndarray:
        return np.hypot(self.sigma_dph, self.transient_dph)


@timing.timed("estimators")
def predict_controlled(model: LoopErrorModel, *, control_nav_s: tuple[float, float],
                       bias_guess_radps: np.ndarray, min_window_s: float = 5.0,
                       start_s: float | None = None) -> ControlledPrediction:
    """Best window start (or the given ``start_s``) inside the control span [nav s].

    The window ends at control end; its start minimises sum over axes of sigma^2 +
    transient^2, where the transient is the loop's response to ``bias_guess_radps`` (body,
    e.g. the direct estimate) from the aligned state and sigma comes from the record's noise.
    """
    c0, c1 = control_nav_s
    i_end = int(math.floor((c1 - c0) / model.step_s + 1e-9))
    if i_end < 2:
        raise PipelineError(
            f"controlled estimate: control span {c0:g}..{c1:g} s: expected at least 2 s")
    p = model.covariance(i_end)
    a_pow = model.powers(i_end)
    x_det = model.transient(model.c_ref @ np.asarray(bias_guess_radps, float), i_end)
    if start_s is None:
        i1 = np.arange(0, max(1, i_end - int(math.ceil(min_window_s / model.step_s))) + 1)
        i1 = i1[i1 < i_end]
    else:
        i1 = np.array([int(round((start_s - c0) / model.step_s))])
        if not 0 <= i1[0] < i_end:
            raise PipelineError(f"controlled estimate: window start {start_s:g} s: expected it "
                                f"inside the control span {c0:g}..{c1:g} s")
    i2 = np.full_like(i1, i_end)
    cov = model.window_cov_body(p, a_pow, i1, i2)
    sig = np.sqrt(np.maximum(np.diagonal(cov, axis1=-2, axis2=-1), 0.0))
    tr = model.window_bias_body(x_det, i1, i2)
    cost = np.sum(sig**2 + tr**2, axis=1)
    j = int(np.argmin(cost))
    return ControlledPrediction(
        window_nav_s=(c0 + i1[j] * model.step_s, c0 + i_end * model.step_s),
        sigma_dph=sig[j] * DPH_PER_RADPS,
        transient_dph=np.abs(tr[j]) * DPH_PER_RADPS,
    )


@timing.timed("estimators")
def controlled_estimate(nav_time_s: np.ndarray, nav_rate_body_radps: np.ndarray,
                        velocity_enu_mps: np.ndarray, heading_error_rad: np.ndarray, *,
                        c_ref: np.ndarray, lat_rad: float, height_m: float,
                        gains: tuple[float, float, float], window_nav_s: tuple[float, float],
                        model: LoopErrorModel, nav_start_s: float) -> BiasEstimate:
    """Controlled estimate, exact form of docs/method.md §3, from one controlled navigator run.

    nav_time_s (M,): end of each output block [nav s]; nav_rate_body_radps (M, 3) block means of
    C_hat^T (w_ie(L_hat) + w_en + w_c); velocity_enu_mps (M, 2); heading_error_rad (M,)
    H_hat - H_ref. bias = mean over the window of nav_rate_body - C_ref^T w_ie(L), which is
    (I + T) b plus noise in a window that starts before the loop has settled: T
    (:meth:`LoopErrorModel.transient_matrix`) is undone, in the final and every running
    estimate (details["transient_correction_dph"]: what that changed). The eq. 14 form
    C_ref^T (-(K2 + 1/R) V_N, (K2 + 1/R) V_E, -K3 dH) is in details, not undone. sigma and the
    running sigma come from ``model`` (the record's noise through the loop and the window, and
    through (I + T)^-1).
    """
    t = np.asarray(nav_time_s, float)
    dt = t[1] - t[0] if len(t) > 1 else t[0]
    t_start = t - dt
    sel = (t_start >= window_nav_s[0] - 1e-9) & (t <= window_nav_s[1] + 1e-9)
    if not np.any(sel):
        raise PipelineError(f"controlled estimate: window {window_nav_s}: no navigator output "
                            "inside it")
    w_ref = np.asarray(c_ref, float).T @ earth_rate_enu(lat_rad)
    rate = np.asarray(nav_rate_body_radps, float)[sel]
    bias = rate.mean(axis=0) - w_ref
    k1, k2, k3 = gains
    r_m, r_n = (float(r) + height_m for r in radii_m(lat_rad))
    v = np.asarray(velocity_enu_mps, float)[sel]
    dh = np.asarray(heading_error_rad, float)[sel]
    eps14 = np.array([-(k2 + 1.0 / r_m) * v[:, 1].mean(), (k2 + 1.0 / r_n) * v[:, 0].mean(),
                      -k3 * dh.mean()])
    bias14 = np.asarray(c_ref, float).T @ eps14
    # Running estimate at 1 Hz: cumulative means from the window start.
    per_s = max(1, int(round(1.0 / dt)))
    if len(rate) < per_s:
        raise CalibrationError(
            f"controlled estimate: its window {window_nav_s[0]:.2f}..{window_nav_s[1]:.2f} s "
            f"holds {len(rate) * dt:.2f} s of navigator output, less than the 1 s its running "
            "estimate is made of: expected a longer control_s", field="control_s")
    cum = np.cumsum(rate, axis=0)
    idx = np.arange(per_s, len(rate) + 1, per_s)
    run_b = cum[idx - 1] / idx[:, None] - w_ref
    w_len = float(sel.sum() * dt)
    # Sigma from the model: window [i1, i2] on its 1-s grid.
    step = model.step_s
    i1 = int(round(window_nav_s[0] / step))
    n_run = len(idx)
    i2 = i1 + np.maximum(1, np.round(idx * dt / step).astype(int))
    i_full = i1 + max(1, int(round(w_len / step)))
    n_grid = int(max(i2.max(), i_full))
    p = model.covariance(n_grid)
    a_pow = model.powers(n_grid)
    i1s, i2s = np.full(n_run + 1, i1), np.concatenate([i2, [i_full]])
    # Each window mean is (I + T) b + noise (T: the loop's transient, LoopErrorModel.
    # transient_matrix); solved for b, the noise's covariance goes through (I + T)^-1 too.
    undo = np.linalg.inv(np.eye(3) + model.transient_matrix(i1s, i2s))
    means = np.einsum("pij,pj->pi", undo, np.concatenate([run_b, bias[None]]))
    cov = undo @ model.window_cov_body(p, a_pow, i1s, i2s) @ np.swapaxes(undo, -1, -2)
    sig = np.sqrt(np.maximum(np.diagonal(cov, axis1=-2, axis2=-1), 0.0)) * DPH_PER_RADPS
    win_rec = (nav_start_s + float(t_start[sel][0]), nav_start_s + float(t[sel][-1]))
    return BiasEstimate(
        method=Method.CONTROLLED,
        bias_dph=means[-1] * DPH_PER_RADPS,
        sigma_dph=sig[-1],
        window_start_s=win_rec[0],
        window_end_s=win_rec[1],
        running_time_s=win_rec[0] + idx * dt,
        running_bias_dph=means[:-1] * DPH_PER_RADPS,
        running_sigma_dph=sig[:-1],
        details={
            "gains": {"k1_per_s": k1, "k2_per_m": k2, "k3_per_s": k3},
            "eq14_bias_dph": (bias14 * DPH_PER_RADPS).tolist(),
            "transient_correction_dph": ((means[-1] - bias) * DPH_PER_RADPS).tolist(),
            "form": "exact: mean(C_hat^T (w_ie(L_hat) + w_en + w_c)) - C_ref^T w_ie(L), "
                    "the loop's transient undone: (I + T)^-1",
            "sigma_model": "linear loop error model, white ARW/VRW of the record, Van Loan",
        },
    )


# --- traditional (free mode, full-model Gauss-Newton) ------------------------------------


def _free_residuals(nav: Any, c_ref: np.ndarray, every: int) -> np.ndarray:
    """(B, K, 3) observed free-mode errors (V_E, V_N, H_hat - H_ref) at every ``every``-th
    navigator output (a NavResult or a feed's NavOutputs; the heading errors a block of
    outputs at a time, :func:`pipeline.nav.strapdown.attitude_errors`)."""
    v = nav.velocity_enu_mps[:, every - 1::every]
    dh = attitude_errors(nav.c_b_n[:, every - 1::every], c_ref)[..., 2]
    return np.concatenate([v, dh[..., None]], axis=-1)


def free_residuals(outputs: Any, c_ref: np.ndarray) -> np.ndarray:
    """(B, M, 3) V_E, V_N [m/s] and heading error H_hat - H_ref [rad] of every output of a
    navigator feed (NavOutputs) or run (NavResult): what the traditional fit keeps of a pass
    (3 of the 19 numbers an output), so a caller feeding :func:`traditional_first_pass`'s
    navigator converts each feed as it comes and gives their concatenation as ``first_pass``."""
    return _free_residuals(outputs, np.asarray(c_ref, float), 1)


def _residual_pass(source: ImuBlocks, n_outputs: int, c_ref: np.ndarray,
                   nav: Navigator) -> np.ndarray:
    """:func:`free_residuals` of ``nav`` fed the first ``n_outputs`` outputs' samples of
    ``source`` block by block (the navigator's outputs are never held whole: B = 6 at 1 Hz,
    26 MB at 8 h; the same bits as one :func:`navigate`)."""
    dec = nav.config.decimation
    parts = [free_residuals(nav.feed(dth, dv), c_ref)
             for dth, dv in source.blocks(0, n_outputs * dec)]
    return np.concatenate(parts, axis=1)


#: Finite-difference steps of the traditional fit's Jacobian: 0.05 deg/h of bias, 5 urad of tilt.
_D_BIAS_RADPS = 0.05 / DPH_PER_RADPS
_D_TILT_RAD = 5e-6


def _pass_configurations(p: np.ndarray, c_ref: np.ndarray, decimation: int
                         ) -> tuple[np.ndarray, NavConfig]:
    """The initial attitudes (6, 3, 3) and navigator configurations of one Gauss-Newton pass at
    the fit state ``p`` (5,): the nominal run and one run per parameter stepped (gyro biases
    [rad/s], initial attitudes), free, outputs every ``decimation`` samples."""
    gb = np.tile(p[:3], (6, 1))
    gb[1:4] += np.eye(3) * _D_BIAS_RADPS
    tilt = np.zeros((6, 3))
    tilt[:, :2] = p[3:]
    tilt[4, 0] += _D_TILT_RAD
    tilt[5, 1] += _D_TILT_RAD
    c0 = (np.eye(3)[None] - skew(tilt)) @ np.asarray(c_ref, float)
    return c0, NavConfig(np.zeros((6, 3)), control_s=None, gyro_bias_radps=gb,
                         decimation=decimation)


#: Most residual epochs the traditional fit holds. Its arrays are per epoch (covariances,
#: Jacobians, prefix sums: about 2.5 kB an epoch, 210 MB for a day at one epoch a second), so a
#: record longer than this many seconds (9.1 h) is fitted at an epoch of a whole number of
#: seconds instead, keeping the fit under about 85 MB at any length. The residuals are
#: integrals of the noise (velocity and attitude errors, the Schuler and Earth periods of
#: 84 min and more), so a sample every few seconds carries what every second does; the
#: sigma is the model's on the grid used, so it stays exact (tests/nav/test_estimators.py).
MAX_FIT_EPOCHS = 32_768


def fit_epoch_outputs(n_samples: int, period_s: float, decimation: int,
                      max_epochs: int = MAX_FIT_EPOCHS) -> int:
    """Navigator outputs (of ``decimation`` samples each) per residual epoch of the traditional
    fit over ``n_samples``: those of one second, or of the fewest whole seconds that keep the
    epochs at most ``max_epochs`` (:data:`MAX_FIT_EPOCHS`)."""
    per_s = max(1, samples_in(1.0, decimation * period_s))
    seconds = n_samples // (decimation * per_s)
    return per_s * max(1, -(-seconds // max(1, max_epochs)))


def traditional_first_pass(*, n_samples: int, period_s: float, position: Position,
                           c_ref: np.ndarray, heading_ref_rad: float, decimation: int = 10,
                           max_epochs: int = MAX_FIT_EPOCHS) -> tuple[Navigator, int]:
    """The navigator of the traditional fit's first pass (no compensation yet, so it needs
    nothing the fit learns) and how many of the ``n_samples`` after alignment to feed it:
    a caller that reads the record anyway feeds it alongside and gives its outputs to
    :func:`traditional_estimate` (same ``max_epochs``) as ``first_pass`` (one pass over the
    record less)."""
    every = fit_epoch_outputs(n_samples, period_s, decimation, max_epochs)
    c0, config = _pass_configurations(np.zeros(5), c_ref, decimation * every)
    nav = Navigator(period_s, position, c0, heading_ref_rad, config)
    return nav, n_samples // (decimation * every) * (decimation * every)


def _quiet_epochs(quiet_s: np.ndarray, n_epochs: int, epoch_samples: int,
                  second_samples: int) -> np.ndarray:
    """(n_epochs,) 1.0 for each epoch of ``epoch_samples`` samples whose seconds (of
    ``second_samples`` samples, ``quiet_s`` one flag each) are all quiet, else 0.0. An epoch
    need not be a whole number of seconds (75 Hz with 8-sample outputs: 72-sample epochs);
    the incomplete second at the end of the record, which has no flag, counts as its last."""
    j = np.arange(n_epochs, dtype=np.int64)
    first = j * epoch_samples // second_samples
    last = np.minimum(((j + 1) * epoch_samples - 1) // second_samples, len(quiet_s) - 1)
    disturbed = np.concatenate([[0], np.cumsum(~quiet_s)])
    return (disturbed[last + 1] - disturbed[first] == 0).astype(float)


@dataclass(frozen=True)
class FitSettings:
    """How :func:`traditional_estimate` fits: Gauss-Newton ``passes``, samples per navigator
    output (``decimation``), the most residual epochs (``max_epochs``, :data:`MAX_FIT_EPOCHS`)
    and ``quiet_s``, a bool per second of navigation (None: all quiet); ``start_bias_radps``
    (3,) body [rad/s]: the compensation the first pass starts from (None: zero), so that a
    large bias is fitted from near its value, where the navigator's errors are linear in it."""

    passes: int = 3
    decimation: int = 10
    quiet_s: np.ndarray | None = None
    max_epochs: int = MAX_FIT_EPOCHS
    start_bias_radps: np.ndarray | None = None


#: The residual channels V_E, V_N, Phi_U (heading error) of the error model's state.
_RESIDUALS = [0, 1, 4]


def _fit_weights(model: LoopErrorModel, n_out: int, epoch_samples: int, period_s: float,
                 quiet_s: np.ndarray | None) -> np.ndarray:
    """(K, 3) weights of the residuals V_E, V_N, heading error: 1 / the model's noise std of
    each channel and epoch, zero for epochs holding a disturbed second."""
    p_x = model.covariance(n_out)[1:]  # (K, 8, 8) at x_1 .. x_K, from x_0 = 0
    std = np.sqrt(np.maximum(np.diagonal(p_x, axis1=1, axis2=2)[:, _RESIDUALS], 0.0))  # (K, 3)
    std = np.maximum(std, 1e-3 * std.max(axis=0))
    wts = 1.0 / std  # (K, 3)
    if quiet_s is not None:
        wts = wts * _quiet_epochs(np.asarray(quiet_s, bool), n_out, epoch_samples,
                                  max(1, samples_in(1.0, period_s)))[:, None]
    return wts


@dataclass(frozen=True)
class _GaussNewton:
    """The fit after its passes: state p (5,), the steps [deg/h] of each pass, the last pass's
    residuals y0 (K, 3) and Jacobian (K, 3, 5) and its step dp (5,)."""

    p: np.ndarray
    steps: list[list[float]]
    y0: np.ndarray
    jac: np.ndarray
    dp: np.ndarray


def _gauss_newton(source: ImuBlocks, n_out: int, every: int, wts: np.ndarray, *,
                  period_s: float, position: Position, c_ref: np.ndarray,
                  heading_ref_rad: float, fit: FitSettings,
                  first_pass: NavResult | np.ndarray | None) -> _GaussNewton:
    """``fit.passes`` Gauss-Newton passes, each one batched navigator over the record."""
    d_bias, d_tilt = _D_BIAS_RADPS, _D_TILT_RAD
    p = np.zeros(5)
    if fit.start_bias_radps is not None:
        p[:3] = fit.start_bias_radps
        first_pass = None  # the uncompensated first pass is not the start's
    steps: list[list[float]] = []
    jac = y0 = None
    for i in range(max(1, fit.passes)):
        # Outputs only at the 1 Hz residuals (decimation * every samples): the attitude and
        # velocity there are those of the 10 Hz run bit for bit, at a tenth of its memory.
        if i == 0 and first_pass is not None:
            y = (first_pass if isinstance(first_pass, np.ndarray)
                 else free_residuals(first_pass, c_ref))[:, :n_out]
        else:
            c0, config = _pass_configurations(p, c_ref, fit.decimation * every)
            y = _residual_pass(source, n_out, c_ref,
                               Navigator(period_s, position, c0, heading_ref_rad, config))
        y0 = y[0]
        jac = np.stack([(y[k + 1] - y0) / (d_bias if k < 3 else d_tilt) for k in range(5)],
                       axis=-1)  # (K, 3, 5)
        jw = jac * wts[..., None]
        a_mat = np.einsum("kci,kcj->ij", jw, jw)
        b_vec = np.einsum("kci,kc->i", jw, y0 * wts)
        dp = -np.linalg.solve(a_mat, b_vec)
        p = p + dp
        steps.append((dp[:3] * DPH_PER_RADPS).tolist())
    assert jac is not None and y0 is not None
    return _GaussNewton(p, steps, y0, jac, dp)


@timing.timed("estimators")
def traditional_estimate(dtheta_rad: np.ndarray | ImuBlocks, dv_mps: np.ndarray | None, *,
                         period_s: float, position: Position, c_ref: np.ndarray,
                         heading_ref_rad: float, arw_radpss: np.ndarray, vrw_mpss: np.ndarray,
                         nav_start_s: float, fit: FitSettings | None = None,
                         coloured_radps: tuple[np.ndarray, np.ndarray] | None = None,
                         first_pass: NavResult | np.ndarray | None = None) -> BiasEstimate:
    """Traditional estimate: fit the gyro biases to the free-mode errors of the whole record.

    dtheta_rad, dv_mps (N, 3): the record after alignment (navigation starts at sample 0,
    ``nav_start_s`` record seconds); or ``dtheta_rad`` an :class:`pipeline.nav.blocks.ImuBlocks`
    (``dv_mps`` None) that each pass reads block by block. The fit state p = (beta_X, beta_Y,
    beta_Z body [rad/s], Phi_E0, Phi_N0 [rad]): the initial level error is fitted too (alignment
    leaves noise in the tilt; its Schuler response, sin(nu t), would otherwise leak into the
    biases), the initial heading is known (H_ref) and the accelerometer leakage is unobservable
    (docs/method.md §5), so it is not in the state. Each Gauss-Newton pass runs ONE batched
    navigator (fed block by block, only its residuals kept): the nominal run with the current
    compensation and one perturbed run per parameter (finite-difference Jacobian through the
    navigator itself), solves the weighted normal equations of the 1-Hz residuals (V_E, V_N,
    heading error) and compensates; ``fit.passes`` passes (3 converge at 1-10 deg/h). The residual
    epochs are seconds, or whole numbers of seconds beyond ``fit.max_epochs`` of them
    (:data:`MAX_FIT_EPOCHS`, :func:`fit_epoch_outputs`); the running estimate is at the epochs.

    Weights: 1 / (noise std of each channel and second), from the covariance of the linear
    free-mode error model driven by the record's ARW/VRW. sigma: the fitted biases' error is
    linear in the model's (integrated, non-white) noise state, so its covariance follows
    exactly from the model's (:meth:`LoopErrorModel.prefix_sum_covariance`; the first form used 200
    realisations, slower and with 5 % scatter). Running estimate and its sigma at
    1 Hz: prefix sums of the final pass's normal equations (NaN for the first 60 s).
    ``fit.quiet_s`` bool per second of navigation (``samples_in(1.0, period_s)`` samples): an epoch
    that holds any disturbed second gets zero weight (the navigator tracks a real rotation; a
    real displacement shows only while it happens).
    ``coloured_radps``: (B [rad/s], K [rad/s/sqrt(s)]) per body axis, the record's bias
    instability and rate random walk; their share of the error against the window's mean bias
    goes to details["sigma_coloured_dph"] (:mod:`pipeline.nav.coloured`; sigma_dph stays the
    white part). ``first_pass``: the outputs of :func:`traditional_first_pass`'s navigator fed
    the record, or their :func:`free_residuals` (the first pass is then not run here).
    """
    fit = fit or FitSettings()
    decimation = fit.decimation
    source = as_blocks(dtheta_rad, dv_mps, period_s, None)
    c_ref = np.asarray(c_ref, float)
    every = fit_epoch_outputs(source.n_samples, period_s, decimation, fit.max_epochs)
    n_out = source.n_samples // decimation // every
    if n_out * every * decimation * period_s < 120.0 - 1e-9:
        raise PipelineError(f"traditional estimate: {source.n_samples * period_s:g} s of "
                            "navigation: expected at least 120 s")
    model = LoopErrorModel((0.0, 0.0, 0.0), lat_rad=position.lat_rad,
                           height_m=position.height_m, c_ref=c_ref, arw_radpss=arw_radpss,
                           vrw_mpss=vrw_mpss, step_s=every * decimation * period_s)
    wts = _fit_weights(model, n_out, every * decimation, period_s, fit.quiet_s)
    gn = _gauss_newton(source, n_out, every, wts, period_s=period_s, position=position,
                       c_ref=c_ref, heading_ref_rad=heading_ref_rad, fit=fit,
                       first_pass=first_pass)
    return _fit_result(model, gn, wts, n_out, c_ref, nav_start_s, coloured_radps)


def _fit_result(model: LoopErrorModel, gn: _GaussNewton, wts: np.ndarray, n_out: int,
                c_ref: np.ndarray, nav_start_s: float,
                coloured_radps: tuple[np.ndarray, np.ndarray] | None) -> BiasEstimate:
    """The traditional BiasEstimate of the fit: running estimate and sigma at the epochs, the
    model's exact sigma and the coloured terms' share (:func:`traditional_estimate`)."""
    p, steps, y0, jac, dp = gn.p, gn.steps, gn.y0, gn.jac, gn.dp
    # y0 is at the compensation before the last step; linearised residual at the final p:
    y_fin = y0 + np.einsum("kci,i->kc", jac, dp)
    jw = jac * wts[..., None]
    a_k = np.cumsum(np.einsum("kci,kcj->kij", jw, jw), axis=0)
    b_k = np.cumsum(np.einsum("kci,kc->ki", jw, y_fin * wts), axis=0)
    t_run = np.arange(1, n_out + 1) * model.step_s
    ok = t_run >= 60.0
    run_b = np.full((n_out, 3), np.nan)
    run_s = np.full((n_out, 3), np.nan)
    idx = np.flatnonzero(ok)
    run_b[idx] = (p[None, :] - np.linalg.solve(a_k[idx], b_k[idx][..., None])[..., 0])[:, :3]
    # The fit's error is linear in the model's noise state: rhs_k = sum_(i<=k) M_i x_i with
    # M_i = jw_i^T diag(wts_i) H (H picks the residual channels); sigma from its covariance.
    m_k = np.zeros((n_out, 5, 8))
    m_k[:, :, _RESIDUALS] = np.swapaxes(jw * wts[..., None], 1, 2)
    a_full = a_k[-1]
    cov_rhs = model.prefix_sum_covariance(m_k)  # (K, 5, 5)
    inv_a = np.linalg.inv(a_k[idx])
    cov_fit = inv_a @ cov_rhs[idx] @ np.swapaxes(inv_a, 1, 2)
    run_s[idx] = np.sqrt(np.diagonal(cov_fit, axis1=1, axis2=2)[:, :3])
    inv_full = np.linalg.inv(a_full)
    sigma = np.sqrt(np.diag(inv_full @ cov_rhs[-1] @ inv_full.T)[:3])
    sigma_coloured: dict[str, list[float]] = {}
    if coloured_radps is not None:
        # The fitted bias error is linear in the coloured rate u (K, 3) held on the grid:
        # -(A^-1 sum_k M_k x_(k+1))[:3] minus the window mean of u; its gains by one adjoint
        # pass (pipeline.nav.coloured).
        g = adjoint_gains(model.a, model.b[:, 0:3] @ c_ref, m_k)  # (K, 5, 3): rhs per u
        g = -np.einsum("ij,kja->kia", inv_full, g)[:, :3]
        g -= np.eye(3)[None] / n_out
        sigma_coloured = coloured_sigma(g, model.step_s, *coloured_radps)
    end_s = nav_start_s + n_out * model.step_s
    last = float(np.max(np.abs(np.asarray(steps[-1]))))
    return BiasEstimate(
        method=Method.TRADITIONAL,
        bias_dph=p[:3] * DPH_PER_RADPS,
        sigma_dph=sigma * DPH_PER_RADPS,
        window_start_s=float(nav_start_s),
        window_end_s=float(end_s),
        running_time_s=nav_start_s + t_run,
        running_bias_dph=run_b * DPH_PER_RADPS,
        running_sigma_dph=run_s * DPH_PER_RADPS,
        details={
            "passes": len(steps),
            "step_dph_per_pass": steps,
            "converged": bool(last < 0.1 * float(np.min(sigma)) * DPH_PER_RADPS),
            "epoch_s": float(model.step_s),
            "initial_tilt_urad": (p[3:] * 1e6).tolist(),
            "fit_state": "gyro bias X,Y,Z + initial level error Phi_E0, Phi_N0; heading known",
            "sigma_model": "covariance of the linear free-mode error model (record ARW/VRW) "
                           "through the same weighted linearised fit, exact",
            "residual_rms_weighted": float(np.sqrt(np.mean((y_fin * wts) ** 2))),
            "sigma_coloured_dph": sigma_coloured,
        },
    )


def controlled_coloured_sigma(model: LoopErrorModel, window_nav_s: tuple[float, float],
                              coloured_radps: tuple[np.ndarray, np.ndarray]
                              ) -> dict[str, list[float]]:
    """1 sigma [deg/h] per body axis of the controlled estimate's error against the window's
    mean bias from each coloured term (B [rad/s], K [rad/s/sqrt(s)] per body axis): the loop's
    attitude response to the wandering bias, C^T (Phi(t2) - Phi(t1)) / W (module docstring),
    on the model's grid from the start of control, its variance exact
    (:func:`pipeline.nav.coloured.coloured_sigma`)."""
    i1 = int(round(window_nav_s[0] / model.step_s))
    i2 = max(i1 + 1, int(round(window_nav_s[1] / model.step_s)))
    pick = np.zeros((3, 8))
    pick[:, 2:5] = np.eye(3)
    m_k = np.zeros((i2, 3, 8))  # weights on x_1 .. x_i2: +Phi(i2), -Phi(i1), body, / W
    m_k[i2 - 1] = model.c_ref.T @ pick / ((i2 - i1) * model.step_s)
    if i1 >= 1:
        m_k[i1 - 1] = -m_k[i2 - 1]
    g = adjoint_gains(model.a, model.b[:, 0:3] @ model.c_ref, m_k)
    return coloured_sigma(g, model.step_s, *coloured_radps)
