"""MJCF (MuJoCo XML) of the FPR generated from ``config/robot.yaml``.

Kinematic tree (thesis 2.2–2.3):

* ``platform`` on a free joint, body frame F_p at P; its inertia is given at
  the CoM s_p (MuJoCo's convention) from I_Op at P (Khalil's, 2.31–2.32) by
  the parallel-axis theorem.
* ``leg_i`` at A_i = r[cos α_i, sin α_i, 0] with the fixed rotation
  ``Rz(α_i) Rx(-π/2)`` and a hinge about its local z, so that the leg frame is
  ``ᵖR_li = Rz(α_i) Rx(-π/2) Rz(θ_i)`` (2.8) and the leg lies along its x.
* ``quad_i`` on a ball joint at the leg tip B_i = (l, 0, 0) in F_li. With the
  joint offset option (2.3.3) the ball centre S_i sits at
  ``ᵇr_BS = d[cos β, sin β, 0]`` from the quadrotor CoM B_i, in its body frame.
* four rotors per quadrotor, quad-X in PX4's motor order, as MuJoCo motors on
  sites with gear ``[0,0,1, 0,0,±c_Q/c_T]`` (thrust along the body z and the
  drag torque of 3.41) and a first-order lag (``dyntype="filterexact"``).

Frames are the thesis' (world z-up, bodies FLU). The quadrotor body frame at
a zero ball rotation is rotated from the leg frame by ``(Rz(α)Rx(-π/2))ᵀ``, so
that it is level and aligned with F_p when θ_i = 0 (initial states set the
ball quaternion explicitly).
"""

from __future__ import annotations

import math

import numpy as np

from onboard.model.params import RobotParams
from onboard.model.rotations import rot_to_quat, rot_x, rot_z
from onboard.model.rotations import euler_zyx_to_quat
from sitl.airframe import quad_rotor_layout
from sitl.config import BoardConfig, PhysicsConfig, RotorConfig

__all__ = ["build_mjcf", "quad_rotor_layout", "com_inertia", "leg_base_rotation", "QUAD_BOX_HALF",
           "quad_rotor_sites", "quad_rotor_actuators", "quad_sensors"]

#: Half-size of the collision box of a quadrotor frame [m] (x, y, z).
QUAD_BOX_HALF = (0.12, 0.12, 0.03)


