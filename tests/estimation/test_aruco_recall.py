"""Recall of the marker detector vs OpenCV's default ``ArucoDetector`` (issue 20), real OpenCV.

The detector must find every marker OpenCV's default detector finds, on
the shared board photos (full size and shrunk so that markers are about
20x17 px, the failure of the public set's third photo) and on rendered
small and tilted markers, with and without a predicted pose (crop search).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from onboard.estimation.aruco import FAST_WINDOWS, MarkerDetector, detector_parameters
from onboard.estimation.camera import Frame
from onboard.estimation.config import EstimationConfig, MarkerConfig
from onboard.estimation.render import Effects, look_at, marker_corners_px, render_marker
from onboard.estimation.transforms import platform_T_body, rot_angle
from onboard.model.rotations import quat_from_axis_angle, quat_to_rot, rot_x, rot_y
from tests.estimation.test_aruco import DATA, PHOTO_MARKER, opencv_ids, photo

CFG = EstimationConfig()
CAM, MARKER = CFG.camera, CFG.marker
BODY_T_CAM = CAM.body_T_camera.matrix()
PLAT_T_MARKER = MARKER.platform_T_marker.matrix()
photos = pytest.mark.skipif(not DATA.is_dir(), reason="shared test photos not available")


def two_window_detector(cam, marker) -> MarkerDetector:
    """The former default: two threshold windows (5, 15 px) only, OpenCV's ECC refinement."""
    return MarkerDetector(cam, marker, params=detector_parameters(True, fast=True), refine="ecc", fast_first=False)


@photos
@pytest.mark.parametrize("name,scale", [("img_00.jpg", 0.6), ("img_00.jpg", 0.65), ("img_01.jpg", 0.55)])
def test_two_windows_miss_a_small_marker_opencv_finds(name: str, scale: float) -> None:
    """The failure mode: on shrunk photos, a ~16-20 px marker found by OpenCV's windows only; now found."""
    img, cam = photo(name, scale)
    ref = opencv_ids(img)
    old = {p.marker_id for p in two_window_detector(cam, PHOTO_MARKER).detect_all(img)}
    missed = ref - old
    assert missed, "the two-window detector no longer misses a marker here: pick another scale"
    new = MarkerDetector(cam, PHOTO_MARKER)
    assert ref <= {p.marker_id for p in new.detect_all(img)}
    assert ref <= {p.marker_id for p in new.detect_all(img, expected=range(17))}
    for i in missed:  # the single-marker path too
        d = MarkerDetector(cam, MarkerConfig(dictionary="DICT_6X6_250", size_m=0.02, id=i)).detect(Frame(img, 0.0, 0))
        assert d is not None and 12.0 < np.sqrt(d.pose.area_px) < 22.0


@photos
@pytest.mark.parametrize("scale", [1.0, 0.7, 0.6, 0.5])
@pytest.mark.parametrize("name", ["img_00.jpg", "img_01.jpg"])
def test_photo_recall_superset_of_opencv(name: str, scale: float) -> None:
    img, cam = photo(name, scale)
    ref = opencv_ids(img)
    det = MarkerDetector(cam, PHOTO_MARKER)
    assert ref <= {p.marker_id for p in det.detect_all(img)}
    # with the board's ids expected: the fast pass first, OpenCV's windows only if it missed one
    assert ref <= {p.marker_id for p in det.detect_all(img, expected=range(17))}


