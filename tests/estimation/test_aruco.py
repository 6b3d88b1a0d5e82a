"""Marker detection + pose on rendered and real images (real OpenCV)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from onboard.estimation.aruco import MarkerDetector
from onboard.estimation.camera import Frame
from onboard.estimation.config import CameraConfig, EstimationConfig, MarkerConfig
from onboard.estimation.reconstruct import flat_rotation, leg_angle, platform_roll_pitch
from onboard.estimation.render import (
    Decoy,
    Effects,
    look_at,
    marker_corners_px,
    render_marker,
)
from onboard.estimation.synthetic import hover_truth
from onboard.estimation.transforms import cam_T_marker, inv, platform_T_body, rot_angle
from onboard.model import load_robot
from onboard.model.rotations import quat_to_euler_zyx, rot_to_euler_zyx, rot_x

PARAMS = load_robot("config/robot.yaml")
CFG = EstimationConfig()
CAM, MARKER = CFG.camera, CFG.marker
BODY_T_CAM = CAM.body_T_camera.matrix()
PLAT_T_MARKER = MARKER.platform_T_marker.matrix()
DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "aruco"


def test_fixed_transforms_follow_table_d1() -> None:
    T = BODY_T_CAM
    assert np.allclose(T[:3, 3], [0.0845, -0.0935, 0.0079])
    Rz = lambda a: np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    # static-axes composition of Table D.1's ZXZ angles (see FixedTransform)
    assert np.allclose(T[:3, :3], Rz(0.829) @ rot_x(0.708) @ Rz(1.561))
    assert np.allclose(PLAT_T_MARKER[:3, 3], [-0.0083, 0.0026, -0.0247])
    # the marker faces down (φ ≈ π): it is glued under the platform
    assert PLAT_T_MARKER[2, 2] < -0.99


def test_chain_inverts() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        A = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        A *= np.sign(np.linalg.det(A))
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = A, rng.normal(size=3)
        assert np.allclose(inv(T) @ T, np.eye(4))
        assert np.allclose(platform_T_body(cam_T_marker(T, BODY_T_CAM, PLAT_T_MARKER), BODY_T_CAM, PLAT_T_MARKER), T)


@pytest.mark.parametrize("theta_deg", [40.0, 50.0, 60.0])
@pytest.mark.parametrize("rp_deg", [(0.0, 0.0), (6.0, -4.0), (-8.0, 5.0)])
def test_noiseless_leg_angle_and_platform_attitude_within_0_2_deg(theta_deg: float, rp_deg: tuple[float, float]) -> None:
    """Single noiseless frames: θᵢ (4.18) and platform roll/pitch (4.21) within 0.2°."""
    tr = hover_truth(PARAMS, BODY_T_CAM, duration_s=1.0, rate_hz=4.0, theta0_deg=theta_deg,
                     platform_roll_pitch_deg=rp_deg, seed=int(theta_deg))  # fmt: skip
    det = MarkerDetector(CAM, MARKER)
    n_ok = n_seen = 0
    for k in range(len(tr.t)):
        e_true = quat_to_euler_zyx(tr.q[k, 3:7])
        for i in range(PARAMS.n):
            T_cm = cam_T_marker(tr.T_pb[k, i], BODY_T_CAM, PLAT_T_MARKER)
            c = marker_corners_px(CAM, MARKER.size_m, T_cm)
            if c.min() < 10 or c[:, 0].max() > CAM.width_px - 10 or c[:, 1].max() > CAM.height_px - 10:
                continue  # marker (partly) out of the field of view: the thesis' visibility limit
            n_seen += 1
            img = render_marker(CAM, MARKER, T_cm)
            d = det.detect(Frame(img, tr.t[k], k))
            assert d is not None, det.drops
            th = leg_angle(PARAMS, i, d.T_platform_body[:3, 3])
            assert abs(np.degrees(th - tr.q[k, 7 + i])) < 0.2
            roll_i, pitch_i, _ = rot_to_euler_zyx(tr.R_local[k, i])  # the agent's IMU (yaw unknown)
            phi, theta = platform_roll_pitch(flat_rotation(roll_i, pitch_i), d.T_platform_body[:3, :3])
            assert abs(np.degrees(phi - e_true[0])) < 0.2
            assert abs(np.degrees(theta - e_true[1])) < 0.2
            n_ok += 1
    assert n_ok == n_seen >= len(tr.t) * PARAMS.n // 2


def test_detection_quality_and_stamp() -> None:
    T = look_at(np.zeros(3), np.array([0.02, -0.03, 0.9]))
    T[:3, :3] = T[:3, :3] @ rot_x(np.radians(45.0))  # oblique view as on the FPR (frontal views are ambiguous)
    d = MarkerDetector(CAM, MARKER).detect(Frame(render_marker(CAM, MARKER, T), 12.5, 7))
    assert d is not None and d.stamp_s == 12.5 and d.seq == 7
    assert d.pose.reproj_err_px < 0.2 and 1500 < d.pose.area_px < 5000
    assert np.linalg.norm(d.T_cam_marker[:3, 3] - T[:3, 3]) < 0.002
    assert np.degrees(rot_angle(d.T_cam_marker[:3, :3], T[:3, :3])) < 0.3
    assert d.z.shape == (7,) and d.z[3] >= 0 and abs(np.linalg.norm(d.z[3:]) - 1) < 1e-9


def test_refinement_methods_ranked() -> None:
    """Template alignment (ours, and OpenCV's ECC) beats edge fitting, which beats the detector's cornerSubPix."""
    tr = hover_truth(PARAMS, BODY_T_CAM, duration_s=2.0, rate_hz=5.0, seed=3)
    errs = {}
    for method in ("align", "ecc", "edges", "none"):
        det = MarkerDetector(CAM, MARKER, refine=method)
        e = []
        for k in range(len(tr.t)):
            for i in range(PARAMS.n):
                img = render_marker(CAM, MARKER, cam_T_marker(tr.T_pb[k, i], BODY_T_CAM, PLAT_T_MARKER))
                d = det.detect(Frame(img, 0.0, 0))
                assert d is not None
                e.append(rot_angle(d.T_platform_body[:3, :3], tr.T_pb[k, i][:3, :3]))
        errs[method] = float(np.sqrt(np.mean(np.square(e))))
    assert max(errs["align"], errs["ecc"]) < errs["edges"] < errs["none"], errs
    assert errs["align"] < 1.5 * errs["ecc"], errs
    with pytest.raises(ValueError, match="refine"):
        MarkerDetector(CAM, MARKER, refine="magic")


@pytest.mark.parametrize("dist", [(-0.25, 0.08, 0.0, 0.0, 0.0), (0.12, -1.08, 0.0, 0.0, 2.95)])
def test_distorted_lens_pose(dist: tuple[float, ...]) -> None:
    """Rendered with distortion, detected with ECC + undistortion: rotation error <= 0.4°, position <= 5 mm."""
    cam = CameraConfig(distortion=dist)
    tr = hover_truth(PARAMS, BODY_T_CAM, duration_s=1.0, rate_hz=5.0, seed=4)
    det = MarkerDetector(cam, MARKER)
    for k in range(len(tr.t)):
        for i in range(PARAMS.n):
            img = render_marker(cam, MARKER, cam_T_marker(tr.T_pb[k, i], BODY_T_CAM, PLAT_T_MARKER))
            d = det.detect(Frame(img, 0.0, 0))
            assert d is not None
            assert np.linalg.norm(d.T_platform_body[:3, 3] - tr.T_pb[k, i][:3, 3]) < 0.005
            assert np.degrees(rot_angle(d.T_platform_body[:3, :3], tr.T_pb[k, i][:3, :3])) < 0.4
    assert det.refine_fallbacks == 0


def test_prior_resolves_ippe_ambiguity() -> None:
    T = look_at(np.zeros(3), np.array([0.0, 0.0, 1.2]))
    det = MarkerDetector(CAM, MARKER, ambiguity_limit=0.0)
    d = det.detect(Frame(render_marker(CAM, MARKER, T), 0.0, 0))
    assert d is not None and d.pose.T_cam_marker_alt is not None
    T_alt_pb = platform_T_body(d.pose.T_cam_marker_alt, BODY_T_CAM, PLAT_T_MARKER)
    d2 = det.detect(Frame(render_marker(CAM, MARKER, T), 0.0, 0), prior_T_platform_body=T_alt_pb)
    assert d2 is not None and det.prior_choices == 1
    assert np.allclose(d2.T_platform_body, T_alt_pb)


def _bad_frames() -> list[tuple[object, str]]:
    ok = render_marker(CAM, MARKER, look_at(np.zeros(3), np.array([0.0, 0.0, 0.8])))
    return [
        (Frame(np.zeros((0, 0), np.uint8), 0.0, 0), "empty_frame"),
        (Frame(np.zeros((240, 320), np.uint8), 0.0, 0), "wrong_size"),
        (Frame(ok.astype(np.float32), 0.0, 0), "bad_dtype"),
        (Frame(np.zeros((480, 640, 2), np.uint8), 0.0, 0), "bad_channels"),
        (Frame(ok, float("nan"), 0), "bad_stamp"),
        (Frame(None, 0.0, 0), "not_an_image"),  # type: ignore[arg-type]
        ("not a frame", "not_a_frame"),
        (Frame(np.random.default_rng(0).integers(0, 256, (480, 640), dtype=np.uint8), 0.0, 0), "no_marker"),
    ]


@pytest.mark.parametrize("frame,reason", _bad_frames())
def test_bad_frames_dropped_with_reason(frame: object, reason: str) -> None:
    det = MarkerDetector(CAM, MARKER)
    assert det.detect(frame) is None  # type: ignore[arg-type]
    assert det.drops == {reason: 1}


def test_wrong_id_dropped_and_colour_accepted() -> None:
    det = MarkerDetector(CAM, MARKER)
    only_decoy = render_marker(CAM, MARKER, None, effects=Effects(decoys=(Decoy(3, look_at(np.zeros(3), np.array([0, 0, 0.8]))),)))
    assert det.detect(Frame(only_decoy, 0.0, 0)) is None and det.drops["wrong_id"] == 1
    bgr = cv2.cvtColor(render_marker(CAM, MARKER, look_at(np.zeros(3), np.array([0, 0, 0.8]))), cv2.COLOR_GRAY2BGR)
    assert det.detect(Frame(bgr, 0.0, 1)) is not None


def _photo_camera(scale: float = 1.0, offset_px: tuple[int, int] = (0, 0)) -> CameraConfig:
    """The photos' intrinsics; for an image resized by ``scale`` and pasted at ``offset_px``."""
    fs = cv2.FileStorage(str(DATA / "tutorial_camera_charuco.yml"), cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    D = fs.getNode("distortion_coefficients").mat().ravel()
    fs.release()
    ox, oy = offset_px
    # pixel centres: x' = s (x + 0.5) - 0.5 + ox; the distortion acts on normalised coordinates: unchanged
    return CameraConfig(fx_px=K[0, 0] * scale, fy_px=K[1, 1] * scale, cx_px=scale * (K[0, 2] + 0.5) - 0.5 + ox,
                        cy_px=scale * (K[1, 2] + 0.5) - 0.5 + oy, distortion=tuple(float(x) for x in D))  # fmt: skip


def photo(name: str, scale: float = 1.0) -> tuple[np.ndarray, CameraConfig]:
    """A shared board photo, optionally shrunk by ``scale`` and centred on a 640x480 canvas of its median gray.

    Shrunk to 0.6, the photo reproduces the failure of the public set's third
    photo: markers of about 20x17 px, one of which only OpenCV's three
    threshold windows find (id 8 of img_00).
    """
    img = cv2.imread(str(DATA / name), cv2.IMREAD_GRAYSCALE)
    assert img is not None and img.shape == (480, 640)
    if scale == 1.0:
        return img, _photo_camera()
    small = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    out = np.full_like(img, int(np.median(small)))
    oy, ox = (img.shape[0] - small.shape[0]) // 2, (img.shape[1] - small.shape[1]) // 2
    out[oy : oy + small.shape[0], ox : ox + small.shape[1]] = small
    return out, _photo_camera(scale, (ox, oy))


PHOTO_MARKER = MarkerConfig(dictionary="DICT_6X6_250", size_m=0.02)


def opencv_ids(img: np.ndarray) -> set[int]:
    """Ids OpenCV's default ``ArucoDetector`` finds (the recall reference)."""
    _, ids, _ = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250)).detectMarkers(img)
    return set() if ids is None else {int(i) for i in ids.ravel()}


