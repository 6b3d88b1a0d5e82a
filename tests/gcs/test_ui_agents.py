"""The operator screen shows what the agents say (headless, textual's real pilot),
fed by real bus messages from TEST PEERS (tests/gcs/peers.py) over a real zenoh session:
the agent's own state and alerts, the placeholder-estimator warning, loop health,
staleness, ζ at the measured configuration; the operator keys in the footer and
the command palette; the log in its pane and file, never on the terminal."""

from __future__ import annotations

import asyncio
import logging
import math
import sys
import threading
import time
from pathlib import Path

import msgspec
import numpy as np
import pytest
import zenoh

from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.bus.session import BusConfig
from onboard.messages import AgentInfo

from gcs.bus import loopback_config
from gcs.config import GcsConfig, LiveSettings
from gcs.recorder import RecorderConfig
from gcs.station import GroundStation
from gcs.teleop import KeyboardSource, ScriptSource
from gcs.teleop.script import Script
from gcs.ui import OperatorApp
from gcs.uilog import PaneHandler, tui_logging

from .peers import FakeAgent, free_port

GOOD = dict(link_ok=True, battery_v=15.9, battery_remaining=0.8, detection_rate_hz=20.0, ekf_stale=False,
            marker_age_s=0.03, f_max_n=20.0, loop_rate_hz=50.0, loop_jitter_p99_s=0.0012, px4_mode="OFFBOARD",
            armed=True, comm_mode="C")
PLACEHOLDER = dict(GOOD, detection_rate_hz=20.0, loop_overruns=3, comm_mode="NC",
                   alerts=["placeholder estimator", "peers stale: NC"])


def _cfg(tmp_path: Path, endpoint: str) -> GcsConfig:
    return msgspec.structs.replace(GcsConfig(), bus=BusConfig(robot="t", listen=[endpoint]), record=False,
                                   recorder=RecorderConfig(directory=str(tmp_path / "logs")),
                                   live=LiveSettings(enabled=False))


class Fleet:
    """Three test peers on a real zenoh session; ``tel[i]`` is what agent i publishes at 20 Hz."""

    def __init__(self, tmp_path: Path, source, margin_fn=None) -> None:
        ep = f"tcp/127.0.0.1:{free_port()}"
        self.session = zenoh.open(loopback_config(listen=[ep]))
        self.agents = [FakeAgent("t", i, ep) for i in range(3)]
        self.station = GroundStation(_cfg(tmp_path, ep), self.session, source, margin_fn=margin_fn)
        self.tel: dict[int, dict] = {}
        self.info_theta: float | None = None
        self._info = Codec(AgentInfo)
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._publish, daemon=True)

    def _publish(self) -> None:
        seq = 0
        while not self._stop.wait(0.05):
            seq += 1
            for i, kw in list(self.tel.items()):
                self.agents[i].publish_telemetry(**kw)
            if self.info_theta is not None:
                for a in self.agents:
                    msg = AgentInfo(agent=a.agent, theta_rad=self.info_theta, v_fp_mps=(0.0, 0.0, 0.0), seq=seq)
                    a.session.put(keys.agent_info("t", a.agent), self._info.encode(msg))

    def __enter__(self) -> "Fleet":
        self.station.start()
        self._th.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._th.join()
        self.station.stop()
        for a in self.agents:
            a.close()
        self.session.close()


