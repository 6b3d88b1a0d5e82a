"""The field bus (TLS + mutual authentication + the role table of
config/zenoh/field-tls.json5) with real zenoh sessions and real certificates.

The victim is agent 0 (``uav1``) with the agent's own polled inboxes; the
ground station is the real :class:`gcs.bus.GcsLink` on a :class:`Bus` with
the ``gcs`` certificate. Each attacker is a separate zenoh session of its
own making. Before (issue 17): any CN listed in the config, e.g. a drone's,
could publish commands. Now each attack gets 0 of N messages through while
the legitimate ground station gets N of N.
"""

from __future__ import annotations

import itertools
import time

import pytest

from gcs.bus import GcsLink
from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.bus.session import Bus
from onboard.messages import AgentInfo, Command, CommandAck, Teleop

from .conftest import free_tcp_port, node_cfg, raw_session, robot_name, wait_for

N = 20
_robots = itertools.count()


@pytest.fixture
def field(pki):
    """Agent uav1 (listening), the GCS and agent uav2 (both connecting to it), all on TLS + ACL."""
    robot = f"{robot_name()}x{next(_robots)}"
    pa = free_tcp_port()
    agent = Bus(node_cfg(pki, "uav1", pa, [], robot)).open()
    gcs_bus = Bus(node_cfg(pki, "gcs", free_tcp_port(), [pa], robot)).open()
    peer = Bus(node_cfg(pki, "uav2", free_tcp_port(), [pa], robot)).open()
    inbox = {
        "command": agent.inbox(keys.command(robot), Command, polled=True, queue=4 * N, restart_after_s=0.0),
        "teleop": agent.inbox(keys.teleop(robot), Teleop, polled=True, buffer=4 * N, queue=4 * N),
        "info": agent.inbox(keys.all_agents(robot, "info"), AgentInfo, polled=True, buffer=4 * N, queue=4 * N),
    }
    gcs = GcsLink(gcs_bus.session, robot)
    acks: list[CommandAck] = []
    gcs.on_ack = acks.append
    assert wait_for(lambda: len(agent.peers()) == 2), "the GCS and uav2 must connect over TLS"
    time.sleep(0.5)  # declarations propagate
    yield {"robot": robot, "port": pa, "agent": agent, "gcs": gcs, "peer": peer, "inbox": inbox, "acks": acks}
    gcs.close()
    for b in (peer, gcs_bus, agent):
        b.close()


def drained(box) -> list:
    return [r.msg for r in box.drain()]


def legit_commands(field, ids) -> None:
    for i in ids:
        field["gcs"].send_command(Command(id=i, action="land", seq=i))
        time.sleep(0.005)


def put_commands(session, robot, ids) -> None:
    codec = Codec(Command)
    for i in ids:
        session.put(keys.command(robot), codec.encode(Command(id=i, action="kill", seq=2**62 + i)))
        time.sleep(0.005)


def test_legitimate_gcs_commands_and_teleop_get_through(field):
    legit_commands(field, range(1, N + 1))
    for s in range(1, N + 1):
        field["gcs"].publish_teleop(Teleop(v_p_mps=(0.1, 0.0, 0.0), seq=s))
    box = field["inbox"]
    got: list = []
    assert wait_for(lambda: got.extend(drained(box["command"])) or len(got) == N)
    assert sorted(c.id for c in got) == list(range(1, N + 1))
    assert wait_for(lambda: box["teleop"].drain() is not None and box["teleop"].received == N)