def board_fit(poses: list) -> tuple[np.ndarray, np.ndarray]:
    """Residuals [m] of the marker centres after a rigid fit to the board layout, and the fitted rotation."""
    board = cv2.aruco.CharucoBoard((5, 7), 0.04, 0.02, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250))
    ideal = {int(i): np.asarray(o).reshape(4, 3).mean(0) for i, o in zip(board.getIds().ravel(), board.getObjPoints())}
    A = np.array([ideal[p.marker_id] for p in poses])
    B = np.array([p.T_cam_marker[:3, 3] for p in poses])
    ca, cb = A.mean(0), B.mean(0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    R = Vt.T @ np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))]) @ U.T
    return np.linalg.norm(B - (A - ca) @ R.T - cb, axis=1), R


@pytest.mark.skipif(not DATA.is_dir(), reason="shared test photos not available")
@pytest.mark.parametrize("name,scale", [("img_00.jpg", 1.0), ("img_01.jpg", 1.0), ("img_00.jpg", 0.6), ("img_01.jpg", 0.6)])
def test_real_charuco_photos(name: str, scale: float) -> None:
    """Real photos (opencv_contrib aruco tutorial, Apache-2.0; see shared/data/README.md), full size and shrunk.

    ChArUco board 5x7, squares 0.04 m, markers 0.02 m, DICT_6X6_250, ids 0–16.
    Every marker OpenCV's default detector finds is found (all 17 at full
    size; 16 at 0.6, markers down to about 20x17 px; the former two-window
    detector missed id 8 of img_00 there).  Measured with the template
    alignment: marker centres fit the board layout (rigid 3D fit) to
    1.6–1.9 mm RMS (max 2.8–3.2 mm full size, 3.5–3.9 mm shrunk);
    orientations agree with the board's to 1.2–1.6° RMS (max 3.9° full size,
    4.1° shrunk) once the planar IPPE ambiguity is resolved with the board's
    rotation.  Tolerances asserted: 2.5 mm RMS everywhere, 4 mm max (5 mm
    shrunk); 5° max / 2° RMS (8° / 3° shrunk).
    """
    img, cam = photo(name, scale)
    det = MarkerDetector(cam, PHOTO_MARKER)
    poses = det.detect_all(img)
    found = sorted(p.marker_id for p in poses)
    assert len(found) == len(set(found))
    assert opencv_ids(img) <= set(found), f"missed {opencv_ids(img) - set(found)}"
    if scale == 1.0:
        assert found == list(range(17))
    res, R = board_fit(poses)
    assert np.sqrt(np.mean(res**2)) < 0.0025 and res.max() < (0.004 if scale == 1.0 else 0.005), res
    B = np.array([p.T_cam_marker[:3, 3] for p in poses])
    # nearest-neighbour spacing on the 0.04 m grid: diagonal neighbours are 0.04·√2 apart
    dmin = [min(np.linalg.norm(B[j] - B[k]) for k in range(len(B)) if k != j) for j in range(len(B))]
    assert np.allclose(dmin, 0.04 * np.sqrt(2), atol=0.004), dmin
    R_marker = R @ rot_x(np.pi)  # CharucoBoard object points: y down, z into the board
    ang = np.degrees([rot_angle(p.closest_to(R_marker).T_cam_marker[:3, :3], R_marker) for p in poses])
    lim_max, lim_rms = (5.0, 2.0) if scale == 1.0 else (8.0, 3.0)
    assert ang.max() < lim_max and np.sqrt(np.mean(ang**2)) < lim_rms, ang


@settings(max_examples=30, deadline=None)
@given(
    hnp.arrays(
        dtype=st.sampled_from([np.uint8, np.uint16, np.float32, np.int8]),
        shape=st.one_of(st.just((480, 640)), st.just((480, 640, 3)), hnp.array_shapes(min_dims=1, max_dims=4, max_side=8)),
    ),
    st.floats(allow_nan=True, allow_infinity=True),
)
def test_property_garbage_frames_never_raise(image: np.ndarray, stamp: float) -> None:
    det = MarkerDetector(CAM, MARKER)
    d = det.detect(Frame(image, stamp, 0))
    assert d is None or np.all(np.isfinite(d.z))
    assert det.frames == 1 and (d is not None or sum(det.drops.values()) == 1)
