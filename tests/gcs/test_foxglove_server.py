"""The live view end to end: real bus messages on a real zenoh session, the real
Foxglove SDK server (gcs.live.server), and a real WebSocket client speaking the
Foxglove protocol (serverInfo, advertise, subscribe, binary message data) that
decodes what it receives — protobuf with the advertised FileDescriptorSet, JSON
with the advertised JSON Schema. The client offers the protocol's subprotocol
names, ``foxglove.sdk.v1`` (what SDK 0.30 requires) and the older
``foxglove.websocket.v1``; the messages are the same."""

from __future__ import annotations

import base64
import json
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
import zenoh
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import connect

from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.messages import AgentInfo, AgentTelemetry, SimTruth
from onboard.model import load_robot, make_q
from onboard.model.geometry import igm
from onboard.model.rotations import euler_zyx_to_quat

from gcs.bus import loopback_config
from gcs.live.server import LiveServer, LiveServerError
from tests.ports import free_tcp_port

ROOT = Path(__file__).resolve().parents[2]
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


@dataclass
class Received:
    topic: str
    t_ns: int
    data: Any
    recv_ns: int


@dataclass
class FoxgloveClient:
    """A minimal Foxglove WebSocket client (protocol v1), for tests and the bench."""

    url: str
    ws: Any = None
    _cm: Any = None
    channels: dict[int, dict] = field(default_factory=dict)
    server_info: dict | None = None
    _subs: dict[int, int] = field(default_factory=dict)  # subscription id -> channel id
    _decoders: dict[int, Any] = field(default_factory=dict)

    def __enter__(self) -> "FoxgloveClient":
        self._cm = connect(self.url, subprotocols=SUBPROTOCOLS, open_timeout=5, max_size=None)
        self.ws = self._cm.__enter__()
        assert self.ws.subprotocol in SUBPROTOCOLS
        return self

    def __exit__(self, *exc: object) -> None:
        self._cm.__exit__(None, None, None)

    def _handle_text(self, msg: dict) -> None:
        if msg.get("op") == "serverInfo":
            self.server_info = msg
        elif msg.get("op") == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["id"]] = ch
        elif msg.get("op") == "unadvertise":
            for cid in msg["channelIds"]:
                self.channels.pop(cid, None)

    def pump(self, timeout_s: float) -> list[Received]:
        """Read for up to ``timeout_s``: handle control messages, return decoded data."""
        out: list[Received] = []
        t_end = time.monotonic() + timeout_s
        while (left := t_end - time.monotonic()) > 0:
            try:
                raw = self.ws.recv(timeout=left)
            except TimeoutError:
                break
            if isinstance(raw, str):
                self._handle_text(json.loads(raw))
                continue
            if raw[0] != 0x01:  # only MessageData is expected here
                continue
            sub_id, t_ns = struct.unpack_from("<IQ", raw, 1)
            cid = self._subs[sub_id]
            out.append(Received(self.channels[cid]["topic"], t_ns, self._decode(cid, raw[13:]), time.time_ns()))
        return out

    def _decode(self, cid: int, payload: bytes) -> Any:
        ch = self.channels[cid]
        if ch["encoding"] == "json":
            return json.loads(payload)
        if ch["encoding"] == "protobuf":
            cls = self._decoders.get(cid)
            if cls is None:
                fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ch["schema"]))
                pool = descriptor_pool.DescriptorPool()
                for f in fds.file:
                    pool.Add(f)
                cls = self._decoders[cid] = message_factory.GetMessageClass(pool.FindMessageTypeByName(ch["schemaName"]))
            return cls.FromString(payload)
        raise AssertionError(f"unexpected encoding {ch['encoding']}")

    def topics(self) -> dict[str, int]:
        return {c["topic"]: cid for cid, c in self.channels.items()}

    def subscribe(self, topics: list[str]) -> None:
        ids = self.topics()
        subs = []
        for t in topics:
            sid = len(self._subs) + 1
            self._subs[sid] = ids[t]
            subs.append({"id": sid, "channelId": ids[t]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))