def test_a_drones_certificate_cannot_command_nor_teleop_nor_forge_a_peer(field, pki):
    """uav2 is a member of the fleet (its own ζ gets through: N of N), but its
    certificate may publish only fpr/<robot>/agent/1/**."""
    robot, box = field["robot"], field["inbox"]
    drone = raw_session(f"tls/127.0.0.1:{field['port']}", ca=pki.ca, cert=pki.cert("uav2"), key=pki.key("uav2"))
    try:
        assert wait_for(lambda: len(list(drone.info.peers_zid())) >= 1), "TLS link must be up (the CA signed it)"
        time.sleep(0.3)
        put_commands(drone, robot, range(1000, 1000 + N))
        for s in range(N):
            drone.put(keys.teleop(robot), Codec(Teleop).encode(Teleop(roll_rad=1.4, seq=2**62 + s)))
            # a forged ζ of agent 2 (uav3's key) and the drone's own ζ (agent 1)
            drone.put(keys.agent_info(robot, 2), Codec(AgentInfo).encode(
                AgentInfo(agent=2, theta_rad=0.5, v_fp_mps=(15.0, 0, 0), seq=s + 1)))
            drone.put(keys.agent_info(robot, 1), Codec(AgentInfo).encode(
                AgentInfo(agent=1, theta_rad=0.5, v_fp_mps=(0.0, 0, 0), seq=s + 1)))
        # acks pre-answering the GCS's next command ids, as agent 0 (not its own key) and as itself
        for i in range(N):
            for a in (0, 1):
                drone.put(keys.agent_ack(robot, a), Codec(CommandAck).encode(
                    CommandAck(id=500 + i, agent=a, action="kill", result="accepted", state="disarmed", seq=i + 1)))
        legit_commands(field, range(1, N + 1))
        got: list = []
        assert wait_for(lambda: got.extend(drained(box["command"])) or len([c for c in got if c.id < 1000]) == N)
        time.sleep(0.3)
        got.extend(drained(box["command"]))
        infos = drained(box["info"])
        assert [a for a in field["acks"] if a.agent == 0] == []                  # 0 of N forged acks (agent 0's key)
        assert len([a for a in field["acks"] if a.agent == 1]) == N              # its own: N of N
        assert [c.id for c in got if c.id >= 1000] == []                       # 0 of N commands
        assert drained(box["teleop"]) == [] and box["teleop"].received == 0     # 0 of N teleop
        assert [m for m in infos if m.agent == 2] == []                          # 0 of N forged ζ
        assert len([m for m in infos if m.agent == 1]) == N                      # its own: N of N
        assert sorted(c.id for c in got) == list(range(1, N + 1))                # the GCS: N of N
    finally:
        drone.close()


def _unknown_cn(pki, rogue, port):
    return raw_session(f"tls/127.0.0.1:{port}", ca=pki.ca, cert=pki.cert("mallory"), key=pki.key("mallory"))


def _rogue_ca(pki, rogue, port):
    # the attacker knows our CA certificate (public) and made its own 'gcs'
    return raw_session(f"tls/127.0.0.1:{port}", ca=pki.ca, cert=rogue.cert("gcs"), key=rogue.key("gcs"))


def _no_cert(pki, rogue, port):
    return raw_session(f"tls/127.0.0.1:{port}", ca=pki.ca, mtls=False)


def _plain_tcp(pki, rogue, port):
    return raw_session(f"tcp/127.0.0.1:{port}")


@pytest.mark.parametrize("attack, linked", [
    (_unknown_cn, True),    # TLS is fine (our CA signed it), the ACL knows no 'mallory'
    (_rogue_ca, False),     # the handshake fails: not signed by the robot's CA
    (_no_cert, False),      # mutual TLS: no client certificate, no link
    (_plain_tcp, False),    # a TLS port does not speak plain TCP
])
def test_strangers_get_nothing_through(field, pki, rogue, attack, linked):
    robot, box = field["robot"], field["inbox"]
    s = attack(pki, rogue, field["port"])
    try:
        if linked:
            assert wait_for(lambda: len(list(s.info.peers_zid())) >= 1)
        else:
            time.sleep(1.5)
            assert list(s.info.peers_zid()) == []
        time.sleep(0.3)
        put_commands(s, robot, range(1000, 1000 + N))
        for k in range(N):
            s.put(keys.teleop(robot), Codec(Teleop).encode(Teleop(roll_rad=1.4, seq=2**62 + k)))
        legit_commands(field, range(1, N + 1))
        got: list = []
        assert wait_for(lambda: got.extend(drained(box["command"])) or len([c for c in got if c.id < 1000]) == N)
        time.sleep(0.3)
        got.extend(drained(box["command"]))
        assert [c.id for c in got if c.id >= 1000] == []                          # 0 of N
        assert drained(box["teleop"]) == [] and box["teleop"].received == 0
        assert sorted(c.id for c in got) == list(range(1, N + 1))                 # the GCS: N of N
    finally:
        s.close()


def test_the_simulators_certificate_publishes_only_sim_keys(field, pki):
    robot, box = field["robot"], field["inbox"]
    sim = raw_session(f"tls/127.0.0.1:{field['port']}", ca=pki.ca, cert=pki.cert("sim"), key=pki.key("sim"))
    try:
        assert wait_for(lambda: len(list(sim.info.peers_zid())) >= 1)
        time.sleep(0.3)
        put_commands(sim, robot, range(1000, 1000 + N))
        legit_commands(field, range(1, N + 1))
        got: list = []
        assert wait_for(lambda: got.extend(drained(box["command"])) or len(got) >= N)
        time.sleep(0.3)
        got.extend(drained(box["command"]))
        assert sorted(c.id for c in got) == list(range(1, N + 1))
    finally:
        sim.close()
