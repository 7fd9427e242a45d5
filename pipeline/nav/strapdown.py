"""Batched strapdown navigator of a stationary unit: free and controlled modes in one call.

Mechanisation (docs/method.md §2, Savage's single-sample form), per sample k of period T:

- body increments, bias-compensated: a_k = dtheta_k - b_g T, u_k = dv_k - b_a T;
- attitude: rotation vector with previous-sample coning phi_k = a_k + a_{k-1} x a_k / 12,
  C_k = exp(-[zeta_k x]) C_{k-1} exp([phi_k x]) with the nav-frame rotation
  zeta_k = (w_ie(L) + w_en + w_c) T (ENU; L, R_M, R_N those of the output block's start,
  below);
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
plan, docs/design.md §2) cost more than the recursion itself for the B = 6 Gauss-Newton
batches, in time and memory (outputs equal bit for bit). The outputs are vectorised numpy. The
kernel's ``py_func`` is the per-sample plain-Python reference of the same code (benchmark and
equivalence test).

Floating point: the kernel is compiled with LLVM's ``contract``, ``reassoc``, ``nsz`` and
``arcp`` flags (:data:`KERNEL_FASTMATH`: fused multiply-adds, reassociation, reciprocals; not
``nnan``/``ninf``/``afn``, so NaN and infinity keep their meaning and sin, cos, atan2 and sqrt
are libm's), faster than strict IEEE order while the estimates move far below their sigma
(figures: benchmarks/README.md). Outputs differ from ``py_func``'s by
rounding only (the test bounds it; 9e-12 m/s of velocity after 1000 s at 400 Hz), and
any split of a record still equals the whole record bit for bit: the same compiled code does the
same operations on each sample whatever the chunk.

Earth terms once an output block: the Earth rate, the radii of curvature and the latitude's
tangent and secant (a sine, a cosine, a square root and four divisions) are taken at the
latitude of the first sample of each output block (``decimation`` samples, the block of the
record's sample index, so any split holds) instead of every sample. Within a block the
computed latitude moves by v T decimation / R: 1.6e-9 rad at 1 m/s of velocity error and 0.1 s,
so the Earth rate is off by 1e-13 rad/s (2e-8 deg/h) at most, far below anything estimated;
the kernel is faster for it (figures: benchmarks/README.md).

Streaming: the kernel runs over one chunk of samples and carries everything the recursion has
(:class:`NavState`: attitude, velocity, position, the output block under way, the
predecessor sample of the coning and sculling terms) to the next; its inputs are bundled
(:class:`KernelConfig`, :class:`NavState`, :class:`NavOutputs`). :class:`Navigator` feeds
chunks, so a record of any length navigates in memory bounded by the chunk; any split equals
the whole record bit for bit (tests), at the speed of the single-call kernel it replaced.
Configurations are independent, so the kernel runs them in parallel threads (``numba.prange``
over the batch axis, same numbers); the attitude lives in nine scalars, not a (3, 3) scratch
array (figures: benchmarks/README.md).

Velocity increments: a real integrating accelerometer (and the simulator,
:mod:`pipeline.sim.record`) reports the integral of the specific force along its own moving axes;
the rotation term a x u / 2 turns it into the body frame at the interval start. Without it a
unit at rest sees 0.5 T (w_ie x f) ~ 2e-6 m/s^2 at 100 Hz: negligible for any bias estimate
(0.2 ug), but a 1.6e-3 m/s Schuler oscillation in the perfect-IMU rest test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from pipeline.core import timing
from pipeline.core.errors import PipelineError
from pipeline.core.site import Position
from pipeline.nav.blocks import ImuBlocks, as_blocks
from pipeline.nav.earth import A_M, E2, RATE_RADPS
from pipeline.nav.rotations import attitude_error, quat_from_dcm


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

    def attitude_error_rad(self, c_ref: np.ndarray, modes: slice | int = slice(None)
                           ) -> np.ndarray:
        """(B, M, 3) Phi [rad] with C_hat = (I - [Phi x]) C_ref; C_ref (3, 3), (B, 3, 3) or
        (B, M, 3, 3). ``modes``: the configurations (an int gives (M, 3) of that one).

        For a level unit the third component is the heading error H_hat - H_ref. Computed
        :data:`EPOCH_BLOCK` outputs at a time (:func:`attitude_errors`).
        """
        c_ref = np.asarray(c_ref, dtype=float)
        if c_ref.ndim == 3:
            c_ref = c_ref[:, None, :, :]
        if c_ref.ndim == 4:
            c_ref = c_ref[modes]
        return attitude_errors(self.c_b_n[modes], c_ref)


#: Navigator outputs per block of the vectorised conversions (attitude errors, quaternions):
#: their numpy temporaries are ~300 B an output and a configuration (quat_from_dcm's candidate
#: rows and masks), 180 MB for the (2, 288,000) outputs of 8 h taken whole; a block of 16,384
#: keeps them near 10 MB, and the same elementwise operations on slices give the same bits.
EPOCH_BLOCK = 1 << 14


def attitude_errors(c_b_n: np.ndarray, c_ref: np.ndarray) -> np.ndarray:
    """:func:`pipeline.nav.rotations.attitude_error` of (..., M, 3, 3) attitudes against
    ``c_ref`` (3, 3) or (..., 1 or M, 3, 3), :data:`EPOCH_BLOCK` outputs (axis -3) at a time:
    (..., M, 3) [rad], bit for bit the whole call."""
    c_b_n = np.asarray(c_b_n, dtype=float)
    c_ref = np.asarray(c_ref, dtype=float)
    m = c_b_n.shape[-3]
    per_epoch = c_ref.ndim >= 3 and c_ref.shape[-3] == m and m > 1
    out = np.empty(c_b_n.shape[:-2] + (3,))
    for a in range(0, m, EPOCH_BLOCK):
        b = min(m, a + EPOCH_BLOCK)
        ref = c_ref[..., a:b, :, :] if per_epoch else c_ref
        out[..., a:b, :] = attitude_error(c_b_n[..., a:b, :, :], ref)
    return out


def quaternions(c_b_n: np.ndarray) -> np.ndarray:
    """:func:`pipeline.nav.rotations.quat_from_dcm` of (..., M, 3, 3) attitudes,
    :data:`EPOCH_BLOCK` outputs at a time: (..., M, 4) scalar-first, bit for bit the whole
    call."""
    c_b_n = np.asarray(c_b_n, dtype=float)
    m = c_b_n.shape[-3]
    out = np.empty(c_b_n.shape[:-2] + (4,))
    for a in range(0, m, EPOCH_BLOCK):
        b = min(m, a + EPOCH_BLOCK)
        out[..., a:b, :] = quat_from_dcm(c_b_n[..., a:b, :, :])
    return out


# --- the recursion: small jitted helpers on 3-vectors and 3x3 matrices as scalar tuples -------
#
# pyins' ``_numba_integrate.py`` style: each piece of 3x3 algebra is written once as a small
# jitted function and inlined into the kernel (``inline="always"``, numba IR level), so the
# attitude stays in registers (nine scalars, not a (3, 3) scratch array: B = 6 0.28 -> 0.23 s
# CPU, measured when the kernel was first written); the kernel's fast-math flags apply to them
# as to its own code (module docstring).

_inline = numba.njit(inline="always", cache=True)


@_inline
def _cross(a0, a1, a2, b0, b1, b2):
    """a x b."""
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


@_inline
def _mat_vec(c, x0, x1, x2):
    """C x for C a 9-tuple, row-major."""
    return (c[0] * x0 + c[1] * x1 + c[2] * x2,
            c[3] * x0 + c[4] * x1 + c[5] * x2,
            c[6] * x0 + c[7] * x1 + c[8] * x2)


@_inline
def _mat_t_vec(c, x0, x1, x2):
    """C^T x for C a 9-tuple, row-major."""
    return (c[0] * x0 + c[3] * x1 + c[6] * x2,
            c[1] * x0 + c[4] * x1 + c[7] * x2,
            c[2] * x0 + c[5] * x1 + c[8] * x2)


@_inline
def _mat_mul(a, b):
    """A B for two row-major 9-tuples."""
    return (a[0] * b[0] + a[1] * b[3] + a[2] * b[6],
            a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
            a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
            a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
            a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
            a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
            a[6] * b[0] + a[7] * b[3] + a[8] * b[6],
            a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
            a[6] * b[2] + a[7] * b[5] + a[8] * b[8])


@_inline
def _rotation(x, y, z):
    """exp([v x]) = I + s [v x] + q [v x]^2 of the rotation vector v, row-major 9-tuple
    ([v x]^2 = v v^T - |v|^2 I; Taylor terms of s, q below |v|^2 = 1e-6)."""
    a2 = x * x + y * y + z * z
    if a2 < 1e-6:
        s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0
        q = 0.5 - a2 / 24.0 + a2 * a2 / 720.0
    else:
        a = math.sqrt(a2)
        s = math.sin(a) / a
        q = (1.0 - math.cos(a)) / a2
    return (1.0 + q * (x * x - a2), -s * z + q * x * y, s * y + q * x * z,
            s * z + q * x * y, 1.0 + q * (y * y - a2), -s * x + q * y * z,
            -s * y + q * x * z, s * x + q * y * z, 1.0 + q * (z * z - a2))


@_inline
def _store(m, c):
    """Write the row-major 9-tuple ``c`` into the (3, 3) array ``m``."""
    m[0, 0] = c[0]
    m[0, 1] = c[1]
    m[0, 2] = c[2]
    m[1, 0] = c[3]
    m[1, 1] = c[4]
    m[1, 2] = c[5]
    m[2, 0] = c[6]
    m[2, 1] = c[7]
    m[2, 2] = c[8]


@_inline
def _radii(lat, height_m):
    """(R_N + h, R_M + h) [m] at latitude ``lat`` [rad] (WGS-84)."""
    sl = math.sin(lat)
    w = math.sqrt(1.0 - E2 * sl * sl)
    return A_M / w + height_m, A_M * (1.0 - E2) / (w * w * w) + height_m


@_inline
def _earth_terms(lat, height_m):
    """What the recursion needs of the latitude ``lat`` [rad]: Earth rate north and up
    [rad/s], 1 / (R_M + h) and 1 / (R_N + h) [1/m], tan(lat) / (R_N + h) [1/m] and
    1 / ((R_N + h) cos(lat)) [1/m] (module docstring: taken once an output block)."""
    sl = math.sin(lat)
    cl = math.cos(lat)
    rn, rm = _radii(lat, height_m)
    return (RATE_RADPS * cl, RATE_RADPS * sl, 1.0 / rm, 1.0 / rn, sl / (cl * rn),
            1.0 / (rn * cl))


class KernelConfig(NamedTuple):
    """What stays fixed over a record, for B configurations (the kernel's bundled inputs).

    gains: (B, 3) [K1 1/s, K2 1/m, K3 1/s]; bias_row: (B,) row of ``gyro_bias_inc_rad`` and
    ``accel_bias_inc_mps`` (P, 3) body bias increments b T [rad], [m/s] each configuration
    removes; ctrl_first, ctrl_end: (B,) control on for samples ctrl_first <= k < ctrl_end (k
    counted from the first sample navigated); height_m, period_s, heading_ref_rad; decimation:
    samples per output.
    """

    gains: np.ndarray
    bias_row: np.ndarray
    gyro_bias_inc_rad: np.ndarray
    accel_bias_inc_mps: np.ndarray
    ctrl_first: np.ndarray
    ctrl_end: np.ndarray
    height_m: float
    period_s: float
    heading_ref_rad: float
    decimation: int


class NavState(NamedTuple):
    """What the recursion carries from one chunk of samples to the next (B configurations).

    c_b_n (B, 3, 3) attitude; vel_en_mps (B, 2) V_E, V_N; pos_rad (B, 2) latitude, longitude;
    acc (B, 2, 3) running sums of w_c (ENU) and C^T w_n (body) [rad/s] over the output block
    under way; prev_dtheta_rad, prev_dv_mps (1, 3) the raw increments of the sample before
    the next chunk (the predecessor of its first sample in the coning and sculling terms;
    the record's first sample is its own predecessor); next_sample (1,) int64 index of the
    next sample; lat_block_rad (B,) the latitude at the start of the output block under way
    (its Earth terms hold for the block, module docstring).
    """

    c_b_n: np.ndarray
    vel_en_mps: np.ndarray
    pos_rad: np.ndarray
    acc: np.ndarray
    prev_dtheta_rad: np.ndarray
    prev_dv_mps: np.ndarray
    next_sample: np.ndarray
    lat_block_rad: np.ndarray


class NavOutputs(NamedTuple):
    """(B, M, ...) outputs of one chunk: M = outputs that end inside it (the NavResult fields
    of the same names, which :func:`nav_result` fills from these by name)."""

    c_b_n: np.ndarray
    velocity_enu_mps: np.ndarray
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    control_rate_radps: np.ndarray
    nav_rate_body_radps: np.ndarray


#: LLVM fast-math flags of the kernel (module docstring): rounding-level freedom only.
KERNEL_FASTMATH = {"contract", "reassoc", "nsz", "arcp"}


@numba.njit(cache=True, parallel=True, fastmath=KERNEL_FASTMATH)
def _kernel(dth, dv, cfg, state, out):
    """The recursion over one chunk: dth, dv (n, 3) raw body increments, continuing ``state``
    (updated in place) and filling ``out`` with the outputs that end in the chunk.

    Per sample: bias removal, previous-sample coning and sculling, the rotation term a x u / 2
    (module docstring), Earth and transport rates at the computed latitude, control while on,
    velocity with the half-step nav-frame rotation, position by the trapezoid, attitude
    C <- exp(-[zeta x]) C exp([phi x]).
    """
    # The bundles unpacked to plain arrays and scalars before the parallel loop (numba's
    # parfor pass mistranslated namedtuple attribute access inside prange: measured, outputs
    # left unwritten).
    gains, bias_row = cfg.gains, cfg.bias_row
    gbt, abt = cfg.gyro_bias_inc_rad, cfg.accel_bias_inc_mps
    ctrl_first, ctrl_end = cfg.ctrl_first, cfg.ctrl_end
    height_m, heading_ref, dec = cfg.height_m, cfg.heading_ref_rad, cfg.decimation
    st_c, st_v, st_pos, st_acc = state.c_b_n, state.vel_en_mps, state.pos_rad, state.acc
    st_pth, st_pdv, st_lat_blk = state.prev_dtheta_rad, state.prev_dv_mps, state.lat_block_rad
    o_c, o_v, o_lat, o_lon = out.c_b_n, out.velocity_enu_mps, out.lat_rad, out.lon_rad
    o_wc, o_wnb = out.control_rate_radps, out.nav_rate_body_radps
    n_batch = gains.shape[0]
    n = dth.shape[0]
    k0 = state.next_sample[0]
    out0 = k0 // dec  # outputs completed before this chunk
    inv12 = 1.0 / 12.0
    t = cfg.period_s
    for b in numba.prange(n_batch):
        cs = st_c[b]
        c = (cs[0, 0], cs[0, 1], cs[0, 2], cs[1, 0], cs[1, 1], cs[1, 2], cs[2, 0], cs[2, 1],
             cs[2, 2])
        ve = st_v[b, 0]
        vn = st_v[b, 1]
        lat = st_pos[b, 0]
        lon = st_pos[b, 1]
        acc_wc0 = st_acc[b, 0, 0]
        acc_wc1 = st_acc[b, 0, 1]
        acc_wc2 = st_acc[b, 0, 2]
        acc_nb0 = st_acc[b, 1, 0]
        acc_nb1 = st_acc[b, 1, 1]
        acc_nb2 = st_acc[b, 1, 2]
        k1 = gains[b, 0]
        k2 = gains[b, 1]
        k3 = gains[b, 2]
        p = bias_row[b]
        gb0 = gbt[p, 0]
        gb1 = gbt[p, 1]
        gb2 = gbt[p, 2]
        ab0 = abt[p, 0]
        ab1 = abt[p, 1]
        ab2 = abt[p, 2]
        first = ctrl_first[b]
        end = ctrl_end[b]
        lat_blk = st_lat_blk[b]
        wie_n, wie_u, inv_rm, inv_rn, tan_rn, inv_rncl = _earth_terms(lat_blk, height_m)
        for i in range(n):
            k = k0 + i
            if k % dec == 0:  # a new output block: its Earth terms at the current latitude
                lat_blk = lat
                wie_n, wie_u, inv_rm, inv_rn, tan_rn, inv_rncl = _earth_terms(lat_blk, height_m)
            # Compensated increments: bias removed, previous-sample coning and sculling, the
            # rotation term; the chunk's first sample takes its predecessor from the state.
            a0 = dth[i, 0] - gb0
            a1 = dth[i, 1] - gb1
            a2 = dth[i, 2] - gb2
            u0 = dv[i, 0] - ab0
            u1 = dv[i, 1] - ab1
            u2 = dv[i, 2] - ab2
            pth = dth if i > 0 else st_pth
            pdv = dv if i > 0 else st_pdv
            ip = i - 1 if i > 0 else 0
            ap0 = pth[ip, 0] - gb0
            ap1 = pth[ip, 1] - gb1
            ap2 = pth[ip, 2] - gb2
            up0 = pdv[ip, 0] - ab0
            up1 = pdv[ip, 1] - ab1
            up2 = pdv[ip, 2] - ab2
            cn0, cn1, cn2 = _cross(ap0, ap1, ap2, a0, a1, a2)
            phi0 = cn0 * inv12 + a0
            phi1 = cn1 * inv12 + a1
            phi2 = cn2 * inv12 + a2
            sa0, sa1, sa2 = _cross(ap0, ap1, ap2, u0, u1, u2)
            sb0, sb1, sb2 = _cross(up0, up1, up2, a0, a1, a2)
            rt0, rt1, rt2 = _cross(a0, a1, a2, u0, u1, u2)
            du0 = ((sa0 + sb0) * inv12 + u0) + rt0 * 0.5
            du1 = ((sa1 + sb1) * inv12 + u1) + rt1 * 0.5
            du2 = ((sa2 + sb2) * inv12 + u2) + rt2 * 0.5
            # Earth and transport rates at the output block's latitude.
            wen_e = -vn * inv_rm
            wen_n = ve * inv_rn
            wen_u = ve * tan_rn
            # Control rates (ENU) while control is on.
            if first <= k < end:
                dh = math.atan2(c[1], c[4]) - heading_ref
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
            nb0, nb1, nb2 = _mat_t_vec(c, wn_e, wn_n, wn_u)
            acc_nb0 += nb0
            acc_nb1 += nb1
            acc_nb2 += nb2
            ze = wn_e * t
            zn = wn_n * t
            zu = wn_u * t
            # Velocity: specific force to n with the half-step nav-frame rotation, Coriolis,
            # transport rate and the -K1 V damping; vertical channel held.
            fe, fn, fu = _mat_vec(c, du0, du1, du2)
            dve = fe - 0.5 * (zn * fu - zu * fn)
            dvn = fn - 0.5 * (zu * fe - ze * fu)
            cor_u = 2.0 * wie_u + wen_u
            ve_new = ve + dve + (cor_u * vn - kv * ve) * t
            vn_new = vn + dvn + (-cor_u * ve - kv * vn) * t
            lat = lat + 0.5 * (vn + vn_new) * inv_rm * t
            lon = lon + 0.5 * (ve + ve_new) * inv_rncl * t
            ve = ve_new
            vn = vn_new
            # Attitude: C <- exp(-[zeta x]) C exp([phi x]).
            c = _mat_mul(_rotation(-ze, -zn, -zu), _mat_mul(c, _rotation(phi0, phi1, phi2)))
            if (k + 1) % dec == 0:
                o = (k + 1) // dec - 1 - out0
                _store(o_c[b, o], c)
                o_v[b, o, 0] = ve
                o_v[b, o, 1] = vn
                o_lat[b, o] = lat
                o_lon[b, o] = lon
                o_wc[b, o, 0] = acc_wc0 / dec
                o_wc[b, o, 1] = acc_wc1 / dec
                o_wc[b, o, 2] = acc_wc2 / dec
                o_wnb[b, o, 0] = acc_nb0 / dec
                o_wnb[b, o, 1] = acc_nb1 / dec
                o_wnb[b, o, 2] = acc_nb2 / dec
                acc_wc0 = 0.0
                acc_wc1 = 0.0
                acc_wc2 = 0.0
                acc_nb0 = 0.0
                acc_nb1 = 0.0
                acc_nb2 = 0.0
        _store(cs, c)
        st_v[b, 0] = ve
        st_v[b, 1] = vn
        st_pos[b, 0] = lat
        st_pos[b, 1] = lon
        st_lat_blk[b] = lat_blk
        st_acc[b, 0, 0] = acc_wc0
        st_acc[b, 0, 1] = acc_wc1
        st_acc[b, 0, 2] = acc_wc2
        st_acc[b, 1, 0] = acc_nb0
        st_acc[b, 1, 1] = acc_nb1
        st_acc[b, 1, 2] = acc_nb2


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


def _increments(dtheta_rad: np.ndarray, dv_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two (N, 3) C-contiguous float arrays of finite increments, else PipelineError."""
    dtheta = np.ascontiguousarray(dtheta_rad, dtype=float)
    dv = np.ascontiguousarray(dv_mps, dtype=float)
    if dtheta.ndim != 2 or dtheta.shape[1] != 3 or dv.shape != dtheta.shape:
        raise PipelineError(
            f"navigate: dtheta_rad {dtheta.shape}, dv_mps {dv.shape}: expected two (N, 3) "
            "arrays of the same length"
        )
    if not (np.all(np.isfinite(dtheta)) and np.all(np.isfinite(dv))):
        raise PipelineError("navigate: dtheta_rad/dv_mps: expected finite increments")
    return dtheta, dv


@dataclass(frozen=True)
class NavConfig:
    """What B configurations of the navigator run (arguments as :func:`navigate`): gains (B, 3)
    rows [K1 1/s, K2 1/m, K3 1/s] (zeros = free; (3,) is one row), control_s (B, 2) start, end
    of control [s] (None: always), gyro_bias_radps and accel_bias_mps2 (B, 3) body biases
    subtracted from the increments (None: none), decimation: samples per output."""

    gains: np.ndarray
    control_s: np.ndarray | None = None
    gyro_bias_radps: np.ndarray | None = None
    accel_bias_mps2: np.ndarray | None = None
    decimation: int = 10


class Navigator:
    """The navigator of :func:`navigate` fed chunk by chunk: the state (attitude, velocity,
    position, the output block under way, the last sample for the coning and sculling terms)
    is carried from one :meth:`feed` to the next, so any split of a record into chunks gives
    the outputs of the whole record bit for bit. Arguments as :func:`navigate`
    (``config.control_s`` None: control on from sample 0 to the end of whatever is fed).
    """

    def __init__(self, period_s: float, position: Position, c_b_n0: np.ndarray,
                 heading_ref_rad: float, config: NavConfig, *, reference: bool = False) -> None:
        lat_rad, lon_rad, height_m = position.lat_rad, position.lon_rad, position.height_m
        gains, control_s, decimation = config.gains, config.control_s, config.decimation
        gyro_bias_radps, accel_bias_mps2 = config.gyro_bias_radps, config.accel_bias_mps2
        if not (period_s > 0.0 and math.isfinite(period_s)):
            raise PipelineError(f"navigate: period_s={period_s!r}: expected a positive period")
        if not (isinstance(decimation, int | np.integer) and decimation >= 1):
            raise PipelineError(
                f"navigate: decimation={decimation!r}: expected an integer >= 1")
        gain_rows = np.asarray(gains, dtype=float)
        if gain_rows.ndim == 1:
            gain_rows = gain_rows[None, :]
        if (gain_rows.ndim != 2 or gain_rows.shape[1] != 3
                or not np.all(np.isfinite(gain_rows))):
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
            end = np.full(n_batch, np.iinfo(np.int64).max, dtype=np.int64)
        else:
            if np.any(ctrl[:, 1] < ctrl[:, 0]):
                raise PipelineError("navigate: control_s: expected start <= end in every row")
            first = np.ceil(ctrl[:, 0] / period_s - 1e-9).astype(np.int64)
            end = np.ceil(ctrl[:, 1] / period_s - 1e-9).astype(np.int64)
        gb = _batch_rows(gyro_bias_radps, "gyro_bias_radps", n_batch, 3)
        ab = _batch_rows(accel_bias_mps2, "accel_bias_mps2", n_batch, 3)
        if gb is None and ab is None:
            row = np.zeros(n_batch, dtype=np.int64)
        else:
            row = np.arange(n_batch, dtype=np.int64)
            gb = np.zeros((n_batch, 3)) if gb is None else gb
            ab = np.zeros((n_batch, 3)) if ab is None else ab
        self.config = KernelConfig(
            gains=np.ascontiguousarray(gain_rows),
            bias_row=row,
            gyro_bias_inc_rad=np.zeros((1, 3)) * period_s if gb is None else gb * period_s,
            accel_bias_inc_mps=np.zeros((1, 3)) * period_s if ab is None else ab * period_s,
            ctrl_first=first,
            ctrl_end=end,
            height_m=float(height_m),
            period_s=float(period_s),
            heading_ref_rad=float(heading_ref_rad),
            decimation=int(decimation),
        )
        self.state = NavState(
            c_b_n=np.array(c0, dtype=float, order="C"),
            vel_en_mps=np.zeros((n_batch, 2)),
            pos_rad=np.tile(np.array([float(lat_rad), float(lon_rad)]), (n_batch, 1)),
            acc=np.zeros((n_batch, 2, 3)),
            prev_dtheta_rad=np.zeros((1, 3)),
            prev_dv_mps=np.zeros((1, 3)),
            next_sample=np.zeros(1, dtype=np.int64),
            lat_block_rad=np.full(n_batch, float(lat_rad)),
        )
        self.reference = reference

    @property
    def samples_fed(self) -> int:
        """Samples navigated so far."""
        return int(self.state.next_sample[0])

    @timing.timed("navigator")
    def feed(self, dtheta_rad: np.ndarray, dv_mps: np.ndarray) -> NavOutputs:
        """Navigate the next (n, 3) increments; return the outputs that end inside them
        (M = those of the samples fed so far minus those returned before)."""
        dth, dv = _increments(dtheta_rad, dv_mps)
        n_batch = self.config.gains.shape[0]
        timing.count(timing.NAV_SAMPLE_RUNS, n_batch * len(dth))
        dec = self.config.decimation
        k0 = self.samples_fed
        m = (k0 + len(dth)) // dec - k0 // dec
        out = NavOutputs(
            c_b_n=np.empty((n_batch, m, 3, 3)),
            velocity_enu_mps=np.empty((n_batch, m, 2)),
            lat_rad=np.empty((n_batch, m)),
            lon_rad=np.empty((n_batch, m)),
            control_rate_radps=np.empty((n_batch, m, 3)),
            nav_rate_body_radps=np.empty((n_batch, m, 3)),
        )
        if len(dth) == 0:
            return out
        if k0 == 0:  # the record's first sample is its own predecessor
            self.state.prev_dtheta_rad[0] = dth[0]
            self.state.prev_dv_mps[0] = dv[0]
        kernel = _kernel.py_func if self.reference else _kernel
        kernel(dth, dv, self.config, self.state, out)
        self.state.prev_dtheta_rad[0] = dth[-1]
        self.state.prev_dv_mps[0] = dv[-1]
        self.state.next_sample[0] = k0 + len(dth)
        return out


def navigate(dtheta_rad: np.ndarray | ImuBlocks, dv_mps: np.ndarray | None, *, period_s: float,
             position: Position, c_b_n0: np.ndarray, heading_ref_rad: float, config: NavConfig,
             reference: bool = False, chunk_samples: int | None = None) -> NavResult:
    """Run B configurations of the strapdown navigator over one stationary record.

    Args:
        dtheta_rad, dv_mps: (N, 3) body increments [rad], [m/s]; navigation starts at the
            start of sample 0 (the caller slices off the alignment span). Or ``dtheta_rad`` an
            :class:`pipeline.nav.blocks.ImuBlocks` and ``dv_mps`` None: its blocks are fed one
            after the other (same outputs bit for bit).
        period_s: sample period T [s].
        position: initial latitude, longitude [rad] and the known height [m].
        c_b_n0: initial attitude C_b^n, (3, 3) for all or (B, 3, 3).
        heading_ref_rad: the known heading H_ref [rad] the heading control drives to.
        config: the B configurations (:class:`NavConfig`): gains (B, 3) rows [K1 1/s, K2 1/m,
            K3 1/s] (zeros = free; (3,) is one row); control_s (B, 2) start, end of control
            [s from the start of sample 0], sample k (spanning k T .. (k+1) T) controlled when
            start <= k T < end (None: always); gyro_bias_radps, accel_bias_mps2 (B, 3) body
            biases subtracted from the increments before navigating [rad/s], [m/s^2] (None:
            none); decimation: samples per output (10 gives 10 Hz outputs at 100 Hz).
        reference: run the same kernel as plain Python (``_kernel.py_func``), the per-sample
            reference of the benchmark and the equivalence test (about 1e3 times slower).
        chunk_samples: feed arrays to a :class:`Navigator` in chunks of this many samples
            (None: one chunk); the outputs are the same bit for bit (tests use small chunks).

    Returns:
        NavResult with M = N // decimation outputs per configuration (samples after the last
        full output block are not navigated).
    """
    source = as_blocks(dtheta_rad, dv_mps, period_s, chunk_samples)
    nav = Navigator(period_s, position, c_b_n0, heading_ref_rad, config, reference=reference)
    decimation = config.decimation
    n = source.n_samples
    if n < decimation:
        raise PipelineError(
            f"navigate: {n} samples: expected at least decimation={decimation} samples"
        )
    m = n // decimation
    parts = [nav.feed(dth, dv) for dth, dv in source.blocks(0, m * decimation)]
    return nav_result(parts, period_s, decimation)


def output_times(first: int, m: int, period_s: float, decimation: int) -> np.ndarray:
    """(m,) navigation times [s] of outputs ``first`` .. ``first + m - 1``: the end of each
    output's ``decimation`` samples, counted from the start of navigation."""
    return np.arange(first + 1, first + m + 1) * (decimation * period_s)


def nav_result(parts: list[NavOutputs], period_s: float, decimation: int,
               first: int = 0) -> NavResult:
    """The NavResult of a Navigator's outputs ``parts`` (its feeds in order, the first
    starting with output ``first``): times from the count of outputs, the values of the
    whole record's ``time_s[first:]``."""
    out = parts[0] if len(parts) == 1 else NavOutputs(
        *(np.concatenate(field_parts, axis=1) for field_parts in zip(*parts, strict=True)))
    m = out.c_b_n.shape[1]
    return NavResult(time_s=output_times(first, m, period_s, decimation), **out._asdict(),
                     period_s=float(period_s), decimation=int(decimation))
