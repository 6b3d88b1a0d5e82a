"""PD position hold for the calibration flight (thesis App. C, after [Kamel, 2017]).

No integral term on purpose: an integrator would hide the battery's effect on
thrust, which is exactly what the calibration measures.  Pure function: state
and time in, setpoint out (thrust normalised by a *nominal* f_max, eq. C.1,
and the attitude whose body z axis points along the desired force).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onboard.model.rotations import rot_to_quat

__all__ = ["PDGains", "HoverSetpoint", "pd_hover_setpoint"]

G = 9.81


@dataclass(frozen=True)
class PDGains:
    kp_xy: float = 2.0       # 1/s^2
    kd_xy: float = 2.5       # 1/s
    kp_z: float = 4.0
    kd_z: float = 3.5
    tilt_max_deg: float = 20.0


@dataclass(frozen=True)
class HoverSetpoint:
    u_f: float               # normalised collective thrust, 0..1 (eq. C.1)
    quat: np.ndarray         # desired attitude, body z-up in world z-up, w first
    thrust_n: float          # desired thrust magnitude f_t^d [N]


def pd_hover_setpoint(p: np.ndarray, v: np.ndarray, p_ref: np.ndarray, yaw_ref: float,
                      mass: float, f_max_nominal: float, gains: PDGains = PDGains(),
                      body_z: np.ndarray | None = None, g: float = G) -> HoverSetpoint:
    """Desired force F = m (a_des − g_vec), a_des = Kp (p_ref − p) − Kd v (world z-up).

    The thrust is F projected on the current body z axis (``body_z``, world
    frame; F's own direction if not given), as in geometric controllers; the
    desired attitude has its z axis along F (tilt clipped to ``tilt_max_deg``)
    and the yaw ``yaw_ref``.
    """
    p, v, p_ref = (np.asarray(a, dtype=float) for a in (p, v, p_ref))
    e, ed = p_ref - p, -v
    a_des = np.array([gains.kp_xy * e[0] + gains.kd_xy * ed[0],
                      gains.kp_xy * e[1] + gains.kd_xy * ed[1],
                      gains.kp_z * e[2] + gains.kd_z * ed[2]])
    F = mass * (a_des + np.array([0.0, 0.0, g]))
    F[2] = max(F[2], 0.1 * mass * g)
    # tilt limit: shrink the horizontal part
    tmax = np.tan(np.radians(gains.tilt_max_deg))
    h = np.hypot(F[0], F[1])
    if h > tmax * F[2]:
        F[:2] *= tmax * F[2] / h
    zb = F / np.linalg.norm(F)
    thrust = float(F @ (zb if body_z is None else np.asarray(body_z, dtype=float)))
    thrust = max(thrust, 0.0)
    # attitude: z axis zb, x axis as close as possible to the yaw heading
    xc = np.array([np.cos(yaw_ref), np.sin(yaw_ref), 0.0])
    yb = np.cross(zb, xc)
    yb /= np.linalg.norm(yb)
    xb = np.cross(yb, zb)
    quat = rot_to_quat(np.column_stack([xb, yb, zb]))
    u = float(np.clip(thrust / f_max_nominal, 0.0, 1.0))   # eq. (C.1)
    return HoverSetpoint(u, quat, thrust)

