"""Synthetic image sequences with known ground truth through the whole pipeline.

Issue 4 targets: raw detections with thesis-like error (≈ 4 cm / 3° RMS per
axis, Table 4.6) → EKF RMSE <= 1.5 cm and <= 1.5° per axis; >= 99 % of
injected false detections rejected.  Real OpenCV detection on rendered
640x480 frames (sensor noise, blur, lighting changes, a decoy marker).
"""

from __future__ import annotations

import numpy as np
import pytest

from onboard.estimation.camera import Frame
from onboard.estimation.config import EstimationConfig
from onboard.estimation.pipeline import AgentEstimator
from onboard.estimation.render import Decoy, Effects, look_at, render_marker
from onboard.estimation.synthetic import hover_truth, perturb_pose
from onboard.estimation.transforms import cam_T_marker, rotvec_of
from onboard.model import load_robot
from onboard.model.rotations import quat_from_axis_angle, quat_to_rot

PARAMS = load_robot("config/robot.yaml")
CFG = EstimationConfig()
BODY_T_CAM = CFG.camera.body_T_camera.matrix()
PLAT_T_MARKER = CFG.marker.platform_T_marker.matrix()
RATE = 200.0  # truth sampling [Hz]
CTRL_EVERY = 4  # 50 Hz control / gyro
CAM_EVERY = 10  # 20 Hz camera (thesis)
LATENCY_S = 0.06  # capture -> detection available


def _false_pose(T: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A wrong ᵖT_b: >= 15 cm or >= 15° away from the truth (thesis: false if > 10 cm / 10°)."""
    out = T.copy()
    if rng.random() < 0.5:
        d = rng.normal(size=3)
        out[:3, 3] += d / np.linalg.norm(d) * rng.uniform(0.15, 0.5)
    else:
        ax = rng.normal(size=3)
        out[:3, :3] = T[:3, :3] @ quat_to_rot(quat_from_axis_angle(ax, np.radians(rng.uniform(15, 60))))
    return out


def _err(T_est: np.ndarray, T_true: np.ndarray) -> np.ndarray:
    return np.concatenate((T_est[:3, 3] - T_true[:3, 3], rotvec_of(T_true[:3, :3].T @ T_est[:3, :3])))


def _run(agent: int, seed: int, duration_s: float, false_rate: float):
    rng = np.random.default_rng(seed)
    tr = hover_truth(PARAMS, BODY_T_CAM, duration_s=duration_s, rate_hz=RATE, theta_amp_deg=2.0,
                     platform_amp_deg=2.0, yaw_rate_dps=2.0, seed=seed)  # fmt: skip
    est = AgentEstimator(PARAMS, agent, CFG)
    decoy = (Decoy(7, look_at(np.zeros(3), np.array([-0.35, 0.15, 1.4]))),)
    pending: list[tuple[float, Frame, bool]] = []
    raw, ekf_err, false_results, true_results = [], [], [], []
    for k in range(len(tr.t)):
        t = tr.t[k]
        if k % CAM_EVERY == 0:
            is_false = rng.random() < false_rate
            T_seen = _false_pose(tr.T_pb[k, agent], rng) if is_false else perturb_pose(
                tr.T_pb[k, agent], rng, 0.04, np.radians(3.0))  # fmt: skip
            eff = Effects(noise_std=3.0, blur_px=float(rng.uniform(0, 3)), gain=float(rng.uniform(0.6, 1.3)),
                          offset=float(rng.uniform(-20, 20)), decoys=decoy)  # fmt: skip
            img = render_marker(CFG.camera, CFG.marker, cam_T_marker(T_seen, BODY_T_CAM, PLAT_T_MARKER), rng, eff)
            pending.append((t + LATENCY_S, Frame(img, t, k), is_false))
            if not is_false:
                raw.append((k, T_seen))
        if k % CTRL_EVERY == 0:
            gyro = tr.omega_body[max(k - 1, 0), agent] + rng.normal(0.0, 0.005, 3)
            assert est.on_gyro(t, gyro)
            while pending and pending[0][0] <= t + 1e-9:
                _, frame, is_false = pending.pop(0)
                res = est.on_frame(frame)
                (false_results if is_false else true_results).append(res)
            out = est.output(t)
            if out.initialized and t > 3.0:
                ekf_err.append(_err(out.T, tr.T_pb[k, agent]))
    det_err = []
    for k, T_seen in raw:
        det_err.append(_err(T_seen, tr.T_pb[k, agent]))
    return est, np.array(det_err), np.array(ekf_err), false_results, true_results


def _rms(a: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(a**2, axis=0))


@pytest.mark.parametrize("agent", [0, 1, 2])
def test_ekf_rmse_beats_thesis_on_noisy_sequence(agent: int) -> None:
    est, det_err, ekf_err, false_res, true_res = _run(agent, seed=10 + agent, duration_s=25.0, false_rate=0.1)
    raw_pos, raw_rot = _rms(det_err[:, :3]), np.degrees(_rms(det_err[:, 3:]))
    # the injected detection error is thesis-like (Table 4.6: 2.3–5.1 cm, 1.7–3.7°)
    assert np.all((raw_pos > 0.03) & (raw_pos < 0.05)), raw_pos
    assert np.all((raw_rot > 2.3) & (raw_rot < 3.7)), raw_rot
    pos, rot = _rms(ekf_err[:, :3]), np.degrees(_rms(ekf_err[:, 3:]))
    print(f"agent {agent}: raw {raw_pos * 100} cm {raw_rot} deg -> EKF {pos * 100} cm {rot} deg; {est.results}")
    assert np.all(pos <= 0.015), pos
    assert np.all(rot <= 1.5), rot
    out = est.output()
    assert out.initialized and not out.stale
    assert out.accepted > 0.75 * len(true_res)
    assert np.all(np.isfinite(out.P)) and np.all(np.linalg.eigvalsh(out.P) > 0)


def test_false_detections_rejected() -> None:
    est, _, _, false_res, true_res = _run(0, seed=42, duration_s=40.0, false_rate=0.3)
    detected = [r for r in false_res if r != "no_detection"]
    assert len(detected) >= 100
    accepted = sum(r == "accepted" for r in detected)
    assert accepted <= 0.01 * len(detected), (accepted, len(detected))
    assert est.ekf.reinits == 0
    assert sum(r == "accepted" for r in true_res) > 0.75 * len(true_res)
