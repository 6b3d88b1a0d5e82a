"""MAVLink link against a PX4-like peer over real UDP on 127.0.0.1."""

from __future__ import annotations

import logging
import math
import os
import time

import pytest

from onboard.configfile import ConfigError, convert
from onboard.link.mavlink_link import LinkConfig, MavLink
from onboard.link.url import SerialUrl, UdpUrl, UrlError, parse_url
from onboard.model.rotations import euler_zyx_to_quat
from tests.link.px4_peer import Px4Peer, free_udp_port
from pymavlink.dialects.v20 import common as mav


def make(sysid=1, **peer_kw):
    port = free_udp_port()
    link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{port}", sysid=sysid, heartbeat_hz=5.0, timeout_s=0.5))
    peer = Px4Peer(remote_port=port, sysid=sysid, **peer_kw).start()
    return link, peer


def run_until(link, pred, timeout=10.0, setpoint=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        now = time.monotonic()
        link.poll(now)
        if setpoint is not None:
            link.send_attitude_target(now, *setpoint)
        if pred():
            return True
        time.sleep(0.004)
    return pred()


@pytest.fixture
def pair():
    link, peer = make()
    yield link, peer
    peer.stop()
    link.close()


def test_detects_autopilot_requests_streams_and_reads_params(pair):
    link, peer = pair
    assert run_until(link, lambda: link.state.detected and "MC_BAT_SCALE_EN" in link.state.params)
    assert run_until(link, lambda: len(peer.rx.heartbeats) > 0)
    hb = list(peer.rx.heartbeats)
    assert hb and all(h == (1, mav.MAV_COMP_ID_ONBOARD_COMPUTER, mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID) for h in hb)
    wanted = {
        mav.MAVLINK_MSG_ID_BATTERY_STATUS: 5.0,  # PX4's onboard default is 0.5 Hz
        mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 100.0,
        mav.MAVLINK_MSG_ID_HIGHRES_IMU: 100.0,
        mav.MAVLINK_MSG_ID_ODOMETRY: 50.0,
        mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
        mav.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
        mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    }
    assert run_until(link, lambda: all(peer.rates_hz.get(k) == v for k, v in wanted.items()))
    assert link.state.params["MC_BAT_SCALE_EN"] == 0  # INT32 decoded byte-wise
    st = link.state
    assert st.alive and st.mode == "POSCTL" and not st.armed
    assert run_until(link, lambda: link.state.battery_v > 0)
    assert link.state.battery_v == pytest.approx(16.0)
    # IMU and odometry converted to FLU: FRD accel (0,0,-g) is +g up in FLU
    assert run_until(link, lambda: link.state.t_imu > -math.inf and link.state.t_velocity > -math.inf)
    assert link.state.accel_flu == pytest.approx((0.0, 0.0, 9.81))
    assert link.state.gyro_flu == pytest.approx((0.01, 0.02, -0.03))
    assert link.state.p_enu == pytest.approx((2.0, 1.0, 3.0))
    assert sum(link.drops.values()) == 0


def test_velocity_frd_to_flu():
    link, peer = make(velocity_frd=(1.0, 0.5, -0.2))
    try:
        assert run_until(link, lambda: link.state.t_velocity > -math.inf)
        assert link.state.v_body_flu == pytest.approx((1.0, -0.5, 0.2))
    finally:
        peer.stop()
        link.close()


def test_setpoint_stream_frames_and_echo(pair):
    link, peer = pair
    q_enu = tuple(euler_zyx_to_quat(math.radians(10), math.radians(-5), 0.0))
    assert run_until(link, lambda: len(peer.rx.setpoints) > 20, setpoint=(q_enu, 0.55))
    t, mask, q_ned, thrust, target = peer.rx.setpoints[-1]
    assert mask == 7 and target == 1 and thrust == pytest.approx(0.55)
    expected = euler_zyx_to_quat(math.radians(10), math.radians(5), math.radians(90))
    assert abs(abs(sum(a * b for a, b in zip(q_ned, expected))) - 1) < 1e-6
    # the peer reports the commanded attitude back: we read it in ENU again
    assert run_until(link, lambda: abs(abs(sum(a * b for a, b in zip(link.state.q_enu_flu, q_enu))) - 1) < 1e-6)
    assert link.send_attitude_target(time.monotonic(), q_enu, 3.0)
    assert run_until(link, lambda: peer.thrust == 1.0)  # clamped to PX4's 0..1
    assert not link.send_attitude_target(time.monotonic(), (float("nan"), 0, 0, 0), 0.5)
    assert link.drops["bad_setpoint"] == 1
    # a non-finite thrust is not sent as 0 (that would drop the vehicle): refused, counted
    n_sent = link.tx_setpoints
    assert not link.send_attitude_target(time.monotonic(), q_enu, float("nan"))
    assert link.drops["bad_setpoint"] == 2 and link.tx_setpoints == n_sent


def test_arm_offboard_sequence(pair):
    link, peer = pair
    assert run_until(link, lambda: link.state.alive)
    now = time.monotonic()
    early = link.set_offboard(now)
    assert early.done and not early.accepted and "setpoint stream" in early.failed
    arm = link.arm(now)
    assert run_until(link, lambda: arm.done) and arm.accepted
    assert run_until(link, lambda: link.state.armed)
    level = (1.0, 0.0, 0.0, 0.0)
    assert run_until(link, lambda: link.setpoint_stream_running(time.monotonic()), setpoint=(level, 0.5))
    off = link.set_offboard(time.monotonic())
    assert run_until(link, lambda: off.done, setpoint=(level, 0.5)) and off.accepted
    assert run_until(link, lambda: link.state.mode == "OFFBOARD" and link.state.offboard, setpoint=(level, 0.5))
    # stop streaming: PX4 leaves offboard by itself
    assert run_until(link, lambda: link.state.mode == "AUTO.LAND")
    kill = link.disarm(time.monotonic(), force=True)
    assert run_until(link, lambda: kill.done) and kill.accepted
    assert (mav.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 21196.0, 0.0)) in peer.rx.commands
    assert run_until(link, lambda: not link.state.armed)


