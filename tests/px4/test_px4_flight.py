"""One real PX4 SITL flies the single-quadrotor plant through the HIL bridge.

* Our agent link (``onboard.link.mavlink_link.MavLink``), driven tick by tick on
  the simulator clock as the agent drives it, in lockstep: connect, read the
  FPR parameters PX4 booted with, the plant's battery voltage through PX4,
  arm, OFFBOARD with SET_ATTITUDE_TARGET, climb and hold, then stop the
  stream: PX4 leaves OFFBOARD after COM_OF_LOSS_T and does what
  COM_OBL_RC_ACT says (4: AUTO.LAND, then it lands and disarms itself;
  5: AUTO.LOITER, holds, then our land and disarm commands).
* The real MAVSDK (native 4.x binding) in real time: connect, parameters,
  battery, arm, offboard attitude, land, disarm.

Mode changes are timed on the simulator clock (PX4 runs in lockstep with it)
from PX4's CURRENT_MODE (MAVLink 436), asked at 50 Hz: PX4 sends it as soon
as vehicle_status changes, where HEARTBEAT comes at 1 Hz and PX4 refuses to
change that rate (MAV_RESULT_FAILED on this build).
"""

from __future__ import annotations

import math
import struct
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from onboard.link.mavlink_link import LinkConfig, MavLink
from onboard.link.px4 import decode_custom_mode
from onboard.model.rotations import quat_to_euler_zyx
from sitl.hil.params import px4_params
from sitl.lockstep import run_realtime
from tests.px4.rig import Px4Rig, single_quad_px4

COM_OF_LOSS_T = 1.0
PARAMS = ["MC_BAT_SCALE_EN", "COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MAV_SYS_ID", "CA_ROTOR0_PX", "SIM_BAT_ENABLE"]


class TimedLink(MavLink):
    """Our link plus PX4's CURRENT_MODE (not in pymavlink's common dialect: UNKNOWN_436)."""

    def __init__(self, *a, **k) -> None:
        super().__init__(*a, **k)
        self.mode_changes: list[tuple[float, str]] = []

    def _handle(self, m, now: float) -> None:
        if m.get_type() == "UNKNOWN_436":  # pymavlink keeps no header for an unknown message: read it
            buf = bytes(m.get_msgbuf())
            if buf[0] == 0xFD and buf[5] == self.cfg.sysid and buf[6] == self.cfg.autopilot_compid:
                payload = buf[10:-2].ljust(9, b"\0")  # MAVLink 2: trailing zeros are truncated
                custom_mode, _intended, _standard = struct.unpack_from("<IIB", payload)
                name = decode_custom_mode(custom_mode)[2]
                if not self.mode_changes or self.mode_changes[-1][1] != name:
                    self.mode_changes.append((now, name))
            return
        super()._handle(m, now)


@dataclass
class Agent:
    """A minimal agent loop around our link: altitude hold on PX4's own position estimate."""

    rig: Px4Rig
    link: MavLink
    z_ref: float = 0.0
    z_int: float = 0.0
    streaming: bool = False
    t_last_sp: float = -math.inf
    truth: list[tuple[float, float, float, float, float]] = field(default_factory=list)  #: t, z, roll, pitch [deg], PX4's z

    def tick(self, sim) -> None:
        t = sim.time_s
        st = self.link.poll(t)
        s = self.rig.plant.state()
        e = np.degrees(quat_to_euler_zyx(s.q[3:7]))
        self.truth.append((t, float(s.q[2]), float(e[0]), float(e[1]), float(st.p_enu[2])))
        if self.streaming:
            z, vz = st.p_enu[2], st.v_enu[2]  # PX4's estimate, as the agent would use
            m, g = self.rig.plant.mass, 9.80665
            a_f, b_f = self.rig.cfg.battery.a_f[0], self.rig.cfg.battery.b_f[0]
            e = self.z_ref - z
            self.z_int = float(np.clip(self.z_int + 0.02 * e, -0.5, 0.5)) if self.z_ref > 0 else 0.0
            f = m * (g + 4.0 * e + 3.0 * self.z_int - 3.0 * vz)  # PID: PX4's thrust curve is not ours
            u = float(np.clip(f / (a_f * st.battery_v + b_f), 0.05, 0.9))
            if self.link.send_attitude_target(t, (1.0, 0.0, 0.0, 0.0), u):
                self.t_last_sp = t

    def run_until(self, cond, timeout_s: float) -> bool:
        sim = self.rig.sim
        end = sim.time_s + timeout_s
        while not cond():
            if sim.time_s >= end:
                return False
            sim.run(0.02)
        return True

    def command(self, pending, timeout_s: float = 3.0):
        assert self.run_until(lambda: pending.done, timeout_s), pending.describe()
        return pending

    def mode_after(self, t0: float) -> tuple[float, str]:
        """The first mode change after ``t0``."""
        return next((t, m) for t, m in self.link.mode_changes if t > t0)


