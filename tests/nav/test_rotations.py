"""Rotations: C = R3(-H) R1(pitch) R2(roll) (docs/method.md §1), round trips, and the Phi
convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.nav.rotations import (
    attitude_error,
    dcm_from_euler,
    dcm_from_quat,
    dcm_from_rotvec,
    euler_from_dcm,
    quat_from_dcm,
    quat_from_rotvec,
    quat_product,
    rotvec_from_dcm,
    rotvec_from_quat,
    skew,
)

RNG = np.random.default_rng(7)


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def random_angles(n):
    return (RNG.uniform(0, 2 * math.pi, n), RNG.uniform(-1.4, 1.4, n),
            RNG.uniform(-3.0, 3.0, n))


def test_dcm_is_r3_r1_r2_and_body_axes_point_as_stated():
    # docs/method.md §1: C = R3(-H) R1(pitch) R2(roll) (active elementary rotations), so body Y in
    # ENU is (cos p sin H, cos p cos H, sin p); exact to rounding.
    h, p, r = random_angles(20)
    c = dcm_from_euler(h, p, r)
    for i in range(20):
        np.testing.assert_allclose(c[i], rot_z(-h[i]) @ rot_x(p[i]) @ rot_y(r[i]), atol=1e-15)
    np.testing.assert_allclose(
        c[:, :, 1], np.stack([np.cos(p) * np.sin(h), np.cos(p) * np.cos(h), np.sin(p)], -1),
        atol=1e-15)
    # Heading 90 deg level: Y forward points east, X right points south.
    c90 = dcm_from_euler(math.pi / 2, 0.0, 0.0)
    np.testing.assert_allclose(c90 @ [0, 1, 0], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(c90 @ [1, 0, 0], [0, -1, 0], atol=1e-15)
    # Positive roll: the right side (X) goes down.
    assert (dcm_from_euler(0.0, 0.0, 0.1) @ [1, 0, 0])[2] < 0


def test_euler_round_trip():
    h, p, r = random_angles(50)
    h2, p2, r2 = euler_from_dcm(dcm_from_euler(h, p, r))
    np.testing.assert_allclose(np.mod(h2 - h + math.pi, 2 * math.pi) - math.pi, 0, atol=1e-12)
    np.testing.assert_allclose(p2, p, atol=1e-12)
    np.testing.assert_allclose(r2, r, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.3, 2.0, 3.1])
def test_rotvec_quat_dcm_round_trips(angle):
    axes = RNG.normal(size=(10, 3))
    rv = axes / np.linalg.norm(axes, axis=-1, keepdims=True) * angle
    c = dcm_from_rotvec(rv)
    np.testing.assert_allclose(c @ np.swapaxes(c, -1, -2), np.broadcast_to(np.eye(3), c.shape),
                               atol=1e-15)
    np.testing.assert_allclose(rotvec_from_dcm(c), rv, atol=1e-12)
    q = quat_from_dcm(c)
    # q = (cos a/2, sin a/2 axis) for the same rotation (w >= 0 for angles < pi).
    np.testing.assert_allclose(q[:, 0], math.cos(angle / 2), atol=1e-12)
    np.testing.assert_allclose(dcm_from_quat(q), c, atol=1e-14)
    np.testing.assert_allclose(rotvec_from_quat(q), rv, atol=1e-12)


def test_skew_is_the_cross_product():
    a, b = RNG.normal(size=(2, 5, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", skew(a), b), np.cross(a, b), atol=1e-15)


def test_attitude_error_convention():
    # C_hat = (I - [Phi x]) C: build C_hat with the exact rotation exp(-[Phi x]) and get Phi
    # back to rounding; for a level unit the third component is H_hat - H.
    h, p, r = random_angles(10)
    c = dcm_from_euler(h, p, r)
    phi = RNG.normal(scale=1e-3, size=(10, 3))
    c_hat = dcm_from_rotvec(-phi) @ c
    np.testing.assert_allclose(attitude_error(c_hat, c), phi, atol=1e-15)
    first_order = (np.eye(3) - skew(phi)) @ c
    # The neglected term [Phi x]^2 / 2 has elements bounded by |Phi|^2 / 2.
    bound = 0.5 * float(np.max(np.sum(phi * phi, axis=-1))) + 1e-15
    np.testing.assert_allclose(first_order, c_hat, atol=bound)
    dh = 2e-3
    err = attitude_error(dcm_from_euler(0.7 + dh, 0.0, 0.0), dcm_from_euler(0.7, 0.0, 0.0))
    np.testing.assert_allclose(err, [0.0, 0.0, dh], atol=1e-15)
    # Leading axes broadcast: (B, M) attitudes against one reference.
    assert attitude_error(np.broadcast_to(c_hat[0], (2, 4, 3, 3)), c[0]).shape == (2, 4, 3)


def test_quaternion_of_a_rotation_vector_and_products_are_the_dcms() -> None:
    # exp([phi x]) as a quaternion is dcm_from_rotvec's rotation (angles up to pi, and 1e-9 rad
    # where the sinc's series is taken), and the Hamilton product q p is C(q) C(p), against
    # the DCM functions to rounding
    phi = np.concatenate([RNG.normal(size=(50, 3)), 1e-9 * RNG.normal(size=(5, 3))])
    q = quat_from_rotvec(phi)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(dcm_from_quat(q), dcm_from_rotvec(phi), atol=1e-13)
    p = quat_from_rotvec(RNG.normal(size=(55, 3)))
    np.testing.assert_allclose(dcm_from_quat(quat_product(q, p)),
                               dcm_from_quat(q) @ dcm_from_quat(p), atol=1e-13)
