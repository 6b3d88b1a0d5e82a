"""The agent's state estimators (thesis 4.2): a relative pose ᵖT_bᵢ, then the reconstruction.

:class:`ZetaEstimator` is the one path from a relative pose to the agent's
:class:`~onboard.runtime.types.Estimate`: leg angle (4.17–4.18), platform
roll/pitch in F_Fp (4.19–4.21), ᶠᵖvᵢ (4.23) and ζᵢ (4.36), by
:func:`onboard.estimation.reconstruct.reconstruct_agent`, from the autopilot's
roll/pitch and body velocity. Where ᵖT_bᵢ comes from is a
:class:`RelativePoseSource`:

* :class:`MarkerPose` — the onboard camera: ArUco detection + relative-pose
  EKF (4.2, 4.4–4.16), :class:`onboard.estimation.pipeline.AgentEstimator`;
  in the real-time agent the detection runs in a :class:`DetectionWorker`
  thread (``threaded=True``) and its result corrects the EKF on a later tick
  at the frame's capture stamp (the EKF's delayed-measurement path);
* in simulation, a source that reads the plant (``sitl.sensing``), standing in
  for the camera + EKF with the thesis' 4.4.1 noise.

:class:`PlaceholderEstimator` is the clearly labelled stand-in (no camera).
"""

from __future__ import annotations

import logging
import math
import os
import sys
import threading
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from onboard.estimation.camera import Frame
from onboard.estimation.config import EstimationConfig
from onboard.estimation.reconstruct import reconstruct_agent
from onboard.messages import AgentInfo
from onboard.model.geometry import joint_positions
from onboard.model.params import RobotParams
from onboard.model.rotations import euler_zyx_to_quat, quat_to_rot, roll_pitch_f, rot_z, rotate_inv_f, yaw_f
from onboard.runtime.types import Estimate, VehicleState

__all__ = ["FRESH_S", "coast_relative_position", "PoseFix", "RelativePoseSource", "DetectionWorker", "MarkerPose", "ZetaEstimator", "PlaceholderEstimator"]

Array = NDArray[np.float64]

log = logging.getLogger("fpr.agent")


@dataclass(frozen=True, slots=True)
class PoseFix:
    """The relative pose ᵖT_bᵢ of quadrotor i in the platform frame, and its health."""

    T_pb: Array                          #: (4, 4) ᵖT_bᵢ
    marker_age_s: float                  #: since the last accepted marker detection (inf: never)
    detection_rate_hz: float
    stale: bool                          #: beyond the EKF's staleness limit (thesis 4.4)
    innovation_d2: float = float("nan")  #: Mahalanobis² of the last correction's innovation (gate, 4.16)


class RelativePoseSource(Protocol):
    def update(self, t: float, vehicle: VehicleState, frames: Sequence[Frame]) -> PoseFix | None:
        """ᵖT_bᵢ at ``t`` given the autopilot's state (body rate, attitude) and the camera
        frames since the last call (None: not initialised yet)."""


