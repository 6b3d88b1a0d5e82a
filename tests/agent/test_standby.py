"""One process commands a link; a warm standby (``fpr-agent --standby``) takes over when it dies.

Real processes, a real flock, the PX4-like peer over real UDP, telemetry over a real
zenoh session. The flight through a takeover (demo, built-in and real PX4) is in
``tests/e2e/test_faults.py``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from onboard.bus import keys
from onboard.bus.session import Bus, BusConfig
from onboard.messages import AgentTelemetry
from onboard.runtime.standby import AgentLock, LockHeld, default_lock_path
from tests.agent.harness import free_tcp_port
from tests.link.px4_peer import Px4Peer, free_udp_port


def _config(tmp_path: Path, udp: int, zport: int, robot: str) -> Path:
    p = tmp_path / "uav.yaml"
    p.write_text(textwrap.dedent(f"""
        agent: 0
        rate_hz: 50
        lock_file: {tmp_path / "agent0.lock"}
        link: {{url: "udp://127.0.0.1:{udp}", sysid: 1}}
        bus: {{robot: {robot}, listen: ["tcp/127.0.0.1:{zport}"]}}
    """))
    return p


def test_lock_path_names_the_link(tmp_path: Path) -> None:
    p = default_lock_path("udp://127.0.0.1:14541", str(tmp_path))
    assert p == tmp_path / "fpr-agent-udp-127.0.0.1-14541.lock"
    assert default_lock_path("serial:///dev/ttyAMA0:921600", str(tmp_path)).name == \
        "fpr-agent-serial-dev-ttyAMA0-921600.lock"


def test_a_second_lock_is_refused_with_the_holders_pid(tmp_path: Path) -> None:
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        from onboard.runtime.standby import AgentLock
        AgentLock({str(tmp_path / "l.lock")!r}).acquire()
        print("held", flush=True)
        time.sleep(60)
    """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(LockHeld, match=f"held by pid {holder.pid}"):
            AgentLock(tmp_path / "l.lock").acquire()
        holder.kill()  # kill -9: the kernel drops the flock
        holder.wait(10)
        mine = AgentLock(tmp_path / "l.lock")
        mine.acquire()
        assert mine.held and mine.holder() == str(os.getpid())
        mine.release()
    finally:
        holder.kill()


def test_the_watchdog_kills_a_holder_that_stops_beating_and_only_then(tmp_path: Path) -> None:
    """A holder that beats (its loop ticks) is waited for; once it is stopped (SIGSTOP: alive,
    lock held, no beat) the standby kills it and takes the lock."""
    import threading

    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import time
        from onboard.runtime.standby import AgentLock
        lock = AgentLock({str(tmp_path / "l.lock")!r})
        lock.acquire()
        print("held", flush=True)
        while True:
            lock.beat(time.monotonic())
            time.sleep(0.02)
    """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        mine = AgentLock(tmp_path / "l.lock")
        th = threading.Thread(target=mine.acquire, kwargs={"wait": True, "watchdog_s": 0.3}, daemon=True)
        th.start()
        th.join(1.5)
        assert th.is_alive() and holder.poll() is None  # beating: waited for, not killed
        assert AgentLock(tmp_path / "l.lock").last_beat() is not None
        holder.send_signal(signal.SIGSTOP)
        t_stop = time.monotonic()
        th.join(10.0)
        assert not th.is_alive() and mine.held
        assert holder.wait(10) == -signal.SIGKILL
        print(f"watchdog: lock taken {time.monotonic() - t_stop:.2f} s after the SIGSTOP")
        assert mine.holder() == str(os.getpid()) and mine.last_beat() is None  # ours, not ticking yet
        mine.release()
    finally:
        holder.kill()


def test_a_second_agent_on_one_link_is_refused_and_a_standby_takes_over_when_it_is_killed(tmp_path: Path) -> None:
    udp, zport, robot = free_udp_port(), free_tcp_port(), f"sb{free_tcp_port()}"
    cfg = _config(tmp_path, udp, zport, robot)
    agent = [sys.executable, "-m", "onboard.agent", "--config", str(cfg)]
    with Px4Peer(remote_port=udp, sysid=1):
        gcs = Bus(BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{free_tcp_port()}"],
                            connect=[f"tcp/127.0.0.1:{zport}"])).open()
        tel = gcs.inbox(keys.agent_telemetry(robot, 0), AgentTelemetry)
        first = subprocess.Popen(agent, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        standby = None
        try:
            assert _until(lambda: (r := tel.latest(keys.agent_telemetry(robot, 0))) is not None
                          and r.msg.state == "ready", 30.0), "first agent never ready"
            # a second process for the same link: refused, naming the holder, nothing opened
            second = subprocess.run(agent, capture_output=True, text=True, timeout=60)
            assert second.returncode == 2, second.stderr[-2000:]
            line = second.stderr.strip().splitlines()[-1]
            assert line.startswith("fpr-agent: agent 0: another process commands udp://127.0.0.1:") and \
                f"held by pid {first.pid}" in line and "--standby" in line, line
            # the standby: ready, waiting, silent on the bus
            standby = subprocess.Popen(agent + ["--standby"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                       text=True)
            time.sleep(3.0)  # its imports and parts (seconds on a loaded machine); it must not speak
            assert standby.poll() is None
            assert AgentLock(tmp_path / "agent0.lock").holder() == str(first.pid)
            first.kill()
            first.wait(10)
            t_kill = time.monotonic()
            assert _until(lambda: AgentLock(tmp_path / "agent0.lock").holder() == str(standby.pid), 10.0)
            before = tel.latest(keys.agent_telemetry(robot, 0))
            assert _until(lambda: (r := tel.latest(keys.agent_telemetry(robot, 0))) is not None
                          and r is not before and r.msg.state == "ready" and r.msg.link_ok, 20.0), \
                "the standby never reported ready"
            print(f"standby: telemetry ready {time.monotonic() - t_kill:.2f} s after the kill")
            standby.send_signal(signal.SIGTERM)
            _, err = standby.communicate(timeout=20)
            assert standby.returncode == 0, err[-2000:]
            assert "standby, ready: waiting for" in err and "standby taking over" in err, err[-2000:]
            assert "Traceback" not in err, err[-3000:]
        finally:
            for p in (first, standby):
                if p is not None and p.poll() is None:
                    p.kill()
            gcs.close()


def _until(pred, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False
