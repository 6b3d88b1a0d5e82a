"""The real clients a lab uses, against both targets: MAVSDK (offboard, then Offboard.stop()
→ Hold keeps height, then land) and MAVProxy (connects, loads every parameter at once —
MAVFTP answered — arms and disarms). Paced to the wall clock: these clients keep their own."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav

from tests.conformance.conftest import wait_armable

AUTO, LOITER = 4, 3


def _wait(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_mavsdk_offboard_then_hold_keeps_height_then_land(vehicle) -> None:
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action.action import Action
    from mavsdk.plugins.offboard.offboard import Attitude, Offboard
    from mavsdk.plugins.telemetry.telemetry import FlightMode, Telemetry

    wait_armable(vehicle)
    # take off with pymavlink and read the hover thrust the autopilot commands in Hold
    assert vehicle.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert vehicle.command(mav.MAV_CMD_NAV_TAKEOFF, float("nan"), 0, 0, float("nan"), float("nan"),
                           float("nan"), float("nan")) == 0
    assert vehicle.wait_mode(AUTO, LOITER, 20.0) is not None
    vehicle.run(5.0)
    m0 = vehicle.mark()
    vehicle.run(0.5)
    thr = [m.thrust for _, m in vehicle.since(m0, "ATTITUDE_TARGET")]
    hover = sum(thr) / len(thr)
    vehicle.speed = 1.0
    vehicle.detach()
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        m.add_any_connection(f"udpin://{vehicle.url}")
        system = m.first_autopilot(15.0)
        assert system is not None, f"{vehicle.kind}: MAVSDK found no autopilot"
        tel, act, off = Telemetry(system), Action(system), Offboard(system)
        assert _wait(lambda: tel.armed(), 10.0)
        assert _wait(lambda: tel.flight_mode() == FlightMode.HOLD, 10.0), tel.flight_mode()
        off.set_attitude(Attitude(0.0, 0.0, 0.0, hover))
        off.start()
        assert _wait(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 10.0), tel.flight_mode()
        time.sleep(1.0)
        off.stop()  # MAVSDK asks for Hold
        assert _wait(lambda: tel.flight_mode() == FlightMode.HOLD, 5.0), tel.flight_mode()
        h0 = vehicle.height()
        low = h0
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            low = min(low, vehicle.height())
            time.sleep(0.05)
        assert low > h0 - 0.3, f"{vehicle.kind}: Hold after Offboard.stop() sank {h0 - low:.2f} m in 5 s"
        act.land()
        assert _wait(lambda: not tel.armed(), 30.0), f"{vehicle.kind}: not disarmed after MAVSDK land"
        assert vehicle.height() < 0.1
    finally:
        m.destroy()
        vehicle.speed = None
        vehicle.attach()


def _mavproxy() -> str:
    exe = Path(sys.executable).with_name("mavproxy.py")
    if exe.exists():
        return str(exe)
    found = shutil.which("mavproxy.py")
    if not found:
        pytest.fail("MAVProxy is a test dependency (pip install -e '.[test]'): mavproxy.py not found")
    return found


def test_mavproxy_params_arm_disarm(vehicle, tmp_path) -> None:
    wait_armable(vehicle)
    vehicle.speed = 1.0
    vehicle.detach()
    t0 = time.monotonic()
    proc = subprocess.Popen([_mavproxy(), f"--master=udpin:{vehicle.url}", "--source-system=250"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=tmp_path, bufsize=1)
    lines: list[tuple[float, str]] = []

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append((time.monotonic() - t0, line.rstrip()))

    threading.Thread(target=read, daemon=True).start()

    def seen(text: str, timeout: float) -> float | None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for t, line in list(lines):
                if text in line:
                    return t
            time.sleep(0.05)
        return None

    def say(cmd: str) -> None:
        assert proc.stdin is not None
        proc.stdin.write(cmd + "\n")
        proc.stdin.flush()

    try:
        t_on = seen("online system", 15.0)
        assert t_on is not None, f"{vehicle.kind}: MAVProxy saw no vehicle:\n" + "\n".join(x for _, x in lines)
        t_par = seen("parameters", 20.0)  # "Received N parameters" (param protocol or FTP)
        assert t_par is not None and t_par - t_on < 8.0, f"{vehicle.kind}: parameters after {t_par} s"
        say("param show COM_OBL_RC_ACT")
        assert seen("COM_OBL_RC_ACT", 5.0) is not None
        say("arm throttle")
        assert seen("COMPONENT_ARM_DISARM: ACCEPTED", 5.0) is not None, "\n".join(x for _, x in lines[-10:])
        assert _wait(lambda: any("ARMED" == x.strip() for _, x in lines), 5.0)
        say("disarm")
        assert _wait(lambda: any("DISARMED" == x.strip() for _, x in lines), 5.0), "\n".join(x for _, x in lines[-10:])
    finally:
        proc.terminate()
        try:
            proc.wait(5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
        vehicle.speed = None
        vehicle.attach()
