"""The FPR plant: MuJoCo physics, rotors with motor lag, batteries, IMU.

``Plant`` steps the physics at ``physics.timestep`` (1 kHz by default) and
offers each quadrotor's samples and actuator inputs through the types of
:mod:`sitl.simapi`. Ground truth in FPR coordinates (q, ν of thesis 2.2) is
available for scenario criteria and for the centralized test controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.model.params import RobotParams
from onboard.model.rotations import quat_to_rot, rot_to_quat
from sitl.config import SitlConfig
from sitl.plant.battery import Battery
from sitl.plant.mjcf import build_mjcf, leg_base_rotation, QUAD_BOX_HALF
from sitl.simapi import HilActuatorControls, HilBattery, HilSensor, HilState

Array = NDArray[np.float64]

__all__ = ["Plant", "PlantState", "quad_yaw_attitude", "EARTH_FIELD_ENU_GAUSS"]

#: Earth magnetic field in ENU at a mid-latitude lab (east, north, up) [gauss].
EARTH_FIELD_ENU_GAUSS = np.array([0.0, 0.21, -0.42])


@dataclass(frozen=True)
class PlantState:
    """Ground truth of the FPR in thesis coordinates (2.2)."""

    time_s: float
    q: Array  #: [p_p, q_p (w first), θ]
    nu: Array  #: [v_p (world), ω_p (platform body), θ̇]
    quad_pos: Array  #: (n, 3) quadrotor CoM positions
    quad_quat: Array  #: (n, 4) quadrotor attitudes (FLU → ENU)


def quad_yaw_attitude(z_axis: ArrayLike, leg_dir: ArrayLike, beta: float) -> Array:
    """Attitude with body z along ``z_axis`` and the yaw rule of (3.37)–(3.38)."""
    z = np.asarray(z_axis, float)
    z = z / np.linalg.norm(z)
    xp = np.cross(np.asarray(leg_dir, float), z)
    xp = xp / np.linalg.norm(xp)
    a = beta - math.pi / 2
    x = xp * math.cos(a) + np.cross(z, xp) * math.sin(a) + z * (z @ xp) * (1 - math.cos(a))  # Rodrigues
    return rot_to_quat(np.column_stack([x, np.cross(z, x), z]))


class Plant:
    """MuJoCo model of the FPR generated from the robot parameters."""

    def __init__(self, params: RobotParams, cfg: SitlConfig | None = None, *, seed: int | None = None) -> None:
        self.params = params
        self.cfg = cfg or SitlConfig()
        n = params.n
        self.n = n
        xml = build_mjcf(params, self.cfg.physics, self.cfg.rotors, board=self.cfg.world.board)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep
        m = self.model
        self._hinge_q = np.array([m.jnt_qposadr[m.joint(f"hinge{i}").id] for i in range(n)])
        self._hinge_v = np.array([m.jnt_dofadr[m.joint(f"hinge{i}").id] for i in range(n)])
        self._ball_q = np.array([m.jnt_qposadr[m.joint(f"ball{i}").id] for i in range(n)])
        self._ball_v = np.array([m.jnt_dofadr[m.joint(f"ball{i}").id] for i in range(n)])
        self._quad_body = np.array([m.body(f"quad{i}").id for i in range(n)])
        self._leg_body = np.array([m.body(f"leg{i}").id for i in range(n)])
        self._fpr_dofs = np.r_[0:6, self._hinge_v]

        def sens(name: str) -> slice:
            s = m.sensor(name)
            return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))

        self._s_acc = [sens(f"acc{i}") for i in range(n)]
        self._s_gyro = [sens(f"gyro{i}") for i in range(n)]
        self._s_pos = [sens(f"pos{i}") for i in range(n)]
        self._s_quat = [sens(f"quat{i}") for i in range(n)]
        self._s_vel = [sens(f"vel{i}") for i in range(n)]
        self._s_lacc = [sens(f"lacc{i}") for i in range(n)]
        bc = self.cfg.battery
        if len(bc.a_f) < n:
            raise ValueError(f"battery.a_f has {len(bc.a_f)} values, the robot has {n} quadrotors")
        self.batteries = [Battery(bc, bc.a_f[i], bc.b_f[i]) for i in range(n)]
        self._u = np.zeros((n, 4))
        self._armed = np.zeros(n, dtype=bool)
        nz = self.cfg.noise
        self.rng = np.random.default_rng(nz.seed if seed is None else seed)
        self._gyro_bias = self.rng.normal(0.0, nz.gyro_bias_rad_s, (n, 3))
        self._external = np.zeros((m.nbody, 6))
        self.reset_flat(height=None)

    # -- state -----------------------------------------------------------
    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def time_usec(self) -> int:
        return int(round(self.data.time * 1e6))

    def set_fpr_state(
        self, q: ArrayLike, nu: ArrayLike | None = None, quad_quats: ArrayLike | None = None
    ) -> None:
        """Place the robot at FPR state (q, ν); quadrotors level with the β yaw
        rule (3.37) unless ``quad_quats`` (FLU → ENU, w first) is given; their
        angular velocity is set to zero."""
        m, d = self.model, self.data
        q = np.asarray(q, float)
        nu = np.zeros(6 + self.n) if nu is None else np.asarray(nu, float)
        mujoco.mj_resetData(m, d)
        d.qpos[0:7] = q[0:7]
        d.qpos[3:7] /= np.linalg.norm(q[3:7])
        d.qpos[self._hinge_q] = q[7:]
        for i in range(self.n):
            d.qpos[self._ball_q[i] : self._ball_q[i] + 4] = [1, 0, 0, 0]
        mujoco.mj_kinematics(m, d)
        for i in range(self.n):
            R_leg = d.xmat[self._leg_body[i]].reshape(3, 3)
            if quad_quats is None:
                qq = quad_yaw_attitude([0, 0, 1], R_leg[:, 0], self.params.beta)
            else:
                qq = np.asarray(quad_quats, float)[i]
            R_q = quat_to_rot(qq)
            # ball rotation = quad orientation relative to its zero-rotation frame
            R_zero = R_leg @ leg_base_rotation(float(self.params.alpha[i])).T
            a = self._ball_q[i]
            d.qpos[a : a + 4] = rot_to_quat(R_zero.T @ R_q)
        d.qvel[self._fpr_dofs] = nu
        mujoco.mj_forward(m, d)
        # ball velocity cancels the leg's angular velocity: quadrotors not spinning
        for i in range(self.n):
            w_leg = d.cvel[self._leg_body[i], 0:3]  # world frame angular velocity
            R_q = d.xmat[self._quad_body[i]].reshape(3, 3)
            b = self._ball_v[i]
            d.qvel[b : b + 3] = -R_q.T @ w_leg
        d.act[:] = 0.0
        mujoco.mj_forward(m, d)

    def reset_flat(self, theta_deg: float = 45.0, height: float | None = None, yaw: float = 0.0) -> None:
        """Level platform, all legs at ``theta_deg``; ``height=None`` puts the
        quadrotors on the ground."""
        th = math.radians(theta_deg)
        if height is None:
            height = self.params.l * math.sin(th) + QUAD_BOX_HALF[2] + 0.002
        q = np.r_[0.0, 0.0, height, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2), np.full(self.n, th)]
        self.set_fpr_state(q)

    def state(self) -> PlantState:
        """Ground truth in FPR coordinates."""
        d = self.data
        q = np.r_[d.qpos[0:7], d.qpos[self._hinge_q]]
        nu = d.qvel[self._fpr_dofs].copy()
        return PlantState(
            time_s=float(d.time),
            q=q,
            nu=nu,
            quad_pos=d.xpos[self._quad_body].copy(),
            quad_quat=d.xquat[self._quad_body].copy(),
        )

    # -- simulator interface ----------------------------------------------
    def hil_state(self, i: int) -> HilState:
        sd = self.data.sensordata
        return HilState(
            time_usec=self.time_usec,
            quat=sd[self._s_quat[i]].copy(),
            omega_rad_s=sd[self._s_gyro[i]].copy(),
            position_m=sd[self._s_pos[i]].copy(),
            velocity_m_s=sd[self._s_vel[i]].copy(),
            accel_m_s2=sd[self._s_lacc[i]].copy(),
        )

    def hil_sensor(self, i: int) -> HilSensor:
        """Noisy IMU sample (noise added by the simulator, as PX4's simulators do)."""
        sd = self.data.sensordata
        nz = self.cfg.noise
        R = quat_to_rot(sd[self._s_quat[i]])
        alt = float(sd[self._s_pos[i]][2])
        p_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        w = self.rng.standard_normal(6)
        return HilSensor(
            time_usec=self.time_usec,
            acc_m_s2=sd[self._s_acc[i]] + nz.accel_m_s2 * w[0:3],
            gyro_rad_s=sd[self._s_gyro[i]] + self._gyro_bias[i] + nz.gyro_rad_s * w[3:6],
            mag_gauss=R.T @ EARTH_FIELD_ENU_GAUSS,
            abs_pressure_hpa=p_hpa,
            diff_pressure_hpa=0.0,
            pressure_alt_m=alt,
            temperature_c=15.0 - 0.0065 * alt,
        )

    def hil_battery(self, i: int) -> HilBattery:
        b = self.batteries[i]
        return HilBattery(self.time_usec, b.voltage_v, b.current_a, b.soc, b.cfg.cells)

    def set_actuators(self, i: int, ctl: HilActuatorControls) -> None:
        """Motor outputs of quadrotor ``i``: rotor j's commanded thrust is
        ``u_j f_max(V) / 4`` (ESC with thrust linearisation; C.1–C.2)."""
        u = np.asarray(ctl.controls, float)
        if not ctl.armed or u.shape != (4,) or not np.isfinite(u).all():
            u = np.zeros(4)  # a bad output stops the rotors (counted by the caller's failsafes)
        u = np.minimum(np.maximum(u, 0.0), 1.0)
        self._u[i] = u
        self._armed[i] = bool(ctl.armed)

    @property
    def armed(self) -> tuple[bool, ...]:
        """Which quadrotors' autopilots last said armed (their HIL_ACTUATOR_CONTROLS mode)."""
        return tuple(bool(a) for a in self._armed)

    def rotor_thrusts(self, i: int) -> Array:
        """Present (lagged) rotor thrusts of quadrotor ``i`` [N]."""
        return self.data.act[4 * i : 4 * i + 4].copy()

    def apply_external_wrench(self, body: str, force: ArrayLike, torque: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        """World-frame force/torque at a body's CoM held until changed (disturbances)."""
        bid = self.model.body(body).id
        self.data.xfrc_applied[bid, 0:3] = force
        self.data.xfrc_applied[bid, 3:6] = torque

    def body_id(self, name: str) -> int:
        return int(self.model.body(name).id)

    def contact_force(self, geom: str = "platform", other: str | None = None) -> Array:
        """Total contact force [N] exerted ON ``geom`` (world frame), optionally only by ``other``."""
        m, d = self.model, self.data
        g = m.geom(geom).id
        o = None if other is None else m.geom(other).id
        total = np.zeros(3)
        f6 = np.zeros(6)
        for k in range(d.ncon):
            c = d.contact[k]
            if g not in (c.geom1, c.geom2) or (o is not None and o not in (c.geom1, c.geom2)):
                continue
            mujoco.mj_contactForce(m, d, k, f6)
            f_world = c.frame.reshape(3, 3).T @ f6[0:3]  # force on geom2, from geom1
            total += f_world if c.geom2 == g else -f_world
        return total

    def set_platform_load(self, mass_kg: float, offset_m: ArrayLike) -> None:
        """Add a point mass rigidly to the platform at ``offset_m`` (F_p): the
        platform body's mass, CoM and inertia change in place (payload pick-up).
        ``mass_kg = 0`` restores the nominal platform."""
        m = self.model
        b = self.body_id("platform")
        if not hasattr(self, "_platform_nominal"):
            self._platform_nominal = (float(m.body_mass[b]), m.body_ipos[b].copy(), m.body_iquat[b].copy(),
                                      m.body_inertia[b].copy())
        m0, c0, iq0, I0d = self._platform_nominal
        R0 = quat_to_rot(iq0)
        I0 = R0 @ np.diag(I0d) @ R0.T  # at c0, body frame
        if mass_kg <= 0:
            m.body_mass[b], m.body_ipos[b], m.body_iquat[b], m.body_inertia[b] = m0, c0, iq0, I0d
            return
        r = np.asarray(offset_m, float)
        mt = m0 + mass_kg
        c = (m0 * c0 + mass_kg * r) / mt
        def shift(mass: float, p: Array) -> Array:
            return mass * (float(p @ p) * np.eye(3) - np.outer(p, p))
        I = I0 + shift(m0, c0 - c) + shift(mass_kg, r - c)
        w, V = np.linalg.eigh(I)
        if np.linalg.det(V) < 0:
            V[:, 0] = -V[:, 0]
        m.body_mass[b] = mt
        m.body_ipos[b] = c
        m.body_iquat[b] = rot_to_quat(V)
        m.body_inertia[b] = w

    def step(self, nsteps: int = 1) -> None:
        """Advance the physics by ``nsteps`` timesteps (commands held constant)."""
        d = self.data
        for i, b in enumerate(self.batteries):
            d.ctrl[4 * i : 4 * i + 4] = self._u[i] * (b.f_max() / 4.0)
        mujoco.mj_step(self.model, d, nsteps)
        mujoco.mj_forward(self.model, d)  # sensors consistent with the new state
        dt = nsteps * self.dt
        for i, b in enumerate(self.batteries):
            b.update(dt, d.act[4 * i : 4 * i + 4].tolist())
