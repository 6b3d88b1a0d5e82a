"""A centralized ground-truth controller for simulator checks (not the
thesis' decentralized controllers, which live in ``onboard/control``).

Computed-torque PID on the FPR coordinates with the onboard model:
``τ = M(q)(K_P e − K_D (ν − ν^d) + K_I ∫e) + c(q, ν)``, then thrusts ``f = J^{-T} τ`` (2.28; least squares for n > 3),
thrust magnitude and attitude per (3.36)–(3.38), and the normalised
collective ``u_f = f_t / f_max`` with f_max from a battery law (C.1–C.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.control.allocation import distribute
from onboard.control.setpoints import attitude_from_thrust
from onboard.model import FPRModel
from onboard.model.rotations import quat_conj, quat_mul, rot_to_quat

Array = NDArray[np.float64]

__all__ = ["TruthController", "ThrustAttitude", "thrust_attitude_setpoint", "flat_target"]


@dataclass(frozen=True)
class ThrustAttitude:
    thrust_n: float
    quat: Array  #: FLU → ENU


def thrust_attitude_setpoint(f: Array, leg_dir: Array, beta: float) -> ThrustAttitude:
    """(3.36)–(3.38): magnitude, z along f, x by the leg/β rule — the agent's own
    :func:`onboard.control.setpoints.attitude_from_thrust`."""
    ft, R = attitude_from_thrust(f, leg_dir, beta)
    return ThrustAttitude(ft, rot_to_quat(R))


@dataclass
class TruthController:
    model: FPRModel
    kp: Array = field(default_factory=lambda: np.array([9.0, 9, 16, 9, 9, 9]))
    kd: Array = field(default_factory=lambda: np.array([6.0, 6, 8, 6, 6, 6]))
    ki_pos: float = 2.0
    ki_orient: float = 1.0  #: Table 4.1 centralized o_xy
    kp_theta: float = 9.0
    kd_theta: float = 6.0
    ki_theta: float = 5.0
    _int: Array | None = None

    def wrench(self, q: Array, nu: Array, q_d: Array, dt: float, nu_d: Array | None = None) -> Array:
        """Generalised actuation wrench τ (6 + n)."""
        n = self.model.n
        nu_d = np.zeros(6 + n) if nu_d is None else nu_d
        e = np.zeros(6 + n)
        e[0:3] = q_d[0:3] - q[0:3]
        qe = quat_mul(quat_conj(q[3:7]), q_d[3:7])  # body-frame error
        e[3:6] = 2.0 * math.copysign(1.0, qe[0] if qe[0] != 0 else 1.0) * qe[1:4]
        e[6:] = q_d[7:] - q[7:]
        if self._int is None:
            self._int = np.zeros(6 + n)
        self._int = np.clip(self._int + e * dt, -0.5, 0.5)
        kp = np.r_[self.kp, np.full(n, self.kp_theta)]
        kd = np.r_[self.kd, np.full(n, self.kd_theta)]
        ki = np.r_[np.full(3, self.ki_pos), np.full(3, self.ki_orient), np.full(n, self.ki_theta)]
        a = kp * e - kd * (nu - nu_d) + ki * self._int
        terms = self.model.evaluate(q, nu)
        return terms.M @ a + terms.c

    def thrusts(self, q: Array, tau: Array) -> Array:
        """``f = J^{-T} τ`` as (n, 3) world vectors (2.28)."""
        f, _singular = distribute(self.model.jacobian(q), tau)  # [Jᵀ]† τ, the agents' own (3.32)
        return f.reshape(self.model.n, 3)

    def setpoints(self, q: Array, nu: Array, q_d: Array, dt: float) -> list[ThrustAttitude]:
        f = self.thrusts(q, self.wrench(q, nu, q_d, dt))
        fr = self.model.frames(q)
        R_p = fr.R_p
        out = []
        for i in range(self.model.n):
            leg = R_p @ fr.l_dir[i]
            out.append(thrust_attitude_setpoint(f[i], leg, self.model.params.beta))
        return out


def flat_target(model: FPRModel, z: float, theta_deg: float, xy: ArrayLike = (0.0, 0.0), yaw: float = 0.0) -> Array:
    """q^d for a level platform at height ``z`` with all legs at ``theta_deg``."""
    x, y = xy
    return np.r_[x, y, z, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2), np.full(model.n, math.radians(theta_deg))]

