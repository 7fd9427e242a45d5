"""Rotations: skew matrices, Euler angles <-> DCM, quaternions, rotation vectors.

All functions are vectorised over leading axes. ``C`` is C_b^n (package docstring):
``C = R3(-H) R1(pitch) R2(roll)`` with heading H clockwise from north, pitch nose up, roll
right side down; angles in rad. Quaternions are scalar-first ``(w, x, y, z)`` and represent the
same rotation as C (v^n = q v^b q*); ROS order ``(x, y, z, w)`` is converted at the archive edge.
"""

from __future__ import annotations

import numpy as np


def skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrix [v x]."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [
            np.stack([z, -w, y], axis=-1),
            np.stack([w, z, -x], axis=-1),
            np.stack([-y, x, z], axis=-1),
        ],
        axis=-2,
    )


def dcm_from_euler(heading_rad: np.ndarray | float, pitch_rad: np.ndarray | float,
                   roll_rad: np.ndarray | float) -> np.ndarray:
    """C_b^n from heading, pitch, roll [rad]; (...) -> (..., 3, 3)."""
    h, p, r = np.broadcast_arrays(
        np.asarray(heading_rad, float), np.asarray(pitch_rad, float), np.asarray(roll_rad, float)
    )
    ch, sh = np.cos(h), np.sin(h)
    cp, sp = np.cos(p), np.sin(p)
    cr, sr = np.cos(r), np.sin(r)
    c = np.empty(h.shape + (3, 3))
    # R3(-H) @ R1(p) @ R2(r), expanded.
    c[..., 0, 0] = ch * cr + sh * sp * sr
    c[..., 0, 1] = sh * cp
    c[..., 0, 2] = ch * sr - sh * sp * cr
    c[..., 1, 0] = -sh * cr + ch * sp * sr
    c[..., 1, 1] = ch * cp
    c[..., 1, 2] = -sh * sr - ch * sp * cr
    c[..., 2, 0] = -cp * sr
    c[..., 2, 1] = sp
    c[..., 2, 2] = cp * cr
    return c


def euler_from_dcm(c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(heading, pitch, roll) [rad] of C_b^n; heading in [0, 2 pi)."""
    c = np.asarray(c, dtype=float)
    pitch = np.arcsin(np.clip(c[..., 2, 1], -1.0, 1.0))
    roll = np.arctan2(-c[..., 2, 0], c[..., 2, 2])
    heading = np.mod(np.arctan2(c[..., 0, 1], c[..., 1, 1]), 2.0 * np.pi)
    return heading, pitch, roll


def dcm_from_rotvec(rv: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vector (..., 3) [rad] -> DCM (..., 3, 3), exact for any angle."""
    rv = np.asarray(rv, dtype=float)
    a2 = np.sum(rv * rv, axis=-1)[..., None, None]
    a = np.sqrt(a2)
    small = a2 < 1e-12
    safe_a = np.where(small, 1.0, a)
    s = np.where(small, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, np.sin(safe_a) / safe_a)
    c = np.where(small, 0.5 - a2 / 24.0 + a2 * a2 / 720.0, (1.0 - np.cos(safe_a)) / safe_a**2)
    k = skew(rv)
    return np.eye(3) + s * k + c * (k @ k)


def rotvec_from_dcm(c: np.ndarray) -> np.ndarray:
    """DCM (..., 3, 3) -> rotation vector (..., 3) [rad], angle in [0, pi)."""
    return rotvec_from_quat(quat_from_dcm(c))


def quat_from_dcm(c: np.ndarray) -> np.ndarray:
    """DCM (..., 3, 3) -> unit quaternion (..., 4) scalar-first with w >= 0."""
    c = np.asarray(c, dtype=float)
    tr = c[..., 0, 0] + c[..., 1, 1] + c[..., 2, 2]
    cand = np.stack(
        [
            1.0 + tr,
            1.0 + 2.0 * c[..., 0, 0] - tr,
            1.0 + 2.0 * c[..., 1, 1] - tr,
            1.0 + 2.0 * c[..., 2, 2] - tr,
        ],
        axis=-1,
    )
    best = np.argmax(cand, axis=-1)
    q = np.empty(c.shape[:-2] + (4,))
    w = c[..., 2, 1] - c[..., 1, 2]
    x = c[..., 0, 2] - c[..., 2, 0]
    y = c[..., 1, 0] - c[..., 0, 1]
    xy = c[..., 0, 1] + c[..., 1, 0]
    xz = c[..., 0, 2] + c[..., 2, 0]
    yz = c[..., 1, 2] + c[..., 2, 1]
    rows = [
        np.stack([cand[..., 0], w, x, y], axis=-1),
        np.stack([w, cand[..., 1], xy, xz], axis=-1),
        np.stack([x, xy, cand[..., 2], yz], axis=-1),
        np.stack([y, xz, yz, cand[..., 3]], axis=-1),
    ]
    for i, row in enumerate(rows):
        mask = best == i
        q[mask] = row[mask]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return q * np.where(q[..., :1] < 0.0, -1.0, 1.0)


def dcm_from_quat(q: np.ndarray) -> np.ndarray:
    """Unit quaternion (..., 4) scalar-first -> DCM (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    c = np.empty(q.shape[:-1] + (3, 3))
    c[..., 0, 0] = 1 - 2 * (y * y + z * z)
    c[..., 0, 1] = 2 * (x * y - w * z)
    c[..., 0, 2] = 2 * (x * z + w * y)
    c[..., 1, 0] = 2 * (x * y + w * z)
    c[..., 1, 1] = 1 - 2 * (x * x + z * z)
    c[..., 1, 2] = 2 * (y * z - w * x)
    c[..., 2, 0] = 2 * (x * z - w * y)
    c[..., 2, 1] = 2 * (y * z + w * x)
    c[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return c


def rotvec_from_quat(q: np.ndarray) -> np.ndarray:
    """Unit quaternion (..., 4) scalar-first -> rotation vector (..., 3) [rad]."""
    q = np.asarray(q, dtype=float)
    q = q * np.where(q[..., :1] < 0.0, -1.0, 1.0)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    tiny = s < 1e-12
    scale = np.where(tiny, 2.0 / np.maximum(q[..., :1], 1e-300), angle / np.where(tiny, 1.0, s))
    return v * scale


def quat_from_rotvec(phi: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) [rad] -> scalar-first unit quaternions (..., 4) of the same
    rotation as :func:`dcm_from_rotvec` (exp([phi x])), elementwise; the half-angle sinc by
    its series below |phi| = 1e-6 rad."""
    phi = np.asarray(phi, dtype=float)
    th2 = np.sum(phi * phi, axis=-1, keepdims=True)
    th = np.sqrt(th2)
    small = th2 < 1e-12
    half_sinc = np.where(small, 0.5 - th2 / 48.0, np.sin(0.5 * th) / np.where(small, 1.0, th))
    return np.concatenate([np.cos(0.5 * th), phi * half_sinc], axis=-1)


def quat_product(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Hamilton products q p (..., 4) of scalar-first quaternions: the rotation C(q) C(p)."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(p, dtype=float), -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def attitude_error(c_hat: np.ndarray, c_ref: np.ndarray) -> np.ndarray:
    """Phi (..., 3) [rad] with C_hat = (I - [Phi x]) C_ref, exact (via the rotation vector).

    (I - [Phi x]) ~ C_hat C_ref^T, so Phi = -rotvec(C_hat C_ref^T); for a level unit
    Phi_U = H_hat - H.
    """
    delta = np.einsum("...ij,...kj->...ik", c_hat, c_ref)
    return -rotvec_from_dcm(delta)
