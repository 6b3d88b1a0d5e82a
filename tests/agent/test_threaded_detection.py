"""Marker detection in a worker thread (the real-time agent, issue 21) against the synchronous
path the lockstep simulator keeps: same rendered ArUco frames, same gyro, same EKF."""

from __future__ import annotations

import math
import textwrap
import threading

import numpy as np
import pytest

from onboard.estimation.camera import Frame
from onboard.estimation.config import EstimationConfig
from onboard.estimation.render import Effects, render_marker
from onboard.estimation.synthetic import hover_truth
from onboard.estimation.transforms import cam_T_marker
from onboard.model import load_robot
from onboard.model.rotations import rot_to_quat
from onboard.runtime.sensing import DetectionWorker, MarkerPose, ZetaEstimator
from onboard.runtime.types import VehicleState

PARAMS = load_robot("config/robot.yaml")
CFG = EstimationConfig()
RATE = 250.0
EVERY = 8  # a frame every 8th tick: 31 Hz camera at a 250 Hz loop


@pytest.fixture(scope="module")
def flight():
    """2 s of hover truth for agent 0 at 250 Hz, a rendered (noisy) frame every 8th tick."""
    body_T_cam = CFG.camera.body_T_camera.matrix()
    plat_T_marker = CFG.marker.platform_T_marker.matrix()
    tr = hover_truth(PARAMS, body_T_cam, duration_s=2.0, rate_hz=RATE, seed=3)
    rng = np.random.default_rng(5)
    frames: dict[int, Frame] = {}
    for k in range(0, len(tr.t), EVERY):
        img = render_marker(CFG.camera, CFG.marker, cam_T_marker(tr.T_pb[k, 0], body_T_cam, plat_T_marker), rng,
                            Effects(noise_std=2.0))
        # captured 12 ms before the tick that reads it (camera latency)
        frames[k] = Frame(img, float(tr.t[k]) - 0.012, k)
    states = [VehicleState(q_enu_flu=tuple(rot_to_quat(tr.R_local[k, 0])), gyro_flu=tuple(tr.omega_body[k, 0]),
                           t_imu=float(tr.t[k]), v_body_flu=tuple(tr.v_body[k, 0])) for k in range(len(tr.t))]
    return tr, frames, states


def test_threaded_path_gives_the_synchronous_estimates(flight) -> None:
    tr, frames, states = flight
    sync = ZetaEstimator(PARAMS, 0, MarkerPose(PARAMS, 0, CFG))
    th_pose = MarkerPose(PARAMS, 0, CFG, threaded=True)
    th = ZetaEstimator(PARAMS, 0, th_pose)
    caught_up, lagging = [], []
    try:
        for k, t in enumerate(tr.t):
            fr = [frames[k]] if k in frames else []
            a = sync.update(float(t), states[k], fr)
            if k % EVERY == 3 and th_pose.worker is not None:
                assert th_pose.worker.wait_idle(10.0)  # the detection is done: applied on this tick
            b = th.update(float(t), states[k], fr)
            assert (a is None) == (b is None) or k % EVERY < 3, k
            if a is None or b is None:
                continue
            d = max(abs(a.zeta.theta_rad - b.zeta.theta_rad),
                    float(np.max(np.abs(np.subtract(a.zeta.q_fp, b.zeta.q_fp)))),
                    float(np.max(np.abs(np.subtract(a.zeta.v_fp_mps, b.zeta.v_fp_mps)))))
            (caught_up if k % EVERY >= 3 else lagging).append(d)
            if k % EVERY >= 3:
                assert a.ekf_stale == b.ekf_stale and a.marker_age_s == b.marker_age_s
    finally:
        th_pose.close()
    # every frame was detected and corrected the EKF in both paths, in the same way
    assert th_pose.results == sync.pose.results and sync.pose.results.get("accepted", 0) > 40
    assert th_pose.worker is not None and th_pose.worker.replaced == 0 and th_pose.worker.errors == 0
    # once a detection is in, the estimate is the synchronous one (a correction rolls the EKF
    # back to the capture stamp and replays the gyro samples since: the same arithmetic), up to
    # the initialisation: the EKF starts from a detection at the tick it is applied (no replay),
    # 3 ticks later here, and the following corrections wash that offset out (4e-4 -> 1e-8)
    assert len(caught_up) > 200 and max(caught_up) < 1e-3, max(caught_up)
    assert max(caught_up[-40:]) < 1e-7 and max(caught_up[-40:]) < 1e-3 * caught_up[0], (caught_up[0], caught_up[-40:])
    # the ticks before a detection is applied see the EKF's prediction: within a fraction of a degree
    assert max(lagging) < math.radians(0.5), max(lagging)