def test_refused_and_unanswered_commands():
    link, peer = make(refuse_arm=True)
    try:
        assert run_until(link, lambda: link.state.alive)
        arm = link.arm(time.monotonic())
        assert run_until(link, lambda: arm.done)
        assert arm.result == mav.MAV_RESULT_DENIED and not arm.accepted and "DENIED" in arm.describe()
        peer.answer_commands = False
        arm = link.arm(time.monotonic())
        assert run_until(link, lambda: arm.done)
        assert arm.failed == "timeout" and arm.attempts == link.cfg.command_retries + 1
    finally:
        peer.stop()
        link.close()


def test_link_loss_stops_commanding_and_recovers(pair):
    link, peer = pair
    level = (1.0, 0.0, 0.0, 0.0)
    assert run_until(link, lambda: link.state.alive)
    peer.pause()
    time.sleep(0.05)  # let the peer thread reach its paused state
    pending = link.arm(time.monotonic())
    assert run_until(link, lambda: not link.state.alive)
    assert pending.failed == "link lost"
    assert not link.send_attitude_target(time.monotonic(), level, 0.5)
    assert any("lost" in e for e in link.take_events())
    refused = link.arm(time.monotonic())
    assert refused.done and refused.failed == "autopilot link down"
    peer.pause(False)
    assert run_until(link, lambda: link.state.alive)
    assert link.send_attitude_target(time.monotonic(), level, 0.5)
    assert any("back" in e for e in link.take_events())


def test_warns_if_px4_scales_battery(caplog):
    link, peer = make(params={"MC_BAT_SCALE_EN": 1})
    try:
        with caplog.at_level(logging.WARNING, logger="onboard.link.mavlink_link"):
            assert run_until(link, lambda: "MC_BAT_SCALE_EN" in link.state.params)
        assert link.state.params["MC_BAT_SCALE_EN"] == 1
        assert any("compensate twice" in r.message for r in caplog.records)
        assert any("MC_BAT_SCALE_EN" in e for e in link.take_events())
    finally:
        peer.stop()
        link.close()


