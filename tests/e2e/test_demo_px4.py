"""End to end on real PX4: ``fpr-sitl --autopilot px4-sitl demo --short`` (issue 15).

The same script and the same checks as the built-in demo (tests/e2e/test_demo.py,
:func:`tools.logs.assess.assess`): take-off, hold RMSE within thesis Table 4.2,
every teleop phase, landed, **every agent disarmed** (with real PX4 the agents
used to hang in "landing": PX4's land detector never saw the touchdown). The
simulator process starts three PX4 SITL from the shared build and stops them
(PX4 first); none may be left. Skips, saying why, only without a PX4 build.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.teleop.phases import load_phases
from sitl.hil.px4_sitl import Px4Build, default_build_spec
from tools.logs.assess import assess
from tools.logs.recording import read_recording

from .helpers import port_base

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "config" / "demo" / "script-short.yaml"


def _px4_left(root: Path) -> list[str]:
    out = []
    for d in Path("/proc").iterdir():
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if str(root) in cmd and "bin/px4" in cmd:
            out.append(cmd)
    return out


@pytest.mark.slow
def test_short_demo_on_three_real_px4_flies_lands_and_disarms(tmp_path: Path) -> None:
    spec = default_build_spec()
    if spec is None:
        pytest.skip("no PX4 SITL build: set FPR_PX4=DIR|TAR.GZ or provide ../shared/px4/px4_sitl.tar.gz")
    build = Px4Build.resolve(spec)  # unpacked once here, so that its processes can be found afterwards
    out = tmp_path / "demo"
    p = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "--autopilot", "px4-sitl", "--px4", str(build.root), "demo", "--short",
         "--port-base", str(port_base()), "--out", str(out), "--no-report"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        stdout, stderr = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            p.wait(30)
        left = _px4_left(build.root)
        build.close()
    assert not left, f"PX4 left running: {left}"
    assert p.returncode == 0, (stdout[-2000:], stderr[-2000:])
    assert "PASSED" in stdout
    assert "PX4 x3 ready" in (out / "logs" / "sim.log").read_text()  # it flew real PX4, not the built-in
    (mcap,) = out.glob("*.mcap")
    a = assess(read_recording(mcap), load_phases(SCRIPT))
    lines = "\n".join(c.line() for c in a.checks)
    assert a.passed, lines
    m = a.metrics
    assert m["hold_roll_rmse_deg"] <= 4.1 and m["hold_pitch_rmse_deg"] <= 2.9 and m["hold_mean_theta_rmse_deg"] <= 2.8
    assert abs(m["z_final_m"] - m["z_ground_m"]) <= 0.10, lines
    assert all(s == "disarmed" for s in a.final_states.values()), a.states
    for i, seq in a.states.items():
        assert seq[-2:] == ["landing", "disarmed"], (i, seq)  # they landed and disarmed themselves
