"""Real zenoh sessions on loopback: ζ exchange, bad payloads, liveliness."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import msgspec
import pytest

from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.messages import AgentInfo, Teleop
from onboard.bus.session import Bus, BusConfig, BusError, zenoh_config
from onboard.configfile import ConfigError, convert

ROBOT = f"t{os.getpid()}"


def wait_for(pred, timeout=10.0, step=0.01):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return pred()


@pytest.fixture
def pair(free_port):
    pa = free_port()
    a = Bus(BusConfig(robot=ROBOT, listen=[f"tcp/127.0.0.1:{pa}"])).open()
    b = Bus(BusConfig(robot=ROBOT, listen=[f"tcp/127.0.0.1:{free_port()}"], connect=[f"tcp/127.0.0.1:{pa}"])).open()
    assert wait_for(lambda: a.peers() and b.peers())
    yield a, b, pa
    b.close()
    a.close()


def info(i, seq, theta=0.5):
    return AgentInfo(agent=i, theta_rad=theta, v_fp_mps=(0.1 * i, 0.0, -0.1), thrust_n=10.0, seq=seq)


def test_two_agents_exchange_zeta(pair):
    a, b, _ = pair
    box_a = a.inbox(keys.all_agents(ROBOT, "info"), AgentInfo)
    box_b = b.inbox(keys.all_agents(ROBOT, "info"), AgentInfo)
    pub_a = a.publisher(keys.agent_info(ROBOT, 0), AgentInfo)
    pub_b = b.publisher(keys.agent_info(ROBOT, 1), AgentInfo)
    time.sleep(0.2)  # let declarations propagate
    for s in range(1, 21):
        pub_a.put(info(0, s))
        pub_b.put(info(1, s, theta=0.7))
    assert wait_for(lambda: (r := box_b.latest(keys.agent_info(ROBOT, 0))) is not None and r.msg.seq == 20)
    assert wait_for(lambda: (r := box_a.latest(keys.agent_info(ROBOT, 1))) is not None and r.msg.seq == 20)
    got = box_a.latest(keys.agent_info(ROBOT, 1))
    assert got.msg == info(1, 20, theta=0.7)
    # staleness judged on the receiver's clock at arrival
    assert box_a.fresh(got.key, now=got.t_rx + 0.05, max_age_s=0.1) == got.msg
    assert box_a.fresh(got.key, now=got.t_rx + 0.2, max_age_s=0.1) is None
    assert box_a.drops.total == 0 and box_b.drops.total == 0
    assert pub_a.sent == 20 and pub_a.errors == 0


def test_wrong_schema_payloads_dropped_and_counted(pair):
    a, b, _ = pair
    key = keys.agent_info(ROBOT, 2)
    box = a.inbox(keys.all_agents(ROBOT, "info"), AgentInfo)
    time.sleep(0.2)
    raw = msgspec.msgpack.decode(Codec(AgentInfo).encode(info(2, 1)))
    bad_version = msgspec.msgpack.encode({**raw, "v": 99})
    b.session.put(key, b"\xff\x00garbage")
    b.session.put(key, Codec(Teleop).encode(Teleop()))
    b.session.put(key, bad_version)
    b.session.put(key, Codec(AgentInfo, "json").encode(info(2, 1)))  # JSON on a msgpack bus
    b.session.put(key, Codec(AgentInfo).encode(info(2, 5)))
    assert wait_for(lambda: box.latest(key) is not None)
    assert wait_for(lambda: box.drops.total == 4)
    assert box.drops["type"] == 1 and box.drops["version"] == 1
    assert box.latest(key).msg.seq == 5


def test_duplicates_and_restart(pair):
    a, _, _ = pair
    box = a.inbox("nothing/here", AgentInfo)
    data = lambda s: Codec(AgentInfo).encode(info(0, s))  # noqa: E731
    assert box.feed("k", data(3), 10.0) is not None
    assert box.feed("k", data(3), 10.01) is None
    assert box.feed("k", data(2), 10.02) is None
    assert box.drops["duplicate"] == 2
    # a sender silent longer than restart_after_s may start again from seq 0
    assert box.feed("k", data(0), 12.0) is not None
    assert [r.msg.seq for r in box.drain()] == [3, 0]


def test_lease_is_short_and_scouting_off():
    z = zenoh_config(BusConfig())
    assert json.loads(z.get_json("transport/link/tx/lease")) == 1000
    assert json.loads(z.get_json("scouting/multicast/enabled")) is False
    assert json.loads(z.get_json("mode")) == "peer"


def test_bus_config_validation():
    with pytest.raises(ConfigError, match="lease_ms"):
        convert({"lease_ms": 5}, BusConfig, "bus.yaml")
    with pytest.raises(ConfigError, match="'bogus'.*unknown field"):
        convert({"bogus": 1}, BusConfig, "bus.yaml")
    with pytest.raises(ConfigError, match="robot"):
        convert({"robot": "a/b"}, BusConfig, "bus.yaml")
    with pytest.raises(ConfigError, match="endpoint"):
        convert({"connect": ["localhost"]}, BusConfig, "bus.yaml")


def test_closed_bus_publish_is_counted_not_raised(free_port):
    bus = Bus(BusConfig(robot=ROBOT, listen=[f"tcp/127.0.0.1:{free_port()}"])).open()
    pub = bus.publisher(keys.agent_info(ROBOT, 0), AgentInfo)
    bus.close()
    assert pub.put(info(0, 1)) is False and pub.errors == 1
    with pytest.raises(BusError, match="not open"):
        bus.session  # noqa: B018


CHILD = textwrap.dedent(
    """
    import sys, time
    from onboard.bus import keys
    from onboard.bus.session import Bus, BusConfig
    bus = Bus(BusConfig(robot=sys.argv[1], listen=["tcp/127.0.0.1:0"], connect=[sys.argv[2]])).open()
    bus.token(keys.agent_alive(sys.argv[1], 7))
    print("ready", flush=True)
    time.sleep(120)
    """
)


def test_liveliness_appears_and_vanishes_when_process_killed(free_port):
    port = free_port()
    with Bus(BusConfig(robot=ROBOT, listen=[f"tcp/127.0.0.1:{port}"])) as bus:
        pres = bus.presence(keys.all_agents(ROBOT, "alive"))
        key = keys.agent_alive(ROBOT, 7)
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD, ROBOT, f"tcp/127.0.0.1:{port}"],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert child.stdout.readline().strip() == "ready"
            assert wait_for(lambda: pres.is_alive(key), timeout=10)
            t_kill = time.monotonic()
            os.kill(child.pid, signal.SIGKILL)  # no clean undeclare: only the lease can tell
            child.wait()
            # zenoh's default 10 s lease would not make it within 6 s; ours is 1 s
            assert wait_for(lambda: not pres.is_alive(key), timeout=6)
            gone = [t for t, k, alive in pres.events if k == key and not alive]
            assert gone and gone[0] - t_kill < 6
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()


def test_frozen_process_vanishes_by_lease(free_port):
    """SIGSTOP keeps the TCP socket open (like a drone out of radio range):
    only the transport lease can notice. zenoh's 10 s default would fail here."""
    port = free_port()
    with Bus(BusConfig(robot=ROBOT, listen=[f"tcp/127.0.0.1:{port}"])) as bus:
        pres = bus.presence(keys.all_agents(ROBOT, "alive"))
        key = keys.agent_alive(ROBOT, 7)
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD, ROBOT, f"tcp/127.0.0.1:{port}"],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert child.stdout.readline().strip() == "ready"
            assert wait_for(lambda: pres.is_alive(key), timeout=10)
            os.kill(child.pid, signal.SIGSTOP)
            assert wait_for(lambda: not pres.is_alive(key), timeout=6)
        finally:
            child.kill()
            child.wait()


