"""Simulator configuration: the schema of ``config/sitl.yaml``.

Physical truths the agents must not know (true battery thrust law, motor lag,
joint friction) live here, apart from ``config/robot.yaml``, which is the
agents' nominal model. Defaults are what a user would expect from the thesis
prototype (Table B.1, Table C.1, sec. 3.3.3, sec. 4.4.1).
"""

from __future__ import annotations

from pathlib import Path

import msgspec

from onboard.configfile import FieldError, check_finite, load
from onboard.configfile import check_nonneg as _nonneg
from onboard.configfile import check_positive as _pos


def _seed(v: int) -> None:
    """A random seed numpy accepts (a negative one fails at run time)."""
    if v < 0:
        raise FieldError("seed", v, "must be >= 0")

__all__ = [
    "PhysicsConfig",
    "RotorConfig",
    "BatteryConfig",
    "AttitudeGains",
    "NoiseConfig",
    "AutopilotConfig",
    "MavlinkConfig",
    "OcclusionWindow",
    "CameraSimConfig",
    "WindConfig",
    "PayloadConfig",
    "BoardConfig",
    "WorldConfig",
    "SitlConfig",
    "load_sitl_config",
]


class PhysicsConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """MuJoCo plant settings."""

    timestep: float = 0.001  #: physics step [s] (1 kHz)
    hinge_damping: float = 0.002  #: viscous friction at the leg hinges [N m s/rad]
    hinge_frictionloss: float = 0.001  #: dry friction at the leg hinges [N m]
    ball_damping: float = 0.0005  #: viscous friction at the spherical joints [N m s/rad]
    ground: bool = True  #: ground plane with contact
    #: Model the spherical-joint offset d, β of thesis 2.3.3 (robot.yaml's
    #: quadrotors.joint_offset / yaw_constant_deg); off = joint at the CoM (d = 0).
    joint_offset: bool = False

    def __post_init__(self) -> None:
        _pos("timestep", self.timestep)
        if self.timestep > 0.01:
            raise FieldError("timestep", self.timestep, "must be <= 0.01 s")
        _nonneg("hinge_damping", self.hinge_damping)
        _nonneg("hinge_frictionloss", self.hinge_frictionloss)
        _nonneg("ball_damping", self.ball_damping)


class RotorConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Rotors of one quadrotor (eq. 3.41): thrust c_T Ω², drag torque c_Q Ω²."""

    drag_to_thrust: float = 0.016  #: c_Q / c_T [m]
    time_constant: float = 0.03  #: first-order motor lag [s]

    def __post_init__(self) -> None:
        _nonneg("drag_to_thrust", self.drag_to_thrust)
        _pos("time_constant", self.time_constant)


class BatteryConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """True battery of each quadrotor; maximum thrust f_max = a_f V + b_f (C.2).

    ``a_f``, ``b_f`` default to Table C.1. The open-circuit voltage falls
    linearly with the charge drawn; the terminal voltage sags with the load
    through the internal resistance; the current follows the rotor power
    ``P = k_p Σ_j f_j^{3/2}`` (momentum theory).
    """

    #: [N/V]; Table C.1's three, repeated for robots of up to 6 legs
    a_f: list[float] = msgspec.field(default_factory=lambda: [8.02, 8.22, 8.15, 8.02, 8.22, 8.15])
    b_f: list[float] = msgspec.field(default_factory=lambda: [-61.66, -64.01, -62.28, -61.66, -64.01, -62.28])  #: [N]
    cells: int = 3
    cell_full_v: float = 4.2
    cell_empty_v: float = 3.5
    capacity_mah: float = 4000.0
    internal_resistance_ohm: float = 0.03
    power_coefficient: float = 7.0  #: k_p [W / N^1.5]
    initial_charge: float = 1.0  #: state of charge at start, 0..1

    def __post_init__(self) -> None:
        check_finite("a_f", self.a_f)
        check_finite("b_f", self.b_f)
        if len(self.a_f) != len(self.b_f):
            raise FieldError("b_f", self.b_f, f"needs as many values as a_f ({len(self.a_f)})")
        if self.cells < 1:
            raise FieldError("cells", self.cells, "must be >= 1")
        _pos("cell_full_v", self.cell_full_v)
        _pos("cell_empty_v", self.cell_empty_v)
        if self.cell_empty_v >= self.cell_full_v:
            raise FieldError("cell_empty_v", self.cell_empty_v, "must be below cell_full_v")
        _pos("capacity_mah", self.capacity_mah)
        _nonneg("internal_resistance_ohm", self.internal_resistance_ohm)
        _nonneg("power_coefficient", self.power_coefficient)
        check_finite("initial_charge", self.initial_charge)
        if not 0.0 <= self.initial_charge <= 1.0:
            raise FieldError("initial_charge", self.initial_charge, "must be in [0, 1]")
        for i, (a, b) in enumerate(zip(self.a_f, self.b_f)):
            if a * self.cells * self.cell_full_v + b <= 0:
                raise FieldError(f"a_f[{i}]", a, "gives f_max <= 0 on a full battery")


class AttitudeGains(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Attitude (3.39) and rate PID (3.40) gains, PX4-like, per body axis x, y, z."""

    tau: list[float] = msgspec.field(default_factory=lambda: [0.15, 0.15, 0.35])  #: τ of (3.39) [s]
    rate_max: list[float] = msgspec.field(default_factory=lambda: [3.8, 3.8, 3.5])  #: [rad/s]
    kp: list[float] = msgspec.field(default_factory=lambda: [0.15, 0.15, 0.2])  #: K_P [N m / (rad/s)]
    ki: list[float] = msgspec.field(default_factory=lambda: [0.2, 0.2, 0.1])  #: K_I
    kd: list[float] = msgspec.field(default_factory=lambda: [0.003, 0.003, 0.0])  #: K_D
    integrator_limit: list[float] = msgspec.field(default_factory=lambda: [0.3, 0.3, 0.3])  #: [N m]

    def __post_init__(self) -> None:
        for name in ("tau", "rate_max", "kp", "ki", "kd", "integrator_limit"):
            v = getattr(self, name)
            check_finite(name, v)
            if len(v) != 3:
                raise FieldError(name, v, "needs 3 values (x, y, z)")
            if min(v) < 0:
                raise FieldError(name, v, "must be >= 0")
        if min(self.tau) <= 0:
            raise FieldError("tau", self.tau, "must be > 0")


class NoiseConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Sensor and estimate noise (standard deviations)."""

    gyro_rad_s: float = 0.003
    gyro_bias_rad_s: float = 0.002
    accel_m_s2: float = 0.05
    attitude_deg: float = 0.5  #: EKF attitude error (random walk bounded to this std)
    velocity_m_s: float = 0.02  #: EKF velocity error
    position_m: float = 0.02  #: EKF position error (vision / mocap fused, 4.4.1: 2 cm)
    seed: int = 1

    def __post_init__(self) -> None:
        for name in ("gyro_rad_s", "gyro_bias_rad_s", "accel_m_s2", "attitude_deg", "velocity_m_s", "position_m"):
            _nonneg(name, getattr(self, name))
        _seed(self.seed)


class AutopilotConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """The built-in PX4-like autopilot."""

    rate_hz: float = 250.0  #: attitude/rate loop rate (sec. 3.3.3)
    gains: AttitudeGains = msgspec.field(default_factory=AttitudeGains)
    #: COM_OF_LOSS_T: short, so that a quadrotor whose agent is gone is held by its own
    #: AUTO.LAND before its leg swings (0.5 s was too long, docs/failsafes.md); the other
    #: agents hand theirs to AUTO.LAND after failsafe.peer_lost_s (0.5 s)
    offboard_loss_timeout_s: float = 0.3
    #: MPC_LAND_SPEED: AUTO.LAND descent [m/s]; the agents' failsafe descent reads it
    land_speed_mps: float = 0.5
    #: MPC_XY_P, MPC_XY_VEL_P_ACC: PX4's horizontal position and velocity gains, at the top
    #: of PX4's ranges (2.0, 5.0; PX4's defaults 0.95, 1.8): in a failsafe AUTO.LAND every
    #: quadrotor holds its corner against its leg's pull (docs/failsafes.md)
    xy_p: float = 2.0
    xy_vel_p: float = 5.0
    max_tilt_deg: float = 60.0  #: arming/attitude sanity limit

    def __post_init__(self) -> None:
        _pos("rate_hz", self.rate_hz)
        _pos("offboard_loss_timeout_s", self.offboard_loss_timeout_s)
        _pos("land_speed_mps", self.land_speed_mps)
        _pos("xy_p", self.xy_p)
        _pos("xy_vel_p", self.xy_vel_p)
        _pos("max_tilt_deg", self.max_tilt_deg)


class MavlinkConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """PX4-like offboard ports: the autopilot i binds ``local_port_base + i``
    and sends to ``remote_host:remote_port_base + i`` (PX4 SITL: 14580 / 14540)."""

    remote_host: str = "127.0.0.1"
    remote_port_base: int = 14540
    local_port_base: int = 14580
    sysid_base: int = 1

    def __post_init__(self) -> None:
        for name in ("remote_port_base", "local_port_base"):
            v = getattr(self, name)
            if not 1 <= v <= 65000:
                raise FieldError(name, v, "must be a UDP port in 1..65000")
        if not 1 <= self.sysid_base <= 240:
            raise FieldError("sysid_base", self.sysid_base, "must be in 1..240")


class OcclusionWindow(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """The marker hidden from the listed agents (all if empty) for ``[start_s, end_s)``."""

    start_s: float
    end_s: float
    agents: list[int] = msgspec.field(default_factory=list)

    def __post_init__(self) -> None:
        check_finite("start_s", self.start_s)
        check_finite("end_s", self.end_s)
        if self.end_s <= self.start_s:
            raise FieldError("end_s", self.end_s, "must be after start_s")


class CameraSimConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Synthetic onboard cameras (frames of the marker from the true poses)."""

    enabled: bool = False
    rate_hz: float = 20.0  #: frame rate (thesis: 20 Hz control, 10 iterations = 0.5 s)
    latency_s: float = 0.03  #: capture → delivery to the agent
    noise_std: float = 2.0  #: Gaussian sensor noise [gray levels]
    exposure_s: float = 0.008  #: motion blur = image-plane speed x exposure
    dropout_prob: float = 0.02  #: a frame is lost
    lighting_gain_std: float = 0.08  #: slowly varying gain around 1 (lighting changes)
    lighting_time_s: float = 3.0  #: correlation time of the lighting
    occlusions: list[OcclusionWindow] = msgspec.field(default_factory=list)
    seed: int = 7

    def __post_init__(self) -> None:
        _pos("rate_hz", self.rate_hz)
        for name in ("latency_s", "noise_std", "exposure_s", "lighting_gain_std"):
            _nonneg(name, getattr(self, name))
        _pos("lighting_time_s", self.lighting_time_s)
        _seed(self.seed)
        check_finite("dropout_prob", self.dropout_prob)
        if not 0.0 <= self.dropout_prob <= 1.0:
            raise FieldError("dropout_prob", self.dropout_prob, "must be in [0, 1]")


class WindConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Wind: mean + gusts (Ornstein–Uhlenbeck per axis), quadratic drag on each body."""

    enabled: bool = False
    mean_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: world ENU
    gust_std_m_s: float = 1.0
    gust_time_s: float = 2.0
    quad_drag: float = 0.03  #: ½ ρ C_d A of a quadrotor [N / (m/s)²]
    platform_drag: float = 0.01  #: of the platform [N / (m/s)²]
    seed: int = 3

    def __post_init__(self) -> None:
        check_finite("mean_m_s", list(self.mean_m_s))
        for name in ("gust_std_m_s", "quad_drag", "platform_drag"):
            _nonneg(name, getattr(self, name))
        _pos("gust_time_s", self.gust_time_s)
        _seed(self.seed)


class PayloadConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """A mass rigidly attached to the platform mid-flight (thesis Exp. II, 4.4.2: 200 g, 400 g)."""

    mass_kg: float = 0.2
    attach_s: float = 10.0
    detach_s: float | None = None
    offset_m: tuple[float, float, float] = (0.0, 0.0, -0.10)  #: in the platform frame F_p

    def __post_init__(self) -> None:
        _pos("mass_kg", self.mass_kg)
        check_finite("attach_s", self.attach_s)
        if self.attach_s < 0:
            raise FieldError("attach_s", self.attach_s, "must be >= 0 s (from the start, or the take-off in a scenario)")
        check_finite("offset_m", list(self.offset_m))
        if self.detach_s is not None and self.detach_s <= self.attach_s:
            raise FieldError("detach_s", self.detach_s, "must be after attach_s")


class BoardConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """A stiff static board (box) for contact experiments (thesis Exp. IV)."""

    center_m: tuple[float, float, float] = (0.0, 0.0, 2.0)  #: world ENU
    half_size_m: tuple[float, float, float] = (0.5, 0.5, 0.01)
    euler_zyx_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: roll, pitch, yaw
    stiffness_time_s: float = 0.004  #: MuJoCo solref time constant (stiff)

    def __post_init__(self) -> None:
        check_finite("center_m", list(self.center_m))
        check_finite("euler_zyx_deg", list(self.euler_zyx_deg))
        for i, h in enumerate(self.half_size_m):
            _pos(f"half_size_m[{i}]", h)
        _pos("stiffness_time_s", self.stiffness_time_s)


class WorldConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Disturbances and objects of the world (all off by default)."""

    wind: WindConfig = msgspec.field(default_factory=WindConfig)
    payloads: list[PayloadConfig] = msgspec.field(default_factory=list)
    board: BoardConfig | None = None


class SitlConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Top level of ``config/sitl.yaml``."""

    physics: PhysicsConfig = msgspec.field(default_factory=PhysicsConfig)
    rotors: RotorConfig = msgspec.field(default_factory=RotorConfig)
    battery: BatteryConfig = msgspec.field(default_factory=BatteryConfig)
    autopilot: AutopilotConfig = msgspec.field(default_factory=AutopilotConfig)
    noise: NoiseConfig = msgspec.field(default_factory=NoiseConfig)
    mavlink: MavlinkConfig = msgspec.field(default_factory=MavlinkConfig)
    cameras: CameraSimConfig = msgspec.field(default_factory=CameraSimConfig)
    world: WorldConfig = msgspec.field(default_factory=WorldConfig)

    def __post_init__(self) -> None:
        ratio = self.autopilot.rate_hz * self.physics.timestep
        if abs(1.0 / ratio - round(1.0 / ratio)) > 1e-9:
            raise FieldError(
                "autopilot.rate_hz", self.autopilot.rate_hz, "physics rate must be an integer multiple of it"
            )


def load_sitl_config(path: str | Path) -> SitlConfig:
    """Read and validate a simulator YAML file (see ``config/sitl.yaml``)."""
    return load(path, SitlConfig)
