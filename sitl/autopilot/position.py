"""PX4-like position and velocity control for the AUTO modes (Hold, Takeoff, Land, Return).

Follows ``src/modules/mc_pos_control/PositionControl/PositionControl.cpp``:
a P position loop (``MPC_XY_P``, ``MPC_Z_P``) gives a velocity setpoint,
limited per axis, and a PID velocity loop (``MPC_XY_VEL_*_ACC``,
``MPC_Z_VEL_*_ACC``) gives an acceleration; the thrust vector is
``(a_sp + g ẑ) · hover / g`` (``ControlMath::accelerationToThrust``), tilt
limited to ``MPC_TILTMAX_AIR``, collective clipped to ``[MPC_THR_MIN,
MPC_THR_MAX]``. The vertical integrator carries the hover-thrust error
(what PX4's hover-thrust estimator learns). Frames are the thesis' (ENU).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from onboard.model.rotations import rot_to_quat

Array = NDArray[np.float64]

__all__ = ["PositionGains", "PositionController", "attitude_from_thrust"]

G = 9.80665


@dataclass(frozen=True)
class PositionGains:
    xy_p: float = 0.95  #: MPC_XY_P
    z_p: float = 1.0  #: MPC_Z_P
    xy_vel_p: float = 1.8  #: MPC_XY_VEL_P_ACC
    xy_vel_i: float = 0.4  #: MPC_XY_VEL_I_ACC
    xy_vel_d: float = 0.2  #: MPC_XY_VEL_D_ACC
    z_vel_p: float = 4.0  #: MPC_Z_VEL_P_ACC
    z_vel_i: float = 2.0  #: MPC_Z_VEL_I_ACC
    xy_vel_max: float = 5.0  #: MPC_XY_CRUISE (auto modes)
    z_vel_max_up: float = 3.0  #: MPC_Z_VEL_MAX_UP
    z_vel_max_dn: float = 1.5  #: MPC_Z_VEL_MAX_DN
    tilt_max_deg: float = 45.0  #: MPC_TILTMAX_AIR
    thr_min: float = 0.12  #: MPC_THR_MIN
    thr_max: float = 1.0  #: MPC_THR_MAX


def attitude_from_thrust(f: Array, yaw: float) -> Array:
    """Quaternion (FLU → ENU, w first) with body z along ``f`` and heading ``yaw``
    (``ControlMath::bodyzToAttitude``)."""
    z = f / max(1e-9, float(np.linalg.norm(f)))
    y_c = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    x = np.cross(y_c, z)
    nx = float(np.linalg.norm(x))
    x = x / nx if nx > 1e-9 else np.array([math.cos(yaw), math.sin(yaw), 0.0])
    y = np.cross(z, x)
    return rot_to_quat(np.column_stack([x, y, z]))


@dataclass
class PositionController:
    """Position (optional per axis) + velocity setpoints → attitude and collective thrust."""

    gains: PositionGains = field(default_factory=PositionGains)
    hover_thrust: float = 0.5
    integral: Array = field(default_factory=lambda: np.zeros(3))
    _prev_v: Array | None = None

    def effective_hover(self) -> float:
        """Hover thrust including what the vertical integrator learned (the hover-thrust estimate)."""
        return min(0.95, max(0.05, self.hover_thrust * (G + float(self.integral[2])) / G))

    def reset(self, hover_thrust: float | None = None) -> None:
        """Clear the integrators, keeping what the vertical one learned as hover thrust."""
        self.hover_thrust = self.effective_hover() if hover_thrust is None else hover_thrust
        self.integral = np.zeros(3)
        self._prev_v = None

    def update(self, pos: Array, vel: Array, dt: float, *, pos_sp: Array | None, vel_ff: Array,
               vz_limits: tuple[float, float] | None = None) -> tuple[float, Array]:
        """Collective thrust 0..1 and the body-z direction (unit, ENU) for the setpoints.

        ``pos_sp`` entries may be NaN (that axis is velocity-controlled by ``vel_ff``).
        ``vz_limits`` = (max down, max up) [m/s, both > 0].
        """
        g = self.gains
        v_sp = np.array(vel_ff, float)
        if pos_sp is not None:
            e = np.asarray(pos_sp, float) - pos
            kp = np.array([g.xy_p, g.xy_p, g.z_p])
            ok = np.isfinite(e)
            v_sp = np.where(ok, v_sp + kp * np.where(ok, e, 0.0), v_sp)
        vh = math.hypot(v_sp[0], v_sp[1])
        if vh > g.xy_vel_max:
            v_sp[0:2] *= g.xy_vel_max / vh
        dn, up = vz_limits or (g.z_vel_max_dn, g.z_vel_max_up)
        v_sp[2] = min(up, max(-dn, v_sp[2]))
        ev = v_sp - vel
        dv = np.zeros(3) if self._prev_v is None else (vel - self._prev_v) / max(dt, 1e-6)
        self._prev_v = vel.copy()
        kp = np.array([g.xy_vel_p, g.xy_vel_p, g.z_vel_p])
        kd = np.array([g.xy_vel_d, g.xy_vel_d, 0.0])
        ki = np.array([g.xy_vel_i, g.xy_vel_i, g.z_vel_i])
        acc = kp * ev - kd * dv + self.integral
        f = (acc + np.array([0.0, 0.0, G])) * (self.hover_thrust / G)
        if f[2] < 1e-3:
            f[2] = 1e-3
        tilt_max = math.radians(g.tilt_max_deg)
        fh = math.hypot(f[0], f[1])
        if fh > f[2] * math.tan(tilt_max):
            f[0:2] *= f[2] * math.tan(tilt_max) / fh
        thrust = float(np.linalg.norm(f))
        sat = thrust > g.thr_max or thrust < g.thr_min
        thrust = min(g.thr_max, max(g.thr_min, thrust))
        if not sat:  # anti-windup: no integration while the collective saturates
            self.integral = self.integral + ki * ev * dt
            self.integral[0:2] = np.clip(self.integral[0:2], -3.0, 3.0)
            self.integral[2] = min(G, max(-G, self.integral[2]))
        return thrust, f / max(1e-9, float(np.linalg.norm(f)))
