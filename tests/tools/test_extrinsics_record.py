"""fpr-calibrate-extrinsics record: the agent's real MAVLink link (real UDP, a PX4-like peer
streaming the hand-tilted attitude) and its camera-source interface (a QueueCamera fed rendered
frames; picamera2/V4L2 need the hardware) into a real MCAP file, then calibrated from it."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from gcs.recorder import Recorder, RecorderConfig
from onboard.estimation.aruco import MarkerDetector
from onboard.estimation.camera import QueueCamera
from onboard.estimation.config import CameraConfig, MarkerConfig
from onboard.estimation.render import Effects, render_marker
from onboard.estimation.synthetic import camera_facing_yaw
from onboard.estimation.transforms import rot_angle
from onboard.link.config import LinkConfig
from onboard.link.frames import q_enu_flu_to_ned_frd
from onboard.link.mavlink_link import MavLink
from onboard.model.params import load_robot
from onboard.model.rotations import rot_to_quat
from tests.link.px4_peer import Px4Peer, free_udp_port
from tools.extrinsics.cli import main
from tools.extrinsics.record import record_bench
from tools.extrinsics.recording import read_samples
from tools.extrinsics.synthetic import joint_position, perturb

ROOT = Path(__file__).resolve().parents[2]


def test_record_on_the_agent_then_calibrate(tmp_path, capsys):
    params = load_robot(ROOT / "config" / "robot.yaml")
    cam, mk = CameraConfig(), MarkerConfig()
    rng = np.random.default_rng(4)
    X = perturb(cam.body_T_camera.matrix(), rng, 3.0, 0.01)
    Y = mk.platform_T_marker.matrix()
    J = joint_position(params, 0, np.radians(45.0))
    R0 = Rotation.from_euler("z", camera_facing_yaw(X, np.eye(3), J, Y[:3, 3])).as_matrix()
    amp = np.radians(14.0)

    def R_at(t: float) -> np.ndarray:
        rv = amp * np.array([np.sin(2.1 * t), np.sin(1.7 * t + 1.0), np.sin(1.3 * t + 2.0)])
        return R0 @ Rotation.from_rotvec(rv).as_matrix()

    port = free_udp_port()
    link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{port}", sysid=1, heartbeat_hz=5.0, timeout_s=0.5))
    peer = Px4Peer(remote_port=port, sysid=1).start()
    camera = QueueCamera(maxlen=4)
    stop = threading.Event()
    t0 = time.monotonic()

    def hand() -> None:  # the person tilting it, and the camera shooting at 20 Hz
        k = 0
        while not stop.is_set():
            t = time.monotonic()
            R = R_at(t - t0)
            peer.q_ned = q_enu_flu_to_ned_frd(tuple(rot_to_quat(R)))
            if t - t0 >= 0.05 * k:
                T_pb = np.eye(4)
                T_pb[:3, :3], T_pb[:3, 3] = R, J
                img = render_marker(cam, mk, np.linalg.inv(X) @ np.linalg.inv(T_pb) @ Y, rng, Effects(noise_std=2.0))
                camera.push(img, t)
                k += 1
            time.sleep(0.003)

    th = threading.Thread(target=hand, daemon=True)
    th.start()
    rec = Recorder(RecorderConfig(directory=str(tmp_path), prefix="extrinsics-agent0", rotate_interval_s=0.0))
    lines: list[str] = []
    try:
        with rec:
            st = record_bench(link, camera, MarkerDetector(cam, mk), rec, 0, 8.0, report=lines.append)
    finally:
        stop.set()
        th.join()
        peer.stop()
        link.close()
    assert st.attitudes > 150 and st.detections > 60, st  # 8 s at 50 Hz / 20 Hz, on a loaded machine
    assert lines and "spread roll/pitch/yaw" in lines[-1]
    (f,) = rec.stats.files
    s = read_samples(f, [0])[0][0]
    assert s.marker_count == st.detections
    assert main([str(f), "--agents", "0", "--bootstrap", "10", "--json", str(tmp_path / "cal.json")]) == 0
    import json
    Xe = np.array(json.loads((tmp_path / "cal.json").read_text())["agents"]["0"]["body_T_camera"])
    # real time on a shared machine: the attitude/frame sync is not exact; still far better than nominal (3 deg, 1 cm)
    assert np.degrees(rot_angle(Xe[:3, :3], X[:3, :3])) < 1.0
    assert np.linalg.norm(Xe[:3, 3] - X[:3, 3]) < 0.008
    assert "marker transform not estimated" in capsys.readouterr().out
