"""Rotations and quaternions (thesis Appendix A)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.model import rotations as rt

_quats = st.lists(st.floats(min_value=-1, max_value=1), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 0.1
)


@settings(max_examples=100, deadline=None)
@given(_quats)
def test_quat_rot_roundtrip(v) -> None:
    q = np.asarray(v) / np.linalg.norm(v)
    R = rt.quat_to_rot(q)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    q2 = rt.rot_to_quat(R)
    assert min(np.linalg.norm(q2 - q), np.linalg.norm(q2 + q)) < 1e-9


@settings(max_examples=60, deadline=None)
@given(_quats, _quats)
def test_product_composes_rotations(a, b) -> None:
    qa, qb = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
    assert np.allclose(rt.quat_to_rot(rt.quat_mul(qa, qb)), rt.quat_to_rot(qa) @ rt.quat_to_rot(qb), atol=1e-12)
    assert np.allclose(rt.quat_mul(qa, qb), rt.quat_matrix(qa) @ qb)  # (A.52)


def test_euler_zyx_conventions() -> None:
    roll, pitch, yaw = 0.3, -0.4, 1.2
    q = rt.euler_zyx_to_quat(roll, pitch, yaw)
    R = rt.rot_z(yaw) @ rt.rot_y(pitch) @ rt.rot_x(roll)  # (A.43)
    assert np.allclose(rt.quat_to_rot(q), R)
    assert np.allclose(rt.quat_to_euler_zyx(q), [roll, pitch, yaw])


def test_euler_zxz_roundtrip() -> None:
    ang = (0.7, 1.1, -2.0)
    R = rt.euler_zxz_to_rot(*ang)
    assert np.allclose(rt.rot_to_euler_zxz(R), ang)


def test_quaternion_rates_roundtrip() -> None:
    q = rt.euler_zyx_to_quat(0.1, 0.2, 0.3)
    w = np.array([0.4, -0.5, 0.6])
    assert np.allclose(rt.omega_from_quat_dot(q, rt.quat_dot(q, w)), w)  # (A.83)/(A.84)
    # Integration over a small step agrees with the rate.
    h = 1e-6
    assert np.allclose((rt.quat_integrate(q, w, h) - q) / h, rt.quat_dot(q, w), atol=1e-5)


def test_euler_rate_matrix_maps_to_body_rate() -> None:
    eta = np.array([0.2, -0.3, 0.5])
    eta_dot = np.array([0.1, 0.4, -0.2])
    h = 1e-6
    q0 = rt.euler_zyx_to_quat(*(eta - h * eta_dot))
    q1 = rt.euler_zyx_to_quat(*(eta + h * eta_dot))
    q = rt.euler_zyx_to_quat(*eta)
    w = rt.omega_from_quat_dot(q, (q1 - q0) / (2 * h))
    assert np.allclose(rt.euler_rate_matrix_zyx(eta[0], eta[1]) @ eta_dot, w, atol=1e-8)  # (A.78)
    D1 = rt.euler_rate_matrix_zyx(*(eta[:2] + h * eta_dot[:2]))
    D0 = rt.euler_rate_matrix_zyx(*(eta[:2] - h * eta_dot[:2]))
    Dd = rt.euler_rate_matrix_zyx_dot(eta[0], eta[1], eta_dot[0], eta_dot[1])
    assert np.allclose(Dd, (D1 - D0) / (2 * h), atol=1e-8)  # (A.82)


def test_quat_normalized_accepts_drift_refuses_garbage() -> None:
    q = rt.quat_normalized([1.0005, 0, 0, 0])
    assert np.allclose(q, [1, 0, 0, 0])
    with pytest.raises(rt.QuaternionError, match="too far from 1"):
        rt.quat_normalized([1.1, 0, 0, 0])
    with pytest.raises(rt.QuaternionError, match="finite"):
        rt.quat_normalized([math.nan, 0, 0, 1])


# -- the plain-float helpers against scipy's Rotation (the test oracle) -----
from scipy.spatial.transform import Rotation  # noqa: E402

from onboard.model.rotations import (  # noqa: E402
    body_z_f,
    level_with_yaw_f,
    roll_pitch_f,
    rotate_f,
    rotate_inv_f,
    unit_f,
    yaw_f,
)


def _scipy(q: np.ndarray) -> Rotation:
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])  # scipy is scalar last


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4), st.lists(st.floats(-10, 10), min_size=3, max_size=3))
def test_float_helpers_match_scipy(qv, v) -> None:
    q = np.asarray(qv, float)
    if np.linalg.norm(q) < 0.1:
        return
    q = q / np.linalg.norm(q)
    r = _scipy(q)
    tq = tuple(q.tolist())
    np.testing.assert_allclose(rotate_f(tq, tuple(v)), r.apply(v), atol=1e-9)
    np.testing.assert_allclose(rotate_inv_f(tq, tuple(v)), r.inv().apply(v), atol=1e-9)
    np.testing.assert_allclose(body_z_f(tq), r.as_matrix()[:, 2], atol=1e-12)
    yaw, pitch, roll = r.as_euler("ZYX")  # intrinsic ZYX = R = Rz(yaw) Ry(pitch) Rx(roll) (A.43)
    def wrap(a: float) -> float:
        return (a + math.pi) % (2 * math.pi) - math.pi

    if abs(pitch) < 1.5:  # away from gimbal lock, where roll/yaw are not unique
        assert wrap(yaw_f(tq) - yaw) == pytest.approx(0.0, abs=1e-9)
        r_f, p_f = roll_pitch_f(tq)
        assert wrap(r_f - roll) == pytest.approx(0.0, abs=1e-9) and p_f == pytest.approx(pitch, abs=1e-9)
        lvl = _scipy(np.asarray(level_with_yaw_f(tq))).as_euler("ZYX")
        assert wrap(lvl[0] - yaw) == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(lvl[1:], [0.0, 0.0], atol=1e-9)
    assert unit_f(tuple(2 * q)) == pytest.approx(tq)


def test_unit_f_refuses_garbage() -> None:
    assert unit_f((float("nan"), 0.0, 0.0, 0.0)) == (1.0, 0.0, 0.0, 0.0)
    assert unit_f((0.1, 0.0, 0.0, 0.0)) == (1.0, 0.0, 0.0, 0.0)
    assert unit_f((1.0, 0.0, 0.0)) == (1.0, 0.0, 0.0, 0.0)