def _current_mode_50hz(agent: Agent) -> None:
    agent.link.mav.command_long_send(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 436, 20000, 0, 0, 0, 0, 0)
    assert agent.run_until(lambda: agent.link.mode_changes, 2.0), "no CURRENT_MODE from PX4"


def _arm_offboard_climb(agent: Agent) -> None:
    link, st = agent.link, agent.link.state
    assert agent.run_until(lambda: st.alive, 10.0), "no HEARTBEAT from PX4 on the offboard link"
    assert st.autopilot == mav.MAV_AUTOPILOT_PX4
    _current_mode_50hz(agent)
    assert agent.run_until(lambda: all(p in st.params for p in PARAMS) and st.battery_v > 0, 10.0), \
        (st.params, st.battery_v, dict(link.drops), link.take_events(), agent.rig.px4.instances[0].tail(8))
    agent.streaming = True
    assert agent.command(link.arm(agent.rig.sim.time_s)).accepted, st.status_texts
    assert agent.run_until(lambda: link.setpoint_stream_running(agent.rig.sim.time_s), 2.0)
    assert agent.command(link.set_offboard(agent.rig.sim.time_s)).accepted
    assert agent.run_until(lambda: st.mode == "OFFBOARD" and st.armed, 1.0), st.mode
    agent.z_ref = 1.0
    agent.rig.sim.run(8.0)


@pytest.mark.parametrize("rc_act, failsafe_mode", [(4, "AUTO.LAND"), (5, "AUTO.LOITER")])
def test_agent_link_flies_px4_and_offboard_loss_failsafe(px4_build, ports, no_px4_left, rc_act, failsafe_mode) -> None:
    with single_quad_px4(px4_build, ports, params={"COM_OBL_RC_ACT": rc_act, "COM_OF_LOSS_T": COM_OF_LOSS_T}) as rig:
        link = TimedLink(LinkConfig(url=f"udp://127.0.0.1:{ports[2]}", sysid=1, params=list(PARAMS)))
        try:
            _fly(rig, link, rc_act, failsafe_mode)
        finally:
            link.close()


