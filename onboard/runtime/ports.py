"""What the agent plugs in and what it talks through (small protocols).

Plugged into :class:`~onboard.runtime.core.AgentCore` (pure, no I/O):

* :class:`StateEstimator` — the own part of ζ_i (4.36) and its health each step
  (:mod:`onboard.runtime.sensing`: ArUco + EKF + reconstruction, or the
  labelled placeholder);
* :class:`ControlLaw` — the setpoint (:mod:`onboard.runtime.control_law`: the
  decentralized C/NC/impedance controller of :mod:`onboard.control`, or the
  labelled placeholder).

Ports the :class:`~onboard.runtime.driver.AgentDriver` moves data through, the
same for the Raspberry Pi and for the simulator:

* :class:`AutopilotPort` — :class:`onboard.link.mavlink_link.MavLink` (PX4 over
  MAVLink) on the Pi and with any MAVLink autopilot; ``sitl.loopback`` in
  process for lockstep scenarios;
* :class:`BusPort` — :class:`onboard.bus.port.ZenohBusPort` (zenoh) or
  ``sitl.loopback``'s in-process hub;
* a camera, :class:`onboard.estimation.camera.CameraSource`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from onboard.estimation.camera import Frame
from onboard.messages import AgentInfo, AgentTelemetry, Command, CommandAck, Teleop
from onboard.runtime.types import Estimate, Received, Reference, Setpoint, VehicleState

__all__ = ["StateEstimator", "ControlLaw", "Pending", "AutopilotPort", "BusPort"]


class StateEstimator(Protocol):
    def update(self, t: float, vehicle: VehicleState, frames: Sequence[Frame],
               platform_v_fp: Sequence[float] = (0.0, 0.0, 0.0)) -> Estimate | None:
        """Own estimate at ``t`` from the autopilot's state and the camera frames
        since the last call (None: not initialised yet); ``platform_v_fp``: the
        platform's velocity in F_Fp the agent's reference commands (4.25), for a
        relative pose that is a prediction (marker lost)."""


class ControlLaw(Protocol):
    def step(
        self, t: float, own: Estimate, peers: Sequence[AgentInfo | None], ref: Reference, vehicle: VehicleState
    ) -> Setpoint:
        """One control step; ``peers[j]`` is a fresh ζ_j (own entry ignored), None if stale."""

    def reset(self) -> None:
        """Forget integrators and observer state (called when OFFBOARD starts)."""


class Pending(Protocol):
    """An autopilot command waiting for its answer."""

    @property
    def done(self) -> bool: ...
    @property
    def accepted(self) -> bool: ...
    def describe(self) -> str: ...


class AutopilotPort(Protocol):
    """The agent's autopilot (z-up frames only: the port converts)."""

    @property
    def drops(self) -> dict[str, int]: ...
    def poll(self, now: float) -> VehicleState: ...
    def take_events(self) -> list[str]: ...
    def send_attitude_target(self, now: float, q_enu_flu: tuple[float, ...], thrust_norm: float) -> bool: ...
    def setpoint_stream_running(self, now: float) -> bool: ...
    def arm(self, now: float) -> Pending: ...
    def disarm(self, now: float, force: bool = False) -> Pending: ...
    def set_offboard(self, now: float) -> Pending: ...
    def land(self, now: float) -> Pending: ...
    def close(self) -> None: ...


class BusPort(Protocol):
    """The agent's view of the bus: the latest message of each kind, and its outputs."""

    def peers(self, now: float) -> Sequence[Received[AgentInfo] | None]:
        """The latest ζ_j of every agent j (index j; None: never heard)."""

    def teleop(self, now: float) -> Received[Teleop] | None: ...
    def commands(self, now: float) -> list[Command]:
        """Commands received since the last call, oldest first."""

    def rx_dropped(self) -> int:
        """Messages dropped on receipt so far (malformed, duplicate, out of order)."""

    def publish_info(self, msg: AgentInfo) -> None: ...
    def publish_telemetry(self, msg: AgentTelemetry) -> None: ...
    def publish_ack(self, msg: CommandAck) -> None: ...
    def close(self) -> None: ...
