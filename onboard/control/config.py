"""Schema of ``config/gains.yaml``: controller, observer, reference and
setpoint parameters (thesis Tables 3.1, 4.1, 4.5 and C.1).

Gains are decoupled per group of robot coordinates, as in the thesis tables:
platform position (x/y and z), platform orientation (x/y and z, body axes)
and legs (the same gains on every leg). :func:`expand` turns a group table
into the diagonal of a ``(6+n)`` matrix for a robot with ``n`` legs.

Load with :func:`load_gains`; every bad value gives a one-line
:class:`~onboard.configfile.ConfigError` naming the file, field and value.
"""

from __future__ import annotations

import math
from enum import Enum
from pathlib import Path

import msgspec
import numpy as np

from onboard.configfile import FieldError, check_finite, load
from onboard.configfile import check_nonneg as _nonneg
from onboard.configfile import check_positive as _positive

__all__ = [
    "BatteryThrust",
    "ControlGains",
    "ImpedanceAxis",
    "ImpedanceGains",
    "Law",
    "ObserverGains",
    "ObserverKind",
    "PidAxis",
    "PidGains",
    "ReferenceLimits",
    "SetpointConfig",
    "StateGroups",
    "TABLE_C1",
    "expand",
    "load_gains",
]


class Law(str, Enum):
    """High-level control law."""

    PID = "pid"  #: PID computed torque (4.27–4.28)
    IMPEDANCE = "impedance"  #: impedance + wrench observer (4.33–4.34)


class ObserverKind(str, Enum):
    """Momentum-based wrench observer (thesis 3.2)."""

    FIRST_ORDER = "first_order"  #: FOWO (3.8, 4.35)
    SECOND_ORDER = "second_order"  #: SOWO (3.13)
    SLIDING_MODE = "sliding_mode"  #: SMWO, super-twisting (3.20–3.24)


class PidAxis(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """PID gains of one group (Table 4.1) and its anti-windup bound."""

    kp: float  #: proportional [1/s²]
    kd: float  #: derivative [1/s]
    ki: float  #: integral [1/s³]
    #: bound on each component of ∫ε dt (anti-windup, integral saturation) [rad s]
    integral_limit: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "ki", "integral_limit"):
            _nonneg(name, getattr(self, name))


