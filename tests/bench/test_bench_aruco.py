"""Benchmarks of marker detection vs raw OpenCV (issue 20; run with --benchmark-enable).

Targets: the single-marker onboard path (``MarkerDetector.detect``) takes no
longer than raw OpenCV (default ``ArucoDetector.detectMarkers`` + ``solvePnP``
IPPE_SQUARE); ``detect_all`` on the board photos at most 1.5x raw OpenCV
(detection + one ``solvePnP`` per marker).  "two-window" is the former
default detector (windows 5 and 15 px, cornerSubPix, OpenCV's ECC).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from onboard.estimation.aruco import (
    MarkerDetector,
    detector_parameters,
    square_object_points,
)
from onboard.estimation.camera import Frame
from onboard.estimation.config import CameraConfig, EstimationConfig, MarkerConfig
from onboard.estimation.render import Effects, render_marker
from onboard.estimation.synthetic import hover_truth
from onboard.estimation.transforms import cam_T_marker
from onboard.model import load_robot
from onboard.model.rotations import rot_x

CFG = EstimationConfig()
PARAMS = load_robot("config/robot.yaml")
BODY_T_CAM = CFG.camera.body_T_camera.matrix()
PLAT_T_MARKER = CFG.marker.platform_T_marker.matrix()
TR = hover_truth(PARAMS, BODY_T_CAM, duration_s=1.0, rate_hz=10.0, seed=1)
T_PB = TR.T_pb[3, 0]
DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "aruco"
BOARD = MarkerConfig(dictionary="DICT_6X6_250", size_m=0.02)


def _raw(dictionary: str) -> cv2.aruco.ArucoDetector:
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)))


def _two_window(cam: CameraConfig, marker: MarkerConfig) -> MarkerDetector:
    return MarkerDetector(cam, marker, params=detector_parameters(True, fast=True), refine="ecc", fast_first=False)


@pytest.fixture(scope="module")
def frame() -> Frame:
    img = render_marker(CFG.camera, CFG.marker, cam_T_marker(T_PB, BODY_T_CAM, PLAT_T_MARKER),
                        np.random.default_rng(0), Effects(noise_std=3.0))  # fmt: skip
    return Frame(img, 0.0, 0)


def _prediction() -> np.ndarray:
    """``ᵖT_bᵢ`` 2 cm and 2° off the truth, as from the EKF."""
    T = T_PB.copy()
    T[:3, 3] += 0.02 / np.sqrt(3)
    T[:3, :3] = T[:3, :3] @ rot_x(np.radians(2.0))
    return T


# -- single marker (the onboard path) --------------------------------------------------
def test_bench_single_raw_opencv(benchmark, frame: Frame) -> None:
    """Reference: OpenCV's default detector + solvePnP (IPPE_SQUARE) of the marker."""
    det, obj, K, D = _raw(CFG.marker.dictionary), square_object_points(CFG.marker.size_m), CFG.camera.K, CFG.camera.dist

    def run():
        corners, ids, _ = det.detectMarkers(frame.image)
        k = int(np.flatnonzero(ids.ravel() == CFG.marker.id)[0])
        return cv2.solvePnP(obj, corners[k].reshape(4, 1, 2), K, D, flags=cv2.SOLVEPNP_IPPE_SQUARE)

    assert benchmark(run)[0]


@pytest.mark.parametrize("with_prediction", [False, True], ids=["no-prediction", "prediction"])
def test_bench_single_detect(benchmark, frame: Frame, with_prediction: bool) -> None:
    """``detect``: fast pass (or crop around the prediction) + template alignment + IPPE + chain (4.2)."""
    det = MarkerDetector(CFG.camera, CFG.marker)
    prior = _prediction() if with_prediction else None
    assert benchmark(det.detect, frame, prior) is not None
    assert det.passes["full"] == 0


def test_bench_single_two_window(benchmark, frame: Frame) -> None:
    """The former default detector on the same frame."""
    det = _two_window(CFG.camera, CFG.marker)
    assert benchmark(det.detect, frame) is not None


# -- all markers of a board photo ------------------------------------------------------
def _photo(name: str) -> tuple[np.ndarray, CameraConfig]:
    fs = cv2.FileStorage(str(DATA / "tutorial_camera_charuco.yml"), cv2.FILE_STORAGE_READ)
    K, D = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat().ravel()
    fs.release()
    cam = CameraConfig(fx_px=K[0, 0], fy_px=K[1, 1], cx_px=K[0, 2], cy_px=K[1, 2], distortion=tuple(float(x) for x in D))
    return cv2.imread(str(DATA / name), cv2.IMREAD_GRAYSCALE), cam


