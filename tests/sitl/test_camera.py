"""Synthetic cameras: rendered from the plant's true poses, the agents' ArUco
detector recovers ᵖT_bᵢ; occlusion windows, dropouts and latency behave."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.estimation.aruco import MarkerDetector
from onboard.estimation.config import CameraConfig, MarkerConfig
from onboard.estimation.synthetic import camera_facing_yaw
from onboard.model.rotations import rot_to_quat, rot_z
from sitl.camera import SimCamera, attach_cameras, pose_matrix
from sitl.config import CameraSimConfig, OcclusionWindow
from tests.sitl.helpers import make_rig

CAM, MARKER = CameraConfig(), MarkerConfig()


def _facing_rig():
    """The FPR at θ = 50°, quadrotors yawed so their cameras look at the marker."""
    rig = make_rig()
    pl = rig.plant
    q = np.r_[0, 0, 1.5, 1, 0, 0, 0, np.full(3, math.radians(50))]
    pl.set_fpr_state(q)
    st = pl.state()
    T_p = pose_matrix(st.q[:3], st.q[3:7])
    target = (T_p @ MARKER.platform_T_marker.matrix())[:3, 3]
    quats = [rot_to_quat(rot_z(camera_facing_yaw(CAM.body_T_camera.matrix(), np.eye(3), st.quad_pos[i], target)))
             for i in range(3)]
    pl.set_fpr_state(q, quad_quats=np.array(quats))
    return rig


def test_detector_recovers_the_true_relative_pose() -> None:
    rig = _facing_rig()
    pl = rig.plant
    det = MarkerDetector(CAM, MARKER)
    cfg = CameraSimConfig(enabled=True, dropout_prob=0.0, latency_s=0.0)
    st = pl.state()
    T_p = pose_matrix(st.q[:3], st.q[3:7])
    for i in range(3):
        cam = SimCamera(i, pl, CAM, MARKER, cfg)
        assert cam.capture() is not None
        cam.deliver()
        frame = cam.sink.read()
        assert frame is not None and frame.stamp_s == pytest.approx(pl.time_s)
        d = det.detect(frame)
        assert d is not None, det.drops
        T_true = np.linalg.inv(T_p) @ pose_matrix(st.quad_pos[i], st.quad_quat[i])
        assert np.linalg.norm(d.T_platform_body[:3, 3] - T_true[:3, 3]) < 0.01
        R_err = d.T_platform_body[:3, :3].T @ T_true[:3, :3]
        assert math.degrees(math.acos(min(1.0, (np.trace(R_err) - 1) / 2))) < 1.0


def test_occlusion_dropout_and_latency() -> None:
    rig = _facing_rig()
    cfg = CameraSimConfig(
        enabled=True, rate_hz=20.0, latency_s=0.05, dropout_prob=0.25,
        occlusions=[OcclusionWindow(0.2, 0.6, agents=[1])],
    )
    cams = attach_cameras(rig.sim, [CAM] * 3, MARKER, cfg)
    stamps: list[list[float]] = [[], [], []]
    det = MarkerDetector(CAM, MARKER)
    seen = [[], [], []]

    def read(_):
        for i, c in enumerate(cams):
            while (f := c.sink.read()) is not None:
                stamps[i].append(rig.sim.time_s - f.stamp_s)
                seen[i].append((f.stamp_s, det.detect(f) is not None))

    rig.sim.every(0.004, read)
    rig.sim.run(1.0)
    assert all(c.captured + c.dropped == 20 for c in cams)
    assert sum(c.dropped for c in cams) > 3  # 25 % of 60 frames, seeded
    assert 1 <= cams[1].occluded <= 8 and cams[0].occluded == 0  # 8 frames in the window, minus dropouts
    assert all(abs(d - 0.05) < 0.005 for s in stamps for d in s)  # delivered after the latency
    assert not any(ok for t, ok in seen[1] if 0.2 <= t < 0.6)
    assert any(ok for t, ok in seen[1] if t >= 0.6)
