"""A quick rigid-body plant for closed-loop unit tests of the controllers.

It integrates the onboard model itself (``FPRModel.forward_dynamics`` plus
quaternion integration, semi-implicit Euler with sub-steps), with the
quadrotors' attitudes tracking their setpoints instantly (the thesis'
time-scale hypothesis, 3.3.3). It is *not* an independent plant (the SITL
issue provides that); it checks that the laws, the frames and the setpoint
chain close the loop.

World frame: z up. Each quadrotor's autopilot has its own local frame F_0i
with a yaw offset ``yaw0[i]`` from the world (4.2.3), so the yaw re-basing
of the setpoints (4.38) is exercised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from onboard.control import ControlInput, ControlOutput, Controller
from onboard.model import FPRModel, make_q
from onboard.model.rotations import euler_zyx_to_quat, quat_integrate, quat_to_rot, rot_to_quat, rot_z
from tests.control.zeta import RawZeta, zeta


def yaw_of(R: np.ndarray) -> float:
    return math.atan2(R[1, 0], R[0, 0])


@dataclass
class Plant:
    model: FPRModel
    q: np.ndarray
    nu: np.ndarray
    yaw0: np.ndarray  #: yaw of each autopilot's local frame in the world
    tau_ext: np.ndarray | None = None  #: external wrench (frames of 3.2)
    R_quads: np.ndarray = field(init=False)  #: actual quadrotor attitudes (world)
    thrusts: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n = self.model.n
        self.R_quads = np.stack([rot_z(self.yaw0[i]) for i in range(n)])
        self.thrusts = np.zeros(n)

    @classmethod
    def hovering(cls, model: FPRModel, theta, roll=0.0, pitch=0.0, yaw=0.0, yaw0=None) -> "Plant":
        n = model.n
        q = make_q([0.0, 0.0, 1.0], euler_zyx_to_quat(roll, pitch, yaw), theta)
        y0 = np.zeros(n) if yaw0 is None else np.asarray(yaw0, float)
        return cls(model, q, np.zeros(6 + n), y0)

    # -- what the agents measure (4.2.3) --------------------------------
    def flat_rotation(self) -> np.ndarray:
        """R_0Fp: the flat platform frame (platform yaw, z up)."""
        return rot_z(yaw_of(quat_to_rot(self.q[3:7])))

    def measurements(self) -> tuple[np.ndarray, list]:
        n = self.model.n
        Rf = self.flat_rotation()
        R_p = quat_to_rot(self.q[3:7])
        quat_p = rot_to_quat(Rf.T @ R_p)
        v = (self.model.jacobian(self.q) @ self.nu).reshape(n, 3) @ Rf  # ᶠᵖv_i = R_fᵀ v_i
        infos = [
            zeta(theta=float(self.q[7 + j]),
                v=v[j].copy(),
                quat=rot_to_quat(Rf.T @ self.R_quads[j]),
                thrust=float(self.thrusts[j]),
            )
            for j in range(n)
        ]
        return quat_p, infos

    def yaw_local(self, j: int) -> float:
        return yaw_of(rot_z(-self.yaw0[j]) @ self.R_quads[j])

    # -- actuation ------------------------------------------------------
    def apply(self, outputs: list[ControlOutput]) -> None:
        """Quadrotor j tracks outputs[j] (thrust, attitude in its local frame) instantly."""
        for j, o in enumerate(outputs):
            self.R_quads[j] = rot_z(self.yaw0[j]) @ quat_to_rot(o.quat)
            self.thrusts[j] = o.thrust

    def advance(self, dt: float, substeps: int = 4) -> None:
        h = dt / substeps
        f = (self.R_quads[:, :, 2] * self.thrusts[:, None]).reshape(-1)
        for _ in range(substeps):
            tau = self.model.actuation_wrench(self.q, f)
            if self.tau_ext is not None:
                tau = tau + self.tau_ext
            nu_dot = self.model.forward_dynamics(self.q, self.nu, tau)
            self.nu = self.nu + h * nu_dot
            q = self.q.copy()
            q[0:3] += h * self.nu[0:3]
            q[3:7] = quat_integrate(self.q[3:7], self.nu[3:6], h)
            q[7:] += h * self.nu[6:]
            self.q = q


def run_closed_loop(
    plant: Plant,
    controllers: list[Controller],
    chi_d: np.ndarray,
    duration: float,
    dt: float = 0.01,
    share: bool = True,
    t0: float = 0.0,
    on_step=None,
    **inp_kwargs,
) -> list[list[ControlOutput]]:
    """Run every agent's controller at 1/dt; ``share=False`` hides peers (NC)."""
    n = plant.model.n
    chi_dot = np.zeros_like(chi_d)
    history = []
    steps = int(round(duration / dt))
    for k in range(steps):
        t = t0 + k * dt
        quat_p, infos = plant.measurements()
        outs = []
        for c in controllers:
            agents = infos if share else [infos[j] if j == c.index else None for j in range(n)]
            outs.append(
                c.step(
                    ControlInput(
                        t=t,
                        quat_p=quat_p,
                        agents=agents,
                        chi_d=chi_d,
                        chi_d_dot=chi_dot,
                        yaw_local=plant.yaw_local(c.index),
                        **inp_kwargs,
                    )
                )
            )
        plant.apply(outs)
        if on_step is not None:
            on_step(k, t, plant, outs)
        history.append(outs)
        plant.advance(dt)
    return history