def _fly(rig: Px4Rig, link: TimedLink, rc_act: int, failsafe_mode: str) -> None:
    agent = Agent(rig, link)
    rig.sim.every(0.02, agent.tick)
    if True:
        st = link.state
        _arm_offboard_climb(agent)
        # the parameters PX4 booted with (PX4_PARAM_*), and the plant's battery through PX4
        assert st.params["COM_OF_LOSS_T"] == pytest.approx(COM_OF_LOSS_T)
        assert st.params["COM_OBL_RC_ACT"] == rc_act and st.params["MC_BAT_SCALE_EN"] == 0
        assert st.params["MAV_SYS_ID"] == 1 and st.params["SIM_BAT_ENABLE"] == 0
        assert st.params["CA_ROTOR0_PX"] == pytest.approx(px4_params(rig.robot, rig.cfg, 0)["CA_ROTOR0_PX"], abs=1e-4)
        assert st.battery_v == pytest.approx(rig.plant.batteries[0].voltage_v, abs=0.05)
        assert st.battery_v < 12.55  # the plant's sag under load, which PX4's own simulator would not show
        # offboard hold on SET_ATTITUDE_TARGET
        hold = np.array([r for r in agent.truth if r[0] > rig.sim.time_s - 2.0])
        # the hold closes on PX4's own height estimate: within 0.25 m of 1 m, 0.1 m on average ...
        assert np.all(np.abs(hold[:, 4] - 1.0) < 0.25) and abs(hold[:, 4].mean() - 1.0) < 0.1, hold[:, 4].min()
        # ... and that estimate (EKF2 on baro + HIL GPS) is the plant's height to 0.2 m
        assert np.all(np.abs(hold[:, 1] - hold[:, 4]) < 0.2), np.abs(hold[:, 1] - hold[:, 4]).max()
        print(f"hold: PX4 z mean {hold[:, 4].mean():.3f} m, truth mean {hold[:, 1].mean():.3f} m, "
              f"|truth - PX4| max {np.abs(hold[:, 1] - hold[:, 4]).max():.3f} m")
        assert np.sqrt(np.mean(hold[:, 2] ** 2)) < 2.0 and np.sqrt(np.mean(hold[:, 3] ** 2)) < 2.0
        # offboard loss: stop the stream
        agent.streaming = False
        t_stop = agent.t_last_sp
        assert agent.run_until(lambda: st.mode != "OFFBOARD", 3.0), "PX4 stayed in OFFBOARD without setpoints"
        changes = [(t - t_stop, m) for t, m in link.mode_changes if t > t_stop]
        t_leave = changes[0][0]  # PX4 leaves OFFBOARD ...
        assert COM_OF_LOSS_T - 0.05 <= t_leave <= COM_OF_LOSS_T + 0.25, changes
        # ... for COM_OBL_RC_ACT's mode; on the way to AUTO.LAND PX4 may show AUTO.LOITER for
        # up to ~0.5 s (OFFBOARD can no longer run: Hold replaces it until the failsafe's action)
        assert agent.run_until(lambda: st.mode == failsafe_mode, 0.8), changes
        changes = [(t - t_stop, m) for t, m in link.mode_changes if t > t_stop]
        t_fs = next(t for t, m in changes if m == failsafe_mode)
        assert t_fs <= COM_OF_LOSS_T + 0.8 and [m for _, m in changes][-1] == failsafe_mode, changes
        assert st.armed
        if rc_act == 5:  # Hold: stays up, then our land and disarm
            rig.sim.run(2.0)
            assert abs(rig.plant.state().q[2] - 1.0) < 0.3
            assert agent.command(link.land(rig.sim.time_s)).accepted
            assert agent.run_until(lambda: st.mode == "AUTO.LAND", 1.0)
        # AUTO.LAND: down, PX4's land detector, then PX4's auto-disarm (COM_DISARM_LAND) or ours
        assert agent.run_until(lambda: st.landed_state == mav.MAV_LANDED_STATE_ON_GROUND, 20.0), st.landed_state
        assert rig.plant.state().q[2] < 0.1
        if st.armed and rc_act == 5:
            agent.command(link.disarm(rig.sim.time_s))
        assert agent.run_until(lambda: not st.armed, 5.0)
        assert not rig.client.armed  # HIL_ACTUATOR_CONTROLS: disarmed, motors off


