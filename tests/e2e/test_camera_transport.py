"""Camera frames over real zenoh sessions: simulator publisher -> agent ZenohCamera."""

from __future__ import annotations

import time

import numpy as np
import pytest

from onboard.bus.camera import CameraPublisher, ZenohCamera, camera_key, decode_image, encode_image
from onboard.bus.session import Bus, BusConfig
from onboard.estimation.aruco import MarkerDetector
from onboard.estimation.config import EstimationConfig
from onboard.estimation.render import render_marker

from .helpers import free_tcp_port


def _wait(cond, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


@pytest.fixture
def buses():
    port = free_tcp_port()
    robot = f"cam{port}"
    a = Bus(BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{port}"])).open()
    b = Bus(BusConfig(robot=robot, listen=["tcp/127.0.0.1:0"], connect=[f"tcp/127.0.0.1:{port}"])).open()
    yield robot, a, b
    b.close()
    a.close()


def _marker_image(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    ec = EstimationConfig()
    T = np.eye(4)
    T[:3, 3] = (0.05, -0.03, 1.0)  # marker 1 m in front of the camera, facing it
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    return render_marker(ec.camera, ec.marker, T, rng), T


def test_key_is_outside_the_recorded_robot_prefix() -> None:
    assert camera_key("fpr", 2) == "fpr-camera/fpr/agent/2/image"
    assert not camera_key("fpr", 0).startswith("fpr/fpr/")  # the GCS records fpr/<robot>/**
    with pytest.raises(ValueError):
        camera_key("fpr", -1)


def test_codec_round_trip_and_bad_payloads() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (480, 640), dtype=np.uint8)
    msg, out = decode_image(encode_image(img, 12.5, 7, 1))
    assert (msg.agent, msg.seq, msg.stamp_s, msg.encoding) == (1, 7, 12.5, "mono8")
    assert np.array_equal(out, img)
    _, png = decode_image(encode_image(img, 0.0, 0, 1, "png"))
    assert np.array_equal(png, img)  # lossless
    _, jpg = decode_image(encode_image(img, 0.0, 0, 1, "jpeg"))
    assert jpg.shape == img.shape
    cam = ZenohCamera(1)
    good = encode_image(img, 1.0, 0, 1)
    assert not cam.feed(b"not msgpack")
    assert not cam.feed(good[:-10])  # truncated pixels
    assert not cam.feed(encode_image(img, 1.0, 1, agent=2))  # someone else's camera
    assert cam.feed(good)
    assert cam.drops["agent"] == 1 and sum(cam.drops.values()) == 3
    f = cam.read()
    assert f is not None and f.stamp_s == 1.0 and np.array_equal(f.image, img)
    assert cam.read() is None
    with pytest.raises(ValueError):
        encode_image(np.zeros((480, 640, 3), np.uint8), 0.0, 0, 0)


def test_frames_cross_zenoh_and_the_detector_finds_the_marker(buses) -> None:
    robot, sim_bus, agent_bus = buses
    cam = ZenohCamera.open(agent_bus.session, robot, 0)
    other = ZenohCamera.open(agent_bus.session, robot, 1)
    pub = CameraPublisher(sim_bus.session, robot, 0)
    rng = np.random.default_rng(1)
    img, T_true = _marker_image(rng)
    # zenoh needs a moment to propagate the subscription: publish until the first frame arrives
    assert _wait(lambda: (pub.push(img, time.monotonic()), cam.received > 0)[1])
    n0 = cam.received
    stamps = []
    for k in range(10):
        stamps.append(time.monotonic())
        pub.push(img, stamps[-1])
        time.sleep(0.01)
    assert _wait(lambda: cam.received >= n0 + 10)
    assert other.received == 0  # agent 1 never sees agent 0's frames
    f = cam.read()  # newest frame only (latest_only): what a real-time detector wants
    assert f is not None and f.stamp_s == pytest.approx(stamps[-1]) and np.array_equal(f.image, img)
    assert 0.0 <= cam.latency_s < 1.0
    det = MarkerDetector(EstimationConfig().camera, EstimationConfig().marker).detect(f)
    assert det is not None
    cam.close()
    other.close()
    pub.close()


def test_build_agent_selects_the_zenoh_camera(tmp_path) -> None:
    from onboard.agent import build_agent
    from onboard.runtime.config import load_agent_config
    from onboard.runtime.sensing import ZetaEstimator

    port = free_tcp_port()
    p = tmp_path / "a.yaml"
    p.write_text(f"""
agent: 0
link: {{url: "udp://127.0.0.1:0", sysid: 1}}
bus: {{robot: b{port}, listen: ["tcp/127.0.0.1:{port}"]}}
camera: {{source: sim, device: bus}}
""")
    a = build_agent(load_agent_config(p))
    try:
        assert isinstance(a.core.estimator, ZetaEstimator)
        cam = a.driver.camera
        assert isinstance(cam, ZenohCamera) and cam.key == camera_key(f"b{port}", 0)
    finally:
        a.close()
