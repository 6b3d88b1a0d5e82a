"""What the agent plugs in: a state estimator and a controller (small protocols).

The agent never computes estimation or control itself. It asks a
:class:`StateEstimator` for the own part of ζ_i (eq. 4.36) each tick and a
:class:`Controller` for the setpoint. The real ones live in
``onboard.estimation`` and ``onboard.control`` (see
:mod:`onboard.runtime.adapters`); :class:`PlaceholderEstimator` and
:class:`HoverHoldController` are clearly labelled stand-ins for tests and
bench runs that need no camera.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from onboard.messages import AgentInfo
from onboard.link.mavlink_link import VehicleState
from onboard.model import FPRModel, make_q
from onboard.model.rotations import euler_zyx_to_quat, quat_to_euler_zyx, rot_to_quat

__all__ = [
    "OwnEstimate",
    "Reference",
    "Setpoint",
    "StateEstimator",
    "Controller",
    "PlaceholderEstimator",
    "HoverHoldController",
]

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


@dataclass
class OwnEstimate:
    """This agent's reconstructed state (thesis 4.2): its share of ζ_i and health."""

    t: float
    theta: float                       # θ_i (4.18)
    v_fp: Vec3                         # ^{Fp}v_i (4.23)
    q_fp: Quat                         # ^{Fp}q_i, quadrotor attitude in F_Fp (4.36)
    q_p_fp: Quat = (1.0, 0.0, 0.0, 0.0)  # ^{Fp}q_p, platform roll/pitch (4.21)
    marker_age_s: float = 0.0          # since the last accepted marker detection
    detection_rate_hz: float = 0.0
    ekf_stale: bool = False            # beyond the EKF's staleness limit


@dataclass
class Reference:
    """χ^d and χ̇^d (4.25, length 6+n) plus interaction and scheme choices."""

    chi_d: list[float]
    chi_d_dot: list[float]
    wrench_d: tuple[float, ...] = (0.0,) * 6
    contact_force_n: float = 0.0       # desired contact force f_c^d (3.43)
    controller: str = "motion"         # "motion" | "impedance"
    comm_mode: str = "NC"              # "C" | "NC" (decided by the agent's failsafes)


@dataclass
class Setpoint:
    """What goes to PX4 (z-up: attitude FLU in the local ENU frame, w first)."""

    q_local: Quat
    thrust_n: float                    # f^d_{t,i}
    thrust_norm: float                 # u_f in 0..1 (C.1)
    f_max_n: float = 0.0               # f_max(V) used (C.2)
    comm_mode: str = "NC"
    flags: list[str] = field(default_factory=list)


class StateEstimator(Protocol):
    def update(self, t: float, vehicle: VehicleState) -> OwnEstimate | None:
        """Own estimate at ``t`` (None: not initialised yet)."""


class Controller(Protocol):
    def step(
        self,
        t: float,
        own: OwnEstimate,
        peers: Sequence[AgentInfo | None],
        ref: Reference,
        vehicle: VehicleState,
    ) -> Setpoint:
        """One control step; ``peers[j]`` is ζ_j (own entry ignored), None if stale."""


def _yaw(q: Sequence[float]) -> float:
    return float(quat_to_euler_zyx(np.asarray(q, float))[2])


