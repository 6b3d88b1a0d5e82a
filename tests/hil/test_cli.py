"""``fpr-sitl --autopilot builtin|px4-sitl|px4-hil:PORT,...``: configuration, not code."""

from __future__ import annotations

import os
import subprocess
import sys

from sitl.cli import main
from sitl.hil.frames import GeoOrigin
from sitl.hil.px4_side import Px4Side
from tests.sitl.conftest import ROOT


def test_missing_serial_port_is_one_line(capsys) -> None:
    rc = main(["--autopilot", "px4-hil:/dev/ttyFPRnone0,/dev/ttyFPRnone1,/dev/ttyFPRnone2", "realtime", "--duration", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err == "fpr-sitl: serial port /dev/ttyFPRnone0 does not exist (is the Pixhawk plugged in?)"


def test_px4_only_in_realtime_or_with_a_build(capsys, monkeypatch) -> None:
    monkeypatch.delenv("FPR_PX4", raising=False)
    assert main(["--autopilot", "px4-sitl", "lockstep", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "give a PX4 build (--px4 DIR|TAR.GZ or FPR_PX4)" in err
    assert main(["--autopilot", "px4-hil:/dev/ttyFPRnone0", "lockstep", "--duration", "1"]) == 2
    assert "fpr-sitl realtime" in capsys.readouterr().err
    assert main(["--autopilot", "px4-sitl", "scenario", "config/scenarios/hover-45-C.yaml"]) == 2
    assert "give a PX4 build (--px4 DIR|TAR.GZ or FPR_PX4)" in capsys.readouterr().err  # scenarios fly PX4 with one
    assert main(["--autopilot", "px4-sitl", "--px4", "/nonexistent", "scenario", "config/scenarios/hover-45-C.yaml"]) == 2
    assert capsys.readouterr().err == "fpr-sitl: PX4 build /nonexistent: no such file or directory\n"
    assert main(["--px4", "/nonexistent", "lockstep"]) == 2
    assert "--px4 /nonexistent: only with --autopilot px4-sitl" in capsys.readouterr().err
    assert main(["--autopilot", "px4-sitl", "--px4", "/nonexistent/px4", "lockstep"]) == 2
    assert capsys.readouterr().err == "fpr-sitl: PX4 build /nonexistent/px4: no such file or directory\n"
    assert main(["--autopilot", "ardupilot", "realtime"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_realtime_with_px4_sitl_instances(tmp_path) -> None:
    """fpr-sitl as a separate process, three PX4-protocol peers connect on 4560+i-style ports."""
    base = 21000 + (os.getpid() * 7) % 20000
    hil = tmp_path / "hil.yaml"
    hil.write_text(f"tcp_port_base: {base}\nconnect_timeout_s: 20\nstartup_timeout_s: 20\n")
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "--robot", str(ROOT / "config/robot.yaml"), "--sitl",
         str(ROOT / "config/sitl.yaml"), "--autopilot", "px4-sitl", "--hil", str(hil), "realtime", "--duration", "1.0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    origin = GeoOrigin(47.397742, 8.545594, 488.0)
    sides = [Px4Side("127.0.0.1", base + i, origin=origin, keep=True).start() for i in range(3)]
    try:
        out, err = proc.communicate(timeout=120)
    finally:
        for s in sides:
            s.stop()
    assert proc.returncode == 0, err
    assert "fpr-sitl: ran 1.0 s" in out
    for s in sides:
        assert len(s.decoded.sensors) >= 240  # 250 Hz for 1 s, in lockstep with our answers
        assert s.answers == len(s.decoded.sensors)