async def _until(pilot, cond, timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "condition not reached on screen"
        await pilot.pause(0.05)


def _cells(app: OperatorApp, agent: int) -> dict[str, str]:
    from gcs.agent_view import AGENT_COLUMNS

    table = app.query_one("#health")
    return dict(zip(AGENT_COLUMNS, (str(c) for c in table.get_row(str(agent)))))


def _text(app: OperatorApp, wid: str) -> str:
    w = app.query_one(wid)
    if hasattr(w, "lines"):
        return "\n".join(str(line.text) for line in w.lines)
    return str(w.render())


def test_agents_state_alerts_placeholder_and_loop_health(tmp_path: Path) -> None:
    margin = {"calls": 0}

    def margin_fn(roll, pitch, theta) -> float:  # a margin function of the agents' configuration
        margin["calls"] += 1
        return 100.0 * float(np.mean(theta)) + roll + pitch

    with Fleet(tmp_path, KeyboardSource(), margin_fn=margin_fn) as f:
        f.agents[1].state = "offboard"
        f.tel = {0: GOOD, 1: PLACEHOLDER}
        f.info_theta = math.radians(50.0)

        async def scenario() -> None:
            app = OperatorApp(f.station, refresh_s=0.05)
            async with app.run_test(size=(160, 50)) as pilot:
                await _until(pilot, lambda: _cells(app, 1)["state"] == "offboard" and _cells(app, 0)["state"] == "ready")
                c1, c0 = _cells(app, 1), _cells(app, 0)
                assert c1["link"] == "up" and c1["estimator"] == "PLACEHOLDER" and c1["C/NC"] == "NC"
                assert c1["loop Hz"] == "50.0" and c1["ovr"] == "3" and c1["jit ms"] == "1.20" and c1["alerts"] == "2"
                assert c1["batt V"] == "15.90 80%" and float(c1["age s"]) < 1.0
                assert c0["estimator"] == "EKF ok" and c0["alerts"] == "0" and c0["C/NC"] == "C"
                assert _cells(app, 2)["state"] == "-"  # present on the bus, no telemetry
                banner = app.query_one("#banner")
                assert banner.display and "agent 1: PLACEHOLDER estimator" in _text(app, "#banner")
                detail = _text(app, "#agents")
                assert "agent 1  up  state offboard  NC/motion" in detail
                assert "says: placeholder estimator" in detail and "says: peers stale: NC" in detail
                assert "agent 2  absent" in detail or "agent 2  stale" in detail
                await _until(pilot, lambda: "agent 1: placeholder estimator" in _text(app, "#alerts"))
                assert "[WARNING] agent 1: placeholder estimator" in _text(app, "#alerts")
                assert "agent 1: state offboard" in _text(app, "#alerts")
                # ζ at the agents' configuration (their θ_i, platform roll/pitch of ζ_i)
                want = f"measured ζ: {100.0 * math.radians(50.0):.2f}"
                await _until(pilot, lambda: want in _text(app, "#setpoints"))
                assert "keys: w/s vx  a/d vy  r/f vz  q/e yaw  t/g θ" in _text(app, "#setpoints")
                est = app.query_one("#health").get_row("1")[7]  # coloured so that it is seen
                assert str(est) == "PLACEHOLDER" and "yellow" in str(est.style)
                # the agent changes state and stops saying an alert: the screen follows
                f.agents[1].state = "landing"
                f.tel = {0: GOOD, 1: dict(PLACEHOLDER, alerts=["placeholder estimator", "landing: operator"],
                                          land_reason="operator")}
                await _until(pilot, lambda: _cells(app, 1)["state"] == "landing")
                await _until(pilot, lambda: "no longer reports: peers stale: NC" in _text(app, "#alerts"))
                assert "[WARNING] agent 1: state offboard → landing (operator)" in _text(app, "#alerts")
                assert "[CRITICAL] agent 1: landing: operator" in _text(app, "#alerts")
                # the agent goes silent: stale, its last state kept, the age counts up
                f.tel = {0: GOOD}
                await _until(pilot, lambda: _cells(app, 1)["link"] == "stale", timeout=5.0)
                assert float(_cells(app, 1)["age s"]) >= 1.0 and _cells(app, 1)["state"] == "landing"
                assert "last heard" in _text(app, "#agents")

        asyncio.run(scenario())
    assert margin["calls"] > 0


def _footer(app: OperatorApp) -> dict[str, str]:
    return {k.description: k.key_display for k in app.query("FooterKey")}


def test_operator_keys_in_footer_and_palette(tmp_path: Path) -> None:
    with Fleet(tmp_path, KeyboardSource()) as f:
        async def scenario() -> None:
            app = OperatorApp(f.station, refresh_s=0.5)  # the pilot waits for idle after each key
            async with app.run_test(size=(160, 50)) as pilot:
                await _until(pilot, lambda: len(_footer(app)) >= 8)  # drawn (slower on a loaded machine)
                foot = _footer(app)
                for desc, key in {"arm": "^a", "offboard": "^o", "land": "^l", "disarm": "^d", "KILL": "^k",
                                  "controller": "^t", "reset": "^r", "quit": "^q"}.items():
                    assert foot.get(desc) == key, foot
                # the binding goes the key-press path: loop -> fleet command, acked by every agent
                await pilot.press("ctrl+a")
                await _until(pilot, lambda: [r.action for r in f.station.fleet.history] == ["arm"])
                # the palette: type, pick, the command goes out
                await pilot.press("ctrl+p")
                await pilot.pause(0.2)
                await pilot.press(*"land")
                await pilot.pause(0.5)
                await pilot.press("enter")
                await _until(pilot, lambda: [r.action for r in f.station.fleet.history] == ["arm", "land"])
                titles = [t for _, t, _ in app.operator_commands()]
                assert "KILL (^k)" in titles and "arm (^a)" in titles and "controller (^t)" in titles

        asyncio.run(scenario())
    hist = f.station.fleet.history
    assert all(r.ok for r in hist), [r.summary() for r in hist]
    assert all(a.state == "landing" for a in f.agents)


def test_kill_key_without_the_keyboard_source(tmp_path: Path) -> None:
    """With a gamepad or a script as input, the footer keys still send the fleet commands."""
    with Fleet(tmp_path, ScriptSource(Script(steps=[]))) as f:
        async def scenario() -> None:
            app = OperatorApp(f.station, refresh_s=0.05)
            async with app.run_test(size=(160, 50)) as pilot:
                await _until(pilot, lambda: "KILL" in _footer(app))  # drawn (slower on a loaded machine)
                assert _footer(app)["KILL"] == "^k"
                assert "controller (^t)" not in [t for _, t, _ in app.operator_commands()]
                await pilot.press("ctrl+p")  # the palette's input has its own ctrl+k (delete to the end)
                await pilot.pause(0.3)
                await pilot.press("ctrl+k")
                await _until(pilot, lambda: [r.action for r in f.station.fleet.history] == ["kill"])

        asyncio.run(scenario())
    assert f.station.fleet.history[0].ok and all(a.state == "disarmed" for a in f.agents)


def test_log_goes_to_pane_and_file_never_the_terminal(tmp_path: Path, capfd) -> None:
    root = logging.getLogger()
    term = logging.StreamHandler(sys.stderr)  # what logging.basicConfig installs
    root.addHandler(term)
    old_level = root.level
    root.setLevel(logging.INFO)
    path = tmp_path / "gcs.log"
    try:
        with Fleet(tmp_path, KeyboardSource()) as f, tui_logging(path) as pane:
            assert term not in root.handlers and isinstance(pane, PaneHandler)

            async def scenario() -> None:
                app = OperatorApp(f.station, refresh_s=0.05, log_pane=pane)
                async with app.run_test(size=(160, 50)) as pilot:
                    logging.getLogger("gcs.test").warning("hello from a worker thread")
                    await _until(pilot, lambda: "hello from a worker thread" in _text(app, "#log"))
                    await pilot.press("ctrl+l")  # logged by the UI: "operator: land"
                    await _until(pilot, lambda: "operator: land" in _text(app, "#log"))

            asyncio.run(scenario())
        assert term in root.handlers  # put back afterwards
    finally:
        root.removeHandler(term)
        root.setLevel(old_level)
    text = path.read_text()
    assert "WARNING gcs.test: hello from a worker thread" in text and "operator: land" in text
    assert "hello from a worker thread" not in capfd.readouterr().err


def test_measured_margin_needs_every_agent_fresh_and_valid() -> None:
    from gcs.agent_view import measured_margin
    from gcs.health import AgentHealth

    def h(i: int, age: float = 0.1, valid: bool = True, theta: float = 0.8) -> AgentHealth:
        info = AgentInfo(agent=i, theta_rad=theta, v_fp_mps=(0.0, 0.0, 0.0), platform_rp_rad=(0.1, -0.2), valid=valid)
        return AgentHealth(i, info=info, info_age_s=age)

    seen = []

    def fn(roll, pitch, theta):
        seen.append((roll, pitch, list(theta)))
        return 4.2

    assert measured_margin([h(0), h(1, theta=0.9), h(2)], fn, 1.0) == 4.2
    assert seen == [(pytest.approx(0.1), pytest.approx(-0.2), [0.8, 0.9, 0.8])]
    assert math.isnan(measured_margin([h(0), h(1, age=2.0), h(2)], fn, 1.0))  # one ζ_i stale
    assert math.isnan(measured_margin([h(0), h(1, valid=False), h(2)], fn, 1.0))  # marker/EKF stale there
    assert math.isnan(measured_margin([h(0), AgentHealth(1), h(2)], fn, 1.0))  # never heard
    assert math.isnan(measured_margin([h(0), h(1), h(5)], fn, 1.0))  # not legs 0..n-1
    assert math.isnan(measured_margin([h(0), h(1), h(2)], None, 1.0))  # envelope off: no model
    assert len(seen) == 1


def test_cli_log_file_that_cannot_be_written(tmp_path: Path) -> None:
    import subprocess

    bad = tmp_path / "a-file"
    bad.write_text("")
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "run", "--input", "keyboard", "--log-file", str(bad / "x.log")],
                       capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith(f"fpr-gcs: --log-file {bad / 'x.log'}: ")


