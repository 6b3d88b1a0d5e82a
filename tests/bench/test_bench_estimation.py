"""Benchmarks of the onboard estimation (run with --benchmark-enable).

Targets (issue 4): detection + pose of one 640x480 frame <= 2.5 ms;
EKF predict + update <= 100 µs; reconstruction <= 100 µs.
"""

from __future__ import annotations

import numpy as np
import pytest

from onboard.estimation.aruco import MarkerDetector
from onboard.estimation.camera import Frame
from onboard.estimation.config import EstimationConfig
from onboard.estimation.ekf import RelativePoseEKF
from onboard.estimation.reconstruct import reconstruct_agent
from onboard.estimation.render import Effects, render_marker
from onboard.estimation.synthetic import hover_truth
from onboard.estimation.transforms import cam_T_marker
from onboard.model import load_robot
from onboard.model.geometry import joint_positions

CFG = EstimationConfig()
PARAMS = load_robot("config/robot.yaml")
TR = hover_truth(PARAMS, CFG.camera.body_T_camera.matrix(), duration_s=1.0, rate_hz=10.0, seed=1)
T_CM = cam_T_marker(TR.T_pb[3, 0], CFG.camera.body_T_camera.matrix(), CFG.marker.platform_T_marker.matrix())


@pytest.fixture(scope="module")
def frame() -> Frame:
    img = render_marker(CFG.camera, CFG.marker, T_CM, np.random.default_rng(0), Effects(noise_std=3.0))
    return Frame(img, 0.0, 0)


@pytest.mark.parametrize("refine", ["align", "ecc", "edges", "none"])
def test_bench_detect_and_pose(benchmark, frame: Frame, refine: str) -> None:
    """ArucoDetector + corner refinement + IPPE_SQUARE + chain (4.2) on one frame."""
    det = MarkerDetector(CFG.camera, CFG.marker, refine=refine)
    d = benchmark(det.detect, frame)
    assert d is not None


def test_bench_opencv_detect_markers_only(benchmark, frame: Frame) -> None:
    """Reference: OpenCV's own detectMarkers with the detector's full-frame parameters (OpenCV's windows)."""
    det = MarkerDetector(CFG.camera, CFG.marker)
    _corners, ids, _ = benchmark(det._det.detectMarkers, frame.image)
    assert ids is not None


def test_bench_render(benchmark) -> None:
    """Synthetic camera frame with noise and blur (used by the simulator)."""
    rng = np.random.default_rng(0)
    img = benchmark(render_marker, CFG.camera, CFG.marker, T_CM, rng, Effects(noise_std=3.0, blur_px=3.0))
    assert img.shape == (480, 640)


def _ready_ekf() -> RelativePoseEKF:
    f = RelativePoseEKF(CFG.ekf, joint_positions(PARAMS)[0], PARAMS.l)
    z = np.concatenate((TR.T_pb[0, 0, :3, 3], [1.0, 0.0, 0.0, 0.0]))
    f.predict(0.0, np.zeros(3))
    f.correct(0.0, z)
    f.correct(0.0, z)
    return f


def test_bench_ekf_predict_update(benchmark) -> None:
    """One control step with a detection: predict (4.15) + gated correction (4.16) + leg constraint."""
    f = _ready_ekf()
    z = f.output().p.tolist() + f.output().q.tolist()
    w = np.array([0.01, -0.02, 0.03])
    state = {"t": 0.0}

    def step() -> str:
        state["t"] += 0.02
        f.predict(state["t"], w)
        return f.correct(state["t"], np.asarray(z))

    assert benchmark(step) == "accepted"


def test_bench_ekf_predict_update_delayed(benchmark) -> None:
    """Same with the detection 60 ms old (3 control steps replayed)."""
    f = _ready_ekf()
    z = np.asarray(f.output().p.tolist() + f.output().q.tolist())
    w = np.array([0.01, -0.02, 0.03])
    state = {"t": 0.0}

    def step() -> str:
        state["t"] += 0.02
        f.predict(state["t"], w)
        return f.correct(state["t"] - 0.06, z)

    for _ in range(5):
        step()
    assert benchmark(step) == "accepted"


def test_bench_ekf_predict_only(benchmark) -> None:
    f = _ready_ekf()
    w = np.array([0.01, -0.02, 0.03])
    state = {"t": 0.0}

    def step() -> bool:
        state["t"] += 0.02
        return f.predict(state["t"], w)

    assert benchmark(step)


def test_bench_reconstruction(benchmark) -> None:
    """θᵢ, flat frames and ζᵢ (4.17–4.23, 4.36); the robot state (4.24, 2.21) is part of
    the control step (tests/bench/test_bench_control.py)."""
    anchors = joint_positions(PARAMS)

    def run():
        return reconstruct_agent(PARAMS, 0, TR.T_pb[3, 0], 0.02, -0.01, TR.v_body[3, 0], 0.3, 5.0, True, anchors)

    st = benchmark(run)
    assert st.zeta.agent == 0 and st.zeta.valid