def test_bad_input_dropped_and_counted(pair):
    link, peer = pair
    assert run_until(link, lambda: link.state.alive and link.state.t_attitude > -math.inf)
    q_before = link.state.q_enu_flu
    peer.send_raw(os.urandom(300))
    peer.send_raw(b"\xfd\x09\x00\x00\x00garbage-with-a-v2-magic")
    att = peer.mav.attitude_quaternion_encode(0, 0.0, 1.0, 0.0, 0.0, 0, 0, 0)
    peer.send_as(42, 1, att)  # another vehicle
    peer.send_as(1, 100, att)  # a camera of our vehicle, not the autopilot
    ack = peer.mav.command_ack_encode(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 7, 191)
    peer.send_as(1, 1, ack)  # for another companion
    peer.send_as(1, 1, peer.mav.attitude_quaternion_encode(0, float("nan"), 0, 0, 0, 0, 0, 0))
    assert run_until(
        link,
        lambda: link.drops["wrong_sysid"] >= 1 and link.drops["other_component"] >= 1
        and link.drops["wrong_target"] >= 1 and link.drops["garbage"] >= 1 and link.drops["invalid"] >= 1,
    )
    assert link.state.q_enu_flu == q_before  # none of it touched the state
    assert link.state.alive


def test_wrong_sysid_autopilot_never_detected():
    port = free_udp_port()
    link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{port}", sysid=3))
    peer = Px4Peer(remote_port=port, sysid=1).start()
    try:
        assert run_until(link, lambda: link.drops["wrong_sysid"] > 10)
        assert not link.state.detected
    finally:
        peer.stop()
        link.close()


def test_urls_and_config_errors():
    assert parse_url("udp://:14540") == UdpUrl("0.0.0.0", 14540, False)
    assert parse_url("udpout://10.0.0.2:14580") == UdpUrl("10.0.0.2", 14580, True)
    assert parse_url("serial:///dev/ttyAMA0:921600") == SerialUrl("/dev/ttyAMA0", 921600)
    assert parse_url("serial:///dev/ttyS0") == SerialUrl("/dev/ttyS0", 921600)
    for bad in ("tcp://x:1", "udp://x", "udpout://:14540", "udpout://h:0", "serial:///dev/x:1234", "udp://:99999"):
        with pytest.raises(UrlError, match="MAVLink URL"):
            parse_url(bad)
    with pytest.raises(ConfigError, match=r"field 'url' = 'tcp://a:1'"):
        convert({"url": "tcp://a:1"}, LinkConfig, "uav1.yaml")
    with pytest.raises(ConfigError, match=r"'sysid' = 0"):
        convert({"sysid": 0}, LinkConfig, "uav1.yaml")
    with pytest.raises(ConfigError, match=r"streams_hz.FOO"):
        convert({"streams_hz": {"FOO": 1.0}}, LinkConfig, "uav1.yaml")
    with pytest.raises(ConfigError, match=r"'baud_rate'.*unknown field"):
        convert({"baud_rate": 1}, LinkConfig, "uav1.yaml")


def test_serial_over_a_pty():
    """A real tty pair: the link on the slave end, a PX4 heartbeat on the master."""
    master, slave = os.openpty()
    name = os.ttyname(slave)
    link = MavLink(LinkConfig(url=f"serial://{name}:921600", sysid=1))
    try:

        class W:
            def write(self, b):
                os.write(master, bytes(b))

        px4 = mav.MAVLink(W(), srcSystem=1, srcComponent=1)
        px4.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3 << 16, 4)
        assert run_until(link, lambda: link.state.detected and link.state.mode == "POSCTL", timeout=5)
        link.poll(time.monotonic() + 10.0)  # heartbeat due: written to the tty
        os.set_blocking(master, False)
        data = os.read(master, 4096)
        parser = mav.MAVLink(None)
        msgs = parser.parse_buffer(data) or []
        assert any(m.get_type() == "HEARTBEAT" and m.type == mav.MAV_TYPE_ONBOARD_CONTROLLER for m in msgs)
    finally:
        link.close()
        os.close(master)
        os.close(slave)
