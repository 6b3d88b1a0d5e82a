"""Adapters from the agent's small protocols to the real pure packages.

:class:`ControlAdapter` wraps :class:`onboard.control.Controller` (thesis
4.27–4.38, C.1–C.2) as a :class:`onboard.runtime.interfaces.Controller`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from onboard.messages import AgentInfo
from onboard.control import Controller as PureController
from onboard.control.config import BatteryThrust, ControlGains, Law
from onboard.control.interface import AgentInfo as Zeta
from onboard.control.interface import ControlInput, Mode
from onboard.link.mavlink_link import VehicleState
from onboard.model.params import RobotParams
from onboard.model.rotations import quat_to_euler_zyx
from onboard.runtime.interfaces import OwnEstimate, Reference, Setpoint

__all__ = ["ControlAdapter"]

_LAW = {"motion": Law.PID, "impedance": Law.IMPEDANCE}


class ControlAdapter:
    """The decentralized C/NC/impedance controller behind the agent's protocol."""

    label = "onboard.control.Controller"

    def __init__(self, params: RobotParams, gains: ControlGains, index: int, battery: BatteryThrust | None) -> None:
        self.n = params.n
        self.index = index
        self.ctrl = PureController(params, gains, index, battery)
        self._last_thrust: float | None = None

    def reset(self) -> None:
        """Forget integrators and observer state (called when OFFBOARD starts)."""
        self.ctrl.reset()
        self._last_thrust = None

    def step(
        self,
        t: float,
        own: OwnEstimate,
        peers: Sequence[AgentInfo | None],
        ref: Reference,
        vehicle: VehicleState,
    ) -> Setpoint:
        agents: list[Zeta | None] = []
        for j in range(self.n):
            if j == self.index:
                agents.append(Zeta(own.theta, np.asarray(own.v_fp, float), np.asarray(own.q_fp, float), self._last_thrust))
            else:
                z = peers[j] if j < len(peers) else None
                agents.append(
                    None if z is None else Zeta(z.theta_rad, np.asarray(z.v_fp_mps, float), np.asarray(z.q_fp, float), z.thrust_n)
                )
        wrench = None
        if any(ref.wrench_d):
            wrench = np.concatenate([np.asarray(ref.wrench_d, float), np.zeros(self.n)])
        yaw = float(quat_to_euler_zyx(np.asarray(vehicle.q_enu_flu, float))[2])
        out = self.ctrl.step(
            ControlInput(
                t=t,
                quat_p=np.asarray(own.q_p_fp, float),
                agents=agents,
                chi_d=np.asarray(ref.chi_d, float),
                chi_d_dot=np.asarray(ref.chi_d_dot, float),
                yaw_local=yaw,
                battery_v=vehicle.battery_v if vehicle.battery_v > 0 and math.isfinite(vehicle.battery_v) else None,
                wrench_d=wrench,
                contact_force=float(ref.contact_force_n),
                mode=Mode(ref.comm_mode),
                law=_LAW.get(ref.controller),
            )
        )
        self._last_thrust = float(out.thrust)
        flags = [name for name in ("saturated", "u_f_clipped", "battery_clamped", "reference_saturated", "singular") if getattr(out, name)]
        return Setpoint(
            q_local=tuple(float(c) for c in out.quat),  # type: ignore[arg-type]
            thrust_n=float(out.thrust),
            thrust_norm=float(out.u_f),
            f_max_n=float(out.f_max),
            comm_mode=out.mode.value,
            flags=flags,
        )


class EstimationAdapter:
    """The onboard estimation pipeline (ArUco + EKF + reconstruction, thesis 4.2)
    behind the agent's :class:`~onboard.runtime.interfaces.StateEstimator` protocol.

    Each tick: EKF prediction with PX4's gyro (4.10–4.13), every camera frame
    waiting is detected and corrects the EKF, then θ_i, ^{Fp}v_i, ^{Fp}q_i and
    the platform roll/pitch are reconstructed (4.17–4.23) from PX4's roll/pitch
    and body velocity. ``camera`` is any :class:`onboard.estimation.camera.CameraSource`
    (V4L2, picamera2, or the simulator's queue); frames are read without waiting.
    """

    label = "onboard.estimation.AgentEstimator"

    def __init__(self, params: RobotParams, index: int, cfg, camera, max_frames_per_tick: int = 4) -> None:
        from onboard.estimation.pipeline import AgentEstimator

        self.est = AgentEstimator(params, index, cfg)
        self.camera = camera
        self.max_frames = max_frames_per_tick
        self._detections: list[float] = []
        self.results: dict[str, int] = {}

    def update(self, t: float, vehicle: VehicleState) -> OwnEstimate | None:
        from onboard.model.rotations import rot_to_quat

        gyro = vehicle.gyro_flu if vehicle.t_imu > -math.inf else vehicle.omega_flu
        self.est.on_gyro(t, gyro)
        if self.camera is not None:
            for _ in range(self.max_frames):
                frame = self.camera.read()
                if frame is None:
                    break
                res = self.est.on_frame(frame)
                self.results[res] = self.results.get(res, 0) + 1
                if res in ("accepted", "initialized", "reinitialized"):
                    self._detections.append(t)
        self._detections = [d for d in self._detections if t - d <= 1.0]
        roll, pitch, _ = (float(a) for a in quat_to_euler_zyx(np.asarray(vehicle.q_enu_flu, float)))
        st = self.est.agent_state(t, roll, pitch, vehicle.v_body_flu)
        if st is None:
            return None
        out = self.est.output(t)
        age = t - out.last_accept_s if math.isfinite(out.last_accept_s) else math.inf
        return OwnEstimate(
            t=t,
            theta=float(st.theta_rad),
            v_fp=tuple(float(c) for c in st.v_fp_mps),  # type: ignore[arg-type]
            q_fp=tuple(float(c) for c in st.zeta.q_fp),  # type: ignore[arg-type]
            q_p_fp=tuple(float(c) for c in rot_to_quat(st.R_fp_p)),  # type: ignore[arg-type]
            marker_age_s=max(0.0, age),
            detection_rate_hz=float(len(self._detections)),
            ekf_stale=bool(out.stale),
        )
