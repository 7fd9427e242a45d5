"""Batched strapdown navigator of a stationary unit: free and controlled modes in one call.

Mechanisation (docs/method.md §2, Savage's single-sample form), per sample k of period T:

- body increments, bias-compensated: a_k = dtheta_k - b_g T, u_k = dv_k - b_a T;
- attitude: rotation vector with previous-sample coning phi_k = a_k + a_{k-1} x a_k / 12,
  C_k = exp(-[zeta_k x]) C_{k-1} exp([phi_k x]) with the nav-frame rotation
  zeta_k = (w_ie(L) + w_en + w_c) T (ENU);
- velocity (ENU, V_U held 0, h known): du_k = u_k + rot_k + (a_{k-1} x u_k + u_{k-1} x a_k)/12
  (sculling), rot_k = a_k x u_k / 2 (the sensor increments are along moving axes); then
  V_k = V_{k-1} + (I - [zeta_k x]/2) C_{k-1} du_k + (-(2 w_ie + w_en) x V - K1 V) T,
  horizontal components;
- latitude and longitude by the trapezoid of V_N/(R_M+h), V_E/((R_N+h) cos L);
- control (controlled mode, while ``control_s`` holds): w_c = (-K2 V_N, +K2 V_E,
  -K3 (H_hat - H_ref)) and -K1 V (docs/method.md §2 signs).

Only the recursion is a loop, in one numba kernel (:func:`_kernel`). Bias removal and the
coning and sculling terms are computed per sample inside it, from the raw (N, 3) increments and
each configuration's bias row: materialising them as (B, 3, N) numpy arrays first (the first
plan, docs/design.md §2) cost more than the recursion itself for the B = 6 Gauss-Newton batches
(measured:
navigate B = 6 over 425,000 samples 0.44 s CPU -> 0.31 s, 850 -> 500 MB peak for `pipeline
run`; outputs equal bit for bit). The outputs are vectorised numpy. The kernel's ``py_func`` is
the per-sample plain-Python reference of the same code (benchmark and equivalence test).
Configurations are independent, so the kernel runs them in parallel threads (``numba.prange``
over the batch axis: up to 2x on the 2-core target machine, same numbers); the attitude lives
in nine scalars, not a (3, 3) scratch array (B = 6: 0.28 -> 0.23 s CPU).

Velocity increments: a real integrating accelerometer (and the simulator,
:mod:`pipeline.simulate`) reports the integral of the specific force along its own moving axes;
the rotation term a x u / 2 turns it into the body frame at the interval start. Without it a
unit at rest sees 0.5 T (w_ie x f) ~ 2e-6 m/s^2 at 100 Hz: negligible for any bias estimate
(0.2 ug), but a 1.6e-3 m/s Schuler oscillation in the perfect-IMU rest test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from pipeline.errors import PipelineError
from pipeline.nav.earth import A_M, E2, RATE_RADPS
from pipeline.nav.rotations import attitude_error


@dataclass(frozen=True)
class NavResult:
    """Outputs of :func:`navigate` at the end of every ``decimation``-th sample.

    Attributes:
        time_s: (M,) seconds since the start of sample 0: decimation T, 2 decimation T, ...
        c_b_n: (B, M, 3, 3) computed attitude C_b^n.
        velocity_enu_mps: (B, M, 2) computed V_E, V_N [m/s] (the error: truth is 0).
        lat_rad, lon_rad: (B, M) computed latitude and longitude [rad].
        control_rate_radps: (B, M, 3) mean over each output block of the control rate w_c
            applied (ENU) [rad/s]; 0 outside control.
        nav_rate_body_radps: (B, M, 3) mean over each output block of
            C_hat^T (w_ie(L_hat) + w_en + w_c) [rad/s], body X, Y, Z, with C_hat the attitude at
            the start of each sample (what the exact controlled estimator of docs/method.md §3
            averages).
        period_s: sample period T [s]; decimation: samples per output.
    """

    time_s: np.ndarray
    c_b_n: np.ndarray
    velocity_enu_mps: np.ndarray
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    control_rate_radps: np.ndarray
    nav_rate_body_radps: np.ndarray
    period_s: float
    decimation: int

    def attitude_error_rad(self, c_ref: np.ndarray) -> np.ndarray:
        """(B, M, 3) Phi [rad] with C_hat = (I - [Phi x]) C_ref; C_ref (3, 3) or (B, 3, 3).

        For a level unit the third component is the heading error H_hat - H_ref.
        """
        c_ref = np.asarray(c_ref, dtype=float)
        if c_ref.ndim == 3:
            c_ref = c_ref[:, None, :, :]
        return attitude_error(self.c_b_n, c_ref)


@numba.njit(cache=True, parallel=True)
def _kernel(dth, dv, gbt, abt, src, c0, lat0, lon0, height_m, period_s,
            heading_ref_rad, gains, ctrl_first, ctrl_end, decimation, c_out, v_out, lat_out,
            lon_out, wc_out, wnb_out):
    """The recursion. dth, dv (N, 3) raw body increments; batch b removes the bias increments
    gbt[src[b]], abt[src[b]] (P, 3) [rad], [m/s] and applies, per sample, the previous-sample
    coning and sculling terms and the rotation term a x u / 2 (module docstring).
    c0 (B, 3, 3); gains (B, 3); control on for samples ctrl_first[b] <= k < ctrl_end[b].
    Fills the (B, M, ...) outputs, M = N // decimation."""
    n_batch = gains.shape[0]
    n = dth.shape[0]
    m = n // decimation
    inv12 = 1.0 / 12.0
    t = period_s
    for b in numba.prange(n_batch):
        # The attitude C as nine scalars cij (row i, column j): kept in registers.
        c00 = c0[b, 0, 0]
        c01 = c0[b, 0, 1]
        c02 = c0[b, 0, 2]
        c10 = c0[b, 1, 0]
        c11 = c0[b, 1, 1]
        c12 = c0[b, 1, 2]
        c20 = c0[b, 2, 0]
        c21 = c0[b, 2, 1]
        c22 = c0[b, 2, 2]
        ve = 0.0
        vn = 0.0
        lat = lat0
        lon = lon0
        k1 = gains[b, 0]
        k2 = gains[b, 1]
        k3 = gains[b, 2]
        p = src[b]
        gb0 = gbt[p, 0]
        gb1 = gbt[p, 1]
        gb2 = gbt[p, 2]
        ab0 = abt[p, 0]
        ab1 = abt[p, 1]
        ab2 = abt[p, 2]
        acc_wc0 = 0.0
        acc_wc1 = 0.0
        acc_wc2 = 0.0
        acc_nb0 = 0.0
        acc_nb1 = 0.0
        acc_nb2 = 0.0
        for k in range(m * decimation):
            # Compensated increments: bias removed, previous-sample coning and sculling, the
            # rotation term; sample 0 is its own predecessor.
            kp = k - 1 if k > 0 else 0
            a0 = dth[k, 0] - gb0
            a1 = dth[k, 1] - gb1
            a2_ = dth[k, 2] - gb2
            u0 = dv[k, 0] - ab0
            u1 = dv[k, 1] - ab1
            u2 = dv[k, 2] - ab2
            ap0 = dth[kp, 0] - gb0
            ap1 = dth[kp, 1] - gb1
            ap2 = dth[kp, 2] - gb2
            up0 = dv[kp, 0] - ab0
            up1 = dv[kp, 1] - ab1
            up2 = dv[kp, 2] - ab2
            phi0 = (ap1 * a2_ - ap2 * a1) * inv12 + a0
            phi1 = (ap2 * a0 - ap0 * a2_) * inv12 + a1
            phi2 = (ap0 * a1 - ap1 * a0) * inv12 + a2_
            du0 = ((ap1 * u2 - ap2 * u1) + (up1 * a2_ - up2 * a1)) * inv12 + u0
            du1 = ((ap2 * u0 - ap0 * u2) + (up2 * a0 - up0 * a2_)) * inv12 + u1
            du2 = ((ap0 * u1 - ap1 * u0) + (up0 * a1 - up1 * a0)) * inv12 + u2
            du0 = du0 + (a1 * u2 - a2_ * u1) * 0.5
            du1 = du1 + (a2_ * u0 - a0 * u2) * 0.5
            du2 = du2 + (a0 * u1 - a1 * u0) * 0.5
            # Earth terms at the current computed latitude.
            sl = math.sin(lat)
            cl = math.cos(lat)
            w = math.sqrt(1.0 - E2 * sl * sl)
            rn = A_M / w + height_m
            rm = A_M * (1.0 - E2) / (w * w * w) + height_m
            wie_n = RATE_RADPS * cl
            wie_u = RATE_RADPS * sl
            wen_e = -vn / rm
            wen_n = ve / rn
            wen_u = ve * sl / (cl * rn)
            # Control rates (ENU) while control is on.
            on = ctrl_first[b] <= k < ctrl_end[b]
            if on:
                dh = math.atan2(c01, c11) - heading_ref_rad
                dh = dh - 2.0 * math.pi * math.floor((dh + math.pi) / (2.0 * math.pi))
                wc_e = -k2 * vn
                wc_n = k2 * ve
                wc_u = -k3 * dh
                kv = k1
            else:
                wc_e = 0.0
                wc_n = 0.0
                wc_u = 0.0
                kv = 0.0
            wn_e = wen_e + wc_e
            wn_n = wie_n + wen_n + wc_n
            wn_u = wie_u + wen_u + wc_u
            acc_wc0 += wc_e
            acc_wc1 += wc_n
            acc_wc2 += wc_u
            acc_nb0 += c00 * wn_e + c10 * wn_n + c20 * wn_u
            acc_nb1 += c01 * wn_e + c11 * wn_n + c21 * wn_u
            acc_nb2 += c02 * wn_e + c12 * wn_n + c22 * wn_u
            ze = wn_e * t
            zn = wn_n * t
            zu = wn_u * t
            # Velocity: specific force to n with the half-step nav-frame rotation, Coriolis,
            # transport rate and the -K1 V damping; vertical channel held.
            fe = c00 * du0 + c01 * du1 + c02 * du2
            fn = c10 * du0 + c11 * du1 + c12 * du2
            fu = c20 * du0 + c21 * du1 + c22 * du2
            dve = fe - 0.5 * (zn * fu - zu * fn)
            dvn = fn - 0.5 * (zu * fe - ze * fu)
            cor_u = 2.0 * wie_u + wen_u
            ve_new = ve + dve + (cor_u * vn - kv * ve) * t
            vn_new = vn + dvn + (-cor_u * ve - kv * vn) * t
            lat = lat + 0.5 * (vn + vn_new) / rm * t
            lon = lon + 0.5 * (ve + ve_new) / (rn * cl) * t
            ve = ve_new
            vn = vn_new
            # Attitude: C <- exp(-[zeta x]) C exp([phi x]).
            for side in range(2):
                if side == 0:
                    x = phi0
                    y = phi1
                    z = phi2
                else:
                    x = -ze
                    y = -zn
                    z = -zu
                a2 = x * x + y * y + z * z
                if a2 < 1e-6:
                    s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0
                    q = 0.5 - a2 / 24.0 + a2 * a2 / 720.0
                else:
                    a = math.sqrt(a2)
                    s = math.sin(a) / a
                    q = (1.0 - math.cos(a)) / a2
                # rot = I + s [v x] + q [v x]^2, [v x]^2 = v v^T - a2 I.
                r00 = 1.0 + q * (x * x - a2)
                r11 = 1.0 + q * (y * y - a2)
                r22 = 1.0 + q * (z * z - a2)
                r01 = -s * z + q * x * y
                r10 = s * z + q * x * y
                r02 = s * y + q * x * z
                r20 = -s * y + q * x * z
                r12 = -s * x + q * y * z
                r21 = s * x + q * y * z
                if side == 0:  # C <- C rot
                    n00 = c00 * r00 + c01 * r10 + c02 * r20
                    n01 = c00 * r01 + c01 * r11 + c02 * r21
                    n02 = c00 * r02 + c01 * r12 + c02 * r22
                    n10 = c10 * r00 + c11 * r10 + c12 * r20
                    n11 = c10 * r01 + c11 * r11 + c12 * r21
                    n12 = c10 * r02 + c11 * r12 + c12 * r22
                    n20 = c20 * r00 + c21 * r10 + c22 * r20
                    n21 = c20 * r01 + c21 * r11 + c22 * r21
                    n22 = c20 * r02 + c21 * r12 + c22 * r22
                else:  # C <- rot C
                    n00 = r00 * c00 + r01 * c10 + r02 * c20
                    n01 = r00 * c01 + r01 * c11 + r02 * c21
                    n02 = r00 * c02 + r01 * c12 + r02 * c22
                    n10 = r10 * c00 + r11 * c10 + r12 * c20
                    n11 = r10 * c01 + r11 * c11 + r12 * c21
                    n12 = r10 * c02 + r11 * c12 + r12 * c22
                    n20 = r20 * c00 + r21 * c10 + r22 * c20
                    n21 = r20 * c01 + r21 * c11 + r22 * c21
                    n22 = r20 * c02 + r21 * c12 + r22 * c22
                c00 = n00
                c01 = n01
                c02 = n02
                c10 = n10
                c11 = n11
                c12 = n12
                c20 = n20
                c21 = n21
                c22 = n22
            if (k + 1) % decimation == 0:
                o = (k + 1) // decimation - 1
                c_out[b, o, 0, 0] = c00
                c_out[b, o, 0, 1] = c01
                c_out[b, o, 0, 2] = c02
                c_out[b, o, 1, 0] = c10
                c_out[b, o, 1, 1] = c11
                c_out[b, o, 1, 2] = c12
                c_out[b, o, 2, 0] = c20
                c_out[b, o, 2, 1] = c21
                c_out[b, o, 2, 2] = c22
                v_out[b, o, 0] = ve
                v_out[b, o, 1] = vn
                lat_out[b, o] = lat
                lon_out[b, o] = lon
                wc_out[b, o, 0] = acc_wc0 / decimation
                wc_out[b, o, 1] = acc_wc1 / decimation
                wc_out[b, o, 2] = acc_wc2 / decimation
                wnb_out[b, o, 0] = acc_nb0 / decimation
                wnb_out[b, o, 1] = acc_nb1 / decimation
                wnb_out[b, o, 2] = acc_nb2 / decimation
                acc_wc0 = 0.0
                acc_wc1 = 0.0
                acc_wc2 = 0.0
                acc_nb0 = 0.0
                acc_nb1 = 0.0
                acc_nb2 = 0.0


