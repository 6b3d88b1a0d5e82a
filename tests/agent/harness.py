"""Test harness: one agent on real UDP (PX4-like peer) and real zenoh sessions."""

from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from onboard.agent import Agent
from onboard.auth import Signer, format_key, new_key
from onboard.bus import keys
from onboard.messages import AgentInfo, AgentTelemetry, Command, CommandAck, Teleop
from onboard.bus.session import Bus, BusConfig
from onboard.configfile import convert
from onboard.model import FPRModel, load_robot
from onboard.runtime.config import AgentConfig
from onboard.runtime.control_law import HoverHoldControl
from onboard.runtime.sensing import PlaceholderEstimator
from tests.link.px4_peer import Px4Peer, free_udp_port
from tests.ports import free_tcp_port

ROBOT_YAML = "config/robot.yaml"


#: the test process's key files (removed when it exits)
_KEYS = tempfile.TemporaryDirectory(prefix="fpr-key-")


def write_command_key(folder: str | Path | None = None) -> tuple[Path, bytes]:
    """A fresh command key file (mode 0600) in ``folder`` (default: the process's temporary one)."""
    d = Path(folder) if folder is not None else Path(tempfile.mkdtemp(dir=_KEYS.name))
    key = new_key()
    p = d / "command.key"
    p.write_text(format_key(key))
    p.chmod(0o600)
    return p, key




class RecordingController:
    """The placeholder controller, remembering the references it was given."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.label = inner.label
        self.refs = []
        self.peers = []

    def reset(self) -> None:
        self.inner.reset()

    def step(self, t, own, peers, ref, vehicle):
        self.refs.append(ref)
        self.peers.append(list(peers))
        return self.inner.step(t, own, peers, ref, vehicle)


@dataclass
class Rig:
    agent: Agent
    peer: Px4Peer
    gcs: Bus
    ctrl: RecordingController
    est: PlaceholderEstimator
    acks: object
    telem: object
    robot: str
    signer: Signer | None = None
    acks_seen: list = field(default_factory=list)

    def tick_until(self, pred, timeout=10.0, period=0.01, each=None):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            now = time.monotonic()
            if each is not None:
                each(now)
            self.agent.tick(now)
            if pred():
                return True
            time.sleep(period)
        return pred()

    def ticks(self, seconds, period=0.01, each=None):
        self.tick_until(lambda: False, timeout=seconds, period=period, each=each)

    def send(self, msg):
        """As the ground station: signed with the robot's command key (a new seq each time)."""
        self.send_raw(self.signer.sign(msg) if self.signer is not None else msg)

    def send_raw(self, msg):
        """As given (unsigned, forged, replayed: what an attacker puts on the bus)."""
        key = {Command: keys.command(self.robot), Teleop: keys.teleop(self.robot)}[type(msg)]
        self.gcs.session.put(key, self._codec(type(msg)).encode(msg))

    def _codec(self, typ):
        from onboard.bus.codec import Codec

        return Codec(typ)

    def command(self, cid, action, targets=()):
        self.send(Command(id=cid, action=action, targets=list(targets), seq=cid))

    def ack(self, cid):
        """Last CommandAck received for command ``cid`` (None yet)."""
        self.acks_seen.extend(r.msg for r in self.acks.drain())
        got = [a for a in self.acks_seen if a.id == cid]
        return got[-1] if got else None

    def telemetry(self) -> AgentTelemetry | None:
        r = self.telem.latest(keys.agent_telemetry(self.robot, self.agent.i))
        return r.msg if r else None

    def close(self):
        self.agent.close()
        self.gcs.close()
        self.peer.stop()


def make_rig(index=0, failsafe=None, estimator=None, start_peer=True, signed=True, agent_extra=None,
             link_extra=None, control=None, fallback=None, **peer_kw) -> Rig:
    """``signed``: the agent has a command key and the rig's ground station signs with it.
    ``control``: wraps the rig's recording law (``control(law) -> law``); ``fallback``:
    the agent's fallback law."""
    robot = f"a{os.getpid()}x{free_tcp_port()}"
    udp = free_udp_port()
    port = free_tcp_port()
    raw = {
        "agent": index,
        "robot_config": ROBOT_YAML,
        "gains_config": None,
        "rate_hz": 100.0,
        "telemetry_hz": 20.0,
        "link": {"url": f"udp://127.0.0.1:{udp}", "sysid": index + 1, "heartbeat_hz": 5.0, "timeout_s": 0.5,
                 "offboard_prestream_s": 0.3,
                 "autopilot_pin_s": 0.2,  # the peer is alone on its port: lock it at once
                 **(link_extra or {})},
        "bus": {"robot": robot, "listen": [f"tcp/127.0.0.1:{port}"]},
        "failsafe": failsafe or {},
        **(agent_extra or {}),
    }
    signer = None
    if signed:
        key_file, key = write_command_key()
        raw["command_key"] = str(key_file)
        signer = Signer(key)
    cfg = convert(raw, AgentConfig, "test-agent.yaml")
    params = load_robot(ROBOT_YAML)
    est = estimator or PlaceholderEstimator(index, math.radians(45))
    ctrl = RecordingController(HoverHoldControl(FPRModel(params), index, 8.02, -61.66))
    agent = Agent(cfg, est, ctrl if control is None else control(ctrl), n_agents=params.n, fallback=fallback)
    peer = Px4Peer(remote_port=udp, sysid=index + 1, **peer_kw)
    if start_peer:
        peer.start()
    gcs = Bus(BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{free_tcp_port()}"], connect=[f"tcp/127.0.0.1:{port}"])).open()
    acks = gcs.inbox(keys.all_agents(robot, "ack"), CommandAck)
    telem = gcs.inbox(keys.all_agents(robot, "telemetry"), AgentTelemetry)
    rig = Rig(agent, peer, gcs, ctrl, est, acks, telem, robot, signer)
    end = time.monotonic() + 10
    while not (gcs.peers() and agent.bus.peers()) and time.monotonic() < end:
        time.sleep(0.01)
    time.sleep(0.2)  # let subscriptions propagate
    return rig


def info(j, seq, theta=0.78):
    return AgentInfo(agent=j, theta_rad=theta, v_fp_mps=(0.0, 0.0, 0.0), thrust_n=11.0, seq=seq)
