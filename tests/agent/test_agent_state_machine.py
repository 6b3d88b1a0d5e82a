"""Agent state machine driven by ground-station commands, against a PX4-like peer."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mav

from tests.agent.harness import make_rig
from tests.ports import free_udp_port


@pytest.fixture
def rig():
    r = make_rig()
    yield r
    r.close()


def test_full_sequence_with_acks(rig):
    a, peer = rig.agent, rig.peer
    assert a.state == "link_down"
    assert rig.tick_until(lambda: a.state == "ready")
    # OFFBOARD before arming is refused by the agent
    rig.command(1, "offboard")
    assert rig.tick_until(lambda: rig.ack(1) is not None)
    assert rig.ack(1).result == "rejected" and "armed" in rig.ack(1).reason
    rig.command(2, "arm")
    assert rig.tick_until(lambda: rig.ack(2) is not None)
    assert rig.ack(2).result == "accepted" and rig.ack(2).state == "armed" and a.state == "armed"
    assert peer.armed
    rig.command(3, "offboard")
    assert rig.tick_until(lambda: rig.ack(3) is not None)
    assert rig.ack(3).result == "accepted" and a.state == "offboard"
    assert peer.mode_name == "OFFBOARD"
    # setpoints streamed: body rates ignored, placeholder hover thrust normalised
    t, mask, q, thrust, target = peer.rx.setpoints[-1]
    assert mask == 7 and target == 1 and 0.1 < thrust < 0.3
    # disarm in the air is refused: land instead
    peer.landed_state = mav.MAV_LANDED_STATE_IN_AIR
    assert rig.tick_until(lambda: a.link.state.landed_state == mav.MAV_LANDED_STATE_IN_AIR)
    rig.command(4, "disarm")
    assert rig.tick_until(lambda: rig.ack(4) is not None)
    assert rig.ack(4).result == "rejected" and "land" in rig.ack(4).reason
    rig.command(5, "land")
    assert rig.tick_until(lambda: rig.ack(5) is not None)
    assert rig.ack(5).result == "accepted" and a.state == "landing"
    assert rig.tick_until(lambda: rig.ctrl.refs[-1].chi_d[2] < 0)  # descending in F_Fp
    # the peer never left the ground height noted before arming: the slow touchdown speed
    assert rig.ctrl.refs[-1].chi_d[2] == pytest.approx(-a.cfg.landing.slow_rate_mps)
    peer.landed_state = mav.MAV_LANDED_STATE_ON_GROUND  # touchdown
    assert rig.tick_until(lambda: a.state == "disarmed")
    assert not peer.armed
    assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and t.state == "disarmed" and not t.armed)
    tel = rig.telemetry()
    assert tel.link_ok and not tel.armed and tel.battery_v == pytest.approx(16.0)
    # arm again from disarmed
    rig.command(6, "arm")
    assert rig.tick_until(lambda: rig.ack(6) is not None) and rig.ack(6).result == "accepted"


def test_targets_duplicates_and_kill(rig):
    a, peer = rig.agent, rig.peer
    assert rig.tick_until(lambda: a.state == "ready")
    rig.command(10, "arm", targets=[2])  # for another agent: ignored, no ack
    rig.ticks(0.3)
    assert rig.ack(10) is None and a.state == "ready"
    rig.command(11, "arm", targets=[0, 1])
    assert rig.tick_until(lambda: rig.ack(11) is not None) and a.state == "armed"
    n_before = len(rig.acks_seen)
    rig.command(11, "arm", targets=[0, 1])  # GCS retry of the same id: same answer, not redone
    assert rig.tick_until(lambda: rig.ack(11) is not None and len(rig.acks_seen) == n_before + 1)
    first, again = [x for x in rig.acks_seen if x.id == 11]
    assert (again.result, again.state) == (first.result, first.state) and again.seq > first.seq
    arms = [c for c in peer.rx.commands if c[0] == mav.MAV_CMD_COMPONENT_ARM_DISARM and c[1][0] == 1.0]
    assert len(arms) == 1
    rig.command(12, "kill")
    assert rig.tick_until(lambda: rig.ack(12) is not None)
    assert rig.ack(12).result == "accepted" and a.state == "disarmed"
    assert (mav.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 21196.0, 0.0)) in peer.rx.commands


def test_px4_refusal_is_reported():
    rig = make_rig(refuse_arm=True)
    try:
        assert rig.tick_until(lambda: rig.agent.state == "ready")
        rig.command(1, "arm")
        assert rig.tick_until(lambda: rig.ack(1) is not None)
        ack = rig.ack(1)
        assert ack.result == "failed" and "DENIED" in ack.reason and rig.agent.state == "ready"
    finally:
        rig.close()


def test_px4_link_lost_stops_commanding_and_reports(rig):
    a, peer = rig.agent, rig.peer
    assert rig.tick_until(lambda: a.state == "ready")
    rig.command(1, "arm")
    assert rig.tick_until(lambda: a.state == "armed")
    peer.pause()
    assert rig.tick_until(lambda: a.state == "link_down")
    sent = a.core.setpoints_sent
    rig.ticks(0.3)
    assert a.core.setpoints_sent == sent  # nothing commanded while PX4 is gone
    rig.command(2, "offboard")
    assert rig.tick_until(lambda: rig.ack(2) is not None)
    assert rig.ack(2).result == "rejected" and rig.ack(2).reason == "PX4 link down"
    assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and not t.link_ok)
    assert "PX4 link down" in rig.telemetry().alerts and rig.telemetry().state == "link_down"
    peer.pause(False)
    assert rig.tick_until(lambda: a.state == "armed")  # PX4 still armed: resume there
    assert rig.tick_until(lambda: a.core.setpoints_sent > sent)


def test_px4_leaving_offboard_is_followed(rig):
    a, peer = rig.agent, rig.peer
    assert rig.tick_until(lambda: a.state == "ready")
    rig.command(1, "arm")
    assert rig.tick_until(lambda: a.state == "armed")
    rig.command(2, "offboard")
    assert rig.tick_until(lambda: a.state == "offboard")
    peer.main_mode = 3  # the pilot switched PX4 to POSCTL
    assert rig.tick_until(lambda: a.state == "armed")


def test_a_heartbeat_sent_before_the_mode_change_took_effect_is_not_a_mode_change(request):
    """Real PX4 acked OFFBOARD, then a heartbeat 21 ms later still said AUTO.LOITER: the agent
    left OFFBOARD, stopped streaming, and that PX4 landed its quadrotor alone at take-off."""
    rig = make_rig(failsafe={"peer_lost_s": 60.0})  # no peer publishes here
    request.addfinalizer(rig.close)
    a, peer = rig.agent, rig.peer
    peer.stale_heartbeat_after_mode_ack = True
    assert rig.tick_until(lambda: a.state == "ready")
    rig.command(1, "arm")
    assert rig.tick_until(lambda: a.state == "armed")
    n_hb = peer.heartbeats_sent
    rig.command(2, "offboard")
    assert rig.tick_until(lambda: a.state == "offboard")
    states = []
    rig.ticks(1.0, each=lambda _t: states.append(a.state))
    assert peer.heartbeats_sent >= n_hb + 4 and set(states) == {"offboard"}, (states, a.core.land_reason)
    assert peer.mode_name == "OFFBOARD"
    peer.main_mode = 3  # a real change is still followed
    assert rig.tick_until(lambda: a.state == "armed")


def test_placeholders_are_visible_and_controller_reset_on_offboard(rig):
    a = rig.agent
    resets = []
    rig.ctrl.reset = lambda: resets.append(True)
    assert {"placeholder estimator", "placeholder controller"} <= a.core.alerts
    assert rig.tick_until(lambda: a.state == "ready")
    rig.command(1, "arm")
    assert rig.tick_until(lambda: a.state == "armed")
    assert not resets
    rig.command(2, "offboard")
    assert rig.tick_until(lambda: a.state == "offboard")
    assert resets == [True]
    assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and "placeholder controller" in t.alerts)


def test_land_when_px4_flies_outside_offboard_asks_px4_to_land(rig):
    a, peer = rig.agent, rig.peer
    assert rig.tick_until(lambda: a.state == "ready")
    rig.command(1, "arm")
    assert rig.tick_until(lambda: a.state == "armed")
    peer.landed_state = mav.MAV_LANDED_STATE_IN_AIR
    assert rig.tick_until(lambda: a.link.state.landed_state == mav.MAV_LANDED_STATE_IN_AIR)
    rig.command(2, "land")
    assert rig.tick_until(lambda: rig.ack(2) is not None)
    assert rig.ack(2).result == "accepted" and a.state == "landing"
    assert any(c[0] == mav.MAV_CMD_NAV_LAND for c in peer.rx.commands) and peer.mode_name == "AUTO"
    peer.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
    assert rig.tick_until(lambda: a.state == "disarmed")


def test_agent_started_in_offboard_flight_asks_for_a_heartbeat_and_resumes_at_once():
    """A new process (restart, or a standby taking over) beside a PX4 armed in OFFBOARD flight:
    it asks for a HEARTBEAT (REQUEST_MESSAGE) instead of waiting for PX4's next one, and resumes
    OFFBOARD before EXTENDED_SYS_STATE has said whether the vehicle flies."""
    px4_port = free_udp_port()  # where PX4 is known (serial, or autopilot_address as in the field)
    rig = make_rig(start_peer=False, heartbeat_hz=0.1, local_port=px4_port,  # PX4's own HEARTBEAT: every 10 s
                   link_extra={"autopilot_address": f"127.0.0.1:{px4_port}"})
    try:
        a, peer = rig.agent, rig.peer
        peer.armed, peer.main_mode, peer.landed_state = True, 6, mav.MAV_LANDED_STATE_IN_AIR
        peer.rates_hz.pop(mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)  # the landed state: not streamed
        peer._t_hb = peer._t_sp = time.monotonic()  # its periodic HEARTBEAT was just sent: the next in 10 s;
        peer.offboard_loss_s = 2.0                   # the last setpoint of the process before: just now
        peer.start()
        assert rig.tick_until(lambda: a.state == "offboard", timeout=5.0), (a.state, a.link.state)
        assert a.link.state.landed_state == 0  # resumed without it
        assert (mav.MAV_CMD_REQUEST_MESSAGE, (float(mav.MAVLINK_MSG_ID_HEARTBEAT),)) in [
            (c, p[:1]) for c, p in peer.rx.commands]
        assert peer.heartbeats_sent == 1  # the requested one
        assert a.link.drops["unexpected_ack"] == 0  # its answer was expected
        assert rig.tick_until(lambda: a.core.setpoints_sent > 0)
    finally:
        rig.close()


def test_agent_started_beside_a_px4_landing_it_alone_streams_nothing():
    """A standby taking over after COM_OF_LOSS_T finds its PX4 armed in AUTO.LAND before
    EXTENDED_SYS_STATE said whether it flies: it must not stream (a stream puts real PX4 back
    in OFFBOARD: its offboard-loss fallback clears when setpoints return). It did, for 20 ms,
    in a real-time real-PX4 run: that quadrotor's landing restarted and the robot tipped 71°."""
    rig = make_rig(start_peer=False, heartbeat_hz=5.0, failsafe={"peer_lost_s": 60.0})
    try:
        a, peer = rig.agent, rig.peer
        # the landed state not known yet (PX4's first EXTENDED_SYS_STATE, 1 Hz, not in: said as undefined)
        peer.armed, peer.main_mode, peer.sub_mode, peer.landed_state = True, 4, 6, mav.MAV_LANDED_STATE_UNDEFINED
        peer.start()
        assert rig.tick_until(lambda: a.state == "armed", timeout=5.0), (a.state, a.link.state)
        rig.ticks(1.0)
        assert a.link.state.landed_state == 0 and a.core.setpoints_sent == 0 and not peer.rx.setpoints
        peer.landed_state = mav.MAV_LANDED_STATE_IN_AIR  # now it says: in the air, alone
        assert rig.tick_until(lambda: a.state == "landing", timeout=5.0)
        rig.ticks(0.5)
        assert a.core.setpoints_sent == 0 and peer.mode_name == "AUTO"
    finally:
        rig.close()
