"""Teleop reference (4.26), orientation error (3.28–3.29), tracking error (4.29)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.control.config import ReferenceLimits
from onboard.control.reference import make_chi, teleop_reference
from onboard.control.tracking import orientation_error, tracking_error
from onboard.model.rotations import (
    euler_rate_matrix_zyx,
    euler_rate_matrix_zyx_dot,
    euler_zyx_to_quat,
    quat_from_axis_angle,
    quat_mul,
    quat_to_rot,
    rot_x,
    rot_y,
    rot_z,
)

LIM = ReferenceLimits()


def test_chi_layout_and_desired_pose() -> None:
    chi = make_chi([0.1, -0.2, 0.3], 0.4, math.radians(10), math.radians(-5), np.radians([50, 55, 60]))
    chi_dot = make_chi([0.01, 0.02, 0.03], 0.05, 0.0, 0.0, [0.1, 0.0, -0.1])
    ref = teleop_reference(chi, chi_dot, roll=0.0, pitch=0.0, limits=LIM)
    assert np.all(ref.q_d[0:3] == 0.0)  # unknown position: desired zero
    R_d = quat_to_rot(ref.q_d[3:7])
    np.testing.assert_allclose(R_d, rot_y(math.radians(10)) @ rot_x(math.radians(-5)), atol=1e-12)
    np.testing.assert_allclose(ref.q_d[7:], np.radians([50, 55, 60]))
    np.testing.assert_allclose(ref.nu_d[0:3], [0.1, -0.2, 0.3])
    np.testing.assert_allclose(ref.nu_d[6:], [0.1, 0.0, -0.1])  # θ̇ᵈ from χ̇ᵈ
    np.testing.assert_allclose(ref.nu_d_dot[0:3], [0.01, 0.02, 0.03])
    np.testing.assert_array_equal(ref.nu_d_dot[6:], 0.0)  # zero leg accelerations
    assert not ref.saturated


def test_angular_velocity_and_acceleration_follow_A78_A82(rng) -> None:
    for _ in range(20):
        roll, pitch = rng.uniform(-0.4, 0.4, 2)
        roll_d, pitch_d = rng.uniform(-0.3, 0.3, 2)
        rates = rng.normal(size=3)  # φ̇ᵈ, ϑ̇ᵈ, ψ̇ᵈ
        psi_dd = rng.normal()
        chi = make_chi([0, 0, 0], rates[2], pitch_d, roll_d, [0.8, 0.8, 0.8])
        chi_dot = make_chi([0, 0, 0], psi_dd, rates[1], rates[0], [0, 0, 0])
        ref = teleop_reference(chi, chi_dot, roll, pitch, LIM)
        D = euler_rate_matrix_zyx(roll, pitch)
        Dd = euler_rate_matrix_zyx_dot(roll, pitch, rates[0], rates[1])
        np.testing.assert_allclose(ref.nu_d[3:6], D @ rates, atol=1e-12)
        np.testing.assert_allclose(ref.nu_d_dot[3:6], Dd @ rates + D @ [0, 0, psi_dd], atol=1e-12)


def test_desired_rate_is_the_body_rate_of_the_euler_trajectory() -> None:
    """At measured = desired attitude, D η̇ is the true body rate of R_z(ψ)R_y(ϑ)R_x(φ)."""
    phi, th, psi = 0.2, -0.15, 0.0
    rates = np.array([0.3, -0.2, 0.5])

    def R(t: float) -> np.ndarray:
        return rot_z(psi + rates[2] * t) @ rot_y(th + rates[1] * t) @ rot_x(phi + rates[0] * t)

    h = 1e-6
    W = R(0.0).T @ (R(h) - R(-h)) / (2 * h)
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    chi = make_chi([0, 0, 0], rates[2], th, phi, [0.8] * 3)
    chi_dot = make_chi([0, 0, 0], 0.0, rates[1], rates[0], [0.0] * 3)
    ref = teleop_reference(chi, chi_dot, phi, th, LIM)
    np.testing.assert_allclose(ref.nu_d[3:6], omega, atol=1e-8)


@pytest.mark.parametrize("theta_deg,rate,expect_deg,expect_rate", [(5, -0.2, 15, 0.0), (5, 0.2, 15, 0.2), (88, 0.3, 80, 0.0), (88, -0.3, 80, -0.3)])
def test_leg_reference_saturates(theta_deg, rate, expect_deg, expect_rate) -> None:
    chi = make_chi([0, 0, 0], 0, 0, 0, np.radians([theta_deg, 50, 50]))
    chi_dot = make_chi([0, 0, 0], 0, 0, 0, [rate, 0, 0])
    ref = teleop_reference(chi, chi_dot, 0.0, 0.0, LIM)
    assert ref.saturated
    assert ref.q_d[7] == pytest.approx(math.radians(expect_deg))
    assert ref.nu_d[6] == pytest.approx(expect_rate)


def test_roll_pitch_reference_saturates() -> None:
    chi = make_chi([0, 0, 0], 0, math.radians(-50), math.radians(40), [0.8] * 3)
    chi_dot = make_chi([0, 0, 0], 0, -0.1, 0.1, [0.0] * 3)
    ref = teleop_reference(chi, chi_dot, 0.0, 0.0, LIM)
    assert ref.saturated
    R_d = quat_to_rot(ref.q_d[3:7])
    np.testing.assert_allclose(R_d, rot_y(math.radians(-30)) @ rot_x(math.radians(30)), atol=1e-12)
    np.testing.assert_allclose(ref.nu_d[3:6], 0.0, atol=1e-12)  # outward rates zeroed


def test_orientation_error_small_rotation_and_antipode(rng) -> None:
    q = euler_zyx_to_quat(0.1, -0.2, 0.3)
    np.testing.assert_allclose(orientation_error(q, q), 0.0, atol=1e-15)
    delta = 0.05
    qd = quat_mul(q, quat_from_axis_angle([1, 0, 0], delta))  # rotate about body x
    e = orientation_error(q, qd)
    np.testing.assert_allclose(e, [math.sin(delta / 2), 0, 0], atol=1e-12)
    np.testing.assert_allclose(orientation_error(-q, qd), e, atol=1e-12)  # no unwinding (3.29)
    np.testing.assert_allclose(orientation_error(q, -qd), e, atol=1e-12)


def test_decentralized_tracking_error_zeroes_position_and_yaw() -> None:
    q = np.concatenate([[1.0, 2.0, 3.0], euler_zyx_to_quat(0.1, 0.0, 0.0), [0.8, 0.9, 1.0]])
    q_d = np.concatenate([[0.0, 0.0, 0.0], euler_zyx_to_quat(0.0, 0.1, 0.0), [0.9, 0.9, 0.9]])
    eps = tracking_error(q, q_d)
    np.testing.assert_array_equal(eps[0:3], 0.0)
    assert eps[5] == 0.0
    np.testing.assert_allclose(eps[6:], [0.1, 0.0, -0.1])
    assert eps[3] < 0 and eps[4] > 0
    full = tracking_error(q, q_d, decentralized=False)
    np.testing.assert_allclose(full[0:3], [-1.0, -2.0, -3.0])


def test_approach_command_4_39() -> None:
    from onboard.control.reference import approach_command

    v, yaw_rate = approach_command([1.0, -0.5], 0.4)
    np.testing.assert_allclose(v, [0.4, -0.2])
    assert yaw_rate == pytest.approx(0.1)


def test_damping_ratios_of_table_3_1() -> None:
    from onboard.control.config import ImpedanceAxis
    from onboard.control.impedance import damping_ratio

    # Table 3.1 (centralized): ζ = 0.45, 0.88, 1.15 by (3.42)
    assert damping_ratio(ImpedanceAxis(5, 10, 25)) == pytest.approx(0.45, abs=0.005)
    assert damping_ratio(ImpedanceAxis(8, 25, 25)) == pytest.approx(0.88, abs=0.005)
    assert damping_ratio(ImpedanceAxis(5, 20, 15)) == pytest.approx(1.15, abs=0.005)
    assert damping_ratio(ImpedanceAxis(5, 10, 0)) == math.inf
