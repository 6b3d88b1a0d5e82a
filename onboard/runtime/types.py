"""The agent's own types: what flows into and out of :class:`~onboard.runtime.core.AgentCore`.

No I/O and no wire or MAVLink types here. The ports (:mod:`onboard.runtime.ports`)
translate: the MAVLink link fills a :class:`VehicleState` (z-up frames only),
the bus delivers :class:`Received` messages of :mod:`onboard.messages` (ζ_j
is :class:`~onboard.messages.AgentInfo`, eq. 4.36), the camera delivers
:class:`~onboard.estimation.camera.Frame` objects.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Generic, Literal, TypeVar

import msgspec

from onboard.control.config import Law
from onboard.estimation.camera import Frame
from onboard.messages import AgentInfo, AgentTelemetry, Command, CommandAck, Teleop

__all__ = [
    "VehicleState",
    "Estimate",
    "Reference",
    "Setpoint",
    "Received",
    "AutopilotRequest",
    "RequestResult",
    "LoopFigures",
    "CoreInputs",
    "CoreOutputs",
    "MAIN_MODE_OFFBOARD",
    "LANDED_ON_GROUND",
    "LANDED_IN_AIR",
]

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]
M = TypeVar("M")

#: PX4 custom main mode OFFBOARD (px4_custom_mode.h)
MAIN_MODE_OFFBOARD = 6
#: MAV_LANDED_STATE values the agent reads (0 unknown, 3 takeoff, 4 landing)
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2


@dataclass
class VehicleState:
    """What the autopilot told us, in z-up frames (world ENU, body FLU). Times: ``now`` of the poll."""

    detected: bool = False
    alive: bool = False
    autopilot: int = -1
    vehicle_type: int = -1
    armed: bool = False
    main_mode: int = 0                   # PX4 custom main mode (6 = OFFBOARD)
    sub_mode: int = 0
    mode: str = ""
    landed_state: int = 0                # MAV_LANDED_STATE (0 unknown, 1 on ground, 2 in air, 3 takeoff, 4 landing)
    q_enu_flu: Quat = (1.0, 0.0, 0.0, 0.0)
    omega_flu: Vec3 = (0.0, 0.0, 0.0)
    t_attitude: float = -math.inf
    gyro_flu: Vec3 = (0.0, 0.0, 0.0)
    accel_flu: Vec3 = (0.0, 0.0, 0.0)
    t_imu: float = -math.inf
    p_enu: Vec3 = (0.0, 0.0, 0.0)
    v_enu: Vec3 = (0.0, 0.0, 0.0)
    v_body_flu: Vec3 = (0.0, 0.0, 0.0)  # ^{bi}v_i of eq. (4.23)
    t_velocity: float = -math.inf
    battery_v: float = 0.0
    battery_remaining: float = -1.0      # 0..1, -1 unknown
    battery_current_a: float = -1.0
    t_battery: float = -math.inf
    t_heartbeat: float = -math.inf
    t_rx: float = -math.inf
    params: dict[str, float] = field(default_factory=dict)
    status_texts: list[str] = field(default_factory=list)

    @property
    def offboard(self) -> bool:
        return self.main_mode == MAIN_MODE_OFFBOARD


@dataclass(frozen=True, slots=True)
class Estimate:
    """This agent's reconstruction (thesis 4.2): its ζ_i (4.36) and the health of its sensing.

    ``zeta.thrust_n`` is filled in by the core (the last thrust it commanded);
    ``zeta.platform_rp_rad`` is the platform roll/pitch in F_Fp (4.21).
    """

    zeta: AgentInfo
    marker_age_s: float = 0.0            # since the last accepted marker detection
    detection_rate_hz: float = 0.0
    ekf_stale: bool = False              # beyond the EKF's staleness limit
    innovation_d2: float = float("nan")  # Mahalanobis² yᵀS⁻¹y of the last marker correction (χ² gate, 4.16)


@dataclass
class Reference:
    """χ^d and χ̇^d (4.25, length 6+n) plus the interaction and scheme choices."""

    chi_d: list[float]
    chi_d_dot: list[float]
    wrench_d: tuple[float, ...] = (0.0,) * 6
    contact_force_n: float = 0.0         # desired contact force f_c^d (3.43)
    law: Law = Law.PID                   # the control law of this step
    comm_mode: str = "NC"                # "auto" | "C" | "NC" (requested; the core decides)


@dataclass
class Setpoint:
    """What goes to the autopilot (z-up: attitude FLU in the local ENU frame, w first)."""

    q_local: Quat
    thrust_n: float                      # f^d_{t,i}
    thrust_norm: float                   # u_f in 0..1 (C.1)
    f_max_n: float = 0.0                 # f_max(V) used (C.2)
    comm_mode: str = "NC"
    flags: list[str] = field(default_factory=list)


class Received(msgspec.Struct, Generic[M]):
    """A validated bus message, its key and its arrival time on the receiver's clock
    (staleness is always judged on the arrival time)."""

    msg: M
    key: str
    t_rx: float


AutopilotAction = Literal["arm", "disarm", "force_disarm", "offboard", "land"]


@dataclass(frozen=True, slots=True)
class AutopilotRequest:
    """A command the core asks the autopilot port to send; answered by a :class:`RequestResult`."""

    action: AutopilotAction
    token: int


@dataclass(frozen=True, slots=True)
class RequestResult:
    """The autopilot's answer to request ``token`` (COMMAND_ACK, a timeout, a local refusal)."""

    token: int
    accepted: bool
    detail: str = ""


@dataclass(frozen=True, slots=True)
class LoopFigures:
    """The rate loop's statistics, reported in telemetry (:class:`onboard.runtime.loop.LoopStats`)."""

    rate_hz: float = 0.0
    period_mean_s: float = 0.0
    jitter_p99_s: float = 0.0
    overruns: int = 0


@dataclass
class CoreInputs:
    """Everything one core step sees."""

    vehicle: VehicleState
    #: the latest ζ_j of every agent with its arrival time (None: never heard; own entry ignored)
    peers: Sequence[Received[AgentInfo] | None]
    teleop: Received[Teleop] | None = None
    commands: Sequence[Command] = ()
    #: answers to earlier :class:`AutopilotRequest`s
    results: Sequence[RequestResult] = ()
    frames: Sequence[Frame] = ()
    #: the link has streamed setpoints long enough for PX4 to accept OFFBOARD
    stream_running: bool = False
    #: the link's own events since the last step (logged)
    link_events: Sequence[str] = ()
    link_rx_dropped: int = 0
    bus_rx_dropped: int = 0
    loop: LoopFigures = LoopFigures()


@dataclass
class CoreOutputs:
    """What one core step asks the ports to do."""

    setpoint: Setpoint | None = None
    requests: list[AutopilotRequest] = field(default_factory=list)
    info: AgentInfo | None = None
    acks: list[CommandAck] = field(default_factory=list)
    telemetry: AgentTelemetry | None = None