photos = pytest.mark.skipif(not DATA.is_dir(), reason="shared test photos not available")
NAMES = ["img_00.jpg", "img_01.jpg"]


@photos
@pytest.mark.parametrize("name", NAMES)
def test_bench_all_raw_opencv(benchmark, name: str) -> None:
    """Reference: OpenCV's default detector + one solvePnP (IPPE_SQUARE) per marker."""
    img, cam = _photo(name)
    det, obj = _raw(BOARD.dictionary), square_object_points(BOARD.size_m)

    def run():
        corners, _, _ = det.detectMarkers(img)
        return [cv2.solvePnP(obj, c.reshape(4, 1, 2), cam.K, cam.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE) for c in corners]

    assert len(benchmark(run)) == 17


@photos
@pytest.mark.parametrize("expected", [False, True], ids=["all-windows", "expected-ids"])
@pytest.mark.parametrize("name", NAMES)
def test_bench_all_detect_all(benchmark, name: str, expected: bool) -> None:
    """``detect_all``: OpenCV's windows (or the fast pass when the board's ids are expected) + alignment + IPPE."""
    img, cam = _photo(name)
    det = MarkerDetector(cam, BOARD)
    assert len(benchmark(det.detect_all, img, None, range(17) if expected else None)) == 17


@photos
@pytest.mark.parametrize("name", NAMES)
def test_bench_all_two_window(benchmark, name: str) -> None:
    img, cam = _photo(name)
    assert len(benchmark(_two_window(cam, BOARD).detect_all, img)) == 17


# -- ratios, measured interleaved (robust to the load of a shared machine) --------------
def _interleaved_min(fns: dict, rounds: int) -> dict[str, float]:
    """Best time [ms] of each function over ``rounds`` rounds, the functions taking turns."""
    import time

    best = dict.fromkeys(fns, float("inf"))
    for _ in range(rounds):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            best[k] = min(best[k], (time.perf_counter() - t0) * 1e3)
    return best


@photos
@pytest.mark.parametrize("name", NAMES)
def test_bench_ratio_detect_all_vs_raw(benchmark, name: str) -> None:
    """detect_all / raw OpenCV (target <= 1.5), interleaved; figures in ``extra_info`` and printed (-s)."""
    img, cam = _photo(name)
    det, old, raw, obj = MarkerDetector(cam, BOARD), _two_window(cam, BOARD), _raw(BOARD.dictionary), square_object_points(BOARD.size_m)

    def raw_all():
        for c in raw.detectMarkers(img)[0]:
            cv2.solvePnP(obj, c.reshape(4, 1, 2), cam.K, cam.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)

    fns = {"raw": raw_all, "detect_all": lambda: det.detect_all(img), "two_window": lambda: old.detect_all(img),
           "expected_ids": lambda: det.detect_all(img, None, range(17))}  # fmt: skip
    best = benchmark.pedantic(_interleaved_min, (fns, 40), rounds=1, iterations=1)
    benchmark.extra_info.update({f"{k}_ms": round(v, 3) for k, v in best.items()})
    print(name, {k: f"{v:.2f} ms ({v / best['raw']:.2f}x)" for k, v in best.items()})


def test_bench_ratio_single_vs_raw(benchmark, frame: Frame) -> None:
    """detect (with and without a prediction) / raw OpenCV detect + solvePnP (target <= 1), interleaved."""
    raw, obj, K, D = _raw(CFG.marker.dictionary), square_object_points(CFG.marker.size_m), CFG.camera.K, CFG.camera.dist

    def raw_one():
        corners, ids, _ = raw.detectMarkers(frame.image)
        k = int(np.flatnonzero(ids.ravel() == CFG.marker.id)[0])
        cv2.solvePnP(obj, corners[k].reshape(4, 1, 2), K, D, flags=cv2.SOLVEPNP_IPPE_SQUARE)

    det, old, prior = MarkerDetector(CFG.camera, CFG.marker), _two_window(CFG.camera, CFG.marker), _prediction()
    fns = {"raw": raw_one, "detect": lambda: det.detect(frame), "detect_prediction": lambda: det.detect(frame, prior),
           "two_window": lambda: old.detect(frame)}  # fmt: skip
    best = benchmark.pedantic(_interleaved_min, (fns, 150), rounds=1, iterations=1)
    benchmark.extra_info.update({f"{k}_ms": round(v, 3) for k, v in best.items()})
    print("single", {k: f"{v:.2f} ms ({v / best['raw']:.2f}x)" for k, v in best.items()})
