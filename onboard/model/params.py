"""Robot parameters: the schema of ``config/robot*.yaml`` and the derived
numeric parameters the model uses (thesis Table B.1, eqs 2.7, 2.36–2.42).

Inertia tensors are full 3x3 and expressed at the origin of the body's own
frame; first moments are ``m·s`` (Khalil's convention, eqs 2.31–2.32).
Multirotors are point masses at the leg tips (thesis 2.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import msgspec
import numpy as np

from onboard.configfile import FieldError, check_finite, load
from onboard.configfile import check_positive as _positive

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]


def _inertia(field: str, m: Mat3) -> None:
    check_finite(field, m)
    a = np.asarray(m, dtype=float)
    if not np.allclose(a, a.T, atol=1e-12):
        raise FieldError(field, m, "must be symmetric")
    if np.min(np.linalg.eigvalsh(a)) < -1e-15:
        raise FieldError(field, m, "must be positive semi-definite")


class PlatformConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Moving platform (body frame F_p at P)."""

    radius: float  #: r, distance P→A_i [m]
    mass: float  #: m_p [kg]
    com: Vec3  #: s_p in F_p [m]
    inertia: Mat3  #: I_Op at the origin of F_p [kg m²]

    def __post_init__(self) -> None:
        _positive("radius", self.radius)
        _positive("mass", self.mass)
        check_finite("com", self.com)
        _inertia("inertia", self.inertia)


class LegConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Rigid legs, identical (frame F_li at A_i, leg along x)."""

    length: float  #: l, A_i→B_i [m]
    mass: float  #: m_l [kg]
    com: Vec3  #: s_l in F_li [m]
    inertia: Mat3  #: I_Ol at the origin of F_li [kg m²]
    #: α_i in degrees; ``None`` means the paper's 2π(i-1)/n.
    alpha_deg: list[float] | None = None

    def __post_init__(self) -> None:
        _positive("length", self.length)
        _positive("mass", self.mass)
        check_finite("com", self.com)
        _inertia("inertia", self.inertia)
        if self.alpha_deg is not None:
            check_finite("alpha_deg", self.alpha_deg)


class QuadrotorConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Multirotors: point masses at the leg tips plus actuation limits."""

    masses: list[float]  #: m_b,i [kg], one per leg
    joint_offset: float = 0.0  #: d, spherical joint S_i from CoM B_i [m] (2.13)
    yaw_constant_deg: float = 45.0  #: β [deg] (Table B.1)
    thrust_max: float = 25.0  #: f_max [N] (paper sec. 4)
    tilt_max_deg: float = 35.0  #: γ_max [deg] (paper sec. 4)
    #: Rotational inertia of one quadrotor at its CoM [kg m²] (not in Table B.1;
    #: estimate for a 1 kg, 34 cm frame). Used by the simulator only.
    inertia: Mat3 = ((0.0105, 0.0, 0.0), (0.0, 0.0105, 0.0), (0.0, 0.0, 0.0195))
    arm_length: float = 0.17  #: rotor arm [m] (34 cm frame), simulator only

    def __post_init__(self) -> None:
        for i, m in enumerate(self.masses):
            _positive(f"masses[{i}]", m)
        check_finite("joint_offset", self.joint_offset)
        if self.joint_offset < 0:
            raise FieldError("joint_offset", self.joint_offset, "must be >= 0")
        check_finite("yaw_constant_deg", self.yaw_constant_deg)
        _positive("thrust_max", self.thrust_max)
        check_finite("tilt_max_deg", self.tilt_max_deg)
        if not 0 < self.tilt_max_deg < 90:
            raise FieldError("tilt_max_deg", self.tilt_max_deg, "must be in (0, 90)")
        _inertia("inertia", self.inertia)
        _positive("arm_length", self.arm_length)


class RobotConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Top level of ``config/robot.yaml``."""

    name: str
    n_legs: int
    platform: PlatformConfig
    legs: LegConfig
    quadrotors: QuadrotorConfig
    gravity: float = 9.81

    def __post_init__(self) -> None:
        if self.n_legs < 3:
            raise FieldError("n_legs", self.n_legs, "must be >= 3 (n < 3 is under-actuated)")
        _positive("gravity", self.gravity)
        if len(self.quadrotors.masses) != self.n_legs:
            raise FieldError(
                "quadrotors.masses", self.quadrotors.masses, f"needs exactly n_legs = {self.n_legs} values"
            )
        if self.legs.alpha_deg is not None and len(self.legs.alpha_deg) != self.n_legs:
            raise FieldError("legs.alpha_deg", self.legs.alpha_deg, f"needs exactly n_legs = {self.n_legs} values")


@dataclass(frozen=True)
class RobotParams:
    """Numeric parameters of the FPR used by every model function.

    ``m``, ``ms`` and ``I`` are the composite leg + multirotor parameters of
    eqs (2.36), (2.37), (2.41), (2.42), expressed in each leg frame F_li.
    """

    name: str
    n: int
    g: float
    r: float
    l: float
    d: float
    beta: float  #: yaw constant β [rad]
    alpha: np.ndarray  #: (n,) α_i [rad]
    m_p: float
    ms_p: np.ndarray  #: (3,) first moment of the platform in F_p
    I_p: np.ndarray  #: (3,3) platform inertia at the origin of F_p
    m_l: float
    ms_l: np.ndarray  #: (3,) leg first moment in F_li
    I_l: np.ndarray  #: (3,3) leg inertia at the origin of F_li
    m_b: np.ndarray  #: (n,) multirotor masses
    m: np.ndarray  #: (n,) composite masses m_i (2.36)
    ms: np.ndarray  #: (n,3) composite first moments (2.36–2.37)
    I: np.ndarray  #: (n,3,3) composite inertias (2.41–2.42)
    thrust_max: float
    tilt_max: float  #: γ_max [rad]
    quad_inertia: np.ndarray  #: (3,3) quadrotor inertia at its CoM
    arm_length: float
    r_pa: np.ndarray  #: (n,3) ᵖr_PAi = r [cos α_i, sin α_i, 0] (2.7, 2.12)

    @property
    def m_tot(self) -> float:
        """Total mass of the robot (2.89)."""
        return float(self.m_p + self.m.sum())

    @property
    def dof(self) -> int:
        """Number of generalised velocities N = 6 + n."""
        return 6 + self.n

    @classmethod
    def from_config(cls, c: RobotConfig) -> "RobotParams":
        n = c.n_legs
        if c.legs.alpha_deg is None:
            alpha = 2.0 * math.pi * np.arange(n) / n  # paper's rule (not thesis 2.7)
        else:
            alpha = np.radians(np.asarray(c.legs.alpha_deg, dtype=float))
        l = c.legs.length
        m_b = np.asarray(c.quadrotors.masses, dtype=float)
        ms_l = c.legs.mass * np.asarray(c.legs.com, dtype=float)
        I_l = np.asarray(c.legs.inertia, dtype=float)
        tip = np.array([l, 0.0, 0.0])  # ^li r_AiBi = l · ^li l_i
        m = c.legs.mass + m_b  # (2.36)
        ms = ms_l[None, :] + m_b[:, None] * tip[None, :]  # (2.36), (2.37)
        I_tip = np.diag([0.0, l * l, l * l])  # (2.42)
        I = I_l[None, :, :] + m_b[:, None, None] * I_tip[None, :, :]  # (2.41)
        return cls(
            name=c.name,
            n=n,
            g=c.gravity,
            r=c.platform.radius,
            l=l,
            d=c.quadrotors.joint_offset,
            beta=math.radians(c.quadrotors.yaw_constant_deg),
            alpha=alpha,
            m_p=c.platform.mass,
            ms_p=c.platform.mass * np.asarray(c.platform.com, dtype=float),
            I_p=np.asarray(c.platform.inertia, dtype=float),
            m_l=c.legs.mass,
            ms_l=ms_l,
            I_l=I_l,
            m_b=m_b,
            m=m,
            ms=ms,
            I=I,
            thrust_max=c.quadrotors.thrust_max,
            tilt_max=math.radians(c.quadrotors.tilt_max_deg),
            quad_inertia=np.asarray(c.quadrotors.inertia, dtype=float),
            arm_length=c.quadrotors.arm_length,
            r_pa=c.platform.radius * np.stack([np.cos(alpha), np.sin(alpha), np.zeros(n)], axis=1),
        )


def load_robot_config(path: str | Path) -> RobotConfig:
    """Read and validate a robot YAML file (see ``config/robot.yaml``)."""
    return load(path, RobotConfig)


def load_robot(path: str | Path) -> RobotParams:
    """Read a robot YAML file and derive its :class:`RobotParams`."""
    return RobotParams.from_config(load_robot_config(path))
