"""The relative pose ᵖT_bᵢ from the plant's ground truth: a stand-in for camera + EKF.

:class:`TruthPose` is a :class:`onboard.runtime.sensing.RelativePoseSource`
(what the agent's ArUco + EKF deliver), read off the plant with the noise of
thesis 4.4.1 (Gaussian, ``noise_m`` per axis on the position, ``noise_deg``
per axis on the attitude). The agent's own reconstruction
(:class:`onboard.runtime.sensing.ZetaEstimator`) then builds ζ_i from it, as
on the robot. While the marker is hidden (``occluded(t)``) the pose is what
the gyro-driven EKF prediction gives (4.10–4.13): the platform attitude last
seen held, ᵖR_bᵢ following the own attitude estimate, ᵖpᵢ held; its age
grows and it goes stale after ``stale_after_s`` (the EKF's limit, 4.4).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from onboard.estimation.camera import Frame
from onboard.model.rotations import quat_from_axis_angle, quat_to_rot
from onboard.runtime.sensing import PoseFix
from onboard.runtime.types import VehicleState
from sitl.plant.plant import Plant

Array = NDArray[np.float64]

__all__ = ["TruthPose"]


def _rotvec_rot(v: Array) -> Array:
    a = float(np.linalg.norm(v))
    return quat_to_rot(quat_from_axis_angle(v / a, a)) if a > 1e-12 else np.eye(3)


class TruthPose:
    """ᵖT_bᵢ of quadrotor ``index`` from ``plant`` (+ 4.4.1 noise); the agent's own attitude
    is the one its autopilot reports (``VehicleState.q_enu_flu``)."""

    label = "ground truth + thesis 4.4.1 noise (stand-in for ArUco + EKF)"

    def __init__(
        self,
        plant: Plant,
        index: int,
        rng: np.random.Generator,
        noise_m: float = 0.02,
        noise_deg: float = 2.0,
        occluded: Callable[[float], bool] | None = None,
        stale_after_s: float = 0.5,
        rate_hz: float = 0.0,
    ) -> None:
        self.plant, self.index, self.rng = plant, index, rng
        self.noise_m, self.noise_rad = noise_m, math.radians(noise_deg)
        self.occluded = occluded
        self.stale_after_s = stale_after_s
        self.rate_hz = rate_hz
        self.occluded_steps = 0
        self._held: tuple[Array, Array] | None = None  #: (platform attitude as seen, ᵖpᵢ)
        self._t_seen = -math.inf

    def update(self, t: float, vehicle: VehicleState, frames: Sequence[Frame]) -> PoseFix | None:
        if vehicle.t_attitude == -math.inf:
            return None
        R_i = quat_to_rot(vehicle.q_enu_flu)  # own attitude (the autopilot's EKF)
        if self.occluded is not None and self.occluded(t) and self._held is not None:
            R_pi, p = self._held  # prediction: platform attitude held, ᵖR_bᵢ from the own attitude
            self.occluded_steps += 1
        else:
            st = self.plant.state()
            R_p = quat_to_rot(st.q[3:7])
            R_rel = R_p.T @ quat_to_rot(st.quad_quat[self.index]) @ _rotvec_rot(self.rng.normal(0, self.noise_rad, 3))
            p = R_p.T @ (st.quad_pos[self.index] - st.q[0:3]) + self.rng.normal(0, self.noise_m, 3)
            R_pi = R_i @ R_rel.T  # the platform attitude as agent i sees it
            self._held = (R_pi, p)
            self._t_seen = t
        T = np.eye(4)
        T[:3, :3] = R_pi.T @ R_i
        T[:3, 3] = p
        age = t - self._t_seen
        return PoseFix(T, age, self.rate_hz if age == 0.0 else 0.0, age > self.stale_after_s)