class DetectionWorker:
    """Marker detection off the loop thread: ``detect(frame, prior)`` in a daemon thread.

    :meth:`submit` never blocks: a frame waits in a one-place slot, and a newer
    frame replaces a waiting one (counted in ``replaced``: the detector
    cannot keep up, the newest frame is the useful one). :meth:`take` returns
    the finished ``(frame, detection or None)`` pairs, oldest first. OpenCV
    releases the GIL in its calls, so the loop thread runs meanwhile. Started
    by a ``SCHED_FIFO`` loop thread, the worker drops one priority below it:
    the loop preempts it, yet it still outranks normal threads (measured: at
    ``SCHED_OTHER`` the other agents' realtime loops starved it while it held
    the GIL, and the loop waited for it: 248 overruns in 10 s with three
    agents, 12 one priority below). A detector that raises gives
    ``None`` for that frame (counted in ``errors``, logged once per 100).

    The detector's Python parts (corner refinement, pose glue) hold the GIL;
    a loop thread waking meanwhile waits for it up to the interpreter's
    switch interval (5 ms by default: a whole tick lost), so the worker
    lowers it, process-wide, to ``switch_interval_s`` (measured with one
    agent at 250 Hz, frames at 30 Hz: tick p99 3.0 ms at 5 ms, 2.1 ms at
    0.2 ms, 1.7 ms at 0.05 ms; docs/performance.md, issue 21).
    """

    def __init__(self, detect: Callable[[Frame, Array | None], object], name: str = "fpr-detect",
                 switch_interval_s: float | None = 5e-5) -> None:
        if switch_interval_s is not None and switch_interval_s < sys.getswitchinterval():
            sys.setswitchinterval(switch_interval_s)
        self._detect = detect
        self._cv = threading.Condition()
        self._slot: tuple[Frame, Array | None] | None = None
        self._done: deque[tuple[Frame, object]] = deque()
        self._busy = False
        self._closed = False
        self.submitted = 0
        self.replaced = 0
        self.errors = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, frame: Frame, prior: Array | None) -> None:
        with self._cv:
            if self._closed:
                return
            if self._slot is not None:
                self.replaced += 1
            self._slot = (frame, prior)
            self.submitted += 1
            self._cv.notify()

    def take(self) -> list[tuple[Frame, object]]:
        """Finished detections since the last call (``[]`` most ticks, without taking the lock)."""
        if not self._done:
            return []
        out = []
        while self._done:
            out.append(self._done.popleft())  # deque: append/popleft are atomic
        return out

    @property
    def idle(self) -> bool:
        """Nothing waiting, nothing being detected (results may wait in :meth:`take`)."""
        with self._cv:
            return self._slot is None and not self._busy

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until :attr:`idle` (tests, shutdown); False on timeout."""
        with self._cv:
            return self._cv.wait_for(lambda: self._slot is None and not self._busy, timeout)

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._slot = None
            self._cv.notify_all()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        try:  # on Linux pid 0 is this thread (started by the loop thread: its policy)
            if os.sched_getscheduler(0) == os.SCHED_FIFO:
                prio = os.sched_getparam(0).sched_priority
                if prio > 1:  # just below the loop thread (a SCHED_OTHER holder of the GIL would be starved)
                    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio - 1))
                else:
                    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except (AttributeError, OSError):  # pragma: no cover - non-Linux
            pass
        while True:
            with self._cv:
                self._busy = False
                self._cv.notify_all()
                self._cv.wait_for(lambda: self._slot is not None or self._closed)
                if self._closed:
                    return
                frame, prior = self._slot  # type: ignore[misc]
                self._slot = None
                self._busy = True
            try:
                det = self._detect(frame, prior)
            except Exception:  # noqa: BLE001 - one bad frame never stops the detector
                self.errors += 1
                if self.errors == 1 or self.errors % 100 == 0:
                    log.exception("marker detection failed (%d so far)", self.errors)
                det = None
            self._done.append((frame, det))


class MarkerPose:
    """ArUco + relative-pose EKF (thesis 4.2, 4.4–4.16) on the onboard camera's frames.

    Each call: EKF prediction with the gyro (4.10–4.13), then every frame is
    detected and corrects the EKF (:meth:`AgentEstimator.on_frame`); results
    are counted in ``results``.

    ``threaded=True`` (the real-time agent, ``fpr-agent``): a frame's detection
    runs in a :class:`DetectionWorker` with the EKF's prediction at the
    frame's capture stamp as its prior (as :meth:`AgentEstimator.on_frame`
    computes it), and the detection corrects the EKF on the first tick after
    it is done, at the frame's capture stamp: the EKF rolls back to it and
    replays the gyro samples since (its delayed-detection path, 4.16), so the
    estimate is the one the synchronous path gives once the correction is in
    (``tests/agent/test_threaded_detection.py``). A tick never waits for a
    detection. The lockstep simulator keeps the synchronous default
    (deterministic).
    """

    label = "onboard.estimation.AgentEstimator (ArUco + EKF)"

    def __init__(self, params: RobotParams, index: int, cfg: EstimationConfig, threaded: bool = False) -> None:
        from onboard.estimation.pipeline import AgentEstimator

        self.est = AgentEstimator(params, index, cfg)
        self._detections: deque[float] = deque()
        self.results: dict[str, int] = {}
        self.threaded = threaded
        self.worker: DetectionWorker | None = None

    def _count(self, t: float, res: str) -> None:
        self.results[res] = self.results.get(res, 0) + 1
        if res in ("accepted", "initialized", "reinitialized"):
            self._detections.append(t)

    def update(self, t: float, vehicle: VehicleState, frames: Sequence[Frame]) -> PoseFix | None:
        self.est.on_gyro(t, vehicle.gyro_flu if vehicle.t_imu > -math.inf else vehicle.omega_flu)
        if not self.threaded:
            for frame in frames:
                self._count(t, self.est.on_frame(frame))
        else:
            if self.worker is None and frames:
                self.worker = DetectionWorker(self.est.detector.detect, f"fpr-detect-{self.est.agent}")
            if self.worker is not None:
                for _frame, det in self.worker.take():
                    self._count(t, self.est.correct(det))  # type: ignore[arg-type]
                for frame in frames:
                    self.worker.submit(frame, self.est.prior_for(frame))
        while self._detections and t - self._detections[0] > 1.0:
            self._detections.popleft()
        out = self.est.output(t)
        if not out.initialized:
            return None
        age = t - out.last_accept_s if math.isfinite(out.last_accept_s) else math.inf
        return PoseFix(out.T, max(0.0, age), float(len(self._detections)), bool(out.stale),
                       float(self.est.ekf.last_mahalanobis2))

    def close(self) -> None:
        """Stop the detection thread (if any)."""
        if self.worker is not None:
            self.worker.close()


#: a relative pose at most this old [s] is a detection (the camera's period and latency)
FRESH_S = 0.1
_TRAIL_S = 2 * FRESH_S  #: own positions kept: a fresh pose is at most FRESH_S old


def coast_relative_position(p_seen: Array, R_0p: Array, own_shift_enu: Array) -> Array:
    """ᵖpᵢ moved by the quadrotor's own displacement since it was last seen, less the
    platform's: ``ᵖpᵢ = ᵖpᵢ,seen + ᵖR₀ (Δ⁰pᵢ − Δ⁰p_p)`` (``own_shift_enu`` = Δ⁰pᵢ − Δ⁰p_p,
    ⁰pᵢ the autopilot's position), where the EKF's prediction holds ᵖpᵢ (4.6). Beyond the
    thesis, once the EKF is stale (the marker lost: the robot holds, then descends, so
    the platform's motion is the reference's, without rotation): a quadrotor flying
    blind would otherwise drift unseen (its corner climbed 0.5 m in 3 s on real PX4 and
    tipped the robot). Between detections (not stale) the EKF's hold stands: applied
    there, a platform rotating under teleop (roll 5°) read as the leg moving."""
    return p_seen + R_0p.T @ own_shift_enu


class ZetaEstimator:
    """ζᵢ and its health from a relative pose and the autopilot's attitude and velocity (4.17–4.23, 4.36)."""

    def __init__(self, params: RobotParams, index: int, pose: RelativePoseSource) -> None:
        self.params = params
        self.index = index
        self.pose = pose
        self.label = str(getattr(pose, "label", type(pose).__name__))
        self._anchors = joint_positions(params)
        #: ᵖpᵢ and the own position (the autopilot's) at the last fresh relative pose
        self._seen: tuple[Array, Array] | None = None
        self._platform_shift = np.zeros(3)  #: the platform's displacement since, by the reference
        self._t_last = -math.inf
        self._trail: deque[tuple[float, Sequence[float]]] = deque()  #: (t, own position) of the last _TRAIL_S

    def update(self, t: float, vehicle: VehicleState, frames: Sequence[Frame],
               platform_v_fp: Sequence[float] = (0.0, 0.0, 0.0)) -> Estimate | None:
        fix = self.pose.update(t, vehicle, frames)
        if fix is None:
            return None
        T_pb = fix.T_pb
        trail = self._trail
        trail.append((t, vehicle.p_enu))
        while t - trail[0][0] > _TRAIL_S:
            trail.popleft()
        if fix.marker_age_s <= FRESH_S or self._seen is None:
            t_fix = t - fix.marker_age_s  # the own position when ᵖpᵢ was measured
            p_fix = trail[-1][1]
            for t_k, p_k in reversed(trail):  # the newest at or before t_fix (a few entries back)
                p_fix = p_k
                if t_k <= t_fix:
                    break
            self._seen = (T_pb[:3, 3].copy(), np.array(p_fix))
            self._platform_shift = np.zeros(3)
            self._t_last = t_fix if math.isfinite(t_fix) else t
        elif fix.stale:  # the marker lost: the agent holds, the platform moves as the reference says
            R_0p = quat_to_rot(vehicle.q_enu_flu) @ T_pb[:3, :3].T  # ⁰R_p = ⁰R_bᵢ ᵖR_bᵢᵀ
            v_p = rot_z(math.atan2(R_0p[1, 0], R_0p[0, 0])) @ np.asarray(platform_v_fp, dtype=float)  # F_Fp → F_0
            self._platform_shift += max(0.0, t - self._t_last) * v_p
            self._t_last = t
            p_seen, p_enu_seen = self._seen
            T_pb = T_pb.copy()
            T_pb[:3, 3] = coast_relative_position(
                p_seen, R_0p, np.asarray(vehicle.p_enu, dtype=float) - p_enu_seen - self._platform_shift)
        roll, pitch = roll_pitch_f(vehicle.q_enu_flu)
        st = reconstruct_agent(
            self.params, self.index, T_pb, roll, pitch, vehicle.v_body_flu, t, 0.0, not fix.stale, self._anchors
        )
        return Estimate(st.zeta, fix.marker_age_s, fix.detection_rate_hz, fix.stale, fix.innovation_d2)

    def close(self) -> None:
        """Release the pose source (a detection thread)."""
        close = getattr(self.pose, "close", None)
        if close is not None:
            close()