def _random_views(n: int, seed: int, dist_m: tuple[float, float], tilt_deg: float):
    """Rendered views of the configured marker: random distance, position in the image, tilt; noise, blur."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        d = rng.uniform(*dist_m)
        tilt, az = np.radians(rng.uniform(0.0, tilt_deg)), rng.uniform(0.0, 2 * np.pi)
        T = look_at(np.zeros(3), np.array([rng.uniform(-0.25, 0.25) * d, rng.uniform(-0.18, 0.18) * d, d]))
        T[:3, :3] = T[:3, :3] @ rot_x(tilt * np.cos(az)) @ rot_y(tilt * np.sin(az))
        c = marker_corners_px(CAM, MARKER.size_m, T)
        if c.min() < 5 or c[:, 0].max() > CAM.width_px - 5 or c[:, 1].max() > CAM.height_px - 5:
            continue
        eff = Effects(noise_std=float(rng.uniform(0, 4)), blur_px=float(rng.uniform(0, 1.5)))
        out.append((T, render_marker(CAM, MARKER, T, rng, eff), rng))
    return out


def _prediction(T_cm: np.ndarray, rng: np.random.Generator, rot_deg: float = 3.0, pos_m: float = 0.02) -> np.ndarray:
    """``ᵖT_bᵢ`` of a view, off by ``rot_deg`` and ~``pos_m`` per axis: an EKF prediction."""
    T = T_cm.copy()
    T[:3, :3] = T[:3, :3] @ quat_to_rot(quat_from_axis_angle(rng.normal(size=3), np.radians(rot_deg)))
    T[:3, 3] += rng.normal(0.0, pos_m, 3)
    return platform_T_body(T, BODY_T_CAM, PLAT_T_MARKER)


def test_rendered_small_tilted_markers_recall() -> None:
    """2–5 m (about 12–30 px), tilted up to 60°: whenever OpenCV finds the marker, so does the detector.

    Without a prediction (fast pass, then OpenCV's windows) and with one
    (crop around the predicted position first).  The two-window detector
    misses some of them.
    """
    raw = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, MARKER.dictionary)))
    det, old = MarkerDetector(CAM, MARKER), two_window_detector(CAM, MARKER)
    n_ref = n_old = 0
    for k, (T, img, rng) in enumerate(_random_views(120, 5, (2.0, 5.0), 60.0)):
        _, ids, _ = raw.detectMarkers(img)
        if ids is None or MARKER.id not in ids.ravel():
            continue
        n_ref += 1
        assert det.detect(Frame(img, 0.0, k)) is not None, (k, det.drops)
        assert det.detect(Frame(img, 0.0, k), _prediction(T, rng)) is not None, (k, det.drops)
        n_old += old.detect(Frame(img, 0.0, k)) is not None
    assert n_ref >= 60 and n_old < n_ref
    assert det.passes["roi_fast"] > 0 and det.passes["fast"] > 0


def test_crop_search_matches_full_frame() -> None:
    """With a prediction (3 cm, 5° off) the marker is found in a crop (no full-frame pass), same corners and pose.

    The two-window pass in the first crop finds it in about 85 % of these
    views, OpenCV's windows in the wider crop the rest.
    """
    det = MarkerDetector(CAM, MARKER)
    for k, (T, img, rng) in enumerate(_random_views(30, 7, (0.8, 3.0), 50.0)):
        d_full = det.detect(Frame(img, 0.0, k))
        before = det.passes["full"] + det.passes["fast"]
        d_roi = det.detect(Frame(img, 0.0, k), _prediction(T, rng, rot_deg=5.0, pos_m=0.03))
        assert d_full is not None and d_roi is not None
        assert det.passes["full"] + det.passes["fast"] == before  # found in the crop
        assert np.abs(d_roi.pose.corners_px - d_full.pose.corners_px).max() < 1e-3
        e_full, e_roi = (np.degrees(rot_angle(d.T_cam_marker[:3, :3], T[:3, :3])) for d in (d_full, d_roi))
        assert e_roi < 10.0 and e_roi <= e_full + 1e-6  # never the wrong IPPE solution; the same or better


def test_crop_prediction_far_off_falls_back_to_full_frame() -> None:
    """A prediction 40 cm off: the crop misses, the full-frame pass finds the marker."""
    T = look_at(np.zeros(3), np.array([0.1, 0.05, 1.2]))
    img = render_marker(CAM, MARKER, T)
    off = T.copy()
    off[:3, 3] += [0.4, -0.2, 0.0]
    det = MarkerDetector(CAM, MARKER)
    d = det.detect(Frame(img, 0.0, 0), platform_T_body(off, BODY_T_CAM, PLAT_T_MARKER))
    assert d is not None and det.passes == {"roi_fast": 1, "roi": 1, "full": 1}


@pytest.mark.parametrize("prior", [np.full((4, 4), np.nan), np.eye(3), "garbage", [[1, 2], [3]]])
def test_bad_prediction_counted_and_ignored(prior: object) -> None:
    T = look_at(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    det = MarkerDetector(CAM, MARKER)
    assert det.detect(Frame(render_marker(CAM, MARKER, T), 0.0, 0), prior) is not None  # type: ignore[arg-type]
    assert det.drops == {"bad_prior": 1}


def test_prediction_behind_camera_or_huge_gives_no_crop() -> None:
    det = MarkerDetector(CAM, MARKER)
    behind = look_at(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    behind[:3, 3] = [0.0, 0.0, -1.0]
    assert det.predicted_roi(platform_T_body(behind, BODY_T_CAM, PLAT_T_MARKER)) is None
    near = look_at(np.zeros(3), np.array([0.0, 0.0, 0.12]))  # fills the image
    assert det.predicted_roi(platform_T_body(near, BODY_T_CAM, PLAT_T_MARKER)) is None
    ok = det.predicted_roi(platform_T_body(look_at(np.zeros(3), np.array([0.0, 0.0, 1.0])), BODY_T_CAM, PLAT_T_MARKER))
    assert ok is not None and 0 <= ok[0] < ok[2] <= CAM.width_px and 0 <= ok[1] < ok[3] <= CAM.height_px


def test_fast_windows_are_a_first_pass_only() -> None:
    p = detector_parameters(fast=True)
    assert (p.adaptiveThreshWinSizeMin, p.adaptiveThreshWinSizeMax, p.adaptiveThreshWinSizeStep) == FAST_WINDOWS
    d = cv2.aruco.DetectorParameters()
    q = detector_parameters()
    assert (q.adaptiveThreshWinSizeMin, q.adaptiveThreshWinSizeMax, q.adaptiveThreshWinSizeStep) == (
        d.adaptiveThreshWinSizeMin, d.adaptiveThreshWinSizeMax, d.adaptiveThreshWinSizeStep)  # fmt: skip
