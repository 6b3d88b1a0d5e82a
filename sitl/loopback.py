"""In-process ports, so that lockstep simulation drives the shipped agent.

The agent (:class:`onboard.runtime.core.AgentCore` behind
:class:`onboard.runtime.driver.AgentDriver`) talks through two ports; on the
Raspberry Pi they are the MAVLink link and the zenoh bus. Here, on the
simulator clock and without sockets:

* :class:`LoopbackAutopilot` — the agent's
  :class:`~onboard.runtime.ports.AutopilotPort` on a built-in
  :class:`~sitl.autopilot.autopilot.Autopilot` of the same process: its
  estimate, battery, modes and land detector as a
  :class:`~onboard.runtime.types.VehicleState` (z-up frames: the autopilot
  already speaks them), commands answered at once with its MAV_RESULT;
* :class:`BusHub` — what zenoh carries between the agents and the ground
  station, delivered at once; ``link`` decides, message by message, whether a
  link is up (comm-cut faults). :meth:`BusHub.port` is agent i's
  :class:`~onboard.runtime.ports.BusPort`. Its ``command_key`` is the robot's
  command key of this in-process world: the scripted ground station signs with
  it and the agents verify with it (:mod:`onboard.auth`), as on the robot.

No logic of the agent lives here: these are transports.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from onboard.auth import new_key
from onboard.bus import keys
from onboard.link.config import LinkConfig
from onboard.link.px4 import decode_custom_mode
from onboard.messages import AgentInfo, AgentTelemetry, Command, CommandAck, Teleop
from onboard.model.rotations import rotate_inv_f
from onboard.runtime.types import LANDED_IN_AIR, LANDED_ON_GROUND, Received, VehicleState
from sitl.autopilot.autopilot import Autopilot, MainMode, MavResult, SubMode

__all__ = ["Answer", "LoopbackAutopilot", "BusHub", "LoopbackBusPort", "LinkFilter"]

_STREAM_GAP_S = 0.5  # as onboard.link.mavlink_link: a longer gap means the stream stopped
_PARAMS = LinkConfig().params  # the autopilot parameters the agent reads


@dataclass(frozen=True)
class Answer:
    """An autopilot command answered at once (the :class:`~onboard.runtime.ports.Pending` protocol)."""

    name: str
    result: int

    @property
    def done(self) -> bool:
        return True

    @property
    def accepted(self) -> bool:
        return self.result == MavResult.ACCEPTED

    def describe(self) -> str:
        try:
            return f"{self.name}: {MavResult(self.result).name}"
        except ValueError:
            return f"{self.name}: {self.result}"


def _t3(a: np.ndarray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


class LoopbackAutopilot:
    """Agent i's autopilot port on a built-in autopilot in this process.

    ``prestream_s``: setpoints streamed before OFFBOARD may be asked for (the
    link's ``offboard_prestream_s``). ``frozen_battery``: the agent keeps
    reading the first voltage it saw (a fixed f_max, Appendix C without
    regulation, Fig. 3.5).
    """

    def __init__(self, ap: Autopilot, prestream_s: float = 0.5, frozen_battery: bool = False) -> None:
        self.ap = ap
        self.prestream_s = prestream_s
        self.frozen_battery = frozen_battery
        self.drops: dict[str, int] = {}
        self.setpoints = 0
        self.state = VehicleState()
        self._stream_start: float | None = None
        self._t_last_sp = -math.inf
        self._battery_v: float | None = None

    def poll(self, now: float) -> VehicleState:
        ap, st = self.ap, self.state
        est = ap.estimate
        if est is None:
            st.alive = False
            return st
        st.detected = st.alive = True
        st.autopilot, st.vehicle_type = 12, 2  # MAV_AUTOPILOT_PX4, MAV_TYPE_QUADROTOR
        st.armed = ap.armed
        st.main_mode, st.sub_mode, st.mode = decode_custom_mode(ap.custom_mode())
        landed_state = getattr(ap, "landed_state", None)
        st.landed_state = int(landed_state) if landed_state is not None else (
            LANDED_ON_GROUND if ap.landed else LANDED_IN_AIR)
        q = (float(est.quat[0]), float(est.quat[1]), float(est.quat[2]), float(est.quat[3]))
        st.q_enu_flu = q
        st.omega_flu = _t3(est.omega_rad_s)
        st.gyro_flu = _t3(est.gyro_rad_s)
        st.accel_flu = _t3(est.acc_m_s2)
        st.p_enu = _t3(est.position_m)
        st.v_enu = _t3(est.velocity_m_s)
        st.v_body_flu = rotate_inv_f(q, st.v_enu)
        st.t_attitude = st.t_imu = st.t_velocity = st.t_heartbeat = st.t_rx = now
        bat = ap.battery
        if bat is not None:
            v = float(bat.voltage_v)
            if self._battery_v is None or not self.frozen_battery:
                self._battery_v = v
            st.battery_v = self._battery_v
            st.battery_remaining = float(bat.remaining)
            st.t_battery = now
        for name in _PARAMS:  # what the agent's link reads (onboard.link.config.LinkConfig.params)
            st.params[name] = float(ap.params.value(name))
        st.status_texts = [t for _, t in list(ap.status_texts)[-20:]]
        if now - self._t_last_sp > _STREAM_GAP_S:
            self._stream_start = None
        return st

    def take_events(self) -> list[str]:
        """Link events (detected, lost): none in process."""
        return []

    def send_attitude_target(self, now: float, q_enu_flu: tuple[float, ...], thrust_norm: float) -> bool:
        if not (math.isfinite(thrust_norm) and all(math.isfinite(c) for c in q_enu_flu)):
            self.drops["bad_setpoint"] = self.drops.get("bad_setpoint", 0) + 1
            return False
        self.ap.offboard_attitude(q_enu_flu, thrust_norm)
        if self._stream_start is None:
            self._stream_start = now
        self._t_last_sp = now
        self.setpoints += 1
        return True

    def setpoint_stream_running(self, now: float) -> bool:
        return self._stream_start is not None and now - self._stream_start >= self.prestream_s

    def arm(self, now: float) -> Answer:
        return Answer("arm", int(self.ap.arm()))

    def disarm(self, now: float, force: bool = False) -> Answer:
        return Answer("force_disarm" if force else "disarm", int(self.ap.disarm(force=force)))

    def set_offboard(self, now: float) -> Answer:
        return Answer("offboard", int(self.ap.set_mode(int(MainMode.OFFBOARD))))

    def land(self, now: float) -> Answer:
        return Answer("px4_land", int(self.ap.set_mode(int(MainMode.AUTO), int(SubMode.LAND))))

    def close(self) -> None:
        """Nothing to release."""


#: ``link(kind, src, dst, now) -> bool``: is this message delivered? ``kind`` is
#: "info", "teleop", "command", "ack" or "telemetry"; src/dst are agent indices,
#: -1 for the ground station
LinkFilter = Callable[[str, int, int, float], bool]


def _all_up(kind: str, src: int, dst: int, now: float) -> bool:
    return True


@dataclass
class BusHub:
    """The bus between ``n`` agents and one ground station, in process, on ``clock``."""

    n: int
    clock: Callable[[], float]
    robot: str = "fpr"
    link: LinkFilter = _all_up
    #: the robot's command key in this process (a fresh one per hub)
    command_key: bytes = field(default_factory=new_key, repr=False)
    #: agent i's view: the latest ζ_j of every agent j
    info_rx: list[list[Received[AgentInfo] | None]] = field(init=False)
    teleop_rx: list[Received[Teleop] | None] = field(init=False)
    commands_rx: list[list[Command]] = field(init=False)
    #: the ground station's view
    acks: list[CommandAck] = field(default_factory=list)
    telemetry: list[AgentTelemetry | None] = field(init=False)
    infos: list[AgentInfo | None] = field(init=False)

    def __post_init__(self) -> None:
        self.info_rx = [[None] * self.n for _ in range(self.n)]
        self.teleop_rx = [None] * self.n
        self.commands_rx = [[] for _ in range(self.n)]
        self.telemetry = [None] * self.n
        self.infos = [None] * self.n
        self._info_keys = [keys.agent_info(self.robot, j) for j in range(self.n)]
        self._teleop_key = keys.teleop(self.robot)

    def port(self, i: int) -> LoopbackBusPort:
        return LoopbackBusPort(self, i)

    # -- the ground station's side -------------------------------------------
    def publish_teleop(self, msg: Teleop) -> None:
        now = self.clock()
        for i in range(self.n):
            if self.link("teleop", -1, i, now):
                self.teleop_rx[i] = Received(msg, self._teleop_key, now)

    def send_command(self, cmd: Command) -> None:
        now = self.clock()
        for i in range(self.n):
            if self.link("command", -1, i, now):
                self.commands_rx[i].append(cmd)

    def acks_for(self, cid: int) -> dict[int, CommandAck]:
        return {a.agent: a for a in self.acks if a.id == cid}

    # -- the agents' side ------------------------------------------------------
    def _info(self, src: int, msg: AgentInfo) -> None:
        now = self.clock()
        rec = Received(msg, self._info_keys[src], now)
        for dst in range(self.n):
            if dst != src and self.link("info", src, dst, now):
                self.info_rx[dst][src] = rec
        if self.link("info", src, -1, now):
            self.infos[src] = msg

    def _telemetry(self, src: int, msg: AgentTelemetry) -> None:
        if self.link("telemetry", src, -1, self.clock()):
            self.telemetry[src] = msg

    def _ack(self, src: int, msg: CommandAck) -> None:
        if self.link("ack", src, -1, self.clock()):
            self.acks.append(msg)


class LoopbackBusPort:
    """Agent i's :class:`~onboard.runtime.ports.BusPort` on a :class:`BusHub`."""

    def __init__(self, hub: BusHub, i: int) -> None:
        self.hub, self.i = hub, i

    def peers(self, now: float) -> list[Received[AgentInfo] | None]:
        return self.hub.info_rx[self.i]

    def teleop(self, now: float) -> Received[Teleop] | None:
        return self.hub.teleop_rx[self.i]

    def commands(self, now: float) -> list[Command]:
        q = self.hub.commands_rx[self.i]
        out, q[:] = list(q), []
        return out

    def rx_dropped(self) -> int:
        return 0

    def publish_info(self, msg: AgentInfo) -> None:
        self.hub._info(self.i, msg)

    def publish_telemetry(self, msg: AgentTelemetry) -> None:
        self.hub._telemetry(self.i, msg)

    def publish_ack(self, msg: CommandAck) -> None:
        self.hub._ack(self.i, msg)

    def close(self) -> None:
        """Nothing to release."""
