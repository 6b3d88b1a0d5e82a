"""State reconstruction (4.17–4.25) against ground truth, and the agent pipeline."""

from __future__ import annotations

import numpy as np
import pytest

from onboard.estimation.camera import Frame
from onboard.estimation.config import EstimationConfig
from onboard.estimation.pipeline import AgentEstimator
from onboard.control import ControlInput, Controller, Mode, load_gains
from onboard.estimation.reconstruct import flat_rotation, leg_angle, reconstruct_agent
from onboard.estimation.render import render_marker
from onboard.estimation.synthetic import hover_truth
from onboard.estimation.transforms import cam_T_marker
from onboard.model import FPRModel, load_robot
from onboard.model.rotations import euler_zyx_to_quat, quat_to_euler_zyx, quat_to_rot, rot_to_euler_zyx, rot_y, rot_x, rot_z

CFG = EstimationConfig()
GAINS = load_gains("config/gains.yaml")
BODY_T_CAM = CFG.camera.body_T_camera.matrix()


@pytest.fixture(scope="module", params=["config/robot.yaml", "config/robot-paper.yaml"])
def params(request):
    return load_robot(request.param)


def _truth(params, **kw):
    return hover_truth(params, BODY_T_CAM, duration_s=3.0, rate_hz=100.0, platform_roll_pitch_deg=(7.0, -4.0), **kw)


def test_flat_rotation_is_ry_rx() -> None:
    assert np.allclose(flat_rotation(0.3, -0.2), rot_y(-0.2) @ rot_x(0.3))  # (4.19)


def test_exact_reconstruction_from_true_relative_poses(params) -> None:
    tr = _truth(params)
    model = FPRModel(params)
    for k in (0, 77, 150, 299):
        e = quat_to_euler_zyx(tr.q[k, 3:7])
        Rz = rot_z(-e[2])  # world -> flat platform frame F_Fp (platform yaw removed)
        agents = []
        for i in range(params.n):
            roll, pitch, _ = rot_to_euler_zyx(tr.R_local[k, i])  # own IMU in its own yaw frame F_0i
            a = reconstruct_agent(params, i, tr.T_pb[k, i], roll, pitch, tr.v_body[k, i], tr.t[k], thrust_n=9.0)
            assert a.theta_rad == pytest.approx(tr.q[k, 7 + i], abs=1e-9)  # (4.18)
            assert a.platform_roll_rad == pytest.approx(e[0], abs=1e-9)  # (4.21)
            assert a.platform_pitch_rad == pytest.approx(e[1], abs=1e-9)
            assert np.allclose(a.T_fp_b[:3, :3], Rz @ tr.R_quads[k, i], atol=1e-9)  # (4.22)
            assert np.allclose(a.T_fp_b[:3, 3], Rz @ (tr.p_quads[k, i] - tr.q[k, :3]), atol=1e-9)
            assert np.allclose(a.v_fp_mps, Rz @ tr.v_world[k, i], atol=1e-9)  # (4.23)
            assert np.allclose(quat_to_rot(a.zeta.q_fp), a.T_fp_b[:3, :3])
            z = a.zeta  # ζᵢ (4.36)
            assert (z.agent, z.theta_rad, z.thrust_n, z.v_fp_mps) == (i, a.theta_rad, 9.0, tuple(a.v_fp_mps))
            agents.append(a)
        # the robot state (4.24) and ν by FKM (2.21), computed once: in the controller's step
        zetas = [a.zeta for a in agents]
        for i in range(params.n):
            a = agents[i]
            out = Controller(params, GAINS, i).step(ControlInput(
                t=0.0, quat_p=euler_zyx_to_quat(a.platform_roll_rad, a.platform_pitch_rad, 0.0), agents=zetas,
                chi_d=np.r_[np.zeros(6), tr.q[k, 7:]], chi_d_dot=np.zeros(6 + params.n), mode=Mode.C))
            assert out.mode is Mode.C
            q_t = tr.q[k].copy()
            q_t[:3] = 0.0
            assert np.allclose(out.q[7:], q_t[7:]) and np.allclose(quat_to_euler_zyx(out.q[3:7])[:2], e[:2])  # (4.24)
            # ν from FKM in F_Fp equals the true ν with v_p rotated into F_Fp (2.21)
            v = np.concatenate([Rz @ tr.v_world[k, j] for j in range(params.n)])
            assert np.allclose(out.nu, model.forward_kinematics(out.q, v), atol=1e-9)
            assert np.allclose(out.nu[:3], Rz @ tr.nu[k, :3], atol=2e-3)
            assert np.allclose(out.nu[6:], tr.nu[k, 6:], atol=2e-3)


def test_leg_angle_matches_model(params) -> None:
    tr = _truth(params)
    model = FPRModel(params)
    th = model.leg_angles_local(tr.T_pb[10, :, :3, 3])
    assert np.allclose([leg_angle(params, i, tr.T_pb[10, i, :3, 3]) for i in range(params.n)], th)


def test_pipeline_end_to_end_and_bad_input() -> None:
    params = load_robot("config/robot.yaml")
    tr = hover_truth(params, BODY_T_CAM, duration_s=2.0, rate_hz=50.0, seed=5)
    est = AgentEstimator(params, 1, CFG)
    pT = CFG.marker.platform_T_marker.matrix()
    assert est.agent_state(0.0, 0.0, 0.0, np.zeros(3)) is None
    for k in range(len(tr.t)):
        est.on_gyro(tr.t[k], tr.omega_body[k, 1])
        if k % 2 == 0:
            img = render_marker(CFG.camera, CFG.marker, cam_T_marker(tr.T_pb[k, 1], BODY_T_CAM, pT))
            est.on_frame(Frame(img, tr.t[k], k))
    # garbage in the loop: dropped and counted, the estimate stays usable
    est.on_frame(Frame(np.zeros((10, 10), np.uint8), tr.t[-1], 0))
    est.on_frame(Frame(np.zeros((480, 640), np.uint8), tr.t[-1], 0))
    assert not est.on_gyro(tr.t[-1] + 0.01, [np.nan, 0, 0])
    assert not est.on_gyro(tr.t[-1] - 1.0, [0, 0, 0])
    assert est.detector.drops["wrong_size"] == 1 and est.detector.drops["no_marker"] == 1
    assert est.results["accepted"] >= 40
    roll, pitch, _ = rot_to_euler_zyx(tr.R_local[-1, 1])
    a = est.agent_state(tr.t[-1], roll, pitch, tr.v_body[-1, 1], thrust_n=5.0)
    assert a is not None and a.zeta.valid and a.zeta.agent == 1
    assert abs(np.degrees(a.theta_rad - tr.q[-1, 8])) < 1.0  # EKF lag on a moving leg (R is thesis-like)
    e = quat_to_euler_zyx(tr.q[-1, 3:7])
    assert abs(np.degrees(a.platform_roll_rad - e[0])) < 1.5 and abs(np.degrees(a.platform_pitch_rad - e[1])) < 1.5
    with pytest.raises(ValueError, match="agent"):
        AgentEstimator(params, 3, CFG)
