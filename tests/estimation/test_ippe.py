"""IPPE solution choice with a predicted pose (issue 20), unit and on rendered/real images."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.estimation.aruco import MarkerDetector
from onboard.estimation.camera import Frame
from onboard.estimation.ippe import TIE_RAD, TRUST_RAD, choose_ippe
from onboard.estimation.pipeline import AgentEstimator
from onboard.estimation.render import Effects, render_marker
from onboard.estimation.synthetic import hover_truth
from onboard.estimation.transforms import cam_T_marker, rot_angle
from onboard.model import load_robot
from onboard.model.rotations import rot_x, rot_y, rot_z
from tests.estimation.test_aruco import DATA, PHOTO_MARKER, board_fit, photo
from tests.estimation.test_aruco_recall import (
    BODY_T_CAM,
    CAM,
    MARKER,
    PLAT_T_MARKER,
    _prediction,
    _random_views,
)

PARAMS = load_robot("config/robot.yaml")


def test_closer_rotation_wins_over_reprojection() -> None:
    R_true = rot_x(0.3)
    R_wrong = rot_y(0.9) @ R_true
    c = choose_ippe([R_wrong, R_true], [0.10, 0.12], rot_z(0.02) @ R_true)
    assert c.index == 1 and c.by == "prediction"
    assert c.distances_rad[1] < c.distances_rad[0]


def test_tie_and_untrusted_prediction_fall_back_to_reprojection() -> None:
    R_a, R_b = np.eye(3), rot_x(0.5 * TIE_RAD)  # the prediction cannot tell them apart
    c = choose_ippe([R_a, R_b], [0.3, 0.2], rot_y(0.1))
    assert c.index == 1 and c.by == "reprojection" and len(c.distances_rad) == 2
    far = rot_y(TRUST_RAD + 0.2)  # both candidates farther than TRUST_RAD: prediction ignored
    c = choose_ippe([np.eye(3), rot_x(1.0)], [0.2, 0.3], far @ rot_x(-0.2))
    assert c.index == 0 and c.by == "reprojection"
    assert choose_ippe([rot_x(1.0)], [0.5], np.eye(3)).index == 0
    assert choose_ippe([np.eye(3), rot_x(1.0)], [0.5, 0.1], None).index == 1


def test_mismatched_candidates_raise_one_line_error() -> None:
    with pytest.raises(ValueError, match="2 rotations for 1 errors"):
        choose_ippe([np.eye(3), np.eye(3)], [0.1], None)
    with pytest.raises(ValueError, match="0 rotations"):
        choose_ippe([], [], None)


def _wrong(R: np.ndarray, R_true: np.ndarray, R_alt: np.ndarray | None) -> bool:
    """The chosen rotation is the IPPE solution farther from the truth (and they differ by > 5°)."""
    if R_alt is None:
        return False
    e, e_alt = rot_angle(R, R_true), rot_angle(R_alt, R_true)
    return e > e_alt + math.radians(5.0)


def test_rendered_small_markers_wrong_solution_rate_with_prediction() -> None:
    """Rendered markers 2.5–5 m away (about 12–25 px), tilted up to 50°, noise and blur.

    Without a prediction, the smaller reprojection error picks the wrong
    solution for several percent of them (7 % here, more for the smallest);
    with an EKF-like prediction (3° and 2 cm per axis off), none.
    """
    det = MarkerDetector(CAM, MARKER)
    n = wrong_err = wrong_pred = 0
    for k, (T, img, rng) in enumerate(_random_views(160, 2, (2.5, 5.0), 50.0)):
        d = det.detect(Frame(img, 0.0, k))
        if d is None or d.pose.T_cam_marker_alt is None:
            continue
        n += 1
        wrong_err += _wrong(d.T_cam_marker[:3, :3], T[:3, :3], d.pose.T_cam_marker_alt[:3, :3])
        d2 = det.detect(Frame(img, 0.0, k), _prediction(T, rng))
        assert d2 is not None
        wrong_pred += _wrong(d2.T_cam_marker[:3, :3], T[:3, :3], d2.pose.T_cam_marker_alt[:3, :3])
    assert n >= 100
    assert wrong_err >= 0.03 * n, (wrong_err, n)
    assert wrong_pred == 0, (wrong_pred, n)
    print(f"wrong IPPE solution: {wrong_err}/{n} by reprojection, {wrong_pred}/{n} with the prediction")
    assert det.prior_choices >= wrong_err


@pytest.mark.skipif(not DATA.is_dir(), reason="shared test photos not available")
@pytest.mark.parametrize("name,scale", [("img_01.jpg", 1.0), ("img_01.jpg", 0.6)])
def test_real_photo_ippe_with_predicted_rotation(name: str, scale: float) -> None:
    """Real small markers: 2 of 17 (3 of 16 shrunk) wrong by reprojection; none with a prediction 3° off."""
    img, cam = photo(name, scale)
    poses = MarkerDetector(cam, PHOTO_MARKER).detect_all(img)
    _, R = board_fit(poses)
    R_marker = R @ rot_x(np.pi)  # CharucoBoard object points: y down, z into the board
    R_pred = rot_z(math.radians(2.0)) @ rot_y(math.radians(2.0)) @ R_marker
    far = [math.degrees(rot_angle(p.T_cam_marker[:3, :3], R_marker)) > 20.0 for p in poses]
    assert sum(far) >= 2
    chosen = [p.choose(R_pred) for p in poses]
    assert max(math.degrees(rot_angle(p.T_cam_marker[:3, :3], R_marker)) for p in chosen) < 8.0


def test_pipeline_passes_the_ekf_prediction() -> None:
    """AgentEstimator: after initialisation the detector searches the predicted crop; no prediction when stale."""
    tr = hover_truth(PARAMS, BODY_T_CAM, duration_s=1.0, rate_hz=20.0, seed=11)
    est = AgentEstimator(PARAMS, 0, None)
    assert est.prediction(0.0) is None
    rng = np.random.default_rng(0)
    for k, t in enumerate(tr.t):
        est.on_gyro(float(t), tr.omega_body[k, 0])
        img = render_marker(CAM, MARKER, cam_T_marker(tr.T_pb[k, 0], BODY_T_CAM, PLAT_T_MARKER), rng, Effects(noise_std=2.0))
        est.on_frame(Frame(img, float(t), k))
    assert est.ekf.initialized and est.detector.detections == len(tr.t)
    assert est.detector.passes["roi_fast"] >= len(tr.t) - 3  # all but the first frames searched in the crop
    P = est.prediction(float(tr.t[-1]))
    assert P is not None and np.linalg.norm(P[:3, 3] - tr.T_pb[-1, 0][:3, 3]) < 0.05
    assert est.prediction(float(tr.t[-1]) + 10.0 * est.cfg.ekf.stale_after_s + 1.0) is None
