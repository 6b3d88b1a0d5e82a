"""The agent's control laws behind :class:`~onboard.runtime.ports.ControlLaw`.

* :class:`DecentralizedControl` — :class:`onboard.control.Controller`: the
  decentralized C/NC PID or impedance law (thesis 4.27–4.38), setpoints with
  battery-compensated normalisation (C.1–C.2);
* :class:`HoverHoldControl` — the clearly labelled placeholder (static hover
  share, no feedback), to exercise the runtime without the real controller.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import msgspec
import numpy as np

from onboard.control import Controller
from onboard.control.config import BatteryThrust, ControlGains
from onboard.control.interface import ControlInput, Mode
from onboard.messages import AgentInfo
from onboard.model import FPRModel, make_q
from onboard.model.params import RobotParams
from onboard.model.rotations import euler_zyx_to_quat, rot_to_quat, yaw_f
from onboard.runtime.types import Estimate, Reference, Setpoint, VehicleState

__all__ = ["DecentralizedControl", "HoverHoldControl", "SETPOINT_FLAGS"]

#: ControlOutput flags reported with a setpoint
SETPOINT_FLAGS = ("saturated", "u_f_clipped", "battery_clamped", "reference_saturated", "singular")


def _battery(vehicle: VehicleState) -> float | None:
    v = vehicle.battery_v
    return v if v > 0 and math.isfinite(v) else None


class DecentralizedControl:
    """The decentralized C/NC/impedance controller of agent ``index``.

    ``last`` keeps the last :class:`onboard.control.ControlOutput` (observer
    estimate, flags, state used) for telemetry and simulation records.
    """

    label = "onboard.control.Controller"

    def __init__(self, params: RobotParams, gains: ControlGains, index: int, battery: BatteryThrust | None,
                 backend: str | None = None) -> None:
        self.n = params.n
        self.index = index
        self.ctrl = Controller(params, gains, index, battery, backend)
        self.last = None
        self._thrust = 0.0  # the own last command: ζ_i's f_t,i (4.36, 4.37)

    def backup(self) -> "DecentralizedControl":
        """A second, independent instance of this law for the agent's fallback
        (:class:`onboard.runtime.core.AgentCore`): its own state (integral, observer)
        and the reference numpy model instead of Pinocchio (docs/failsafes.md)."""
        c = self.ctrl
        return DecentralizedControl(c.params, c.gains, self.index, c.battery, backend="numpy")

    def reset(self) -> None:
        self.ctrl.reset()
        self._thrust = 0.0

    def step(
        self, t: float, own: Estimate, peers: Sequence[AgentInfo | None], ref: Reference, vehicle: VehicleState
    ) -> Setpoint:
        me = msgspec.structs.replace(own.zeta, thrust_n=self._thrust)
        agents = [me if j == self.index else (peers[j] if j < len(peers) else None) for j in range(self.n)]
        wrench = None
        if any(ref.wrench_d):
            wrench = np.concatenate([np.asarray(ref.wrench_d, float), np.zeros(self.n)])
        roll_p, pitch_p = own.zeta.platform_rp_rad
        out = self.ctrl.step(
            ControlInput(
                t=t,
                quat_p=euler_zyx_to_quat(roll_p, pitch_p, 0.0),  # ᶠᵖR_p = Ry(ϑ_p) Rx(φ_p) (4.21)
                agents=agents,
                chi_d=np.asarray(ref.chi_d, float),
                chi_d_dot=np.asarray(ref.chi_d_dot, float),
                yaw_local=yaw_f(vehicle.q_enu_flu),
                battery_v=_battery(vehicle),
                wrench_d=wrench,
                contact_force=float(ref.contact_force_n),
                mode=Mode(ref.comm_mode),
                law=ref.law,
            )
        )
        self.last = out
        self._thrust = max(0.0, float(out.thrust))
        return Setpoint(
            q_local=tuple(float(c) for c in out.quat),  # type: ignore[arg-type]
            thrust_n=float(out.thrust),
            thrust_norm=float(out.u_f),
            f_max_n=float(out.f_max),
            comm_mode=out.mode.value,
            flags=[name for name in SETPOINT_FLAGS if getattr(out, name)],
        )


class HoverHoldControl:
    """PLACEHOLDER controller: the static hover thrust of this agent, level attitude.

    f = (Jᵀ)⁺ g(q) at the reference configuration (4.24 with the χ^d angles),
    from :meth:`FPRModel.gravity`; the own thrust vector (in F_Fp, turned into
    the autopilot's frame by the yaw re-basing of 4.38) gives f^d_{t,i} and a
    tilt, yaw is kept at the autopilot's current yaw. It ignores velocity
    references (no feedback): a stand-in to exercise the runtime, not a way to
    fly (nor a fallback: docs/failsafes.md measured it worse than none).
    """

    label = "placeholder controller (static hover thrust from FPRModel.gravity, no feedback)"

    def __init__(self, model: FPRModel, index: int, a_f: float, b_f: float, f_max_min: float = 5.0) -> None:
        self.model = model
        self.index = index
        self.a_f, self.b_f = a_f, b_f
        self.f_max_min = f_max_min
        self._cache: dict[tuple[float, ...], np.ndarray] = {}

    def reset(self) -> None:
        """Nothing to forget (no integrator)."""

    def _hover_forces(self, roll: float, pitch: float, theta: Sequence[float]) -> np.ndarray:
        key = (round(roll, 3), round(pitch, 3), *(round(t, 3) for t in theta))
        f = self._cache.get(key)
        if f is None:
            q = make_q([0.0, 0.0, 0.0], euler_zyx_to_quat(roll, pitch, 0.0), list(theta))
            f = self.model.hover_forces(q).ravel()
            if len(self._cache) > 256:
                self._cache.clear()
            self._cache[key] = f
        return f

    def step(self, t, own, peers, ref, vehicle) -> Setpoint:  # noqa: ANN001 - ControlLaw
        n = self.model.params.n
        chi = ref.chi_d
        pitch, roll = chi[4], chi[5]
        theta = chi[6 : 6 + n] if len(chi) >= 6 + n else [own.zeta.theta_rad] * n
        f_fp = self._hover_forces(roll, pitch, theta)[3 * self.index : 3 * self.index + 3]  # in F_Fp
        yaw = yaw_f(vehicle.q_enu_flu)
        # F_Fp -> the autopilot's local frame: the yaw difference of the own attitude in both (4.38)
        d = yaw - yaw_f(own.zeta.q_fp)
        c, s_ = math.cos(d), math.sin(d)
        f = np.array([c * f_fp[0] - s_ * f_fp[1], s_ * f_fp[0] + c * f_fp[1], f_fp[2]])
        thrust = float(np.linalg.norm(f))
        z = f / thrust if thrust > 1e-9 else np.array([0.0, 0.0, 1.0])
        # attitude whose body z is the thrust direction, with the autopilot's current yaw
        xc = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        y_b = np.cross(z, xc)
        y_b /= np.linalg.norm(y_b)
        x_b = np.cross(y_b, z)
        q = tuple(float(c) for c in rot_to_quat(np.column_stack([x_b, y_b, z])))
        v = _battery(vehicle)
        f_max = max(self.f_max_min, self.a_f * v + self.b_f) if v is not None else self.model.params.thrust_max
        return Setpoint(q_local=q, thrust_n=thrust, thrust_norm=min(1.0, thrust / f_max), f_max_n=f_max,  # type: ignore[arg-type]
                        comm_mode=ref.comm_mode, flags=["placeholder"])
