"""Ground station end to end with TEST PEERS (tests/gcs/peers.py) over zenoh:
scripted operator → fleet commands + teleop, health table, headless textual UI,
the fpr-gcs CLI, and flight commands surviving a failed recorder."""

from __future__ import annotations

import asyncio
import errno
import io
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgspec
import pytest
import zenoh

from onboard.messages import Teleop
from onboard.bus.session import BusConfig
from onboard.configfile import ConfigError

from gcs.bus import loopback_config
from gcs.config import GcsConfig, load_gcs_config
from gcs.recorder import RecorderConfig, recover
from gcs.station import GroundStation
from gcs.teleop import KeyboardSource, ScriptSource, load_script
from gcs.ui import OperatorApp

from .peers import FakeAgent, free_port

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = """
- {t: 0.2, event: arm}
- {t: 0.6, event: offboard}
- {t: 0.8, axes: {vx: 0.8}}
- {t: 1.6, axes: {vx: 0.0}}
- {t: 1.8, event: land}
- {t: 2.4, event: disarm}
"""


def _wait(cond, timeout: float = 15.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "condition not reached"
        time.sleep(0.02)


def _cfg(tmp_path: Path, endpoint: str, **kw) -> GcsConfig:
    return msgspec.structs.replace(
        GcsConfig(),
        bus=BusConfig(robot="t", listen=[endpoint]),
        recorder=RecorderConfig(directory=str(tmp_path / "logs"), flush_interval_s=0.2),
        **kw,
    )


def test_default_config_file_loads() -> None:
    assert load_gcs_config(ROOT / "config" / "gcs.yaml") == GcsConfig()


def test_config_error_names_field(tmp_path: Path) -> None:
    p = tmp_path / "gcs.yaml"
    p.write_text("agents: [0, 1]\n")
    with pytest.raises(ConfigError, match=r"gcs.yaml: field 'agents' = \[0, 1\]: the robot .*robot.yaml\) has n_legs = 3$"):
        load_gcs_config(p)
    p.write_text("teleop: {n_legs: 4}\n")
    with pytest.raises(ConfigError, match=r"field 'teleop.n_legs' = 4: the robot .* has n_legs = 3$"):
        load_gcs_config(p)


def test_fleet_follows_the_robot(tmp_path: Path) -> None:
    """n from one place: a 4-leg robot config sizes the fleet and the teleop's θ^d."""
    p = tmp_path / "gcs.yaml"
    p.write_text("robot_config: config/robot-4legs.yaml\n")
    cfg = load_gcs_config(p)
    assert cfg.agents == [0, 1, 2, 3] and cfg.teleop.n_legs == 4
    p.write_text("robot_config: config/robot-4legs.yaml\nagents: [0, 1, 2]\n")
    with pytest.raises(ConfigError, match=r"field 'agents' = \[0, 1, 2\]: the robot .*robot-4legs.yaml\) has n_legs = 4$"):
        load_gcs_config(p)


def test_scripted_flight_commands_teleop_and_readable_mcap(tmp_path: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    cfg = _cfg(tmp_path, ep)
    p = tmp_path / "s.yaml"
    p.write_text(SCRIPT)
    src = ScriptSource(load_script(p))
    session = zenoh.open(loopback_config(listen=[ep]))
    agents = [FakeAgent("t", i, ep) for i in range(3)]
    station = GroundStation(cfg, session, src)
    try:
        _wait(lambda: station.link.refresh_alive(0.2) == [0, 1, 2])
        station.start()
        _wait(lambda: len(station.fleet.history) == 4)
        agents[0].publish_telemetry(link_ok=True, battery_v=16.0, detection_rate_hz=20.0, ekf_stale=False,
                                    marker_age_s=0.02, f_max_n=20.0, loop_rate_hz=50.0, px4_mode="OFFBOARD")
        _wait(lambda: station.snapshot().health[0].telemetry is not None)
    finally:
        station.stop()
        for a in agents:
            a.close()
        session.close()
    assert [r.action for r in station.fleet.history] == ["arm", "offboard", "land", "disarm"]
    assert all(r.ok for r in station.fleet.history), [r.summary() for r in station.fleet.history]
    assert all(a.state == "disarmed" for a in agents)
    files = station.recorder.stats.files
    msgs = [m for f in files for m in recover(f)[0]]
    topics = {m.topic for m in msgs}
    assert {"fpr/t/teleop", "fpr/t/command", "fpr/t/agent/0/ack", "fpr/t/agent/0/telemetry"} <= topics
    tele = [msgspec.json.decode(m.message.data, type=Teleop) for m in msgs if m.topic == "fpr/t/teleop"]
    assert max(t.v_p_mps[0] for t in tele) > 0.2
    assert [t.seq for t in tele] == sorted(t.seq for t in tele)


def test_flight_commands_keep_working_when_the_disk_is_full(tmp_path: Path, monkeypatch) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    cfg = _cfg(tmp_path, ep)

    class Full(io.RawIOBase):
        def writable(self) -> bool:
            return True

        def write(self, b) -> int:  # type: ignore[override]
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    session = zenoh.open(loopback_config(listen=[ep]))
    agents = [FakeAgent("t", i, ep) for i in range(3)]
    station = GroundStation(cfg, session, KeyboardSource())
    station.recorder._opener = lambda path: Full()
    try:
        station.start()
        try:
            _wait(lambda: station.recorder.stats.state == "failed")
        except AssertionError:
            raise AssertionError(f"{station.recorder.stats} {station.alerts.recent()}")
        _wait(lambda: station.health.alive_agents() == [0, 1, 2])
        rep = station.command("arm")
        assert rep.ok, rep.summary()
        assert any("recording stopped" in a.text for a in station.alerts.active())
        assert station.loop.ticks > 0  # teleop still publishing
    finally:
        station.stop()
        for a in agents:
            a.close()
        session.close()


def test_operator_ui_headless(tmp_path: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    cfg = _cfg(tmp_path, ep, record=False)
    session = zenoh.open(loopback_config(listen=[ep]))
    agents = [FakeAgent("t", i, ep) for i in range(3)]
    kb = KeyboardSource()
    station = GroundStation(cfg, session, kb, margin_fn=lambda r, p, th: 3.0)
    station.start()

    stop = threading.Event()

    def telemetry() -> None:  # the test peer publishes telemetry at 10 Hz
        while not stop.wait(0.1):
            agents[1].publish_telemetry(link_ok=True, battery_v=10.2, detection_rate_hz=20.0, ekf_stale=False,
                                        marker_age_s=0.02, f_max_n=20.0, loop_rate_hz=50.0, px4_mode="OFFBOARD",
                                        armed=True)

    th = threading.Thread(target=telemetry, daemon=True)
    th.start()

    async def scenario() -> None:
        app = OperatorApp(station, refresh_s=0.05)
        async with app.run_test() as pilot:
            for _ in range(100):
                await pilot.pause(0.05)
                if station.snapshot().health[1].telemetry is not None:
                    break
            await pilot.press("w", "w", "t")
            await pilot.press("ctrl+a")
            for _ in range(100):
                await pilot.pause(0.05)
                if station.fleet.history:
                    break
            await pilot.pause(0.3)
            table = app.query_one("#health")
            assert table.row_count == 3
            row1 = [str(c) for c in table.get_row("1")]
            assert row1[1] == "up" and row1[2] == "OFFBOARD" and row1[4] == "10.20"
            assert "battery" in row1[-1]
            text = str(app.query_one("#setpoints").render())
            assert "margin ζ: 3.00" in text and "input: keyboard" in text
            log_text = "\n".join(str(line.text) for line in app.query_one("#alerts").lines)
            assert "battery 10.20 V" in log_text
            assert "arm (id" in log_text

    try:
        asyncio.run(scenario())
    finally:
        stop.set()
        th.join()
        station.stop()
        for a in agents:
            a.close()
        session.close()
    assert station.fleet.history[0].action == "arm" and station.fleet.history[0].ok
    assert station.shaper.value_targets["theta"] == pytest.approx(GcsConfig().teleop.theta.initial + 2.0)


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=60)


def test_cli_command_reports_missing_agent_and_unknown_agent(tmp_path: Path) -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    # the CLI listens; test peers connect (retrying) once it is up
    cfgp = tmp_path / "gcs.yaml"
    cfgp.write_text(f"bus: {{robot: t, listen: ['{ep}']}}\nfleet: {{timeout_s: 1.0}}\n")
    proc = subprocess.Popen([sys.executable, "-m", "gcs.cli", "--config", str(cfgp), "command", "arm", "--wait", "2.0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(0.5)
    agents = []
    for i in (0, 1):
        for _ in range(50):
            try:
                agents.append(FakeAgent("t", i, ep))
                break
            except Exception:
                time.sleep(0.1)
    out, err = proc.communicate(timeout=60)
    for a in agents:
        a.close()
    assert proc.returncode == 1, (out, err)
    assert "2/3 accepted" in out and "no answer from agent 2" in out
    r = _cli("--config", str(cfgp), "command", "land", "--agents", "5", "--wait", "0", cwd=tmp_path)
    assert r.returncode == 2 and "unknown agent 5: known agents are 0, 1, 2" in r.stderr


def test_cli_bad_config_and_recover(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("recorder: {compression: gzip}\n")
    r = _cli("--config", str(bad), "record", "--duration", "0", cwd=tmp_path)
    assert r.returncode == 2 and "recorder.compression" in r.stderr and r.stderr.count("\n") == 1
    r = _cli("recover", str(tmp_path / "nope.mcap"), cwd=tmp_path)
    assert r.returncode == 2 and "no such file" in r.stderr
    r = _cli("run", "--input", "gamepad", "--headless", cwd=tmp_path)
    assert r.returncode == 2 and "no gamepad found" in r.stderr


def test_cli_run_headless_script(tmp_path: Path) -> None:
    """fpr-gcs run --headless --script: flies the script against test peers, exits 0, leaves a readable MCAP."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    cfgp = tmp_path / "gcs.yaml"
    cfgp.write_text(f"bus: {{robot: t, listen: ['{ep}']}}\nrecorder: {{directory: '{tmp_path / 'logs'}'}}\n")
    script = tmp_path / "s.yaml"
    script.write_text("- {t: 1.5, event: arm}\n- {t: 2.0, axes: {vx: 0.5}}\n- {t: 2.5, event: land}\n")
    proc = subprocess.Popen([sys.executable, "-m", "gcs.cli", "--config", str(cfgp), "run", "--headless",
                             "--script", str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    agents = []
    for i in range(3):
        for _ in range(100):
            try:
                agents.append(FakeAgent("t", i, ep))
                break
            except Exception:
                time.sleep(0.05)
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        for a in agents:
            a.close()
    assert proc.returncode == 0, (out, err)
    assert "arm (id" in out and "3/3 accepted" in out and "recorded" in out
    files = sorted((tmp_path / "logs").glob("*.mcap"))
    msgs = [m for f in files for m in recover(f)[0]]
    topics = {m.topic for m in msgs}
    assert {"fpr/t/teleop", "fpr/t/command", "fpr/t/agent/2/ack", "fpr/t/agent/0/alive"} <= topics
