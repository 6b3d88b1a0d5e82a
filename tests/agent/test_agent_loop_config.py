"""Loop timing (injected clock), config validation, CLI, control adapter."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from onboard.agent import main
from onboard.configfile import ConfigError
from onboard.model import load_robot
from onboard.runtime.config import load_agent_config
from onboard.messages import AgentInfo
from onboard.runtime.types import Estimate, Reference, VehicleState
from onboard.runtime.loop import ManualClock, MonotonicClock, RateLoop


def test_loop_on_manual_clock_is_exact():
    clock = ManualClock(100.0)
    loop = RateLoop(250.0, clock)
    seen = []
    loop.run(seen.append, max_ticks=500)
    assert seen == pytest.approx([100.0 + k / 250.0 for k in range(500)])
    assert loop.stats.overruns == 0 and loop.stats.jitter_p99_s == 0.0
    assert loop.stats.rate_hz == pytest.approx(250.0)


def test_loop_counts_overruns_and_reanchors():
    clock = ManualClock()
    loop = RateLoop(100.0, clock)
    starts = []

    def tick(now):
        starts.append(now)
        if len(starts) == 3:
            clock.advance(0.035)  # this tick takes 3.5 periods

    loop.run(tick, max_ticks=6)
    assert loop.stats.overruns == 1
    # the overrun is logged with its start, duration and lateness, for matching to machine stalls
    assert loop.stats.overrun_log[0] == pytest.approx((0.02, 0.035, 0.0))
    assert loop.stats.summary()["overruns_at"] == [[0.02, 35.0, 0.0]]
    # the missed deadlines (0.03, 0.04, 0.05) are skipped, not caught up in a burst
    assert starts == pytest.approx([0.0, 0.01, 0.02, 0.06, 0.07, 0.08])


def test_loop_on_monotonic_clock_keeps_rate():
    loop = RateLoop(200.0, MonotonicClock())
    loop.run(lambda now: None, max_ticks=100)
    assert loop.stats.ticks == 100
    assert loop.stats.period_mean_s == pytest.approx(0.005, rel=0.2)


def test_loop_rejects_bad_rate():
    with pytest.raises(ValueError, match="rate_hz"):
        RateLoop(0.0)


@pytest.mark.parametrize("i", [1, 2, 3])
def test_shipped_agent_configs_load(i):
    cfg = load_agent_config(f"config/agents/uav{i}.yaml")
    assert cfg.agent == i - 1 and cfg.link.sysid == i
    assert cfg.link.url == f"udp://127.0.0.1:{14539 + i}"
    assert cfg.bus.lease_ms == 1000 and not cfg.bus.multicast_scouting


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "uav.yaml"
    p.write_text(textwrap.dedent(text))
    return p


@pytest.mark.parametrize(
    "text, match",
    [
        ("agent: 0\ncolour: red\n", r"field 'colour' = 'red': unknown field"),
        ("agent: 0\nlink: {url: 'udp://x:1', sysid: 1, baud: 9}\n", r"field 'link.baud' = 9: unknown field"),
        ("agent: 0\nrate_hz: 1000\n", r"field 'rate_hz' = 1000"),
        ("agent: 0\nlink: {url: 'tcp://x:1'}\n", r"field 'link.url'"),
        ("agent: 0\nbus: {lease_ms: 10}\n", r"field 'bus.lease_ms' = 10"),
        ("agent: 0\nfailsafe: {teleop_timeout_s: -1}\n", r"field 'failsafe.teleop_timeout_s' = -1"),
        ("agent: 0\nblas_threads: 0\n", r"field 'blas_threads' = 0: must be in 1..64"),
        ("agent: 0\nlock_memory: maybe\n", r"field 'lock_memory' = 'maybe'"),
        ("agent: 0\nrobot_config: nowhere.yaml\n", r"field 'robot_config' = 'nowhere.yaml': file not found"),
        ("rate_hz: 50\n", r"field 'agent' is missing"),
    ],
)
def test_bad_agent_configs_name_the_field(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        load_agent_config(_write(tmp_path, text))


def test_cli_bad_config_exits_2_with_one_line(tmp_path, capsys):
    p = _write(tmp_path, "agent: 0\nbogus: 1\n")
    assert main(["--config", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bogus" in err[0] and err[0].startswith("fpr-agent:")


def test_cli_help():
    out = subprocess.run([sys.executable, "-m", "onboard.agent", "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "--config" in out.stdout and "fpr-agent" in out.stdout


def test_decentralized_control_gives_a_setpoint():
    """The real onboard.control.Controller behind the agent's protocol (NC, hover)."""
    from onboard.control.config import BatteryThrust, load_gains
    from onboard.runtime.control_law import DecentralizedControl

    params = load_robot("config/robot.yaml")
    ctl = DecentralizedControl(params, load_gains("config/gains.yaml"), 0, BatteryThrust(8.02, -61.66))
    th = math.radians(45)
    own = Estimate(AgentInfo(agent=0, theta_rad=th, v_fp_mps=(0.0, 0.0, 0.0)))
    ref = Reference(chi_d=[0.0] * 6 + [th] * 3, chi_d_dot=[0.0] * 9, comm_mode="NC")
    sp = None
    for k in range(5):
        sp = ctl.step(0.02 * k, own, [None, None, None], ref, VehicleState(battery_v=16.0))
    assert sp.comm_mode == "NC" and 0.0 < sp.thrust_norm < 1.0
    assert 5.0 < sp.thrust_n < 25.0 and abs(np.linalg.norm(sp.q_local) - 1) < 1e-9


