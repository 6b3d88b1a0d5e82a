"""``fpr-sitl``: help, scenarios from config/scenarios, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from sitl.cli import main
from sitl.scenarios.runner import load_scenario
from tests.sitl.conftest import ROOT

SCENARIOS = sorted((ROOT / "config" / "scenarios").glob("*.yaml"))


def test_help_lists_the_modes() -> None:
    out = subprocess.run([sys.executable, "-m", "sitl.cli", "--help"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0
    for word in ("lockstep", "realtime", "scenario", "--autopilot"):
        assert word in out.stdout


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_scenario_file_loads(path) -> None:
    assert load_scenario(path).name == path.stem


def test_hover_scenario_passes(capsys) -> None:
    rc = main(["--robot", str(ROOT / "config/robot.yaml"), "--sitl", str(ROOT / "config/sitl.yaml"),
               "scenario", str(ROOT / "config/scenarios/hover-45.yaml"), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["passed"], out
    assert {c["name"] for c in out["criteria"]} >= {"roll_deg rmse", "pitch_deg rmse", "mean_theta_deg rmse"}


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--autopilot", "px4-sitl", "lockstep"], "only 'builtin'"),
        (["--robot", "/nonexistent.yaml", "lockstep"], "cannot read"),
        (["scenario", "/nonexistent.yaml"], "cannot read"),
    ],
)
def test_bad_input_is_one_line_and_nonzero(capsys, argv, fragment) -> None:
    base = ["--robot", str(ROOT / "config/robot.yaml"), "--sitl", str(ROOT / "config/sitl.yaml")]
    rc = main(base + argv if argv[0] != "--robot" else argv[:2] + base[2:] + argv[2:])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and fragment in err and "\n" not in err


def test_bad_scenario_field_names_file_and_field(tmp_path, capsys) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("name: bad\nduration_s: 20\ntheta_deg: 120\n")
    rc = main(["--robot", str(ROOT / "config/robot.yaml"), "--sitl", str(ROOT / "config/sitl.yaml"), "scenario", str(p)])
    err = capsys.readouterr().err
    assert rc == 2 and "bad.yaml" in err and "theta_deg" in err


def test_realtime_mode_serves_mavlink_and_stops_on_sigint(tmp_path) -> None:
    """``fpr-sitl realtime`` as a separate process: its autopilots talk on UDP."""
    import signal
    import socket
    import time

    from pymavlink.dialects.v20 import common as mav

    from tests.sitl.helpers import free_port_block

    remote, local = free_port_block(3), free_port_block(3)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", remote + 2))
    sock.settimeout(0.2)
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "realtime", "--duration", "30",
         "--remote-port-base", str(remote), "--local-port-base", str(local)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        parser = mav.MAVLink(None)
        parser.robust_parsing = True
        hb = None
        end = time.monotonic() + 20.0
        while hb is None and time.monotonic() < end:
            try:
                data, _ = sock.recvfrom(65535)
            except socket.timeout:
                continue
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "HEARTBEAT":
                    hb = m
        assert hb is not None, "no HEARTBEAT from autopilot 2"
        assert hb.get_srcSystem() == 3 and hb.autopilot == mav.MAV_AUTOPILOT_PX4
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
        sock.close()
    assert proc.returncode == 0, err
    assert "real time" in out


def test_realtime_publishes_ground_truth_on_zenoh() -> None:
    """The GCS sees the simulator's truth on fpr/<robot>/sim/truth (typed SimTruth)."""
    import signal
    import socket
    import time

    from onboard.bus import keys
    from onboard.messages import SimTruth
    from onboard.bus.session import Bus, BusConfig
    from tests.sitl.helpers import free_port_block

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    robot = f"sim{port}"
    with Bus(BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{port}"])) as bus:
        box = bus.inbox(keys.sim_truth(robot), SimTruth)
        proc = subprocess.Popen(
            [sys.executable, "-m", "sitl.cli", "realtime", "--duration", "30", "--robot-name", robot,
             "--bus-connect", f"tcp/127.0.0.1:{port}",
             "--remote-port-base", str(free_port_block(3)), "--local-port-base", str(free_port_block(3))],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        try:
            end = time.monotonic() + 20.0
            got = None
            while got is None and time.monotonic() < end:
                got = box.latest(keys.sim_truth(robot))
                time.sleep(0.1)
        finally:
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=15)
        assert got is not None, f"no SimTruth received; stderr: {err[-500:]}"
        assert len(got.msg.q) == 10 and got.msg.q[2] > 0.5  # standing on its quadrotors
    assert proc.returncode == 0, err
