"""End to end: fpr-sitl (MuJoCo plant + autopilots) + three real fpr-agent
processes + the ground station in-process. The GCS arms, switches to offboard,
flies a scripted teleop sequence, lands, and leaves a readable MCAP with every
kind of bus message. (Flight quality is the agents' business; here the
ground-station side is checked: acks, states, recording.)"""

from __future__ import annotations

import random
import subprocess
import sys
import time
from pathlib import Path

import msgspec
import pytest
import yaml
import zenoh
from mcap.reader import make_reader

from onboard.bus.session import BusConfig

from gcs.bus import loopback_config
from gcs.config import GcsConfig
from gcs.recorder import RecorderConfig, recover
from gcs.station import GroundStation
from gcs.teleop import ScriptSource, load_script
from tests.agent.harness import write_command_key
from tests.ports import port_free, random_base

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = """
- {t: 0.5, event: arm}
- {t: 1.5, event: offboard}
- {t: 2.5, axes: {vz: 0.5}}
- {t: 4.0, axes: {vz: 0.0, vx: 0.3}}
- {t: 5.0, axes: {vx: 0.0}, nudge: {theta: -1}}
- {t: 5.5, event: land}
- {t: 7.0, end: true}
"""


def _port_base() -> int:
    for _ in range(50):
        base = random_base(1000, 1000) + random.randrange(0, 700, 10)
        if all(port_free(base + k) for k in (0, 1, 2, 3, 100, 101, 102, 200, 201, 202)):
            return base
    pytest.skip("no free port range")


def _wait(cond, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.slow
def test_gcs_arms_flies_script_lands_and_records(tmp_path: Path) -> None:
    base = _port_base()
    robot = "e2e"
    key_file, _ = write_command_key(tmp_path)  # the robot's command key: the GCS signs, the agents verify
    for i in range(3):
        c = yaml.safe_load((ROOT / "config" / "agents" / f"uav{i + 1}.yaml").read_text())
        c["link"]["url"] = f"udp://127.0.0.1:{base + 100 + i}"
        c["bus"]["robot"] = robot
        c["command_key"] = str(key_file)
        c["bus"]["listen"] = [f"tcp/127.0.0.1:{base + 1 + i}"]
        c["bus"]["connect"] = [f"tcp/127.0.0.1:{base}"] + [f"tcp/127.0.0.1:{base + 1 + j}" for j in range(3) if j != i]
        for k in ("robot_config", "gains_config"):
            if k in c:
                c[k] = str(ROOT / c[k])
        (tmp_path / f"uav{i + 1}.yaml").write_text(yaml.safe_dump(c))
    ep = f"tcp/127.0.0.1:{base}"
    cfg = msgspec.structs.replace(
        GcsConfig(), bus=BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{base}"]),
        recorder=RecorderConfig(directory=str(tmp_path / "logs")),
        fleet=msgspec.structs.replace(GcsConfig().fleet, timeout_s=4.0), command_key=str(key_file),
    )
    session = zenoh.open(loopback_config(listen=[ep]))
    script = tmp_path / "script.yaml"
    script.write_text(SCRIPT)
    station = GroundStation(cfg, session, ScriptSource(load_script(script)))
    procs: list[subprocess.Popen] = []
    logs = []
    try:
        sitl_log = open(tmp_path / "sitl.log", "w")
        logs.append(sitl_log)
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "sitl.cli", "realtime", "--duration", "120", "--remote-port-base", str(base + 100),
             "--local-port-base", str(base + 200), "--robot-name", robot, "--bus-connect", ep],
            cwd=ROOT, stdout=sitl_log, stderr=subprocess.STDOUT))
        for i in range(3):
            lg = open(tmp_path / f"agent{i}.log", "w")
            logs.append(lg)
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "onboard.agent", "--config", str(tmp_path / f"uav{i + 1}.yaml"), "--duration", "120"],
                cwd=ROOT, stdout=lg, stderr=subprocess.STDOUT))
        # every agent present and its PX4 link up before the operator starts the script
        ready = _wait(lambda: (station.link.refresh_alive(0.2) == [0, 1, 2]
                               and all(h.telemetry is not None and h.telemetry.link_ok and h.telemetry.state == "ready"
                                       for h in station.health.evaluate(time.monotonic()))), 60)
        assert ready, [(h.agent, h.link, h.telemetry and h.telemetry.state) for h in station.health.evaluate(time.monotonic())]
        station.start()
        assert _wait(lambda: len(station.fleet.history) == 3 and station.source.finished, 40)
        time.sleep(1.0)
    finally:
        station.stop()
        session.close()
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for lg in logs:
            lg.close()
    reports = station.fleet.history
    assert [r.action for r in reports] == ["arm", "offboard", "land"]
    assert all(r.ok for r in reports), [r.summary() for r in reports]
    (path,) = station.recorder.stats.files
    with open(path, "rb") as f:  # complete file: the official reader opens it
        topics = {ch.topic for _, ch, _ in make_reader(f).iter_messages()}
    msgs, rep = recover(path)
    assert rep.complete and station.recorder.stats.dropped == 0
    for leaf in ("teleop", "command", "sim/truth", "agent/0/info", "agent/1/telemetry", "agent/2/ack", "agent/0/alive"):
        assert f"fpr/{robot}/{leaf}" in topics, leaf
    states = [m.json()["state"] for m in msgs if m.topic == f"fpr/{robot}/agent/0/telemetry"]
    for s in ("ready", "armed", "offboard", "landing"):
        assert s in states, states
    teleop = [m.json() for m in msgs if m.topic == f"fpr/{robot}/teleop"]
    assert max(t["v_p_mps"][2] for t in teleop) > 0.05
