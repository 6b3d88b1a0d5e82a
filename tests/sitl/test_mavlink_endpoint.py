"""The autopilot's MAVLink port, driven by a real pymavlink client over real UDP
on 127.0.0.1, in lockstep (the client is serviced between simulator steps)."""

from __future__ import annotations

import math
import socket
import struct
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from onboard.model.rotations import euler_zyx_to_quat
from sitl.autopilot.autopilot import MainMode
from sitl.autopilot.mavlink_endpoint import enu_to_ned, flu_to_frd, quat_enu_flu_to_ned_frd, quat_ned_frd_to_enu_flu
from tests.sitl.helpers import Rig, make_rig


class Client:
    """An offboard computer: listens on remote_port_base + i like MAVSDK does."""

    def __init__(self, rig: Rig, i: int = 0) -> None:
        self.rig, self.i = rig, i
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", rig.cfg.mavlink.remote_port_base + i))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", rig.cfg.mavlink.local_port_base + i)
        self.mav = mav.MAVLink(None, srcSystem=245, srcComponent=190)
        self.msgs: list = []

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)

    def pump(self, sim_s: float = 0.0) -> None:
        """Advance the simulator ``sim_s`` (in 4 ms steps), collecting what arrives."""
        steps = max(1, int(round(sim_s / 0.004)))
        for _ in range(steps):
            self.rig.sim.step()
            self._drain()
        deadline = time.monotonic() + 0.05
        while time.monotonic() < deadline:
            if not self._drain():
                time.sleep(0.002)

    def _drain(self) -> bool:
        got = False
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                return got
            got = True
            self.msgs.extend(self.mav.parse_buffer(data) or [])

    def of(self, t: str) -> list:
        return [m for m in self.msgs if m.get_type() == t]

    def close(self) -> None:
        self.sock.close()


@pytest.fixture()
def rig_client():
    rig = make_rig(mavlink=True)
    c = Client(rig)
    yield rig, c
    c.close()
    rig.close()


def test_heartbeat_and_telemetry_in_px4_frames(rig_client) -> None:
    rig, c = rig_client
    c.pump(1.2)
    hb = c.of("HEARTBEAT")[-1]
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.autopilot == mav.MAV_AUTOPILOT_PX4 and hb.type == mav.MAV_TYPE_QUADROTOR
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER (Hold)
    ap = rig.autopilots[0]
    att = c.of("ATTITUDE_QUATERNION")[-1]
    est = ap.estimate
    q = np.array([att.q1, att.q2, att.q3, att.q4])
    assert abs(abs(q @ quat_enu_flu_to_ned_frd(est.quat)) - 1) < 1e-6
    imu = c.of("HIGHRES_IMU")[-1]
    assert imu.zacc == pytest.approx(-9.81, abs=0.3)  # standing: specific force up = −z FRD
    assert imu.fields_updated == 0x1FFF
    odo = c.of("ODOMETRY")[-1]
    assert (odo.frame_id, odo.child_frame_id) == (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD)
    np.testing.assert_allclose([odo.x, odo.y, odo.z], enu_to_ned(est.position_m), atol=0.05)
    bat = c.of("BATTERY_STATUS")[-1]
    b = rig.plant.batteries[0]
    assert sum(v for v in bat.voltages if v != 65535) / 1000 == pytest.approx(b.voltage_v, abs=0.01)
    assert len(c.of("ATTITUDE_QUATERNION")) >= 40  # 50 Hz on the simulator clock


def test_params_bytewise_ints_and_set(rig_client) -> None:
    rig, c = rig_client
    c.pump(0.05)
    c.send(c.mav.param_request_read_encode(1, 1, b"MC_BAT_SCALE_EN", -1))
    c.send(c.mav.param_request_read_encode(1, 1, b"COM_OF_LOSS_T", -1))
    c.pump(0.02)
    pv = {m.param_id: m for m in c.of("PARAM_VALUE")}
    assert pv["COM_OF_LOSS_T"].param_value == pytest.approx(rig.cfg.autopilot.offboard_loss_timeout_s)
    p = pv["MC_BAT_SCALE_EN"]
    assert p.param_type == mav.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", p.param_value))[0] == 0
    one = struct.unpack("<f", struct.pack("<i", 1))[0]
    c.send(c.mav.param_set_encode(1, 1, b"MC_BAT_SCALE_EN", one, mav.MAV_PARAM_TYPE_INT32))
    c.send(c.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 0.5, mav.MAV_PARAM_TYPE_REAL32))
    c.pump(0.02)
    assert rig.autopilots[0].params.value("MC_BAT_SCALE_EN") == 1
    assert rig.autopilots[0].params.value("COM_OF_LOSS_T") == 0.5
    c.msgs.clear()
    c.send(c.mav.param_request_list_encode(1, 1))
    c.pump(0.02)
    assert len(c.of("PARAM_VALUE")) == len(rig.autopilots[0].params)


