"""Pin the z-up <-> NED/FRD conversion on known attitudes (MAVROS convention)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.link import frames
from onboard.model.rotations import euler_zyx_to_quat, quat_to_euler_zyx, quat_to_rot

T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU -> NED
B = np.diag([1.0, -1.0, -1.0])  # FLU -> FRD
D = math.radians


def same_rotation(q1, q2, tol=1e-9):
    return abs(abs(float(np.dot(q1, q2))) - 1.0) < tol


def test_vectors():
    assert frames.enu_to_ned((1.0, 0.0, 0.0)) == (0.0, 1.0, -0.0)  # east -> NED y
    assert frames.enu_to_ned((0.0, 1.0, 0.0)) == (1.0, 0.0, -0.0)  # north -> NED x
    assert frames.enu_to_ned((0.0, 0.0, 1.0)) == (0.0, 0.0, -1.0)  # up -> -down
    assert frames.flu_to_frd((1.0, 2.0, 3.0)) == (1.0, -2.0, -3.0)
    assert frames.frd_to_flu(frames.flu_to_frd((1.0, 2.0, 3.0))) == (1.0, 2.0, 3.0)
    assert frames.ned_to_enu(frames.enu_to_ned((1.0, 2.0, 3.0))) == (1.0, 2.0, 3.0)


def angles_close(a, b, tol=1e-9):
    d = np.asarray(a, float) - np.asarray(b, float)
    return bool(np.all(np.abs(np.arctan2(np.sin(d), np.cos(d))) < tol))


# (roll, pitch, yaw) in ENU/FLU [deg] -> expected (roll, pitch, yaw) in NED/FRD [deg]
KNOWN = [
    ((0, 0, 0), (0, 0, 90)),  # level, nose east -> PX4 heading 90°
    ((0, 0, 90), (0, 0, 0)),  # nose north -> PX4 heading 0°
    ((0, 0, -90), (0, 0, 180)),  # nose south
    ((0, 0, 180), (0, 0, -90)),  # nose west
    ((30, 0, 90), (30, 0, 0)),  # right wing down in both conventions
    ((0, 20, 90), (0, -20, 0)),  # FLU +pitch = nose down; FRD +pitch = nose up
    ((-15, 10, 45), (-15, -10, 45)),
    ((10, -25, 0), (10, 25, 90)),
]


@pytest.mark.parametrize("enu, ned", KNOWN)
def test_known_attitudes(enu, ned):
    q_enu = euler_zyx_to_quat(*[D(a) for a in enu])
    q_ned = frames.q_enu_flu_to_ned_frd(q_enu)
    expected = euler_zyx_to_quat(*[D(a) for a in ned])
    assert same_rotation(q_ned, expected)
    assert angles_close(quat_to_euler_zyx(q_ned), [D(a) for a in ned])
    assert same_rotation(frames.q_ned_frd_to_enu_flu(q_ned), q_enu)
    assert angles_close(frames.euler_enu_to_ned(*[D(a) for a in enu]), [D(a) for a in ned])
    assert angles_close(frames.euler_ned_to_enu(*[D(a) for a in ned]), [D(a) for a in enu])


def test_identity_enu_gives_yaw_90_quaternion():
    q = frames.q_enu_flu_to_ned_frd((1.0, 0.0, 0.0, 0.0))
    assert np.allclose(q, [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])


def test_thrust_axis():
    """The z-up thrust direction (+z FLU) is PX4's -z FRD, in the same world direction."""
    q = euler_zyx_to_quat(D(20), D(-10), D(70))
    up_world_enu = quat_to_rot(q) @ [0.0, 0.0, 1.0]
    q_ned = frames.q_enu_flu_to_ned_frd(q)
    minus_z_world_ned = quat_to_rot(q_ned) @ [0.0, 0.0, -1.0]
    assert np.allclose(frames.enu_to_ned(up_world_enu), minus_z_world_ned)
    assert frames.thrust_up_to_px4(1.7) == 1.0 and frames.thrust_up_to_px4(-0.1) == 0.0
    assert frames.thrust_up_to_px4(float("nan")) == 0.0


angles = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles, st.lists(st.floats(-10, 10), min_size=3, max_size=3))
def test_rotation_matrix_identity(roll, pitch, yaw, v):
    """R_NED_FRD = T R_ENU_FLU B on random attitudes, applied to random vectors."""
    q = euler_zyx_to_quat(roll, pitch, yaw)
    R_ned = quat_to_rot(frames.q_enu_flu_to_ned_frd(q))
    assert np.allclose(R_ned, T @ quat_to_rot(q) @ B, atol=1e-9)
    v_flu = np.array(v)
    lhs = R_ned @ frames.flu_to_frd(v_flu)
    rhs = frames.enu_to_ned(quat_to_rot(q) @ v_flu)
    assert np.allclose(lhs, rhs, atol=1e-9)
    back = frames.q_ned_frd_to_enu_flu(frames.q_enu_flu_to_ned_frd(q))
    assert same_rotation(back, q) and back[0] >= 0