class PidGains(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Decentralized PID gains (Table 4.1). ``*`` entries of the table are 0."""

    position_xy: PidAxis
    position_z: PidAxis
    orientation_xy: PidAxis
    orientation_z: PidAxis
    legs: PidAxis
    #: stop integrating while any agent's thrust is saturated (conditional integration)
    freeze_integral_on_saturation: bool = True


class ImpedanceAxis(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Desired mass, damping and stiffness of one group (Tables 3.1, 4.5)."""

    mass: float  #: M^d
    damping: float  #: B^d
    stiffness: float  #: K^d (0 where the state is unknown, Table 4.5 "*")

    def __post_init__(self) -> None:
        _positive("mass", self.mass)
        _nonneg("damping", self.damping)
        _nonneg("stiffness", self.stiffness)


class ImpedanceGains(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Impedance gains (Table 4.5, decentralized)."""

    position_xy: ImpedanceAxis
    position_z: ImpedanceAxis
    orientation_xy: ImpedanceAxis
    orientation_z: ImpedanceAxis
    legs: ImpedanceAxis


class StateGroups(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """One value per robot-state group, as the columns of Table 3.1."""

    position: float
    orientation: float
    legs: float

    def __post_init__(self) -> None:
        for name in ("position", "orientation", "legs"):
            _positive(name, getattr(self, name))


class ObserverGains(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Wrench observer choice and gains (Table 3.1; Table 4.5 for K_O)."""

    kind: ObserverKind = ObserverKind.FIRST_ORDER
    k_o: StateGroups = StateGroups(2.0, 1.0, 1.0)  #: FOWO K_O (3.8)
    k_o1: StateGroups = StateGroups(4.0, 2.0, 2.0)  #: SOWO K_O1 (3.13)
    k_o2: StateGroups = StateGroups(1.0, 0.5, 0.5)  #: SOWO K_O2 (3.13)
    k_os: StateGroups = StateGroups(4.0, 1.0, 1.0)  #: SMWO K_OS (3.20)
    k_ot: StateGroups = StateGroups(3.2, 1.6, 1.6)  #: SMWO K_OT (3.20)
    #: ε of the continuous sign function sgn* (3.21) [kg m/s or kg m²/s]
    epsilon: float = 0.01
    #: longest time step integrated at once; longer gaps are clamped [s]
    max_dt: float = 0.1

    def __post_init__(self) -> None:
        _positive("epsilon", self.epsilon)
        _positive("max_dt", self.max_dt)


class ReferenceLimits(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Where the teleop reference is saturated (away from singular legs, 3.32)."""

    theta_min_deg: float = 15.0  #: smallest desired leg angle θ_min
    theta_max_deg: float = 80.0  #: largest desired leg angle θ_max
    roll_pitch_max_deg: float = 30.0  #: largest desired platform |roll|, |pitch|

    def __post_init__(self) -> None:
        check_finite("theta_min_deg", self.theta_min_deg)
        check_finite("theta_max_deg", self.theta_max_deg)
        if not 0.0 < self.theta_min_deg < 90.0:
            raise FieldError("theta_min_deg", self.theta_min_deg, "must be in (0, 90)")
        if not 0.0 < self.theta_max_deg < 90.0:
            raise FieldError("theta_max_deg", self.theta_max_deg, "must be in (0, 90)")
        if not self.theta_min_deg < self.theta_max_deg:
            raise FieldError("theta_max_deg", self.theta_max_deg, f"must be > theta_min_deg = {self.theta_min_deg}")
        check_finite("roll_pitch_max_deg", self.roll_pitch_max_deg)
        if not 0.0 < self.roll_pitch_max_deg < 90.0:
            raise FieldError("roll_pitch_max_deg", self.roll_pitch_max_deg, "must be in (0, 90)")

    @property
    def theta_min(self) -> float:
        return math.radians(self.theta_min_deg)

    @property
    def theta_max(self) -> float:
        return math.radians(self.theta_max_deg)

    @property
    def roll_pitch_max(self) -> float:
        return math.radians(self.roll_pitch_max_deg)


class BatteryThrust(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Battery-dependent maximum thrust ``f_max = a_f V + b_f`` (C.2)."""

    a_f: float  #: [N/V]
    b_f: float  #: [N]

    def __post_init__(self) -> None:
        check_finite("a_f", self.a_f)
        check_finite("b_f", self.b_f)
        if self.a_f <= 0:
            raise FieldError("a_f", self.a_f, "must be > 0 (more voltage, more thrust)")

    def f_max(self, voltage: float) -> float:
        """``f_max(V)`` (C.2), unbounded."""
        return self.a_f * voltage + self.b_f


#: Thesis Table C.1: (a_f, b_f) of quadrotors 1–3.
TABLE_C1: tuple[BatteryThrust, ...] = (
    BatteryThrust(8.02, -61.66),
    BatteryThrust(8.22, -64.01),
    BatteryThrust(8.15, -62.28),
)


class SetpointConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Thrust normalisation (C.1–C.2) and its bounds."""

    #: per agent (index 0 = agent 1); agents beyond the list use ``f_max = thrust_max``
    battery: list[BatteryThrust] = msgspec.field(default_factory=lambda: list(TABLE_C1))
    #: f_max(V) is clamped to [f_max_min, f_max_max] (flagged), guarding u_f against
    #: a bad voltage reading [N]
    f_max_min: float = 5.0
    f_max_max: float = 60.0

    def __post_init__(self) -> None:
        _positive("f_max_min", self.f_max_min)
        _positive("f_max_max", self.f_max_max)
        if not self.f_max_min < self.f_max_max:
            raise FieldError("f_max_max", self.f_max_max, f"must be > f_max_min = {self.f_max_min}")


class ControlGains(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Top level of ``config/gains.yaml``."""

    law: Law
    pid: PidGains
    impedance: ImpedanceGains
    observer: ObserverGains = ObserverGains()
    reference: ReferenceLimits = ReferenceLimits()
    setpoints: SetpointConfig = SetpointConfig()


def load_gains(path: str | Path) -> ControlGains:
    """Read and validate a gains YAML file (see ``config/gains.yaml``)."""
    return load(path, ControlGains)


def expand(xy: float, z: float, oxy: float, oz: float, legs: float, n: int) -> np.ndarray:
    """Diagonal ``(6+n,)`` from group values: [p_x, p_y, p_z, o_x, o_y, o_z, θ_1..θ_n]."""
    return np.array([xy, xy, z, oxy, oxy, oz] + [legs] * n, dtype=float)


def expand_groups(g: StateGroups, n: int) -> np.ndarray:
    """Diagonal ``(6+n,)`` from a Table 3.1 row triple (position, orientation, legs)."""
    return np.array([g.position] * 3 + [g.orientation] * 3 + [g.legs] * n, dtype=float)
