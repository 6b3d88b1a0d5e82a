"""Closed-loop convergence of each controller on the quick rigid-body plant.

Every agent runs its own Controller; each applies only its own setpoint,
expressed in its autopilot's local frame (yaw-offset from the world), so the
whole chain — reference, state assembly, law, distribution, attitude, yaw
re-basing — must be right for the robot to converge.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.control import Controller, Law, Mode, make_chi
from onboard.model import FPRModel
from onboard.model.rotations import quat_to_euler_zyx

from tests.control.conftest import params_for
from tests.control.plant import Plant, run_closed_loop

YAW0 = [0.3, -1.0, 2.0, 2.8]
THETA_D = math.radians(55)


def _start(model: FPRModel) -> Plant:
    n = model.n
    theta0 = np.radians([45, 47, 44, 46][:n])
    return Plant.hovering(model, theta0, roll=math.radians(4), pitch=math.radians(-3), yaw0=YAW0[:n])


def _errors(plant: Plant) -> tuple[float, float, float]:
    rpy = quat_to_euler_zyx(plant.q[3:7])
    legs = float(np.max(np.abs(plant.q[7:] - THETA_D)))
    return math.degrees(legs), math.degrees(max(abs(rpy[0]), abs(rpy[1]))), float(np.linalg.norm(plant.nu[0:3]))


@pytest.mark.parametrize(
    ("law", "share", "n", "tol_deg"),
    [
        (Law.PID, True, 3, 0.5),  # C-controller
        (Law.PID, False, 3, 0.6),  # NC-controller
        (Law.IMPEDANCE, True, 3, 0.05),
        (Law.PID, True, 4, 0.5),  # n > 3: minimum-norm distribution
    ],
)
def test_controller_converges_to_the_teleop_reference(gains, law, share, n, tol_deg) -> None:
    params = params_for(n)
    model = FPRModel(params)
    plant = _start(model)
    ctrls = [Controller(params, gains, i) for i in range(n)]
    chi = make_chi([0, 0, 0], 0.0, 0.0, 0.0, [THETA_D] * n)
    e0 = _errors(plant)
    hist = run_closed_loop(plant, ctrls, chi, 8.0, dt=0.01, share=share, law=law, battery_v=11.8)
    legs, tilt, speed = _errors(plant)
    assert legs < tol_deg < e0[0] and tilt < tol_deg < e0[1]
    assert speed < 0.01  # the velocity reference (zero) is held
    last = hist[-1]
    assert all(o.mode is (Mode.C if share else Mode.NC) for o in last)
    assert not any(o.any_flag for o in last)
    # the platform neither sinks nor climbs away while converging
    assert abs(plant.q[2] - 1.0) < 0.3


def test_velocity_command_is_tracked(params3, model3, gains) -> None:
    plant = Plant.hovering(model3, [THETA_D] * 3, yaw0=YAW0[:3])
    ctrls = [Controller(params3, gains, i) for i in range(3)]
    v_d = np.array([0.3, -0.2, 0.1])
    chi = make_chi(v_d, 0.0, 0.0, 0.0, [THETA_D] * 3)
    run_closed_loop(plant, ctrls, chi, 3.0, dt=0.01, law=Law.PID)
    np.testing.assert_allclose(plant.nu[0:3], v_d, atol=0.01)  # yaw stays ~0: F_Fp ≈ world


def test_impedance_yields_to_an_external_wrench_like_a_spring(params3, model3, gains) -> None:
    """Constant leg moments and a platform roll moment: in steady state
    ``Kᵈ ε = −τ_e`` on the stiff axes (3.25 with τ̂_e = τ_e), and τ̂_e → τ_e."""
    plant = Plant.hovering(model3, [THETA_D] * 3, yaw0=YAW0[:3])
    tau_e = np.array([0, 0, 0, 0.4, 0, 0, 0.3, -0.2, 0.25])
    plant.tau_ext = tau_e
    ctrls = [Controller(params3, gains, i) for i in range(3)]
    chi = make_chi([0, 0, 0], 0.0, 0.0, 0.0, [THETA_D] * 3)
    hist = run_closed_loop(plant, ctrls, chi, 14.0, dt=0.01, law=Law.IMPEDANCE)
    out = hist[-1][0]
    np.testing.assert_allclose(out.tau_e_hat, tau_e, atol=0.01)
    k_legs = gains.impedance.legs.stiffness
    k_o = gains.impedance.orientation_xy.stiffness
    np.testing.assert_allclose(out.eps[6:], -tau_e[6:] / k_legs, rtol=0.03)
    assert out.eps[3] == pytest.approx(-tau_e[3] / k_o, rel=0.03)
    # the PID law would have removed the leg offsets instead (integral action)


def test_impedance_tracks_a_desired_contact_force_on_a_ceiling(params3, model3, gains) -> None:
    """The platform pushes up against a stiff ceiling with f_cᵈ along its normal;
    the estimated contact force (3.45) and the real one converge to f_cᵈ."""
    plant = Plant.hovering(model3, [THETA_D] * 3, yaw0=YAW0[:3])
    z_wall, k_wall, c_wall = 1.05, 3000.0, 150.0
    f_c = 3.0
    forces = []

    def ceiling(k, t, plant, outs):
        pen = plant.q[2] - z_wall
        F = k_wall * pen + c_wall * plant.nu[2] if pen > 0 else 0.0
        F = max(F, 0.0)
        forces.append(F)
        tau = np.zeros(9)
        tau[2] = -F  # the ceiling pushes the platform down (at P: no moment)
        plant.tau_ext = tau

    ctrls = [Controller(params3, gains, i) for i in range(3)]
    chi = make_chi([0, 0, 0], 0.0, 0.0, 0.0, [THETA_D] * 3)
    hist = run_closed_loop(plant, ctrls, chi, 12.0, dt=0.01, on_step=ceiling, law=Law.IMPEDANCE, contact_force=f_c)
    est = np.array([h[0].contact_force_est for h in hist])
    assert est[-100:].mean() == pytest.approx(f_c, rel=0.05)
    assert np.mean(forces[-100:]) == pytest.approx(f_c, rel=0.05)
    assert plant.q[2] > z_wall  # in contact


def test_yaw_rate_command_is_tracked(params3, model3, gains) -> None:
    """ψ̇ᵈ enters νᵈ through D (4.26): the platform turns at the commanded rate
    while roll, pitch and legs hold, although F_Fp turns with it."""
    from onboard.model.rotations import euler_rate_matrix_zyx

    plant = Plant.hovering(model3, [THETA_D] * 3, yaw0=YAW0[:3])
    ctrls = [Controller(params3, gains, i) for i in range(3)]
    chi = make_chi([0, 0, 0], 0.3, 0.0, 0.0, [THETA_D] * 3)
    run_closed_loop(plant, ctrls, chi, 4.0, dt=0.01, law=Law.PID)
    roll, pitch, _ = quat_to_euler_zyx(plant.q[3:7])
    eta_dot = np.linalg.solve(euler_rate_matrix_zyx(roll, pitch), plant.nu[3:6])  # (A.79)
    assert eta_dot[2] == pytest.approx(0.3, abs=0.01)
    assert max(abs(roll), abs(pitch)) < math.radians(1.0)
    assert np.max(np.abs(plant.q[7:] - THETA_D)) < math.radians(1.0)
