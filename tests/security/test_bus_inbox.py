"""Attacks on the agent's inboxes through a stranger's own zenoh session
(loopback, the default bus: anyone on the machine may publish there; on a
real network the TLS + ACL tests show strangers cannot publish at all).

The agent side is the real :class:`onboard.bus.session.Bus` with the polled
inboxes the agent port declares; the ground station the real
:class:`gcs.bus.GcsLink`.
"""

from __future__ import annotations

import json
import time

import msgspec
import pytest
import zenoh

from gcs.bus import GcsLink
from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.bus.session import Bus, BusConfig
from onboard.messages import AgentInfo, Teleop

from .conftest import free_tcp_port, robot_name, wait_for


def stranger(port: int) -> zenoh.Session:
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    c.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(c)


@pytest.fixture
def loop():
    robot = f"{robot_name()}i{free_tcp_port()}"
    pa = free_tcp_port()
    agent = Bus(BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{pa}"])).open()
    gcs_bus = Bus(BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{free_tcp_port()}"],
                            connect=[f"tcp/127.0.0.1:{pa}"])).open()
    gcs = GcsLink(gcs_bus.session, robot)
    s = stranger(pa)
    assert wait_for(lambda: len(agent.peers()) == 2)
    yield robot, agent, gcs, s
    s.close()
    gcs.close()
    gcs_bus.close()
    agent.close()


def test_a_strangers_seq_2_62_does_not_silence_the_ground_station(loop):
    """Before: seq was compared per key across all senders (session.py ~185):
    78 % of the real GCS's teleop dropped. Now seq streams are per sender."""
    robot, agent, gcs, s = loop
    box = agent.inbox(keys.teleop(robot), Teleop, polled=True, buffer=1024, queue=1024)
    time.sleep(0.3)
    codec = Codec(Teleop)
    got: list[Teleop] = []
    n = 100
    for k in range(1, n + 1):
        gcs.publish_teleop(Teleop(v_p_mps=(0.1, 0.0, 0.0), seq=k))
        if k % 5 == 0:   # a stranger's teleop now and then, far ahead of any real seq
            s.put(keys.teleop(robot), codec.encode(Teleop(v_p_mps=(-0.5, 0.0, 0.0), seq=2**62 + k)))
        time.sleep(0.005)
        got.extend(r.msg for r in box.drain())
    assert wait_for(lambda: got.extend(r.msg for r in box.drain()) or
                    len([m for m in got if m.v_p_mps[0] > 0]) == n, timeout=5)
    assert sorted(m.seq for m in got if m.v_p_mps[0] > 0) == list(range(1, n + 1))   # n of n, in order
    assert box.drops["duplicate"] == 0


def test_a_replayed_or_duplicated_sample_is_still_dropped(loop):
    robot, agent, gcs, s = loop
    box = agent.inbox(keys.teleop(robot), Teleop, polled=True, buffer=64, queue=64)
    time.sleep(0.3)
    data = Codec(Teleop).encode(Teleop(seq=7))
    for _ in range(3):
        s.put(keys.teleop(robot), data)
    assert wait_for(lambda: box.drain() is not None and box.drops["duplicate"] == 2)
    assert box.received == 1


def test_a_forged_zeta_beyond_any_fpr_is_dropped_and_counted(loop):
    """Before: v = 1e200 m/s (finite, so 'valid') reached two controllers, which
    raised every tick (153° tilt). Now it never becomes a message."""
    robot, agent, gcs, s = loop
    box = agent.inbox(keys.all_agents(robot, "info"), AgentInfo, polled=True)
    time.sleep(0.3)
    key = keys.agent_info(robot, 1)
    good = AgentInfo(agent=1, theta_rad=0.7, v_fp_mps=(0.1, 0.0, 0.0), seq=1)
    raw = msgspec.msgpack.decode(Codec(AgentInfo).encode(good))
    forged = [dict(raw, v_fp_mps=[1e200, 0.0, 0.0], seq=2), dict(raw, thrust_n=1e9, seq=3),
              dict(raw, theta_rad=7.0, seq=4), dict(raw, platform_rp_rad=[3.0, 0.0], seq=5),
              dict(raw, agent=10**6, seq=6)]
    s.put(key, Codec(AgentInfo).encode(good))
    for f in forged:
        s.put(key, msgspec.msgpack.encode(f))
    assert wait_for(lambda: box.latest(key) is not None and box.drops["invalid"] == len(forged))
    assert box.latest(key).msg == good and box.received == 1


def test_an_oversize_payload_is_refused_before_decoding(loop):
    """Before: one 200k-element array decoded for 296 ms inside the tick."""
    robot, agent, gcs, s = loop
    box = agent.inbox(keys.teleop(robot), Teleop, polled=True)
    time.sleep(0.3)
    raw = msgspec.msgpack.decode(Codec(Teleop).encode(Teleop(seq=1)))
    huge = msgspec.msgpack.encode(dict(raw, theta_rad=[0.5] * 200_000))
    assert len(huge) > 1_000_000
    s.put(keys.teleop(robot), huge)
    gcs.publish_teleop(Teleop(seq=2))
    assert wait_for(lambda: box.latest(keys.teleop(robot)) is not None and box.drops["oversize"] == 1)
    assert box.latest(keys.teleop(robot)).msg.seq == 2
    assert box.received == 1