class BusRig:
    """A publisher session (the agents and the simulator) and the live server on a second session."""

    def __init__(self, robot: str = "t", scene_hz: float = 50.0, port: int = 0) -> None:
        self.robot = robot
        self.params = load_robot(ROOT / "config" / "robot.yaml")
        ep = self.endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        self.pub = zenoh.open(loopback_config(listen=[ep]))
        self.sub = zenoh.open(loopback_config(connect=[ep]))
        self.server = LiveServer(self.sub, robot, self.params, port=port, scene_hz=scene_hz)
        self.codecs = {t: Codec(t) for t in (AgentInfo, AgentTelemetry, SimTruth)}
        self.seq = 0
        self.q = make_q([0.3, -0.1, 1.1], euler_zyx_to_quat(0.06, -0.04, 0.3), np.radians([40.0, 50.0, 55.0]))

    def put(self, key: str, msg) -> None:
        self.pub.put(key, self.codecs[type(msg)].encode(msg))

    def publish_round(self, stamp_s: float | None = None) -> None:
        self.seq += 1
        s = time.time() if stamp_s is None else stamp_s
        n = self.params.n
        self.put(keys.sim_truth(self.robot), SimTruth(stamp_s=s, seq=self.seq, t_s=s, q=self.q.tolist(),
                                                      nu=[0.0] * (6 + n), thrust_n=[11.0] * n))
        for i in range(n):
            self.put(keys.agent_info(self.robot, i), AgentInfo(
                agent=i, seq=self.seq, stamp_s=s, theta_rad=float(self.q[7 + i]) + 0.01, v_fp_mps=(0.0, 0.0, 0.0),
                platform_rp_rad=(0.06, -0.04), thrust_n=10.5))
            self.put(keys.agent_telemetry(self.robot, i), AgentTelemetry(
                agent=i, seq=self.seq, stamp_s=s, state="offboard", loop_rate_hz=50.0, loop_jitter_p99_s=0.002))

    def close(self) -> None:
        self.server.close()
        self.sub.close()
        self.pub.close()


@pytest.fixture
def rig():
    r = BusRig()
    yield r
    r.close()


def _wait_topics(client: FoxgloveClient, rig: BusRig, topics: list[str], timeout_s: float = 10.0) -> None:
    t_end = time.monotonic() + timeout_s
    while not set(topics) <= set(client.topics()):
        assert time.monotonic() < t_end, f"never advertised: {set(topics) - set(client.topics())}"
        rig.publish_round()
        client.pump(0.05)


def test_a_foxglove_client_subscribes_and_decodes_the_scene_and_the_plots(rig):
    with FoxgloveClient(rig.server.url) as client:
        client.pump(0.3)
        assert client.server_info is not None and client.server_info["name"] == "fpr-gcs t"
        wanted = ["/fpr/scene", "/tf", "/fpr/agent/1/plot", "/fpr/margin", "fpr/t/agent/1/info", "fpr/t/sim/truth"]
        _wait_topics(client, rig, wanted)
        by_topic = {c["topic"]: c for c in client.channels.values()}
        assert by_topic["/fpr/scene"]["schemaName"] == "foxglove.SceneUpdate"
        assert by_topic["/tf"]["schemaName"] == "foxglove.FrameTransforms"
        assert by_topic["fpr/t/agent/1/info"]["schemaEncoding"] == "jsonschema"
        client.subscribe(wanted)
        got: dict[str, list[Received]] = {}
        t_end = time.monotonic() + 10.0
        while not set(wanted) <= set(got):
            assert time.monotonic() < t_end, f"nothing on {set(wanted) - set(got)}"
            rig.publish_round()
            for r in client.pump(0.05):
                got.setdefault(r.topic, []).append(r)

    # the scene: the truth robot's leg cylinders end on the IGM's quadrotors
    scene = got["/fpr/scene"][-1].data
    legs = next(e for e in scene.entities if e.id == "truth/legs")
    from tests.gcs.test_foxglove_scene import cylinder_ends

    tips = igm(rig.params, rig.q)
    for i, c in enumerate(legs.cylinders):
        a, b = cylinder_ends(c)
        assert min(np.linalg.norm(a - tips[i]), np.linalg.norm(b - tips[i])) < 1e-4  # 2^-16 rounding on the wire
    assert {e.id for e in scene.entities} >= {"truth/platform", "estimate/platform", "truth/thrust", "estimate/quads"}
    plat = next(e for e in scene.entities if e.id == "truth/platform")
    assert plat.texts[0].text.startswith("ζ ")
    tf = got["/tf"][-1].data
    root = next(t for t in tf.transforms if t.child_frame_id == "truth/platform")
    assert root.parent_frame_id == "world"
    assert [root.translation.x, root.translation.y, root.translation.z] == pytest.approx(rig.q[:3].tolist(), abs=2e-5)
    # the plots: estimate vs truth, setpoints, loop timing
    plot = got["/fpr/agent/1/plot"][-1].data
    assert plot["theta_true_deg"] == pytest.approx(50.0)
    assert plot["theta_err_deg"] == pytest.approx(np.degrees(0.01), abs=1e-4)  # 4 decimals on the wire
    assert plot["thrust_cmd_n"] == 10.5 and plot["thrust_true_n"] == 11.0
    assert plot["loop_rate_hz"] == 50.0 and plot["loop_jitter_p99_ms"] == pytest.approx(2.0)
    assert plot["state"] == "offboard"
    assert got["/fpr/margin"][-1].data["zeta_n"] > 0
    # the bus messages themselves, as JSON of their typed message
    info = msgspec.json.decode(json.dumps(got["fpr/t/agent/1/info"][-1].data).encode(), type=AgentInfo)
    assert info.agent == 1 and info.thrust_n == 10.5