def test_commands_acks_and_offboard_attitude_frames(rig_client) -> None:
    rig, c = rig_client
    ap = rig.autopilots[0]
    c.pump(0.1)

    def cmd(command: int, *p: float) -> int:
        c.msgs.clear()
        c.send(c.mav.command_long_encode(1, 1, command, 0, *(list(p) + [0.0] * (7 - len(p)))))
        c.pump(0.01)
        acks = [a for a in c.of("COMMAND_ACK") if a.command == command]
        assert len(acks) == 1
        assert (acks[0].target_system, acks[0].target_component) == (245, 190)
        return acks[0].result

    # disarmed, PX4 accepts any mode (UserModeIntention: "always allow mode change while disarmed") ...
    assert cmd(mav.MAV_CMD_DO_SET_MODE, 1, 6) == mav.MAV_RESULT_ACCEPTED
    # ... but does not arm in OFFBOARD without setpoints (refused: TEMPORARILY_REJECTED, as PX4)
    assert cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, float("nan")) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert cmd(mav.MAV_CMD_DO_SET_MODE, 1, 4, 3) == mav.MAV_RESULT_ACCEPTED  # Hold
    assert cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, float("nan")) == mav.MAV_RESULT_ACCEPTED
    assert ap.armed
    assert cmd(mav.MAV_CMD_DO_SET_MODE, 1, 6) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # armed: needs setpoints
    # nose north, right side down 5 deg, in PX4's frames
    q_ned = euler_zyx_to_quat(math.radians(5), 0, 0)
    for _ in range(3):
        c.send(c.mav.set_attitude_target_encode(0, 1, 1, 0b111, q_ned.tolist(), 0, 0, 0, 0.3))
        c.pump(0.02)
    assert cmd(mav.MAV_CMD_DO_SET_MODE, 1, 6) == mav.MAV_RESULT_ACCEPTED
    assert ap.main_mode == MainMode.OFFBOARD
    sp = ap.setpoint
    expect = quat_ned_frd_to_enu_flu(q_ned)
    assert abs(abs(sp.quat @ expect) - 1) < 1e-9 and sp.thrust == pytest.approx(0.3)
    np.testing.assert_allclose(sp.quat, euler_zyx_to_quat(math.radians(5), 0, math.pi / 2), atol=1e-9)
    # body rates only (attitude ignored): FRD → FLU
    c.send(c.mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0.1, 0.2, 0.3, 0.3))
    c.pump(0.01)
    np.testing.assert_allclose(ap.setpoint.body_rates, flu_to_frd([0.1, 0.2, 0.3]))
    assert cmd(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_BATTERY_STATUS, 20000) == 0
    assert cmd(31337) == mav.MAV_RESULT_UNSUPPORTED
    assert cmd(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    assert c.of("AUTOPILOT_VERSION")[0].capabilities & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    # 0.3 thrust on the ground is "in air" for PX4's land detector: disarming is refused until
    # the thrust is at its minimum for LNDMC_TRIG_TIME (ground contact, maybe landed, landed)
    assert cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    for _ in range(5):
        c.send(c.mav.set_attitude_target_encode(0, 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, 0.0))
        c.pump(0.3)
    assert ap.landed
    assert cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mav.MAV_RESULT_ACCEPTED
    assert not ap.armed


def test_bad_input_is_dropped_and_counted(rig_client) -> None:
    rig, c = rig_client
    ep = rig.endpoints[0]
    c.pump(0.02)
    c.sock.sendto(b"\xfd\x09garbage-not-mavlink" * 3, c.dest)
    c.send(c.mav.set_attitude_target_encode(0, 1, 1, 0b111, [0.0, 0, 0, 0], 0, 0, 0, 0.3))  # no attitude
    c.send(c.mav.set_attitude_target_encode(0, 1, 1, 0b111, [1.0, 0, 0, 0], 0, 0, 0, float("nan")))
    c.send(c.mav.set_attitude_target_encode(0, 7, 1, 0b111, [1.0, 0, 0, 0], 0, 0, 0, 0.5))  # other vehicle
    c.pump(0.02)
    assert ep.stats.dropped >= 3
    assert rig.autopilots[0].setpoint is None
    assert rig.sim.time_s > 0  # still running


def test_port_in_use_is_a_clear_error() -> None:
    rig = make_rig(mavlink=True)
    try:
        from sitl.autopilot.mavlink_endpoint import MavlinkEndpoint

        with pytest.raises(OSError, match="cannot bind UDP"):
            MavlinkEndpoint(rig.autopilots[0])
    finally:
        rig.close()
