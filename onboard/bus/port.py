"""The agent's :class:`~onboard.runtime.ports.BusPort` on zenoh.

Polled inboxes (decoded on the agent's loop thread, no zenoh callback runs
Python in the agent) for the peers' ζ_j, the teleop reference and the
commands; typed publishers for ζ_i, telemetry and acknowledgements; the
agent's liveliness token.
"""

from __future__ import annotations

from onboard.bus import keys
from onboard.bus.session import Bus
from onboard.messages import AgentInfo, AgentTelemetry, Command, CommandAck, Teleop
from onboard.runtime.types import Received

__all__ = ["ZenohBusPort"]


class ZenohBusPort:
    """Agent ``index`` of robot ``bus.cfg.robot`` (n agents) on an open :class:`Bus`."""

    def __init__(self, bus: Bus, index: int, n: int) -> None:
        self.bus = bus
        r = bus.cfg.robot
        self._info_keys = [keys.agent_info(r, j) for j in range(n)]
        self._teleop_key = keys.teleop(r)
        # our own ζ is on that key too, and the core ignores it (a ζ forged on it comes from another session)
        self.peers_in = bus.inbox(keys.all_agents(r, "info"), AgentInfo, polled=True, remote_only=True)
        self.teleop_in = bus.inbox(self._teleop_key, Teleop, polled=True)
        self.cmd_in = bus.inbox(keys.command(r), Command, polled=True, queue=64, restart_after_s=0.0)
        self.info_out = bus.publisher(keys.agent_info(r, index), AgentInfo)
        self.telem_out = bus.publisher(keys.agent_telemetry(r, index), AgentTelemetry)
        self.ack_out = bus.publisher(keys.agent_ack(r, index), CommandAck)
        self.token = bus.token(keys.agent_alive(r, index))

    def peers(self, now: float) -> list[Received[AgentInfo] | None]:
        latest = self.peers_in.latest
        return [latest(k) for k in self._info_keys]

    def teleop(self, now: float) -> Received[Teleop] | None:
        return self.teleop_in.latest(self._teleop_key)

    def commands(self, now: float) -> list[Command]:
        return [r.msg for r in self.cmd_in.drain()]

    def rx_dropped(self) -> int:
        return self.peers_in.drops.total + self.teleop_in.drops.total + self.cmd_in.drops.total

    def publish_info(self, msg: AgentInfo) -> None:
        self.info_out.put(msg)

    def publish_telemetry(self, msg: AgentTelemetry) -> None:
        self.telem_out.put(msg)

    def publish_ack(self, msg: CommandAck) -> None:
        self.ack_out.put(msg)

    def close(self) -> None:
        self.bus.close()