def test_a_slow_detection_never_delays_a_tick(flight) -> None:
    """The detector blocks until the test lets it go: the ticks go on meanwhile (in the
    synchronous path the first one would not return), the waiting frame is replaced by
    the newest, and the detections correct the EKF at their capture stamps afterwards."""
    tr, frames, states = flight
    pose = MarkerPose(PARAMS, 0, CFG, threaded=True)
    gate = threading.Event()
    real = pose.est.detector.detect
    started = threading.Event()

    def slow(frame, prior):
        started.set()
        gate.wait(30.0)
        return real(frame, prior)

    pose.est.detector.detect = slow  # type: ignore[method-assign]
    est = ZetaEstimator(PARAMS, 0, pose)
    try:
        ticks_while_blocked = 0
        for k in range(6 * EVERY):
            fr = [frames[k]] if k in frames else []
            assert est.update(float(tr.t[k]), states[k], fr) is None  # nothing detected yet
            if k == 0:
                assert started.wait(10.0)  # the first frame's detection is running (and blocked)
            elif not gate.is_set():
                ticks_while_blocked += 1
        assert ticks_while_blocked == 6 * EVERY - 1
        w = pose.worker
        assert w is not None and not w.idle and w.submitted == 6 and w.replaced == 4  # 1 in work, newest waits
        gate.set()
        assert w.wait_idle(10.0)
        k = 6 * EVERY
        est.update(float(tr.t[k]), states[k], [])
        # two detections (the first frame, the newest): the EKF initialised on the second
        assert pose.results == {"candidate": 1, "initialized": 1}, pose.results
        assert pose.est.ekf.last_accept_s == frames[5 * EVERY].stamp_s
        fix = est.update(float(tr.t[k + 1]), states[k + 1], [])
        assert fix is not None and not fix.ekf_stale
    finally:
        gate.set()
        est.close()
    assert not pose.worker._thread.is_alive()


def test_worker_counts_a_failing_detector_and_goes_on() -> None:
    calls = []

    def detect(frame, prior):
        calls.append(frame.seq)
        if frame.seq == 0:
            raise RuntimeError("bad frame")
        return "ok"

    w = DetectionWorker(detect)
    try:
        w.submit(Frame(np.zeros((4, 4), np.uint8), 0.0, 0), None)
        assert w.wait_idle(10.0)
        w.submit(Frame(np.zeros((4, 4), np.uint8), 0.1, 1), None)
        assert w.wait_idle(10.0)
        got = w.take()
        assert [(f.seq, d) for f, d in got] == [(0, None), (1, "ok")] and w.errors == 1
        assert w.take() == []
    finally:
        w.close()
    w.submit(Frame(np.zeros((4, 4), np.uint8), 0.2, 2), None)  # after close: ignored
    assert calls == [0, 1]


def test_real_time_agent_detects_in_a_thread_lockstep_does_not(tmp_path) -> None:
    from onboard.agent import build_agent
    from onboard.runtime.config import load_agent_config
    from onboard.runtime.loop import ManualClock
    from tests.agent.harness import free_tcp_port

    p = tmp_path / "uav.yaml"
    p.write_text(textwrap.dedent(f"""
        agent: 1
        camera: {{source: sim}}
        link: {{url: "udp://127.0.0.1:0", sysid: 2}}
        bus: {{robot: b{free_tcp_port()}, listen: ["tcp/127.0.0.1:{free_tcp_port()}"]}}
    """))
    for clock, threaded in ((None, True), (ManualClock(), False)):
        a = build_agent(load_agent_config(p), clock=clock, placeholder_control=True)
        try:
            assert a.core.estimator.pose.threaded is threaded
            a.core.estimator.pose.update(0.0, VehicleState(), [Frame(np.zeros((480, 640), np.uint8), 0.0, 0)])
            worker = a.core.estimator.pose.worker
            assert (worker is not None) is threaded
        finally:
            a.close()
        if worker is not None:
            assert not worker._thread.is_alive()  # the driver's close stopped it
