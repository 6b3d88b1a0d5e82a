"""End to end: ``fpr-sitl demo --short`` — the README's main job, in separate processes.

Simulator (MuJoCo + PX4-like autopilots, cameras rendered and sent over zenoh),
three ``fpr-agent`` processes running the real vision pipeline and controller,
and ``fpr-gcs`` playing config/demo/script-short.yaml and recording MCAP, all
over real UDP + zenoh on 127.0.0.1. The outcome is checked from the recording
(ground truth channel) with the official MCAP reader and the demo's own
assessment (:func:`tools.logs.assess.assess`, what ``fpr-log --assess`` runs), plus
clean shutdown on Ctrl-C and a clear failure on busy ports.

Bounds (stated here, generous for a loaded 2-core machine but meaningful):
take-off >= 0.3 m; hold RMSE roll/pitch/mean θ within thesis Table 4.2
(decentralized C, real flights: 4.1/2.9/2.8°) and no excursion beyond 10°;
the roll 5° and leg 53° `set`s followed within 2.5° (mean error from 2.5 s
after the set; every other set within the Table 4.2 figure); the vx stick
phase moves the platform >= 0.15 m; final height within 10 cm of the
take-off height; every agent disarmed; arm/offboard/land accepted by all.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from gcs.teleop.phases import load_phases
from tools.logs.assess import assess
from tools.logs.recording import read_recording

from .helpers import port_base

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "config" / "demo" / "script-short.yaml"


def _demo(out: Path, base: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "demo", "--short", "--port-base", str(base), "--out", str(out), *extra],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _child_pids(out: Path) -> dict[str, int]:
    txt = (out / "logs" / "demo.log").read_text()
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"started (\w+) \(pid (\d+)\)", txt)}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.slow
def test_short_demo_flies_teleop_lands_and_leaves_mcap_and_report(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    p = _demo(out, port_base())
    try:
        stdout, stderr = p.communicate(timeout=240)
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            p.wait(30)
    assert p.returncode == 0, (stdout[-2000:], stderr[-2000:])
    assert "PASSED" in stdout
    pids = _child_pids(out)
    assert set(pids) == {"sim", "agent0", "agent1", "agent2", "gcs"}
    assert not [n for n, pid in pids.items() if _alive(pid)], "children left running"
    for name in (*pids, "demo", "fpr-log"):
        assert (out / "logs" / f"{name}.log").stat().st_size > 0, name

    (mcap,) = out.glob("*.mcap")
    assert str(mcap) in stdout
    with open(mcap, "rb") as f:  # complete file: the official reader opens it
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {ch.topic for ch in summary.channels.values()}
        schemas = {s.name for s in summary.schemas.values()}
    for leaf in ("teleop", "command", "sim/truth"):
        assert f"fpr/fpr/{leaf}" in topics, leaf
    for i in range(3):
        for leaf in ("info", "telemetry", "ack", "alive"):
            assert f"fpr/fpr/agent/{i}/{leaf}" in topics, (i, leaf)
    assert not [t for t in topics if "camera" in t]  # raw images stay out of the flight log
    assert schemas

    a = assess(read_recording(mcap), load_phases(SCRIPT))
    assert (out / "assessment.txt").read_text().splitlines() == a.lines()   # what the demo's fpr-log wrote
    lines = "\n".join(c.line() for c in a.checks)
    assert a.passed, lines
    m = a.metrics
    assert m["z_max_m"] - m["z_ground_m"] >= 0.3, lines                # took off
    assert m["hold_ref_mean_theta_deg"] == pytest.approx(45.0, abs=0.05), lines  # config/demo/gcs.yaml theta.initial
    assert m["hold_roll_rmse_deg"] <= 4.1 and m["hold_pitch_rmse_deg"] <= 2.9, lines
    assert m["hold_mean_theta_rmse_deg"] <= 2.8, lines
    for k in ("roll", "pitch", "mean_theta"):
        assert m[f"hold_{k}_max_abs_deg"] <= 10.0, (k, lines)
    assert m["set_roll_5_at_12s_err_deg"] <= 2.5, lines                # teleop moved it: roll
    assert m["set_theta_53_at_16s_err_deg"] <= 2.5, lines              # leg angle
    assert m["move_vx_at_22s_m"] >= 0.15, lines                        # velocity stick
    assert abs(m["z_final_m"] - m["z_ground_m"]) <= 0.10, lines        # landed
    assert all(s == "disarmed" for s in a.final_states.values()), a.states
    for i, seq in a.states.items():
        for s in ("ready", "armed", "offboard", "landing", "disarmed"):
            assert s in seq, (i, seq)
    assert all(a.acks[act] == {0: "accepted", 1: "accepted", 2: "accepted"} for act in ("arm", "offboard", "land"))
    # the agents flew on the real camera pipeline (detections at ~20 Hz, EKF fresh), not a placeholder
    assert m["offboard_detection_rate_hz_mean"] >= 12.0, m
    assert m["offboard_ekf_stale_fraction"] <= 0.1, m
    for i in range(3):
        assert "placeholder" not in (out / "logs" / f"agent{i}.log").read_text().lower()

    report = out / "report"
    assert (report / "report.html").stat().st_size > 1000
    assert list(report.glob("*.png"))
    assert str(report / "report.html") in stdout


@pytest.mark.slow
def test_ctrl_c_stops_every_child(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    p = _demo(out, port_base(), "--no-report")
    try:
        log = out / "logs" / "demo.log"
        end = time.monotonic() + 120
        while time.monotonic() < end and p.poll() is None:
            if log.exists() and "agent 0: armed" in log.read_text():  # mid-flight
                break
            time.sleep(0.2)
        assert p.poll() is None, p.communicate()
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 1
    assert "interrupted" in stderr and len(stderr.strip().splitlines()) == 1, stderr
    pids = _child_pids(out)
    assert {"sim", "agent0", "agent1", "agent2", "gcs"} <= set(pids)
    assert not [n for n, pid in pids.items() if _alive(pid)], "children left running"
    (mcap,) = out.glob("*.mcap")  # the ground station closed its recording properly
    with open(mcap, "rb") as f:
        topics = {ch.topic for _, ch, _ in make_reader(f).iter_messages()}
    assert "fpr/fpr/command" in topics and str(mcap) in stdout


def test_busy_port_fails_with_one_line(tmp_path: Path) -> None:
    base = port_base()
    s = socket.socket()
    s.bind(("127.0.0.1", base))
    s.listen()
    try:
        p = _demo(tmp_path / "demo", base)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        s.close()
    assert p.returncode == 1
    assert len(stderr.strip().splitlines()) == 1 and f"tcp/{base}" in stderr and "--port-base" in stderr, stderr
