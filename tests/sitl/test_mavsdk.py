"""Proof that the built-in autopilot speaks like PX4: the real MAVSDK library
(``mavsdk`` 4.x, the native binding) connects to it the way it connects to a
PX4 SITL (listening on the offboard port, ``udpin://…:14540+i`` style), reads
attitude and battery telemetry, reads parameters, arms, enters OFFBOARD with
an attitude setpoint, and disarms. The simulator runs in real time here."""

from __future__ import annotations

import threading
import time

import pytest

mavsdk = pytest.importorskip("mavsdk")

from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action.action import Action  # noqa: E402
from mavsdk.plugins.offboard.offboard import Attitude, Offboard  # noqa: E402
from mavsdk.plugins.param.param import Param  # noqa: E402
from mavsdk.plugins.telemetry.telemetry import FlightMode, Telemetry  # noqa: E402

from sitl.autopilot.autopilot import MainMode  # noqa: E402
from sitl.lockstep import run_realtime  # noqa: E402
from tests.sitl.helpers import make_rig  # noqa: E402


def _wait(pred, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_mavsdk_talks_to_the_autopilot_like_to_px4() -> None:
    rig = make_rig(mavlink=True)
    stop = threading.Event()
    th = threading.Thread(target=run_realtime, args=(rig.sim, 60.0, stop.is_set), daemon=True)
    th.start()
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        m.add_any_connection(f"udpin://127.0.0.1:{rig.cfg.mavlink.remote_port_base}")
        system = m.first_autopilot(10.0)
        assert system is not None, "MAVSDK found no autopilot"
        assert system.get_system_id() == 1
        tel, act, off, par = Telemetry(system), Action(system), Offboard(system), Param(system)
        assert _wait(lambda: tel.battery().voltage_v > 10.0, 10.0)
        bat = tel.battery()
        assert bat.voltage_v == pytest.approx(rig.plant.batteries[0].voltage_v, abs=0.05)
        assert bat.remaining_percent == pytest.approx(100.0, abs=1.0)
        # Telemetry fields arrive independently: the attitude may lag the battery.
        assert _wait(lambda: tel.attitude_quaternion().timestamp_us > 0, 10.0)
        q = tel.attitude_quaternion()
        assert abs(q.w**2 + q.x**2 + q.y**2 + q.z**2 - 1) < 1e-4 and q.timestamp_us > 0
        assert par.get_param_float("COM_OF_LOSS_T") == pytest.approx(rig.cfg.autopilot.offboard_loss_timeout_s)
        assert par.get_param_int("MC_BAT_SCALE_EN") == 0
        assert _wait(lambda: tel.flight_mode() == FlightMode.HOLD, 10.0), tel.flight_mode()

        act.arm()
        assert _wait(lambda: tel.armed(), 10.0)  # heartbeat at 1 Hz of simulated time
        assert rig.autopilots[0].armed
        # NED: level, nose east; idle-low thrust (<= MPC_MANTHR_MIN + 0.01: the land detector keeps
        # "landed", so Hold after Offboard.stop() stays on the ground and disarming is allowed, as on PX4)
        off.set_attitude(Attitude(0.0, 0.0, 90.0, 0.05))
        off.start()
        assert _wait(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 10.0), tel.flight_mode()
        assert rig.autopilots[0].main_mode == MainMode.OFFBOARD
        assert rig.endpoints[0].stats.setpoints > 0
        assert rig.autopilots[0].setpoint.thrust == pytest.approx(0.05)
        off.stop()
        act.disarm()
        assert _wait(lambda: not tel.armed(), 10.0)
        assert not rig.autopilots[0].armed
    finally:
        stop.set()
        th.join(5.0)
        m.destroy()
        rig.close()
