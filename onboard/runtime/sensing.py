"""The agent's state estimators (thesis 4.2): a relative pose ᵖT_bᵢ, then the reconstruction.

:class:`ZetaEstimator` is the one path from a relative pose to the agent's
:class:`~onboard.runtime.types.Estimate`: leg angle (4.17–4.18), platform
roll/pitch in F_Fp (4.19–4.21), ᶠᵖvᵢ (4.23) and ζᵢ (4.36), by
:func:`onboard.estimation.reconstruct.reconstruct_agent`, from the autopilot's
roll/pitch and body velocity. Where ᵖT_bᵢ comes from is a
:class:`RelativePoseSource`:

* :class:`MarkerPose` — the onboard camera: ArUco detection + relative-pose
  EKF (4.2, 4.4–4.16), :class:`onboard.estimation.pipeline.AgentEstimator`;
* in simulation, a source that reads the plant (``sitl.sensing``), standing in
  for the camera + EKF with the thesis' 4.4.1 noise.

:class:`PlaceholderEstimator` is the clearly labelled stand-in (no camera).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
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
from onboard.model.rotations import euler_zyx_to_quat, roll_pitch_f, rotate_inv_f, yaw_f
from onboard.runtime.types import Estimate, VehicleState

__all__ = ["PoseFix", "RelativePoseSource", "MarkerPose", "ZetaEstimator", "PlaceholderEstimator"]

Array = NDArray[np.float64]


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


class MarkerPose:
    """ArUco + relative-pose EKF (thesis 4.2, 4.4–4.16) on the onboard camera's frames.

    Each call: EKF prediction with the gyro (4.10–4.13), then every frame is
    detected and corrects the EKF (:meth:`AgentEstimator.on_frame`); results
    are counted in ``results``.
    """

    label = "onboard.estimation.AgentEstimator (ArUco + EKF)"

    def __init__(self, params: RobotParams, index: int, cfg: EstimationConfig) -> None:
        from onboard.estimation.pipeline import AgentEstimator

        self.est = AgentEstimator(params, index, cfg)
        self._detections: deque[float] = deque()
        self.results: dict[str, int] = {}

    def update(self, t: float, vehicle: VehicleState, frames: Sequence[Frame]) -> PoseFix | None:
        self.est.on_gyro(t, vehicle.gyro_flu if vehicle.t_imu > -math.inf else vehicle.omega_flu)
        for frame in frames:
            res = self.est.on_frame(frame)
            self.results[res] = self.results.get(res, 0) + 1
            if res in ("accepted", "initialized", "reinitialized"):
                self._detections.append(t)
        while self._detections and t - self._detections[0] > 1.0:
            self._detections.popleft()
        out = self.est.output(t)
        if not out.initialized:
            return None
        age = t - out.last_accept_s if math.isfinite(out.last_accept_s) else math.inf
        return PoseFix(out.T, max(0.0, age), float(len(self._detections)), bool(out.stale),
                       float(self.est.ekf.last_mahalanobis2))


class ZetaEstimator:
    """ζᵢ and its health from a relative pose and the autopilot's attitude and velocity (4.17–4.23, 4.36)."""

    def __init__(self, params: RobotParams, index: int, pose: RelativePoseSource) -> None:
        self.params = params
        self.index = index
        self.pose = pose
        self.label = str(getattr(pose, "label", type(pose).__name__))
        self._anchors = joint_positions(params)

    def update(self, t: float, vehicle: VehicleState, frames: Sequence[Frame]) -> Estimate | None:
        fix = self.pose.update(t, vehicle, frames)
        if fix is None:
            return None
        roll, pitch = roll_pitch_f(vehicle.q_enu_flu)
        st = reconstruct_agent(
            self.params, self.index, fix.T_pb, roll, pitch, vehicle.v_body_flu, t, 0.0, not fix.stale, self._anchors
        )
        return Estimate(st.zeta, fix.marker_age_s, fix.detection_rate_hz, fix.stale, fix.innovation_d2)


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

    def update(self, t: float, vehicle: VehicleState, frames: Sequence[Frame] = ()) -> Estimate | None:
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
