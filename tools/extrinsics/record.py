"""``fpr-calibrate-extrinsics record``: the bench recording, made on the agent's computer.

The agent does not publish its raw marker detections, so this program makes
the calibration recording itself, with the agent's own parts: the MAVLink
link to PX4 (:class:`onboard.link.mavlink_link.MavLink`, attitude in z-up
frames), the camera source (:func:`onboard.estimation.camera.open_camera`)
and the marker detector (:class:`onboard.estimation.aruco.MarkerDetector`),
all stamped on the same monotonic clock, into an MCAP file written by the
ground station's recorder (channels of :mod:`.recording`).  Run it on each
Pi in turn while that multirotor is tilted by hand; it prints the rotation
spread reached about each body axis every second.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gcs.recorder import Recorder
from onboard.bus import keys
from onboard.estimation.aruco import MarkerDetector
from onboard.estimation.camera import CameraSource
from onboard.messages import AgentTelemetry
from onboard.model.rotations import quat_to_rot, rot_to_quat
from onboard.runtime.ports import AutopilotPort

from .handeye import excitation
from .recording import MarkerObservation, marker_topic

__all__ = ["RecordStats", "record_bench"]


@dataclass
class RecordStats:
    attitudes: int = 0
    frames: int = 0
    detections: int = 0


def record_bench(port: AutopilotPort, camera: CameraSource, detector: MarkerDetector, recorder: Recorder,
                 agent: int, duration_s: float, robot: str = "fpr", clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep, report: Callable[[str], None] = print,
                 report_every_s: float = 1.0) -> RecordStats:
    """Record PX4 attitudes and marker poses of one agent for ``duration_s`` (see the module docstring)."""
    st = RecordStats()
    t_end = clock() + duration_s
    t_att = -np.inf
    prev = None
    Rs: list[np.ndarray] = []
    next_report = clock() + report_every_s
    tel_topic, mk_topic = keys.agent_telemetry(robot, agent), marker_topic(robot, agent)
    while (now := clock()) < t_end:
        vs = port.poll(now)
        if vs.t_attitude > t_att:
            t_att = vs.t_attitude
            st.attitudes += 1
            q = tuple(float(x) for x in vs.q_enu_flu)
            recorder.record_struct(tel_topic, AgentTelemetry(agent=agent, state="ready" if vs.alive else "link_down",
                                                             link_ok=vs.alive, quat_enu_flu=q, stamp_s=t_att,
                                                             seq=st.attitudes))
            if st.attitudes % 5 == 0:
                Rs.append(quat_to_rot(np.asarray(q)))
        frame = camera.read()
        if frame is not None:
            st.frames += 1
            d = detector.detect(frame, prev)
            if d is not None:
                prev = d.T_platform_body
                T = d.T_cam_marker
                qm = rot_to_quat(T[:3, :3])
                st.detections += 1
                recorder.record_struct(mk_topic, MarkerObservation(
                    agent=agent, stamp_s=float(frame.stamp_s), p_cm_m=tuple(float(x) for x in T[:3, 3]),
                    q_cm=tuple(float(x) for x in qm), marker_id=int(d.pose.marker_id),
                    reproj_err_px=float(d.pose.reproj_err_px), seq=int(frame.seq)))
        if now >= next_report:
            next_report = now + report_every_s
            spread = excitation(np.array(Rs)).std_deg if len(Rs) >= 3 else (0.0, 0.0, 0.0)
            report(f"{duration_s - (t_end - now):5.1f} s: {st.attitudes} attitudes, {st.detections}/{st.frames} "
                   f"frames with the marker; spread roll/pitch/yaw {spread[0]:.1f}/{spread[1]:.1f}/{spread[2]:.1f} deg")
        else:
            sleep(0.002)
    return st
