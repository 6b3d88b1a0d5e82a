"""The ENU/FLU ↔ NED/FRD conversion of the autopilot endpoint, pinned on known attitudes."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings, strategies as st

from onboard.model.rotations import euler_zyx_to_quat, quat_to_euler_zyx, quat_to_rot
from sitl.autopilot.mavlink_endpoint import (
    enu_to_ned,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_enu_flu_to_ned_frd,
    quat_ned_frd_to_enu_flu,
)

T_W = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
T_B = np.diag([1.0, -1, -1])


def _same_rotation(a: np.ndarray, b: np.ndarray) -> None:
    assert abs(abs(float(a @ b)) - 1.0) < 1e-12, (a, b)


def test_vectors() -> None:
    np.testing.assert_array_equal(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(frd_to_flu(flu_to_frd([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0])


def test_known_attitudes() -> None:
    # nose east, level (ENU identity) is yaw +90 deg in NED
    _same_rotation(quat_enu_flu_to_ned_frd([1.0, 0, 0, 0]), euler_zyx_to_quat(0, 0, math.pi / 2))
    # nose north, level (ENU yaw +90) is the NED identity
    _same_rotation(quat_enu_flu_to_ned_frd(euler_zyx_to_quat(0, 0, math.pi / 2)), np.array([1.0, 0, 0, 0]))
    # nose north, right side down 10 deg: +roll in both conventions
    q = quat_enu_flu_to_ned_frd(euler_zyx_to_quat(math.radians(10), 0, math.pi / 2))
    np.testing.assert_allclose(quat_to_euler_zyx(q), [math.radians(10), 0, 0], atol=1e-12)
    # nose north, nose up 10 deg: FLU pitch −10 (about +y left), NED pitch +10
    q = quat_enu_flu_to_ned_frd(euler_zyx_to_quat(0, math.radians(-10), math.pi / 2))
    np.testing.assert_allclose(quat_to_euler_zyx(q), [0, math.radians(10), 0], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_quaternion_map_is_the_matrix_map_and_invertible(v: list[float]) -> None:
    q = np.asarray(v) / np.linalg.norm(v)
    qn = quat_enu_flu_to_ned_frd(q)
    np.testing.assert_allclose(quat_to_rot(qn), T_W @ quat_to_rot(q) @ T_B, atol=1e-12)
    assert qn[0] >= 0
    _same_rotation(quat_ned_frd_to_enu_flu(qn), q)
    # a body vector maps consistently: (R v)_NED = R_NED (v_FRD)
    b = np.array([0.3, -0.2, 0.9])
    np.testing.assert_allclose(enu_to_ned(quat_to_rot(q) @ b), quat_to_rot(qn) @ flu_to_frd(b), atol=1e-12)