def _wait(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_mavsdk_flies_real_px4(px4_build, ports, no_px4_left) -> None:
    pytest.importorskip("mavsdk")
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action.action import Action
    from mavsdk.plugins.offboard.offboard import Attitude, Offboard
    from mavsdk.plugins.param.param import Param
    from mavsdk.plugins.telemetry.telemetry import FlightMode, Telemetry

    with single_quad_px4(px4_build, ports) as rig:
        stop = threading.Event()
        th = threading.Thread(target=run_realtime, args=(rig.sim, 120.0, stop.is_set), daemon=True)
        th.start()
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            m.add_any_connection(rig.mavlink_url)
            system = m.first_autopilot(10.0)
            assert system is not None, "MAVSDK found no autopilot"
            assert system.get_system_id() == 1
            tel, act, off, par = Telemetry(system), Action(system), Offboard(system), Param(system)
            assert par.get_param_float("COM_OF_LOSS_T") == pytest.approx(rig.cfg.autopilot.offboard_loss_timeout_s)
            assert par.get_param_int("MC_BAT_SCALE_EN") == 0
            assert _wait(lambda: tel.battery().voltage_v > 10.0, 10.0)
            assert tel.battery().voltage_v == pytest.approx(rig.plant.batteries[0].voltage_v, abs=0.05)
            assert _wait(lambda: tel.flight_mode() == FlightMode.HOLD, 10.0), tel.flight_mode()
            act.arm()
            assert _wait(lambda: tel.armed(), 5.0)
            hover = rig.plant.mass * 9.80665 / (rig.cfg.battery.a_f[0] * tel.battery().voltage_v
                                                 + rig.cfg.battery.b_f[0])
            off.set_attitude(Attitude(0.0, 0.0, 90.0, hover * 1.15))  # NED: level, nose east (= our yaw 0)
            off.start()
            assert _wait(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5.0), tel.flight_mode()
            assert _wait(lambda: rig.plant.state().q[2] > 0.5, 10.0), rig.plant.state().q[2]
            e = np.degrees(quat_to_euler_zyx(rig.plant.state().q[3:7]))
            assert abs(e[0]) < 5.0 and abs(e[1]) < 5.0
            act.land()  # leaves offboard: PX4's AUTO.LAND
            assert _wait(lambda: tel.flight_mode() == FlightMode.LAND, 5.0), tel.flight_mode()
            assert _wait(lambda: not tel.in_air(), 30.0)
            assert rig.plant.state().q[2] < 0.1
            if tel.armed():
                act.disarm()
            assert _wait(lambda: not tel.armed(), 10.0)
        finally:
            stop.set()
            th.join(5.0)
            m.destroy()


def test_px4_reads_hil_gps_time_as_utc(px4_build, ports, no_px4_left) -> None:
    """HIL_GPS.time_usec is UTC: PX4's sensor_gps.time_utc_usec is now, not 1970 + simulator time."""
    with single_quad_px4(px4_build, ports) as rig:
        rig.sim.run(0.5)
        out = rig.px4.command(0, "listener", "sensor_gps")
        utc = next(int(ln.split(":")[1]) for ln in out.splitlines() if ln.strip().startswith("time_utc_usec"))
        assert abs(utc * 1e-6 - time.time()) < 300.0, out


def test_motion_capture_mode_arms_and_agrees_with_the_plant(px4_build, ports, no_px4_left) -> None:
    """--vision: EKF2 on ODOMETRY only (EKF2_GPS_CTRL 0) arms (origin set at boot) and flies; its local
    frame is the motion-capture frame, z included (an origin altitude other than 0 moved it by 488 m)."""
    from sitl.hil.config import HilConfig

    hil = HilConfig(vision_odometry=True, connect_timeout_s=20.0, startup_timeout_s=20.0, answer_timeout_s=5.0)
    with single_quad_px4(px4_build, ports, hil=hil) as rig:
        link = TimedLink(LinkConfig(url=f"udp://127.0.0.1:{ports[2]}", sysid=1, params=list(PARAMS)))
        try:
            agent = Agent(rig, link)
            rig.sim.every(0.02, agent.tick)
            assert agent.run_until(lambda: link.state.alive, 10.0)
            for name, value in (("EKF2_GPS_CTRL", "0"), ("EKF2_EV_CTRL", "15"), ("EKF2_HGT_REF", "3")):
                assert rig.px4.command(0, "param", "show", name).split(f"{name} [")[1].split(":")[1].split()[0] == value
            _arm_offboard_climb(agent)  # arm accepted, OFFBOARD, 1 m on PX4's own (vision) height
            x = rig.plant.hil_state(0)
            assert np.allclose(link.state.p_enu, x.position_m, atol=0.05), (link.state.p_enu, x.position_m)
            assert abs(x.position_m[2] - 1.0) < 0.1
        finally:
            link.close()