def _batch_rows(value: np.ndarray | None, name: str, n_batch: int,
                width: int) -> np.ndarray | None:
    """``value`` as (B, width) float rows (a single (width,) row is repeated), or None."""
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.shape == (width,):
        arr = np.broadcast_to(arr, (n_batch, width))
    if arr.shape != (n_batch, width) or not np.all(np.isfinite(arr)):
        raise PipelineError(
            f"navigate: {name}: expected finite numbers of shape ({n_batch}, {width}), "
            f"got shape {np.shape(value)}"
        )
    return np.ascontiguousarray(arr)


def navigate(dtheta_rad: np.ndarray, dv_mps: np.ndarray, *, period_s: float, lat_rad: float,
             lon_rad: float, height_m: float, c_b_n0: np.ndarray, heading_ref_rad: float,
             gains: np.ndarray, control_s: np.ndarray | None = None,
             gyro_bias_radps: np.ndarray | None = None,
             accel_bias_mps2: np.ndarray | None = None, decimation: int = 10,
             reference: bool = False) -> NavResult:
    """Run B configurations of the strapdown navigator over one stationary record.

    Args:
        dtheta_rad, dv_mps: (N, 3) body increments [rad], [m/s]; navigation starts at the
            start of sample 0 (the caller slices off the alignment span).
        period_s: sample period T [s].
        lat_rad, lon_rad, height_m: initial position [rad], [rad], and the known height [m].
        c_b_n0: initial attitude C_b^n, (3, 3) for all or (B, 3, 3).
        heading_ref_rad: the known heading H_ref [rad] the heading control drives to.
        gains: (B, 3) rows [K1 1/s, K2 1/m, K3 1/s] (zeros = free); (3,) is one row.
        control_s: (B, 2) start, end of control [s from the start of sample 0]; sample k
            (spanning k T .. (k+1) T) is controlled when start <= k T < end. None: always.
        gyro_bias_radps, accel_bias_mps2: (B, 3) body biases subtracted from the increments
            before navigating [rad/s], [m/s^2]; None: none.
        decimation: samples per output (10 gives 10 Hz outputs at 100 Hz).
        reference: run the same kernel as plain Python (``_kernel.py_func``), the per-sample
            reference of the benchmark and the equivalence test (about 1e3 times slower).

    Returns:
        NavResult with M = N // decimation outputs per configuration.
    """
    dtheta = np.asarray(dtheta_rad, dtype=float)
    dv = np.asarray(dv_mps, dtype=float)
    if dtheta.ndim != 2 or dtheta.shape[1] != 3 or dv.shape != dtheta.shape:
        raise PipelineError(
            f"navigate: dtheta_rad {dtheta.shape}, dv_mps {dv.shape}: expected two (N, 3) "
            "arrays of the same length"
        )
    if not (np.all(np.isfinite(dtheta)) and np.all(np.isfinite(dv))):
        raise PipelineError("navigate: dtheta_rad/dv_mps: expected finite increments")
    if not (period_s > 0.0 and math.isfinite(period_s)):
        raise PipelineError(f"navigate: period_s={period_s!r}: expected a positive period")
    if not (isinstance(decimation, int | np.integer) and decimation >= 1):
        raise PipelineError(f"navigate: decimation={decimation!r}: expected an integer >= 1")
    n = dtheta.shape[0]
    if n < decimation:
        raise PipelineError(
            f"navigate: {n} samples: expected at least decimation={decimation} samples"
        )
    gain_rows = np.asarray(gains, dtype=float)
    if gain_rows.ndim == 1:
        gain_rows = gain_rows[None, :]
    if gain_rows.ndim != 2 or gain_rows.shape[1] != 3 or not np.all(np.isfinite(gain_rows)):
        raise PipelineError(
            f"navigate: gains: expected finite (B, 3) rows [K1, K2, K3], got shape "
            f"{np.shape(gains)}"
        )
    n_batch = gain_rows.shape[0]
    c0 = np.asarray(c_b_n0, dtype=float)
    if c0.shape == (3, 3):
        c0 = np.broadcast_to(c0, (n_batch, 3, 3))
    if c0.shape != (n_batch, 3, 3):
        raise PipelineError(
            f"navigate: c_b_n0: expected shape (3, 3) or ({n_batch}, 3, 3), got {c0.shape}"
        )
    ctrl = _batch_rows(control_s, "control_s", n_batch, 2)
    if ctrl is None:
        first = np.zeros(n_batch, dtype=np.int64)
        end = np.full(n_batch, n, dtype=np.int64)
    else:
        if np.any(ctrl[:, 1] < ctrl[:, 0]):
            raise PipelineError("navigate: control_s: expected start <= end in every row")
        first = np.ceil(ctrl[:, 0] / period_s - 1e-9).astype(np.int64)
        end = np.ceil(ctrl[:, 1] / period_s - 1e-9).astype(np.int64)
    gb = _batch_rows(gyro_bias_radps, "gyro_bias_radps", n_batch, 3)
    ab = _batch_rows(accel_bias_mps2, "accel_bias_mps2", n_batch, 3)
    if gb is None and ab is None:
        src = np.zeros(n_batch, dtype=np.int64)
    else:
        src = np.arange(n_batch, dtype=np.int64)
        gb = np.zeros((n_batch, 3)) if gb is None else gb
        ab = np.zeros((n_batch, 3)) if ab is None else ab
    # Bias increments per set, (P, 3) b T.
    gbt = np.zeros((1, 3)) * period_s if gb is None else gb * period_s
    abt = np.zeros((1, 3)) * period_s if ab is None else ab * period_s

    m = n // decimation
    c_out = np.empty((n_batch, m, 3, 3))
    v_out = np.empty((n_batch, m, 2))
    lat_out = np.empty((n_batch, m))
    lon_out = np.empty((n_batch, m))
    wc_out = np.empty((n_batch, m, 3))
    wnb_out = np.empty((n_batch, m, 3))
    kernel = _kernel.py_func if reference else _kernel
    kernel(np.ascontiguousarray(dtheta), np.ascontiguousarray(dv), gbt, abt,
           src, np.ascontiguousarray(c0), float(lat_rad), float(lon_rad),
            float(height_m), float(period_s), float(heading_ref_rad),
            np.ascontiguousarray(gain_rows), first, end, int(decimation),
            c_out, v_out, lat_out, lon_out, wc_out, wnb_out)
    return NavResult(
        time_s=np.arange(1, m + 1) * (decimation * period_s),
        c_b_n=c_out,
        velocity_enu_mps=v_out,
        lat_rad=lat_out,
        lon_rad=lon_out,
        control_rate_radps=wc_out,
        nav_rate_body_radps=wnb_out,
        period_s=float(period_s),
        decimation=int(decimation),
    )
