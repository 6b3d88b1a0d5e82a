"""Adapters from the agent's small protocols to the real pure packages.

:class:`ControlAdapter` wraps :class:`onboard.control.Controller` (thesis
4.27–4.38, C.1–C.2) as a :class:`onboard.runtime.interfaces.Controller`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from onboard.bus.messages import AgentInfo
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
