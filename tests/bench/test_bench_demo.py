"""Benchmarks of the demo's camera transport (onboard/bus/camera.py).

    python -m pytest tests/bench/test_bench_demo.py --benchmark-enable -s

Encode + decode of one rendered 640x480 frame per wire encoding, and the
capture-to-``read()`` latency of raw frames through two real zenoh sessions
on loopback (printed; nothing timed is asserted).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from onboard.bus.camera import CameraPublisher, ZenohCamera, decode_image, encode_image
from onboard.bus.session import Bus, BusConfig
from onboard.estimation.config import EstimationConfig
from onboard.estimation.render import Effects, render_marker
from tests.e2e.helpers import free_tcp_port


def _frame() -> np.ndarray:
    ec = EstimationConfig()
    T = np.eye(4)
    T[:3, 3] = (0.05, -0.03, 1.0)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    return render_marker(ec.camera, ec.marker, T, np.random.default_rng(0), Effects(noise_std=2.0))


@pytest.mark.parametrize("encoding", ["mono8", "png", "jpeg"])
def test_bench_encode_decode(benchmark, encoding: str) -> None:
    img = _frame()

    def roundtrip() -> int:
        data = encode_image(img, 1.0, 0, 0, encoding)  # type: ignore[arg-type]
        decode_image(data)
        return len(data)

    size = benchmark(roundtrip)
    print(f"\n{encoding}: {size / 1000:.0f} kB per frame")
    assert size > 0


def test_bench_zenoh_frame_latency() -> None:
    port = free_tcp_port()
    robot = f"bench{port}"
    with Bus(BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{port}"])) as a, \
            Bus(BusConfig(robot=robot, connect=[f"tcp/127.0.0.1:{port}"])) as b:
        cam = ZenohCamera.open(b.session, robot, 0, maxlen=64)
        pub = CameraPublisher(a.session, robot, 0)
        img = _frame()
        end = time.monotonic() + 10
        while cam.received == 0 and time.monotonic() < end:
            pub.push(img, time.monotonic())
            time.sleep(0.05)
        while cam.read() is not None:
            pass
        lat = []
        for _ in range(100):  # 20 Hz, like one agent's camera
            pub.push(img, time.monotonic())
            t_end = time.monotonic() + 1.0
            f = None
            while f is None and time.monotonic() < t_end:
                f = cam.read()
                if f is None:
                    time.sleep(0.0002)
            if f is not None:
                lat.append(time.monotonic() - f.stamp_s)
            time.sleep(0.05)
        cam.close()
        pub.close()
    lat_ms = np.array(lat) * 1e3
    print(f"\nraw 640x480 over zenoh loopback, capture -> read(): p50 {np.percentile(lat_ms, 50):.2f} ms, "
          f"p99 {np.percentile(lat_ms, 99):.2f} ms, max {lat_ms.max():.2f} ms ({len(lat)}/100 frames)")
    assert len(lat) >= 90
