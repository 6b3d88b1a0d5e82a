"""One free quadrotor: the plant of the thrust-calibration flight (thesis App. C).

The thesis determines f_max = a_f V + b_f (C.2) from a hover of a *single*
UAV, detached from the robot. :func:`build_single_quad_mjcf` generates the
MJCF of quadrotor ``index`` of ``config/robot.yaml`` on a free joint, with the
same rotor sites, motors (3.41, first-order lag) and sensors as the FPR model
(:mod:`sitl.plant.mjcf`'s generators); :class:`SingleQuadPlant` is a
:class:`~sitl.plant.plant.Plant` with ``n = 1`` — the same battery
(:class:`~sitl.plant.battery.Battery`, true a_f, b_f from ``battery.a_f[index]``,
``battery.b_f[index]`` of the simulator config), IMU noise and simulator
interface (HIL_SENSOR / HIL_STATE / battery / actuator controls), so the
built-in autopilot and its MAVLink endpoint drive it unchanged.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from onboard.model.params import RobotParams
from sitl.airframe import quad_rotor_layout
from sitl.config import PhysicsConfig, RotorConfig, SitlConfig
from sitl.plant.battery import Battery
from sitl.plant.mjcf import (
    QUAD_BOX_HALF, _inertial, ground_geom, mjcf_head, quad_rotor_actuators, quad_rotor_sites, quad_sensors,
)
from sitl.plant.plant import Plant, PlantState

__all__ = ["build_single_quad_mjcf", "SingleQuadPlant"]


def build_single_quad_mjcf(params: RobotParams, physics: PhysicsConfig | None = None,
                           rotors: RotorConfig | None = None, *, index: int = 0) -> str:
    """MJCF of quadrotor ``index`` alone (mass m_b[index], ``quad_inertia``) on a free joint.

    Bodies, sites, actuators and sensors are named as in the FPR model with
    i = 0 (``quad0``, ``imu0``, ``rotor0_j``, ``acc0``...), so one plant code
    reads both.
    """
    if not 0 <= index < params.n:
        raise ValueError(f"quadrotor index {index} out of range 0..{params.n - 1}")
    ph = physics or PhysicsConfig()
    ro = rotors or RotorConfig()
    rotor_pos, spin = quad_rotor_layout(params.arm_length)
    hx, hy, hz = QUAD_BOX_HALF
    ground = ground_geom(ph)
    return f"""{mjcf_head(f"{params.name}-quad{index}", ph, params.g)}
  <worldbody>
    {ground}
    <body name="quad0" pos="0 0 {hz + 0.002:.17g}">
      <freejoint name="quad0"/>
      {_inertial(float(params.m_b[index]), np.zeros(3), params.quad_inertia)}
      <geom name="quad0" type="box" size="{hx} {hy} {hz}" contype="2" conaffinity="1" mass="0"/>
      <site name="imu0" pos="0 0 0" size="0.01"/>
      {quad_rotor_sites(0, rotor_pos)}
    </body>
  </worldbody>
  <actuator>
    {quad_rotor_actuators(0, spin, ro)}
  </actuator>
  <sensor>
    {quad_sensors(0)}
  </sensor>
</mujoco>
"""


class SingleQuadPlant(Plant):
    """Quadrotor ``index`` of the robot flying alone (``n = 1``).

    Inherits the simulator interface of :class:`Plant` (``hil_sensor``,
    ``hil_state``, ``hil_battery``, ``set_actuators``, ``step``,
    ``rotor_thrusts``, ``apply_external_wrench``); the FPR-specific state
    methods are replaced by :meth:`reset` / :meth:`state` of the free body.
    """

    def __init__(self, params: RobotParams, cfg: SitlConfig | None = None, *, index: int = 0,
                 seed: int | None = None) -> None:
        self.params = params
        self.cfg = cfg or SitlConfig()
        self.index = index
        self.n = 1
        self.mass = float(params.m_b[index])
        xml = build_single_quad_mjcf(params, self.cfg.physics, self.cfg.rotors, index=index)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep
        m = self.model

        def sens(name: str) -> slice:
            s = m.sensor(name)
            return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))

        self._s_acc = [sens("acc0")]
        self._s_gyro = [sens("gyro0")]
        self._s_pos = [sens("pos0")]
        self._s_quat = [sens("quat0")]
        self._s_vel = [sens("vel0")]
        self._s_lacc = [sens("lacc0")]
        bc = self.cfg.battery
        if len(bc.a_f) <= index:
            raise ValueError(f"battery.a_f has {len(bc.a_f)} values, no entry for quadrotor {index}")
        self.batteries = [Battery(bc, bc.a_f[index], bc.b_f[index])]
        self._u = np.zeros((1, 4))
        self._armed = np.zeros(1, dtype=bool)
        nz = self.cfg.noise
        self.rng = np.random.default_rng(nz.seed if seed is None else seed)
        self._gyro_bias = self.rng.normal(0.0, nz.gyro_bias_rad_s, (1, 3))
        self._external = np.zeros((m.nbody, 6))
        self._quad_body = np.array([m.body("quad0").id])
        self.reset()

    @property
    def true_a_f(self) -> float:
        return self.batteries[0].a_f

    @property
    def true_b_f(self) -> float:
        return self.batteries[0].b_f

    def reset(self, position: ArrayLike | None = None, yaw: float = 0.0) -> None:
        """Level at ``position`` (CoM, world); default resting on the ground at the origin."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        p = np.array([0.0, 0.0, QUAD_BOX_HALF[2] + 0.002]) if position is None else np.asarray(position, float)
        d.qpos[0:3] = p
        d.qpos[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        d.act[:] = 0.0
        mujoco.mj_forward(self.model, d)

    def reset_flat(self, theta_deg: float = 45.0, height: float | None = None, yaw: float = 0.0) -> None:
        """Plant-compatible reset: ``height`` of the CoM (None: on the ground)."""
        self.reset(None if height is None else [0.0, 0.0, height], yaw)

    def set_fpr_state(self, q, nu=None, quad_quats=None) -> None:  # noqa: D401
        raise NotImplementedError("a single quadrotor has no FPR state; use reset()")

    def set_platform_load(self, mass_kg: float, offset_m: ArrayLike) -> None:
        raise NotImplementedError("a single quadrotor has no platform")

    def state(self) -> PlantState:
        """Ground truth: ``q = [p (3), quat (4, w first)]``, ``nu = [v (world), ω (body)]``."""
        d = self.data
        return PlantState(
            time_s=float(d.time),
            q=d.qpos[0:7].copy(),
            nu=d.qvel[0:6].copy(),
            quad_pos=d.xpos[self._quad_body].copy(),
            quad_quat=d.xquat[self._quad_body].copy(),
        )
