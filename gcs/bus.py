"""The ground station's side of the zenoh bus.

One subscription on ``fpr/<robot>/**`` receives everything: each sample is
decoded with the type its key carries (:func:`onboard.bus.keys.message_type`,
validated by :class:`onboard.bus.codec.Codec`; bad payloads are dropped and
counted by reason), recorded (re-encoded as JSON for MCAP), and dispatched to
the health model and the fleet commander. Agent presence comes from zenoh
liveliness tokens ``fpr/<robot>/agent/<i>/alive`` (with history, so agents
already up are seen at start).

What the ground station publishes — teleop and commands — is signed with the
robot's command key (:class:`onboard.auth.Signer`: this process's session, a
new ``seq`` per send, HMAC-SHA256), on typed publishers that attach zenoh's
``source_info`` (per-sender sequence tracking at the agents). Without a key
they go unsigned and the agents refuse them.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path

import msgspec
import zenoh

from onboard.bus import keys
from onboard.bus.codec import Codec, DropCounter, WireFormat
from onboard.auth import Signer, load_key
from onboard.bus.session import BusConfig, TypedPublisher, zenoh_config
from onboard.messages import AgentInfo, AgentTelemetry, BusMessage, Command, CommandAck, MESSAGE_TYPES, Teleop

from .recorder import Recorder

__all__ = ["loopback_config", "GcsLink"]

_log = logging.getLogger("gcs.bus")


def loopback_config(listen: list[str] | None = None, connect: list[str] | None = None) -> zenoh.Config:
    """Peer-mode zenoh config on explicit endpoints (multicast scouting off, 1 s lease),
    built by the bus package's :class:`~onboard.bus.session.BusConfig`."""
    return zenoh_config(BusConfig(listen=list(listen or []), connect=list(connect or [])))