def com_inertia(mass: float, ms: np.ndarray, I_O: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CoM position and inertia at the CoM from first moment and inertia at the origin."""
    c = ms / mass
    I_c = I_O - mass * (float(c @ c) * np.eye(3) - np.outer(c, c))
    return c, I_c


def leg_base_rotation(alpha: float) -> np.ndarray:
    """``Rz(α) Rx(-π/2)``: leg frame at θ = 0 in F_p (2.8)."""
    return rot_z(alpha) @ rot_x(-math.pi / 2)


def _v(x) -> str:
    return " ".join(f"{float(e):.17g}" for e in np.ravel(x))


def _inertial(mass: float, pos: np.ndarray, I: np.ndarray) -> str:
    full = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    return f'<inertial pos="{_v(pos)}" mass="{mass:.17g}" fullinertia="{_v(full)}"/>'


def quad_rotor_sites(i: int, rotor_pos: np.ndarray) -> str:
    """Sites ``rotor{i}_{j}`` of quadrotor ``i``'s four rotors (body frame)."""
    return "".join(f'<site name="rotor{i}_{j}" pos="{_v(rotor_pos[j])}" size="0.02"/>' for j in range(4))


def quad_rotor_actuators(i: int, spin: np.ndarray, ro: RotorConfig) -> str:
    """Rotor motors of quadrotor ``i``: thrust along body z, drag torque (3.41), motor lag."""
    out = []
    for j in range(4):
        k = spin[j] * ro.drag_to_thrust
        out.append(
            f'<general name="rotor{i}_{j}" site="rotor{i}_{j}" gear="0 0 1 0 0 {k:.17g}" gainprm="1" '
            f'dyntype="filterexact" dynprm="{ro.time_constant:.17g}" ctrlrange="0 1000" ctrllimited="true"/>'
        )
    return "".join(out)


def quad_sensors(i: int) -> str:
    """IMU (site ``imu{i}``) and ground-truth frame sensors of body ``quad{i}``."""
    return (
        f'<accelerometer name="acc{i}" site="imu{i}"/><gyro name="gyro{i}" site="imu{i}"/>'
        f'<framepos name="pos{i}" objtype="xbody" objname="quad{i}"/>'
        f'<framequat name="quat{i}" objtype="xbody" objname="quad{i}"/>'
        f'<framelinvel name="vel{i}" objtype="xbody" objname="quad{i}"/>'
        f'<framelinacc name="lacc{i}" objtype="xbody" objname="quad{i}"/>'
    )


def ground_geom(ph: PhysicsConfig) -> str:
    """The ground plane (collides with the bodies' contype 2), or nothing."""
    if not ph.ground:
        return ""
    return '<geom name="ground" type="plane" size="0 0 1" contype="1" conaffinity="2" friction="0.8 0.01 0.001"/>'


def mjcf_head(model: str, ph: PhysicsConfig, g: float) -> str:
    """``<mujoco>`` opening, compiler and option lines shared by every model."""
    return f"""<mujoco model="{model}">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{ph.timestep:.17g}" gravity="0 0 {-g:.17g}" integrator="implicitfast"/>"""


def build_mjcf(
    params: RobotParams,
    physics: PhysicsConfig | None = None,
    rotors: RotorConfig | None = None,
    *,
    quad_inertia_scale: float = 1.0,
    gravity: bool = True,
    board: BoardConfig | None = None,
) -> str:
    """MJCF text of the FPR. ``quad_inertia_scale`` scales the quadrotors'
    rotational inertia (the dynamics check uses ~0: point masses, thesis 2.1)."""
    ph = physics or PhysicsConfig()
    ro = rotors or RotorConfig()
    n = params.n
    c_p, I_pc = com_inertia(params.m_p, params.ms_p, params.I_p)
    c_l, I_lc = com_inertia(params.m_l, params.ms_l, params.I_l)
    rotor_pos, spin = quad_rotor_layout(params.arm_length)
    d = params.d if ph.joint_offset else 0.0
    r_bs = d * np.array([math.cos(params.beta), math.sin(params.beta), 0.0])
    I_q = params.quad_inertia * quad_inertia_scale
    if quad_inertia_scale <= 0:
        I_q = np.eye(3) * 1e-14  # MuJoCo needs a positive inertia on a moving body
    g = params.g if gravity else 0.0
    hx, hy, hz = QUAD_BOX_HALF
    ground = ground_geom(ph)
    if board is not None:
        bq = euler_zyx_to_quat(*(math.radians(a) for a in board.euler_zyx_deg))
        ground += (
            f'<geom name="board" type="box" pos="{_v(board.center_m)}" quat="{_v(bq)}" size="{_v(board.half_size_m)}" '
            f'contype="1" conaffinity="2" solref="{board.stiffness_time_s:.17g} 1" friction="0.5 0.01 0.001"/>'
        )
    legs = []
    actuators = []
    sensors = []
    for i in range(n):
        R0 = leg_base_rotation(float(params.alpha[i]))
        a_pos = params.r * np.array([math.cos(params.alpha[i]), math.sin(params.alpha[i]), 0.0])
        q_rel0 = rot_to_quat(R0.T)  # quad level in F_p at θ = 0
        # Body origin = CoM B_i; the ball centre S_i at the leg tip is r_bs from it.
        b_pos = np.array([params.l, 0.0, 0.0]) - R0.T @ r_bs
        rotor_sites = quad_rotor_sites(i, rotor_pos)
        legs.append(
            f"""
      <body name="leg{i}" pos="{_v(a_pos)}" quat="{_v(rot_to_quat(R0))}">
        <joint name="hinge{i}" type="hinge" axis="0 0 1" damping="{ph.hinge_damping:.17g}"
               frictionloss="{ph.hinge_frictionloss:.17g}"/>
        {_inertial(params.m_l, c_l, I_lc)}
        <geom name="leg{i}" type="capsule" fromto="0.03 0 0 {params.l - 0.05:.17g} 0 0" size="0.008"
              contype="2" conaffinity="1" mass="0"/>
        <body name="quad{i}" pos="{_v(b_pos)}" quat="{_v(q_rel0)}">
          <joint name="ball{i}" type="ball" pos="{_v(r_bs)}" damping="{ph.ball_damping:.17g}"/>
          {_inertial(float(params.m_b[i]), np.zeros(3), I_q)}
          <geom name="quad{i}" type="box" size="{hx} {hy} {hz}" contype="2" conaffinity="1" mass="0"/>
          <site name="imu{i}" pos="0 0 0" size="0.01"/>
          {rotor_sites}
        </body>
      </body>"""
        )
        actuators.append(quad_rotor_actuators(i, spin, ro))
        sensors.append(quad_sensors(i))
    return f"""{mjcf_head(params.name, ph, g)}
  <worldbody>
    {ground}
    <body name="platform" pos="0 0 1">
      <freejoint name="platform"/>
      {_inertial(params.m_p, c_p, I_pc)}
      <geom name="platform" type="cylinder" size="{params.r:.17g} 0.01" contype="2" conaffinity="1" mass="0"/>
      <site name="marker" pos="0 0 -0.012" size="0.01"/>
      {"".join(legs)}
    </body>
  </worldbody>
  <actuator>
    {"".join(actuators)}
  </actuator>
  <sensor>
    {"".join(sensors)}
  </sensor>
</mujoco>
"""
