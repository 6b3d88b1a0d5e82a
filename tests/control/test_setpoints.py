"""Setpoints: saturation, attitude (3.36–3.38), yaw re-basing (4.38), u_f (C.1–C.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.control.config import BatteryThrust
from onboard.control.setpoints import (
    attitude_from_thrust,
    normalised_thrust,
    rebase_yaw,
    saturate_thrusts,
    setpoint,
    wrap_angle,
)
from onboard.model.rotations import (
    euler_zyx_to_quat,
    quat_from_axis_angle,
    quat_to_euler_zyx,
    quat_to_rot,
    rot_to_euler_zyx,
    rot_to_quat,
    rot_z,
)

TILT = math.radians(35)


def _tilt(f: np.ndarray) -> np.ndarray:
    return np.arctan2(np.hypot(f[:, 0], f[:, 1]), f[:, 2])


def test_inside_the_set_nothing_changes() -> None:
    f = np.array([[1.0, 2.0, 12.0], [0.0, 0.0, 5.0], [-3.0, 1.0, 10.0]])
    out, sat = saturate_thrusts(f, 25.0, TILT)
    np.testing.assert_array_equal(out, f)
    assert not sat.any()


def test_saturation_projects_onto_the_set(rng) -> None:
    f = rng.normal(size=(200, 3)) * 20
    out, sat = saturate_thrusts(f, 25.0, TILT)
    mag = np.linalg.norm(out, axis=1)
    assert np.all(mag <= 25.0 + 1e-9)
    assert np.all(_tilt(out[mag > 1e-9]) <= TILT + 1e-9)
    assert np.all(sat == (np.linalg.norm(f, axis=1) > 25.0) | (_tilt(f) > TILT))
    # Projection: no point of the set is closer to f than out (check against samples of the set).
    samples = rng.normal(size=(4000, 3)) * 15
    samples, _ = saturate_thrusts(samples, 25.0, TILT)
    for k in np.flatnonzero(sat)[:30]:
        d_out = np.linalg.norm(f[k] - out[k])
        assert np.all(np.linalg.norm(samples - f[k], axis=1) >= d_out - 1e-9)
    # Azimuth is kept when tilted.
    tilted = sat & (np.hypot(out[:, 0], out[:, 1]) > 1e-6)
    np.testing.assert_allclose(
        np.arctan2(out[tilted, 1], out[tilted, 0]), np.arctan2(f[tilted, 1], f[tilted, 0]), atol=1e-9
    )


def test_downward_thrust_saturates_to_zero() -> None:
    out, sat = saturate_thrusts(np.array([[0.0, 0.0, -5.0], [0.0, 0.0, 0.0]]), 25.0, TILT)
    np.testing.assert_array_equal(out, 0.0)
    assert sat[0] and not sat[1]


@pytest.mark.parametrize("beta_deg", [45.0, 0.0, 90.0, 130.0])
def test_attitude_from_thrust_3_36_to_3_38(rng, beta_deg: float) -> None:
    beta = math.radians(beta_deg)
    for _ in range(20):
        f = rng.normal(size=3) + [0, 0, 8]
        leg = rng.normal(size=3)
        leg /= np.linalg.norm(leg)
        ft, R = attitude_from_thrust(f, leg, beta)
        assert ft == pytest.approx(np.linalg.norm(f))
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], f / np.linalg.norm(f), atol=1e-12)  # z = f/|f|
        xp = np.cross(leg, R[:, 2])
        xp /= np.linalg.norm(xp)
        # x = AxisAngle(z, β − π/2) x'
        angle = math.atan2(np.cross(xp, R[:, 0]) @ R[:, 2], xp @ R[:, 0])
        assert wrap_angle(angle - (beta - math.pi / 2)) == pytest.approx(0.0, abs=1e-9)


def test_beta_fixes_the_leg_direction_in_the_body_frame() -> None:
    """Level quadrotor, horizontal leg: (3.37) puts A_iB_i at angle π − β from body x,
    i.e. the joint direction B_iS_i (toward the platform, −A_iB_i) at β from body x
    (up to the sense of rotation)."""
    for beta_deg in (45.0, 20.0, 80.0):
        beta = math.radians(beta_deg)
        for leg_az in (0.0, 1.0, -2.5):
            leg = np.array([math.cos(leg_az), math.sin(leg_az), 0.0])
            _, R = attitude_from_thrust(np.array([0.0, 0.0, 10.0]), leg, beta)
            leg_b = R.T @ leg
            assert leg_b[2] == pytest.approx(0.0, abs=1e-12)
            assert wrap_angle(math.atan2(leg_b[1], leg_b[0]) - (math.pi - beta)) == pytest.approx(0.0, abs=1e-12)


def test_degenerate_thrust_and_leg_stay_finite() -> None:
    for f, leg in [(np.zeros(3), np.array([0, 0, 1.0])), (np.array([0, 0, 5.0]), np.array([0, 0, 1.0]))]:
        ft, R = attitude_from_thrust(f, leg, 0.7)
        assert np.all(np.isfinite(R))
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_yaw_rebasing_4_38(rng) -> None:
    for _ in range(30):
        R_fp_d = quat_to_rot(quat_from_axis_angle(rng.normal(size=3), rng.uniform(0, 0.8)))
        yaw_fp, yaw_local = rng.uniform(-math.pi, math.pi, 2)
        r0, p0, y0 = rot_to_euler_zyx(R_fp_d)
        quat, yaw_d = rebase_yaw(rot_to_quat(R_fp_d), y0, yaw_fp, yaw_local)
        # (4.38) as the thesis writes it: same roll and pitch, yaw ⁰ⁱψ + (ᶠᵖψᵈ − ᶠᵖψ).
        expected = euler_zyx_to_quat(r0, p0, yaw_local + (y0 - yaw_fp))
        assert min(np.abs(quat - expected).max(), np.abs(quat + expected).max()) < 1e-12
        r1, p1, y1 = quat_to_euler_zyx(quat)
        assert (r1, p1) == (pytest.approx(r0, abs=1e-12), pytest.approx(p0, abs=1e-12))
        assert wrap_angle(yaw_d - y1) == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(quat_to_rot(quat), rot_z(yaw_local - yaw_fp) @ R_fp_d, atol=1e-12)
        assert abs(np.linalg.norm(quat) - 1) < 1e-12 and quat[0] >= 0


def test_normalised_thrust_with_battery_c1_c2() -> None:
    bt = BatteryThrust(8.02, -61.66)
    f_max = bt.f_max(11.5)
    assert f_max == pytest.approx(8.02 * 11.5 - 61.66)
    assert normalised_thrust(12.0, f_max) == (pytest.approx(12.0 / f_max), False)
    assert normalised_thrust(2 * f_max, f_max) == (1.0, True)
    assert normalised_thrust(-1.0, f_max) == (0.0, True)


def test_setpoint_commands_what_it_reports() -> None:
    sp = setpoint(np.array([1.0, -0.5, 11.0]), np.array([0.6, 0.0, 0.8]), math.radians(45), 0.2, 1.1, 20.0)
    assert sp.thrust == pytest.approx(sp.u_f * sp.f_max)
    np.testing.assert_allclose(sp.f, [1.0, -0.5, 11.0], atol=1e-12)
    sp2 = setpoint(np.array([0.0, 0.0, 30.0]), np.array([0.6, 0.0, 0.8]), 0.7, 0.0, None, 20.0)
    assert sp2.u_f == 1.0 and sp2.u_f_clipped and sp2.thrust == pytest.approx(20.0)
    np.testing.assert_allclose(sp2.quat, sp2.quat_fp)


def test_quat_from_rotation_matches_the_model_helper(rng) -> None:
    from onboard.control.setpoints import quat_from_rotation

    cases = [np.eye(3), rot_z(math.pi), quat_to_rot([0, 1, 0, 0]), quat_to_rot([0, 0, 1, 0]), quat_to_rot([0, 0, 0, 1])]
    cases += [quat_to_rot(quat_from_axis_angle(rng.normal(size=3), rng.uniform(0, math.pi))) for _ in range(200)]
    for R in cases:
        np.testing.assert_allclose(quat_from_rotation(R), rot_to_quat(R), atol=1e-12)