class GcsLink:
    """Bridge a zenoh session to the ground-station components.

    Callbacks (all optional) run on zenoh's threads and must be quick:
    ``on_telemetry(msg, now)``, ``on_info(msg, now)``, ``on_ack(msg)``,
    ``on_alive(agent, alive, now)``.

    ``command_key``: the robot's command key (a key file, or its 32 bytes);
    None: teleop and commands go unsigned (every agent with a key refuses them).
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        recorder: Recorder | None = None,
        wire: WireFormat = "msgpack",
        clock: Callable[[], float] = time.monotonic,
        command_key: str | Path | bytes | None = None,
    ) -> None:
        self.session, self.robot = session, keys.check_robot(robot)
        self.signer: Signer | None = None
        if command_key is not None:
            self.signer = Signer(command_key if isinstance(command_key, bytes) else load_key(command_key))
        self._warned_unsigned = False
        self.recorder, self.clock = recorder, clock
        self.codecs = {t: Codec(t, wire) for t in MESSAGE_TYPES}
        self.drops = DropCounter()
        self.received = 0
        self.on_telemetry: Callable[[AgentTelemetry, float], None] | None = None
        self.on_info: Callable[[AgentInfo, float], None] | None = None
        self.on_ack: Callable[[CommandAck], None] | None = None
        self.on_alive: Callable[[int, bool, float], None] | None = None
        self._lock = threading.Lock()
        self._teleop_pub = self._publisher(keys.teleop(robot), Teleop, wire)
        self._cmd_pub = self._publisher(keys.command(robot), Command, wire)
        self._sub = session.declare_subscriber(keys.robot_all(robot), self._on_sample)
        self._alive = session.liveliness().declare_subscriber(
            keys.all_agents(robot, "alive"), self._on_alive, history=True
        )

    def refresh_alive(self, timeout_s: float = 0.5) -> list[int]:
        """Query the liveliness tokens now (self-healing presence: a token declaration
        racing with our subscription can be missed); marks every answering agent alive."""
        found: list[int] = []
        try:
            replies = self.session.liveliness().get(keys.all_agents(self.robot, "alive"), timeout=timeout_s)
            for reply in replies:
                ok = reply.ok
                if ok is None:
                    continue
                parsed = keys.parse_agent_key(str(ok.key_expr))
                if parsed is not None:
                    found.append(parsed[1])
        except Exception:
            _log.exception("liveliness query failed")
            return found
        if self.on_alive is not None:
            now = self.clock()
            for i in found:
                self.on_alive(i, True, now)
        return sorted(found)

    # ---------------------------------------------------------------- outgoing
    def _publisher(self, key: str, typ: type, wire: WireFormat) -> TypedPublisher:
        """As :meth:`onboard.bus.session.Bus.publisher` (source_info on every sample)."""
        pub = self.session.declare_publisher(key, express=True, congestion_control=zenoh.CongestionControl.DROP)
        return TypedPublisher(pub, typ, wire)

    @property
    def auth_session(self) -> int:
        """This ground station's signing session (0: unsigned)."""
        return self.signer.session if self.signer is not None else 0

    def _sign(self, msg):
        if self.signer is not None:
            return self.signer.sign(msg)
        if not self._warned_unsigned:
            self._warned_unsigned = True
            _log.warning("no command_key: teleop and commands go unsigned, every agent refuses them "
                         "(docs/security.md)")
        return msg

    def publish_teleop(self, msg: Teleop) -> Teleop:
        """Sign (a new seq) and publish; returns what was published."""
        msg = self._sign(msg)
        self._teleop_pub.put(msg)
        return msg

    def send_command(self, msg: Command) -> Command:
        """Sign (a new seq: a re-send is a new message with the same id) and publish;
        returns what was published."""
        msg = self._sign(msg)
        self._cmd_pub.put(msg)
        return msg

    # ---------------------------------------------------------------- incoming
    def _on_alive(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse_agent_key(str(sample.key_expr))
        if parsed is None:
            return
        alive = sample.kind == zenoh.SampleKind.PUT
        if self.recorder is not None:  # presence changes are part of the record too
            self.recorder.record(str(sample.key_expr), b'{"alive": true}' if alive else b'{"alive": false}')
        if self.on_alive is not None:
            self.on_alive(parsed[1], alive, self.clock())

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            self._dispatch(str(sample.key_expr), sample.payload.to_bytes())
        except Exception:  # a bad sample never kills the subscription
            _log.exception("bus sample handling failed")
            with self._lock:
                self.drops["handler"] += 1

    def _dispatch(self, key: str, data: bytes) -> None:
        now = self.clock()
        with self._lock:
            self.received += 1
        typ = keys.message_type(key)
        msg: BusMessage | None = None
        if typ is not None:
            with self._lock:
                msg = self.codecs[typ].try_decode(data, self.drops)
            if msg is None:
                return
        if self.recorder is not None:
            if msg is not None:
                self.recorder.record_struct(key, msg)
            else:
                self.recorder.record(key, _as_json(data))
        if isinstance(msg, AgentTelemetry) and self.on_telemetry:
            self.on_telemetry(msg, now)
        elif isinstance(msg, AgentInfo) and self.on_info:
            self.on_info(msg, now)
        elif isinstance(msg, CommandAck) and self.on_ack:
            self.on_ack(msg)

    def close(self) -> None:
        for x in (self._alive, self._sub, self._teleop_pub, self._cmd_pub):
            try:
                x.undeclare()
            except Exception:
                pass  # TypedPublisher.undeclare never raises; zenoh's may


def _as_json(data: bytes) -> bytes:
    """Untyped payload (unknown key) as JSON: JSON as is, msgpack converted, else wrapped."""
    try:
        json.loads(data)
        return data
    except (ValueError, UnicodeDecodeError):
        pass
    try:
        return msgspec.json.encode(msgspec.msgpack.decode(data))
    except Exception:
        return msgspec.json.encode({"raw_hex": data.hex()})