@pytest.mark.parametrize("name", ["loopback.json5", "field-tls.json5"])
def test_shipped_zenoh_configs_parse_with_short_lease(name, tmp_path):
    import zenoh

    path = f"config/zenoh/{name}"
    z = zenoh.Config.from_file(path)
    assert json.loads(z.get_json("transport/link/tx/lease")) == 1000
    assert json.loads(z.get_json("scouting/multicast/enabled")) is False
    cfg = convert({"zenoh_config": path}, BusConfig, "bus.yaml")
    if name == "loopback.json5":
        zenoh_config(cfg)
    else:  # the field config names the Pi's TLS files (fpr-deploy installs them)
        with pytest.raises(BusError, match=r"field-tls.json5: field 'transport/link/tls/root_ca_certificate' = "
                                           r"'/etc/fpr/tls/ca.pem': cannot read"):
            zenoh_config(cfg)
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: 'peer', transport: { link: { tx: { lease: 'soon' } } } }")
    with pytest.raises(BusError, match="invalid zenoh config"):
        zenoh_config(convert({"zenoh_config": str(bad)}, BusConfig, "bus.yaml"))
    with pytest.raises(ConfigError, match="file not found"):
        convert({"zenoh_config": "nowhere.json5"}, BusConfig, "bus.yaml")


