"""The real estimation pipeline behind the agent's estimator protocol (ZetaEstimator over MarkerPose):
rendered ArUco frames through a queue camera, PX4-like IMU data, hover truth."""

from __future__ import annotations

import math

import numpy as np

from onboard.estimation.camera import QueueCamera
from onboard.estimation.config import EstimationConfig
from onboard.estimation.render import render_marker
from onboard.estimation.synthetic import hover_truth
from onboard.estimation.transforms import cam_T_marker
from onboard.model import load_robot
from onboard.model.rotations import rot_to_quat
from onboard.runtime.sensing import MarkerPose, ZetaEstimator
from onboard.runtime.types import VehicleState


def test_vision_estimator_tracks_theta_and_goes_stale():
    params = load_robot("config/robot.yaml")
    cfg = EstimationConfig()
    body_T_cam = cfg.camera.body_T_camera.matrix()
    plat_T_marker = cfg.marker.platform_T_marker.matrix()
    tr = hover_truth(params, body_T_cam, duration_s=3.0, rate_hz=50.0, seed=1)
    cam = QueueCamera()
    est = ZetaEstimator(params, 0, MarkerPose(params, 0, cfg))
    errs = []
    own = None
    for k, t in enumerate(tr.t):
        if k % 3 == 0:  # ~17 Hz camera
            img = render_marker(cfg.camera, cfg.marker, cam_T_marker(tr.T_pb[k, 0], body_T_cam, plat_T_marker))
            cam.push(img, float(t), k)
        vs = VehicleState(
            q_enu_flu=tuple(rot_to_quat(tr.R_local[k, 0])), gyro_flu=tuple(tr.omega_body[k, 0]), t_imu=float(t),
            v_body_flu=tuple(tr.v_body[k, 0]),
        )
        own = est.update(float(t), vs, [f for f in iter(cam.read, None)])
        if own is not None and t > 1.0:
            errs.append(abs(own.zeta.theta_rad - tr.q[k, 7]))
    assert own is not None and not own.ekf_stale and own.detection_rate_hz > 5
    # the last correction's innovation (telemetry ekf_innovation_d2): inside the χ² gate (4.16)
    gate = est.pose.est.ekf.chi2_limit
    assert 0.0 <= own.innovation_d2 < gate, (own.innovation_d2, gate)
    assert max(errs) < math.radians(2.0), math.degrees(max(errs))
    assert abs(np.linalg.norm(own.zeta.q_fp) - 1) < 1e-9 and own.zeta.valid
    # no more frames: the marker ages and the EKF goes stale (failsafe input)
    t_last = float(tr.t[-1])
    for j in range(1, 60):
        own = est.update(t_last + 0.02 * j, vs, [])
    assert own.marker_age_s > 1.0 and own.ekf_stale and not own.zeta.valid


class _HeldPose:
    """A relative-pose source whose marker was last seen at t = 0: ᵖT_bᵢ held (the EKF's
    prediction, 4.6), its age growing."""

    def __init__(self, T_pb: np.ndarray) -> None:
        self.T_pb = T_pb

    def update(self, t, vehicle, frames):
        from onboard.runtime.sensing import PoseFix

        return PoseFix(self.T_pb, t, 0.0, t > 0.5)


def test_blind_leg_angle_follows_the_quadrotors_own_displacement_less_the_platforms():
    """Marker lost: ᵖpᵢ moves with the autopilot's position, less the platform's motion by
    the reference, so the leg angle a blind agent flies on is not frozen (a corner that
    climbed 0.5 m unseen in 3 s tipped the robot on real PX4, 78°)."""
    from onboard.estimation.reconstruct import leg_angle

    params = load_robot("config/robot.yaml")
    p0 = np.array([0.127 + 1.043 * math.cos(math.radians(45)), 0.0, 1.043 * math.sin(math.radians(45))])
    T = np.eye(4)
    T[:3, 3] = p0
    est = ZetaEstimator(params, 0, _HeldPose(T))
    vs = VehicleState(p_enu=(5.0, 2.0, 1.0))
    assert abs(est.update(0.0, vs, []).zeta.theta_rad - leg_angle(params, 0, p0)) < 1e-12
    for k in range(1, 51):  # 1 s blind, the quadrotor climbs 0.3 m while the platform holds
        vs = VehicleState(p_enu=(5.0, 2.0, 1.0 + 0.3 * k / 50))
        own = est.update(0.02 * k, vs, [], (0.0, 0.0, 0.0))
    assert own.marker_age_s == 1.0 and own.ekf_stale
    want = leg_angle(params, 0, p0 + [0.0, 0.0, 0.3])
    assert abs(own.zeta.theta_rad - want) < 1e-9 and math.degrees(want - leg_angle(params, 0, p0)) > 9
    for k in range(51, 101):  # 1 s more: both descend at 0.5 m/s as the reference says
        vs = VehicleState(p_enu=(5.0, 2.0, 1.3 - 0.5 * (k - 50) / 50))
        own = est.update(0.02 * k, vs, [], (0.0, 0.0, -0.5))
    assert abs(own.zeta.theta_rad - want) < 1e-9