def test_placeholder_banner_names_the_agents_and_the_parts() -> None:
    from gcs.agent_view import placeholder_banner
    from gcs.health import AgentHealth
    from onboard.messages import AgentTelemetry

    def h(i: int, alerts: list[str]) -> AgentHealth:
        return AgentHealth(i, telemetry=AgentTelemetry(agent=i, state="ready", alerts=alerts))

    assert placeholder_banner([h(0, []), h(1, ["peers stale: NC"])]) == ""
    b = placeholder_banner([h(0, ["placeholder estimator"]), h(1, []), h(2, ["placeholder estimator",
                                                                             "placeholder controller"])])
    assert "agents 0, 2: PLACEHOLDER estimator" in b and "agent 2: PLACEHOLDER controller" in b


def test_estimator_status_from_the_agents_own_label() -> None:
    from gcs.agent_view import estimator_status
    from gcs.health import AgentHealth
    from onboard.messages import AgentTelemetry
    from onboard.runtime.sensing import MarkerPose, PlaceholderEstimator
    from sitl.sensing import TruthPose

    def h(label: str, stale: bool = False, alerts: tuple[str, ...] = ()) -> AgentHealth:
        return AgentHealth(0, telemetry=AgentTelemetry(agent=0, state="ready", estimator=label, ekf_stale=stale,
                                                       alerts=list(alerts)))

    assert estimator_status(h(PlaceholderEstimator.label)) == "PLACEHOLDER"
    assert estimator_status(h(TruthPose.label)) == "TRUTH+NOISE"
    assert estimator_status(h(MarkerPose.label)) == "EKF ok"
    assert estimator_status(h(MarkerPose.label, stale=True)) == "EKF stale"
    assert estimator_status(h("", alerts=("placeholder estimator",))) == "PLACEHOLDER"   # an agent too old to say