class PlaceholderEstimator:
    """PLACEHOLDER (no camera): ζ_i from PX4 alone and a nominal leg angle.

    θ_i = ``theta_rad`` (fixed), ^{Fp}q_i = PX4 roll/pitch with zero yaw,
    ^{Fp}v_i = PX4 world velocity rotated by −yaw, platform level. Marker
    health is simulated: call :meth:`detection` to register a detection;
    ``marker_age_s`` grows from the last one (``always_fresh`` skips this).
    """

    label = "placeholder estimator (PX4 attitude + nominal theta, no camera)"

    def __init__(self, theta_rad: float, stale_after_s: float = 0.5, always_fresh: bool = True) -> None:
        self.theta = theta_rad
        self.stale_after_s = stale_after_s
        self.always_fresh = always_fresh
        self._t_det: float | None = None

    def detection(self, t: float) -> None:
        self._t_det = t

    def update(self, t: float, vehicle: VehicleState) -> OwnEstimate | None:
        r, p, y = (float(a) for a in quat_to_euler_zyx(np.asarray(vehicle.q_enu_flu, float)))
        c, s = math.cos(-y), math.sin(-y)
        vx, vy, vz = vehicle.v_enu
        v_fp = (c * vx - s * vy, s * vx + c * vy, vz)
        q_fp = tuple(float(x) for x in euler_zyx_to_quat(r, p, 0.0))
        if self.always_fresh:
            age = 0.0
        else:
            age = math.inf if self._t_det is None else max(0.0, t - self._t_det)
        return OwnEstimate(
            t=t, theta=self.theta, v_fp=v_fp, q_fp=q_fp,  # type: ignore[arg-type]
            marker_age_s=age, detection_rate_hz=0.0, ekf_stale=age > self.stale_after_s,
        )


class HoverHoldController:
    """PLACEHOLDER controller: the static hover thrust of this agent, level attitude.

    f = (Jᵀ)⁺ g(q) at the reference configuration (4.24 with the χ^d angles),
    from :meth:`FPRModel.gravity`; the own thrust vector gives f^d_{t,i} and a
    tilt, yaw is kept at PX4's current yaw. It ignores velocity references
    (no feedback): good enough to exercise the runtime, not to fly.
    """

    label = "placeholder controller (static hover thrust from FPRModel.gravity, no feedback)"

    def __init__(self, model: FPRModel, index: int, a_f: float, b_f: float, f_max_min: float = 5.0) -> None:
        self.model = model
        self.index = index
        self.a_f, self.b_f = a_f, b_f
        self.f_max_min = f_max_min
        self._cache: dict[tuple[float, ...], np.ndarray] = {}

    def _hover_forces(self, roll: float, pitch: float, theta: Sequence[float]) -> np.ndarray:
        key = (round(roll, 3), round(pitch, 3), *(round(t, 3) for t in theta))
        f = self._cache.get(key)
        if f is None:
            q = make_q([0.0, 0.0, 0.0], euler_zyx_to_quat(roll, pitch, 0.0), list(theta))
            J = self.model.jacobian(q)
            g = self.model.gravity(q)
            f = np.linalg.lstsq(J.T, g, rcond=None)[0]  # Jᵀ f = g (2.28 at rest)
            if len(self._cache) > 256:
                self._cache.clear()
            self._cache[key] = f
        return f

    def step(self, t, own, peers, ref, vehicle) -> Setpoint:
        n = self.model.params.n
        chi = ref.chi_d
        pitch, roll = chi[4], chi[5]
        theta = chi[6 : 6 + n] if len(chi) >= 6 + n else [own.theta] * n
        f = self._hover_forces(roll, pitch, theta)[3 * self.index : 3 * self.index + 3]
        thrust = float(np.linalg.norm(f))
        z = f / thrust if thrust > 1e-9 else np.array([0.0, 0.0, 1.0])
        yaw = _yaw(vehicle.q_enu_flu)
        # attitude whose body z is the thrust direction, with PX4's current yaw
        cy, sy = math.cos(yaw), math.sin(yaw)
        xc = np.array([cy, sy, 0.0])
        y_b = np.cross(z, xc)
        y_b /= np.linalg.norm(y_b)
        x_b = np.cross(y_b, z)
        R = np.column_stack([x_b, y_b, z])
        q = tuple(float(c) for c in rot_to_quat(R))
        f_max = max(self.f_max_min, self.a_f * vehicle.battery_v + self.b_f) if vehicle.battery_v > 0 else self.model.params.thrust_max
        return Setpoint(q_local=q, thrust_n=thrust, thrust_norm=min(1.0, thrust / f_max), f_max_n=f_max,  # type: ignore[arg-type]
                        comm_mode=ref.comm_mode, flags=["placeholder"])