def test_build_agent_picks_estimator_from_camera_config(tmp_path):
    from onboard.agent import build_agent
    from onboard.runtime.control_law import DecentralizedControl, HoverHoldControl
    from onboard.runtime.sensing import PlaceholderEstimator, ZetaEstimator
    from tests.agent.harness import free_tcp_port

    base = f"""
        agent: 1
        link: {{url: "udp://127.0.0.1:0", sysid: 2}}
        bus: {{robot: b{free_tcp_port()}, listen: ["tcp/127.0.0.1:{free_tcp_port()}"]}}
    """
    a = build_agent(load_agent_config(_write(tmp_path, base)), placeholder_control=True)
    try:
        assert isinstance(a.core.estimator, PlaceholderEstimator) and isinstance(a.core.control, HoverHoldControl)
    finally:
        a.close()
    p = _write(tmp_path, base.replace("agent: 1", "agent: 1\n        camera: {source: sim}"))
    a = build_agent(load_agent_config(p))
    try:
        assert isinstance(a.core.estimator, ZetaEstimator) and isinstance(a.core.control, DecentralizedControl)
    finally:
        a.close()


def test_cli_process_runs_publishes_and_stops_on_sigterm(tmp_path):
    """fpr-agent as a real process: PX4 peer over UDP, telemetry over zenoh, clean SIGTERM."""
    import signal
    import time

    from onboard.bus import keys
    from onboard.messages import AgentTelemetry
    from onboard.bus.session import Bus, BusConfig
    from tests.agent.harness import free_tcp_port
    from tests.link.px4_peer import Px4Peer, free_udp_port

    udp, zport, robot = free_udp_port(), free_tcp_port(), f"cli{free_tcp_port()}"
    p = _write(tmp_path, f"""
        agent: 0
        rate_hz: 50
        link: {{url: "udp://127.0.0.1:{udp}", sysid: 1}}
        bus: {{robot: {robot}, listen: ["tcp/127.0.0.1:{zport}"]}}
    """)
    with Px4Peer(remote_port=udp, sysid=1) as peer:
        gcs = Bus(BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{free_tcp_port()}"], connect=[f"tcp/127.0.0.1:{zport}"])).open()
        tel = gcs.inbox(keys.agent_telemetry(robot, 0), AgentTelemetry)
        pres = gcs.presence(keys.all_agents(robot, "alive"))
        proc = subprocess.Popen([sys.executable, "-m", "onboard.agent", "--config", str(p)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            end = time.monotonic() + 30
            while time.monotonic() < end:
                r = tel.latest(keys.agent_telemetry(robot, 0))
                if r is not None and r.msg.state == "ready" and peer.rx.setpoints:
                    break
                time.sleep(0.05)
            r = tel.latest(keys.agent_telemetry(robot, 0))
            ok = r is not None and r.msg.state == "ready" and r.msg.link_ok and r.msg.loop_rate_hz > 0
            if not ok:  # say why (this failed once under heavy load, with no message)
                if proc.poll() is None:
                    proc.kill()
                _, err = proc.communicate(timeout=20)
                pytest.fail(f"agent not ready in 30 s: telemetry {r and r.msg}, setpoints {len(peer.rx.setpoints)},"
                            f" exit {proc.returncode}, stderr: {err[-3000:]}")
            assert pres.is_alive(keys.agent_alive(robot, 0))
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=20)
            assert proc.returncode == 0, err[-2000:]
            assert "loop stats" in err and "Traceback" not in err, err[-3000:]
            end = time.monotonic() + 5
            while pres.is_alive(keys.agent_alive(robot, 0)) and time.monotonic() < end:
                time.sleep(0.05)
            assert not pres.is_alive(keys.agent_alive(robot, 0)), "liveliness token still there 5 s after exit"
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            gcs.close()