def test_polled_inbox_decodes_on_the_reading_thread(pair):
    """Polled: samples wait in zenoh's ring buffer; reading decodes them,
    stamps them with the reader's clock and keeps the newest ``buffer``."""
    import threading

    a, b, _ = pair
    key = keys.agent_info(ROBOT, 1)
    box = a.inbox(keys.all_agents(ROBOT, "info"), AgentInfo, polled=True, buffer=8)
    seen_on = []
    cmds = a.inbox(keys.all_agents(ROBOT, "info"), AgentInfo, polled=True, buffer=4,
                   on_message=lambda r: seen_on.append(threading.get_ident()))
    pub = b.publisher(key, AgentInfo)
    time.sleep(0.2)
    t_sent = time.monotonic()
    for s in range(1, 21):
        pub.put(info(1, s))
    b.session.put(key, b"\xff\x00garbage")
    time.sleep(0.3)  # everything has arrived; nothing is decoded until we read
    assert box.received == 0 and box.drops.total == 0
    rec = box.latest(key)
    assert rec is not None and rec.msg.seq == 20
    assert rec.t_rx >= t_sent + 0.3  # stamped at the read, on the reader's clock
    # the ring kept the newest 8 samples: 7 messages and the garbage (dropped, counted)
    assert [r.msg.seq for r in box.drain()] == list(range(14, 21))
    assert box.drops.total == 1
    assert box.received == 7
    assert [r.msg.seq for r in cmds.drain()] == [18, 19, 20]
    assert seen_on and set(seen_on) == {threading.get_ident()}  # callbacks ran here, not on zenoh's threads
    with pytest.raises(ValueError, match="buffer"):
        a.inbox("x/y", AgentInfo, polled=True, buffer=0)


def test_remote_only_inbox_never_sees_its_own_sessions_samples(pair):
    """An agent's peers inbox (all agents' ζ) skips its own ζ before decoding; a
    sample on the same key from another session (a peer, or a forger) still arrives."""
    a, b, _ = pair
    key = keys.agent_info(ROBOT, 0)
    remote = a.inbox(keys.all_agents(ROBOT, "info"), AgentInfo, polled=True, remote_only=True)
    every = a.inbox(keys.all_agents(ROBOT, "info"), AgentInfo, polled=True)
    own, other = a.publisher(key, AgentInfo), b.publisher(key, AgentInfo)
    time.sleep(0.2)
    own.put(info(0, 1))
    time.sleep(0.2)
    assert remote.latest(key) is None and remote.received == 0
    assert every.latest(key).msg.seq == 1
    other.put(info(0, 7))
    time.sleep(0.2)
    assert remote.latest(key).msg.seq == 7 and remote.received == 1
