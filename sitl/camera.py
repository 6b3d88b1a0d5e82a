"""Synthetic onboard cameras: frames of the platform's ArUco marker rendered
from the true poses with each agent's intrinsics and extrinsics.

``ᶜT_M = (T_bᵢ ᵇT_C)⁻¹ T_p ᵖT_M`` (thesis 4.2.1, Appendix D) from the plant's
ground truth, drawn by :func:`onboard.estimation.render.render_marker` with
sensor noise, motion blur (image-plane speed of the body rotation × exposure),
lighting changes (slowly varying gain), random dropouts and configured
occlusion windows, then delivered after a latency to each agent's
camera-source interface (:class:`onboard.estimation.camera.QueueCamera`,
``push(image, stamp_s)``), stamped with the capture time.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from onboard.estimation.camera import QueueCamera
from onboard.estimation.config import CameraConfig, MarkerConfig
from onboard.estimation.render import Effects, render_marker
from onboard.model.rotations import quat_to_rot
from sitl.config import CameraSimConfig
from sitl.lockstep import Simulation
from sitl.plant.plant import Plant

Array = NDArray[np.float64]

__all__ = ["SimCamera", "attach_cameras", "pose_matrix"]


def pose_matrix(p: Array, quat: Array) -> Array:
    T = np.eye(4)
    T[:3, :3] = quat_to_rot(quat)
    T[:3, 3] = p
    return T


class SimCamera:
    """The camera of agent ``index``, fed from ``plant`` ground truth."""

    def __init__(
        self,
        index: int,
        plant: Plant,
        camera: CameraConfig,
        marker: MarkerConfig,
        cfg: CameraSimConfig,
        sink: QueueCamera | None = None,
        occluded: Callable[[int, float], bool] | None = None,
    ) -> None:
        self.index, self.plant, self.camera, self.marker, self.cfg = index, plant, camera, marker, cfg
        self.occluded_fn = occluded
        self.sink = sink or QueueCamera(maxlen=4, latest_only=True, name=f"sim-camera-{index}")
        self.rng = np.random.default_rng(cfg.seed * 7919 + index)
        self._body_T_cam = camera.body_T_camera.matrix()
        self._cam_T_body = np.linalg.inv(self._body_T_cam)
        self._platform_T_marker = marker.platform_T_marker.matrix()
        self._gain_err = 0.0
        self._pending: deque[tuple[float, np.ndarray]] = deque()
        self.captured = 0
        self.dropped = 0
        self.occluded = 0

    def T_cam_marker(self) -> Array:
        """True ``ᶜT_M`` now."""
        st = self.plant.state()
        T_p = pose_matrix(st.q[0:3], st.q[3:7])
        T_b = pose_matrix(st.quad_pos[self.index], st.quad_quat[self.index])
        return self._cam_T_body @ np.linalg.inv(T_b) @ T_p @ self._platform_T_marker

    def _occluded(self, t: float) -> bool:
        if self.occluded_fn is not None and self.occluded_fn(self.index, t):
            return True
        return any(
            w.start_s <= t < w.end_s and (not w.agents or self.index in w.agents) for w in self.cfg.occlusions
        )

    def capture(self) -> np.ndarray | None:
        """Render one frame now (queued for delivery after the latency); ``None`` if lost."""
        c = self.cfg
        t = self.plant.time_s
        dt = 1.0 / c.rate_hz
        a = math.exp(-dt / c.lighting_time_s)
        self._gain_err = a * self._gain_err + math.sqrt(1 - a * a) * c.lighting_gain_std * float(self.rng.standard_normal())
        if self.rng.random() < c.dropout_prob:
            self.dropped += 1
            return None
        omega = self.plant.hil_state(self.index).omega_rad_s
        blur = float(np.linalg.norm(omega)) * self.camera.fx_px * c.exposure_s
        eff = Effects(
            noise_std=c.noise_std,
            blur_px=blur if blur >= 1.0 else 0.0,
            gain=max(0.2, 1.0 + self._gain_err),
        )
        T = None if self._occluded(t) else self.T_cam_marker()
        if T is None:
            self.occluded += 1
        img = render_marker(self.camera, self.marker, T, self.rng, eff)
        self.captured += 1
        self._pending.append((t, img))
        return img

    def deliver(self) -> None:
        """Push every frame whose latency has elapsed (stamped with its capture time)."""
        now = self.plant.time_s
        while self._pending and self._pending[0][0] + self.cfg.latency_s <= now + 1e-9:
            stamp, img = self._pending.popleft()
            self.sink.push(img, stamp)


def attach_cameras(
    sim: Simulation, cameras: list[CameraConfig], marker: MarkerConfig, cfg: CameraSimConfig,
    sinks: list[QueueCamera] | None = None,
    occluded: Callable[[int, float], bool] | None = None,
) -> list[SimCamera]:
    """One :class:`SimCamera` per agent, captured at ``cfg.rate_hz`` and delivered every autopilot step.

    ``occluded(i, t)``: the marker is hidden from agent i at simulator time t
    (beside ``cfg.occlusions``' fixed windows)."""
    if len(cameras) != sim.plant.n:
        raise ValueError(f"{len(cameras)} camera configs for {sim.plant.n} agents")
    cams = [
        SimCamera(i, sim.plant, cameras[i], marker, cfg, None if sinks is None else sinks[i], occluded)
        for i in range(sim.plant.n)
    ]

    def shoot(_: Simulation) -> None:
        for cam in cams:
            cam.capture()

    def deliver(_: Simulation) -> None:
        for cam in cams:
            cam.deliver()

    sim.every(1.0 / cfg.rate_hz, shoot)
    sim.every(sim.steps_per_autopilot * sim.plant.dt, deliver)
    return cams