class PlaceholderEstimator:
    """PLACEHOLDER (no camera): ζ_i from the autopilot alone and a nominal leg angle.

    θ_i = ``theta_rad`` (fixed), ^{Fp}q_i = the autopilot's roll/pitch with zero
    yaw, ^{Fp}v_i = its world velocity rotated by −yaw, platform level. Marker
    health is simulated: call :meth:`detection` to register a detection;
    ``marker_age_s`` grows from the last one (``always_fresh`` skips this).
    """

    label = "placeholder estimator (PX4 attitude + nominal theta, no camera)"

    def __init__(self, index: int, theta_rad: float, stale_after_s: float = 0.5, always_fresh: bool = True) -> None:
        self.index = index
        self.theta = theta_rad
        self.stale_after_s = stale_after_s
        self.always_fresh = always_fresh
        self._t_det: float | None = None

    def detection(self, t: float) -> None:
        self._t_det = t

    def update(self, t: float, vehicle: VehicleState, frames: Sequence[Frame] = (),
               platform_v_fp: Sequence[float] = (0.0, 0.0, 0.0)) -> Estimate | None:
        q = vehicle.q_enu_flu
        roll, pitch = roll_pitch_f(q)
        yaw = yaw_f(q)
        v_fp = rotate_inv_f((math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)), vehicle.v_enu)
        q_fp = tuple(float(x) for x in euler_zyx_to_quat(roll, pitch, 0.0))
        if self.always_fresh:
            age = 0.0
        else:
            age = math.inf if self._t_det is None else max(0.0, t - self._t_det)
        stale = age > self.stale_after_s
        zeta = AgentInfo(agent=self.index, theta_rad=self.theta, v_fp_mps=v_fp, q_fp=q_fp,  # type: ignore[arg-type]
                         valid=not stale, stamp_s=t)
        return Estimate(zeta, age, 0.0, stale)
