"""Camera sources and the synthetic marker renderer (real OpenCV)."""

from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest

from onboard.estimation.camera import CameraError, CameraSource, Frame, PushCamera, QueueCamera, V4L2Camera, open_camera
from onboard.estimation.config import CameraConfig, MarkerConfig
from onboard.estimation.render import Decoy, Effects, look_at, marker_corners_px, render_marker

CAM = CameraConfig()
MARKER = MarkerConfig()


def _detector() -> cv2.aruco.ArucoDetector:
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_ARUCO_MIP_36h12), p)


def test_queue_camera_fifo_and_drop_oldest() -> None:
    cam = QueueCamera(maxlen=2)
    assert isinstance(cam, CameraSource)
    assert cam.read() is None
    for k in range(3):
        cam.push(np.full((4, 4), k, np.uint8), stamp_s=0.1 * k)
    assert cam.dropped == 1 and len(cam) == 2
    f = cam.read()
    assert isinstance(f, Frame) and f.seq == 1 and f.stamp_s == pytest.approx(0.1) and f.image[0, 0] == 1
    assert cam.read().seq == 2  # type: ignore[union-attr]
    assert cam.read() is None
    cam.close()
    cam.push(np.zeros((4, 4), np.uint8), 1.0)
    assert cam.read() is None


def test_push_camera_latest_only_across_threads() -> None:
    cam = PushCamera(maxlen=8, latest_only=True)
    th = threading.Thread(target=lambda: [cam.push(np.zeros((2, 2), np.uint8), float(k)) for k in range(5)])
    th.start()
    th.join()
    f = cam.read()
    assert f is not None and f.stamp_s == 4.0 and f.seq == 4
    assert cam.read() is None and cam.dropped == 4


def test_open_camera_sim_and_missing_devices() -> None:
    assert isinstance(open_camera(CameraConfig(source="sim")), QueueCamera)
    with pytest.raises(CameraError, match="cannot open"):
        V4L2Camera("/dev/does-not-exist-fpr")
    try:
        import picamera2  # noqa: F401
    except ImportError:
        with pytest.raises(CameraError, match="picamera2"):
            open_camera(CameraConfig(source="picamera2"))


def test_render_corners_match_projection() -> None:
    T = look_at(np.zeros(3), np.array([0.05, -0.03, 0.6]))
    img = render_marker(CAM, MARKER, T)
    assert img.shape == (480, 640) and img.dtype == np.uint8
    corners, ids, _ = _detector().detectMarkers(img)
    assert ids is not None and ids.ravel().tolist() == [0]
    err = np.abs(corners[0].reshape(4, 2) - marker_corners_px(CAM, MARKER.size_m, T))
    assert err.max() < 0.3, err


def test_render_with_distortion_matches_distorted_projection() -> None:
    cam = CameraConfig(distortion=(-0.25, 0.08, 0.0, 0.0, 0.0))
    T = look_at(np.zeros(3), np.array([0.18, 0.12, 0.55]))
    img = render_marker(cam, MARKER, T)
    corners, ids, _ = _detector().detectMarkers(img)
    assert ids is not None and ids.ravel().tolist() == [0]
    err = np.abs(corners[0].reshape(4, 2) - marker_corners_px(cam, MARKER.size_m, T))
    assert err.max() < 0.5, err


def test_render_effects_deterministic_and_decoys_visible() -> None:
    T = look_at(np.zeros(3), np.array([0.0, 0.0, 0.7]))
    dec = (Decoy(5, look_at(np.zeros(3), np.array([-0.25, 0.1, 0.9]))),)
    e = Effects(noise_std=5.0, blur_px=3.0, gain=0.7, offset=15.0, decoys=dec)
    a = render_marker(CAM, MARKER, T, np.random.default_rng(3), e)
    b = render_marker(CAM, MARKER, T, np.random.default_rng(3), e)
    assert np.array_equal(a, b)
    _, ids, _ = _detector().detectMarkers(a)
    assert ids is not None and sorted(ids.ravel().tolist()) == [0, 5]
    with pytest.raises(ValueError, match="rng"):
        render_marker(CAM, MARKER, T, None, e)


def test_render_occlusion_hides_marker_and_back_side_invisible() -> None:
    T = look_at(np.zeros(3), np.array([0.0, 0.0, 0.7]))
    img = render_marker(CAM, MARKER, T, effects=Effects(occlusion=0.5, occlusion_side=1))
    _, ids, _ = _detector().detectMarkers(img)
    assert ids is None or len(ids) == 0
    back = T.copy()
    back[:3, :3] = back[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # marker turned away
    assert np.all(render_marker(CAM, MARKER, back) == Effects().background)
    behind = T.copy()
    behind[2, 3] = -0.7
    assert np.all(render_marker(CAM, MARKER, behind) == Effects().background)
