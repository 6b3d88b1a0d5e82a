"""fpr-calibrate-camera: real OpenCV on real photos and on rendered views with known intrinsics."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from onboard.configfile import load
from onboard.estimation.camera import QueueCamera
from onboard.estimation.config import CameraConfig
from tools.camera_calibration.charuco import BoardSpec, Detector
from tools.camera_calibration.cli import main
from tools.camera_calibration.intrinsics import (
    CalibrationError,
    CalibrationOptions,
    calibrate,
    view_rms,
)
from tools.camera_calibration.live import LiveOptions, collect_views
from tools.camera_calibration.synthetic import board_pose, render_board

ROOT = Path(__file__).resolve().parents[2]
# opencv/opencv_contrib modules/aruco/tutorials/aruco_calibration/images (Apache-2.0), see ../shared/data/README.md
SHARED = ROOT.parent / "shared" / "data" / "aruco"
SPEC = BoardSpec()  # the photos' board: 5x7 squares of 40 mm, 20 mm markers, DICT_6X6_250

K_TRUE = np.array([[531.7, 0.0, 322.4], [0.0, 528.9, 236.3], [0.0, 0.0, 1.0]])
D_TRUE = np.array([0.12, -0.25, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def photos():
    if not (SHARED / "img_00.jpg").exists():
        pytest.skip(f"shared ChArUco photos not found in {SHARED}")
    fs = cv2.FileStorage(str(SHARED / "tutorial_camera_charuco.yml"), cv2.FILE_STORAGE_READ)
    K, D = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat().ravel()
    det = Detector(SPEC)
    views = [det.detect(cv2.imread(str(SHARED / f"img_0{i}.jpg"), cv2.IMREAD_GRAYSCALE), f"img_0{i}.jpg")
             for i in (0, 1)]
    assert all(v is not None and len(v.ids) == SPEC.n_corners for v in views)
    return views, K, D


def _poses(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield board_pose(rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(-25, 25),
                         np.array([rng.uniform(-0.09, 0.09), rng.uniform(-0.07, 0.07), rng.uniform(0.3, 0.45)]), SPEC)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """16 rendered 640x480 views (sensor noise 2 gray levels) with K_TRUE and k1, k2 distortion, as files."""
    d = tmp_path_factory.mktemp("views")
    rng = np.random.default_rng(7)
    for i, (R, t) in enumerate(_poses(16, 3)):
        cv2.imwrite(str(d / f"view_{i:02d}.png"), render_board(SPEC, K_TRUE, D_TRUE, R, t, noise_std=2.0, rng=rng))
    return d


def test_reference_intrinsics_reproject_the_photos(photos):
    views, K, D = photos
    rms = [view_rms(v, K, D)[0] for v in views]
    assert max(rms) < 0.3, rms  # the reference calibration states 0.18 px average


def test_calibration_on_the_two_photos(photos):
    views, K, _D = photos
    free = calibrate(views, (640, 480), CalibrationOptions(min_views=2))
    assert free.rms_px < 0.2 and not free.dropped
    # two views tilted alike: only the focal lengths are determined, with the principal point fixed
    pp = (K[0, 2], K[1, 2])
    cal = calibrate(views, (640, 480), CalibrationOptions("k1k2", pp, min_views=2))
    assert cal.cx == pytest.approx(pp[0]) and cal.cy == pytest.approx(pp[1])
    for got, ref, sd in ((cal.fx, K[0, 0], cal.std_px["fx"]), (cal.fy, K[1, 1], cal.std_px["fy"])):
        assert abs(got - ref) < 2.0 * sd and abs(got / ref - 1) < 0.06, (got, ref, sd)
    # the guide says the views do not span the image nor the tilt range
    adv = " ".join(cal.coverage.advice())
    assert cal.coverage.image_fraction < 0.5 and "camera y" in adv and "camera x" in adv


def test_rendered_views_recover_known_intrinsics(rendered):
    det = Detector(SPEC)
    views = [det.detect(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), p.name) for p in sorted(rendered.iterdir())]
    assert all(v is not None for v in views)
    cal = calibrate([v for v in views if v is not None], (640, 480), CalibrationOptions(min_views=10))
    assert cal.fx == pytest.approx(K_TRUE[0, 0], rel=2e-3) and cal.fy == pytest.approx(K_TRUE[1, 1], rel=2e-3)
    assert abs(cal.cx - K_TRUE[0, 2]) < 1.0 and abs(cal.cy - K_TRUE[1, 2]) < 1.0
    assert cal.dist[0] == pytest.approx(D_TRUE[0], abs=0.03)
    assert cal.rms_px < 0.15 and cal.coverage.image_fraction > 0.6


def test_outlier_view_is_named_and_dropped(rendered):
    det = Detector(SPEC)
    views = [det.detect(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), p.name) for p in sorted(rendered.iterdir())]
    # one view whose corners are off by ~1 px (a blurred, moving board) does not fit the others
    R, t = next(_poses(1, 99))
    v = det.detect(render_board(SPEC, K_TRUE, D_TRUE, R, t), "blurred.png")
    rng = np.random.default_rng(0)
    bad = dataclasses.replace(v, image_points=(v.image_points + rng.normal(0, 1.0, v.image_points.shape)).astype(np.float32))
    cal = calibrate(views + [bad], (640, 480), CalibrationOptions(min_views=10))
    assert [v.name for v in cal.dropped] == ["blurred.png"]
    assert cal.fx == pytest.approx(K_TRUE[0, 0], rel=3e-3)


def test_cli_writes_the_camera_config_atomically_and_dry_run_prints_the_diff(rendered, tmp_path, capsys):
    cfg = tmp_path / "camera.yaml"
    cfg.write_text((ROOT / "config" / "agents" / "camera-example.yaml").read_text())
    before = cfg.read_text()
    assert main([str(rendered), "--config", str(cfg), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert cfg.read_text() == before and "-fx_px: 530.0" in out and "+fx_px: 531." in out
    assert "RMS" in out and "coverage:" in out
    assert main([str(rendered), "--config", str(cfg)]) == 0
    cam = load(cfg, CameraConfig)
    assert cam.fx_px == pytest.approx(K_TRUE[0, 0], rel=2e-3) and len(cam.distortion) == 5
    assert cam.body_T_camera == load(ROOT / "config" / "agents" / "camera-example.yaml", CameraConfig).body_T_camera
    assert "# picamera2 | v4l2 | sim" in cfg.read_text()  # comments survive


def test_cli_agent_config_gets_a_camera_section(rendered, tmp_path):
    cfg = tmp_path / "uav1.yaml"
    cfg.write_text((ROOT / "config" / "agents" / "uav1.yaml").read_text())
    old = yaml.safe_load(cfg.read_text())
    assert main([str(rendered), "--config", str(cfg), "--distortion", "none"]) == 0
    new = yaml.safe_load(cfg.read_text())
    assert {k: v for k, v in new.items() if k != "camera"} == old
    assert new["camera"]["distortion"] == [] and new["camera"]["width_px"] == 640


@pytest.mark.parametrize("case", ["empty", "unreadable", "noboard", "fewviews", "badboard"])
def test_cli_bad_input_is_one_line(case, tmp_path, rendered, capsys):
    d = tmp_path / "imgs"
    d.mkdir()
    args = [str(d)]
    if case == "unreadable":
        (d / "a.jpg").write_bytes(b"not a jpeg")
    elif case == "noboard":
        cv2.imwrite(str(d / "gray.png"), np.full((480, 640), 128, np.uint8))
    elif case == "fewviews":
        args = [str(rendered), "--min-views", "30"]
    elif case == "badboard":
        args = [str(rendered), "--board", "5by7"]
    rc = main(args)
    err = capsys.readouterr().err.strip()
    assert rc == (1 if case == "fewviews" else 2) and len(err.splitlines()) == 1 and "Traceback" not in err
    want = {"empty": "no images", "unreadable": "a.jpg: cannot read", "noboard": "no board found",
            "fewviews": "need at least 30", "badboard": "--board '5by7'"}[case]
    assert want in err, err


def test_live_views_through_the_camera_source_interface():
    """The live path reads a CameraSource; here a QueueCamera fed rendered frames (picamera2/V4L2 need hardware)."""
    src = QueueCamera(maxlen=64)
    poses = list(_poses(12, 5))
    for i, (R, t) in enumerate(poses):
        img = render_board(SPEC, K_TRUE, None, R, t)
        src.push(img, 0.05 * i)
        src.push(img, 0.05 * i + 0.01)  # a repeated view is not kept twice
    lines: list[str] = []
    ticks = iter(range(10_000))
    views, size = collect_views(src, Detector(SPEC), K_TRUE, LiveOptions(views=30, timeout_s=100.0),
                                report=lines.append, clock=lambda: float(next(ticks)), idle=lambda: None)
    assert size == (640, 480) and 8 <= len(views) <= 12 and len(lines) == len(views)
    assert "coverage:" in lines[-1]
    cal = calibrate(views, size, CalibrationOptions("none", min_views=8))
    assert cal.fx == pytest.approx(K_TRUE[0, 0], rel=3e-3)
    with pytest.raises(CalibrationError):
        calibrate(views[:3], size, CalibrationOptions(min_views=8))
