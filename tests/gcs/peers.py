"""TEST PEERS (not the real onboard agent): minimal zenoh agents that answer
ground-station commands and publish telemetry, for the gcs tests only."""

from __future__ import annotations

import itertools
import threading

import zenoh

from onboard.bus import keys
from onboard.bus.codec import Codec, DropCounter
from onboard.messages import AgentTelemetry, Command, CommandAck

from gcs.bus import loopback_config
from tests.ports import free_tcp_port


free_port = free_tcp_port


class FakeAgent:
    """Test peer: liveliness token, acks every command addressed to it (unless mute)."""

    def __init__(self, robot: str, agent: int, endpoint: str, mute: bool = False, refuse: str = "") -> None:
        self.robot, self.agent, self.mute, self.refuse = robot, agent, mute, refuse
        self.session = zenoh.open(loopback_config(connect=[endpoint]))
        self.cmd = Codec(Command)
        self.ack = Codec(CommandAck)
        self.tel = Codec(AgentTelemetry)
        self.drops = DropCounter()
        self.handled: dict[int, str] = {}  # command id -> action (each id acted on once)
        self.received = 0
        self.state = "ready"
        self._seq = itertools.count()
        self._lock = threading.Lock()
        self._sub = self.session.declare_subscriber(keys.command(robot), self._on_cmd)
        self._token = self.session.liveliness().declare_token(keys.agent_alive(robot, agent))

    def _on_cmd(self, sample: zenoh.Sample) -> None:
        msg = self.cmd.try_decode(sample.payload.to_bytes(), self.drops)
        if msg is None or not msg.addresses(self.agent):
            return
        with self._lock:
            self.received += 1
            if msg.id not in self.handled:
                self.handled[msg.id] = msg.action
                if msg.action != self.refuse:
                    self.state = {"arm": "armed", "offboard": "offboard", "land": "landing",
                                  "disarm": "disarmed", "kill": "disarmed"}[msg.action]
        if self.mute:
            return
        result = "rejected" if msg.action == self.refuse else "accepted"
        ack = CommandAck(id=msg.id, agent=self.agent, action=msg.action, result=result, state=self.state,
                         reason="test peer refuses" if result == "rejected" else "", seq=next(self._seq))
        self.session.put(keys.agent_ack(self.robot, self.agent), self.ack.encode(ack))

    def publish_telemetry(self, **kw) -> None:
        t = AgentTelemetry(agent=self.agent, state=self.state, seq=next(self._seq), **kw)  # type: ignore[arg-type]
        self.session.put(keys.agent_telemetry(self.robot, self.agent), self.tel.encode(t))

    def close(self) -> None:
        self._token.undeclare()
        self._sub.undeclare()
        self.session.close()