def test_bad_payloads_are_dropped_and_counted(rig):
    t_end = time.monotonic() + 10.0
    while rig.server.stats.received == 0:  # the two sessions are linked
        assert time.monotonic() < t_end, "the live server never heard the bus"
        rig.publish_round()
        time.sleep(0.05)
    time.sleep(0.2)
    before = rig.server.stats.dropped
    assert before == 0
    rig.pub.put(keys.agent_info("t", 0), b"\x00garbage")
    rig.pub.put(keys.sim_truth("t"), msgspec.json.encode({"msg": "fpr.SimTruth", "t_s": 0.0, "q": [0.0], "nu": []}))
    t_end = time.monotonic() + 5.0
    while rig.server.stats.dropped < 2:
        assert time.monotonic() < t_end, rig.server.stats
        time.sleep(0.02)
    assert sum(rig.server.drops.values()) == 2
    assert rig.server.stats.errors == 0


def test_a_taken_port_is_one_line():
    r = BusRig()
    try:
        with pytest.raises(LiveServerError, match=rf"cannot listen on 127\.0\.0\.1:{r.server.port}"):
            LiveServer(None, "t", r.params, port=r.server.port)
    finally:
        r.close()


def test_the_ground_station_serves_the_view_and_flies_without_it_when_the_port_is_taken(tmp_path):
    """gcs.station wires the live view from the config (live.port 0: a free port,
    shown in the snapshot); a taken port is a WARNING alert, not a failure."""
    from onboard.bus.session import BusConfig

    from gcs.config import GcsConfig
    from gcs.station import GroundStation
    from gcs.teleop import KeyboardSource

    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    session = zenoh.open(loopback_config(listen=[ep]))
    base = GcsConfig()
    cfg = msgspec.structs.replace(base, bus=BusConfig(robot="t", listen=[ep]), record=False,
                                  live=msgspec.structs.replace(base.live, port=0))
    first = GroundStation(cfg, session, KeyboardSource())
    try:
        url = first.snapshot().live_url
        assert url.startswith("ws://127.0.0.1:") and first.live is not None
        with FoxgloveClient(url) as client:
            client.pump(0.3)
            assert client.server_info is not None and client.server_info["name"] == "fpr-gcs t"
        taken = msgspec.structs.replace(cfg, live=msgspec.structs.replace(cfg.live, port=first.live.port))
        second = GroundStation(taken, session, KeyboardSource())
        try:
            assert second.live is None and second.snapshot().live_url == ""
            alert = next(a for a in second.alerts.active() if a.key == "live.off")
            assert alert.severity.name == "WARNING" and f":{first.live.port}" in alert.text
        finally:
            second.stop()
        off = GroundStation(msgspec.structs.replace(cfg, live=msgspec.structs.replace(cfg.live, enabled=False)),
                            session, KeyboardSource())
        assert off.live is None and not [a for a in off.alerts.active() if a.key == "live.off"]
        off.stop()
    finally:
        first.stop()
        session.close()
