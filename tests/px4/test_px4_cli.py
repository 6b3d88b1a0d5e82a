"""``fpr-sitl --autopilot px4-sitl --px4 BUILD`` starts, waits for and stops three real PX4.

Each run is a separate process with its own ports (a copy of config/sitl.yaml
with other MAVLink ports, ``--hil`` with another TCP base), and the build
given as the session's unpacked directory, so the PX4 processes of the run
can be found by their command line afterwards: none may be left.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time

import yaml

from tests.px4.conftest import px4_processes
from tests.sitl.conftest import ROOT


def _configs(tmp_path, ports) -> tuple[list[str], dict]:
    tcp, local, remote = ports
    sitl = yaml.safe_load((ROOT / "config/sitl.yaml").read_text())
    sitl["mavlink"].update(local_port_base=local, remote_port_base=remote)
    (tmp_path / "sitl.yaml").write_text(yaml.safe_dump(sitl))
    (tmp_path / "hil.yaml").write_text(f"tcp_port_base: {tcp}\nconnect_timeout_s: 20\n")
    return ["--robot", str(ROOT / "config/robot.yaml"), "--sitl", str(tmp_path / "sitl.yaml"),
            "--hil", str(tmp_path / "hil.yaml")], sitl


def _fpr_sitl(args: list[str], timeout: float = 180.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sitl.cli", *args], check=False, cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def test_lockstep_hover_on_three_real_px4(px4_build, ports, tmp_path, no_px4_left) -> None:
    common, _ = _configs(tmp_path, ports)
    r = _fpr_sitl([*common, "--autopilot", "px4-sitl", "--px4", str(px4_build.root), "lockstep",
                   "--duration", "8", "--json"])
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["armed"] and out["autopilot"] == "px4-sitl"
    assert len(out["px4_boot_to_ready_s"]) == 3 and all(0 < t < 60 for t in out["px4_boot_to_ready_s"])
    e = out["rmse"]  # thesis Table 4.2 limits: roll 4.1 deg, pitch 2.9 deg
    assert e["roll_deg"] < 4.1 and e["pitch_deg"] < 2.9 and e["position_m"] < 0.1, e
    assert "PX4 ready" in r.stderr
    assert not px4_processes(px4_build)


def _start(args: list[str]) -> tuple[subprocess.Popen, list[str]]:
    p = subprocess.Popen([sys.executable, "-m", "sitl.cli", *args], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(iter(p.stderr.readline, "")), daemon=True).start()
    return p, lines


def _wait_line(p: subprocess.Popen, lines: list[str], text: str, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and p.poll() is None:
        if any(text in ln for ln in lines):
            return True
        time.sleep(0.05)
    return False


def test_realtime_starts_and_stops_px4(px4_build, ports, tmp_path, no_px4_left) -> None:
    """Ready, MAVLink on the agents' port, SIGTERM mid-run: PX4 stopped first, exit 0, nothing left."""
    common, sitl = _configs(tmp_path, ports)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", sitl["mavlink"]["remote_port_base"] + 2))  # agent 2's port
    p, lines = _start([*common, "--autopilot", "px4-sitl", "--px4", str(px4_build.root), "realtime", "--duration", "60"])
    try:
        assert _wait_line(p, lines, "PX4 ready", 60.0), "".join(lines)[-2000:]
        assert len(px4_processes(px4_build)) == 3
        s.settimeout(10.0)
        data, _ = s.recvfrom(65536)  # PX4 of quadrotor 2 streams MAVLink to agent 2's port
        assert data[0] == 0xFD
        time.sleep(1.0)
        p.send_signal(signal.SIGTERM)
        out, _ = p.communicate(timeout=30)
    finally:
        s.close()
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, "".join(lines)[-2000:]
    assert "fpr-sitl: ran" in out
    assert not px4_processes(px4_build)


def test_sigterm_while_px4_boots(px4_build, ports, tmp_path, no_px4_left) -> None:
    common, _ = _configs(tmp_path, ports)
    p, lines = _start([*common, "--autopilot", "px4-sitl", "--px4", str(px4_build.root), "realtime", "--duration", "60"])
    try:
        assert _wait_line(p, lines, "PX4 connected", 60.0), "".join(lines)[-2000:]
        p.send_signal(signal.SIGTERM)
        p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 130
    assert not px4_processes(px4_build)


def test_px4_not_ready_in_time_is_one_line(px4_build, ports, tmp_path, no_px4_left) -> None:
    common, _ = _configs(tmp_path, ports)
    t0 = time.monotonic()
    r = _fpr_sitl([*common, "--autopilot", "px4-sitl", "--px4", str(px4_build.root), "--px4-ready-timeout", "0.05",
                   "lockstep", "--duration", "2"])
    assert time.monotonic() - t0 < 30
    assert r.returncode == 2, r.stderr[-2000:]
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("fpr-sitl: PX4 SITL quadrotor") and "not ready within 0.05 s" in last
    assert not px4_processes(px4_build)
