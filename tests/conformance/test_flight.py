"""Behaviour that needs the plant: takeoff, Hold, landing and the land detector, offboard loss
per COM_OBL_RC_ACT, SET_ATTITUDE_TARGET type_mask semantics."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mav

from tests.conformance.conftest import set_param, wait_armable

ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
AUTO, LOITER, LAND, TAKEOFF, OFFBOARD = 4, 3, 6, 2, 6
ON_GROUND, IN_AIR, TAKING_OFF, LANDING = 1, 2, 3, 4


def _landed_states(vehicle, m0: int) -> list[int]:
    seq: list[int] = []
    for _, m in vehicle.since(m0, "EXTENDED_SYS_STATE"):
        if not seq or seq[-1] != m.landed_state:
            seq.append(m.landed_state)
    return seq


def _takeoff(vehicle) -> None:
    wait_armable(vehicle)
    assert vehicle.interval(mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10.0) == 0
    assert vehicle.command(ARM, 1) == 0
    assert vehicle.command(mav.MAV_CMD_NAV_TAKEOFF, float("nan"), 0, 0, float("nan"), float("nan"),
                           float("nan"), float("nan")) == 0
    assert vehicle.wait_mode(AUTO, LOITER, 20.0) is not None, f"{vehicle.kind}: takeoff never ended in Hold"
    vehicle.run(5.0)  # the takeoff overshoot settles (both learn the hover thrust meanwhile)


def test_takeoff_hold_land_landed_states(vehicle) -> None:
    """ON_GROUND → TAKEOFF → IN_AIR (Hold) → LANDING → ON_GROUND, then auto-disarm; Hold keeps
    height; a landed vehicle stays on the ground."""
    m0 = vehicle.mark()
    _takeoff(vehicle)
    h0 = vehicle.height()
    assert h0 > 1.5, f"{vehicle.kind}: took off to {h0:.2f} m only"
    lows = []
    end = vehicle.t + 5.0
    while vehicle.t < end:
        lows.append(vehicle.height())
        vehicle.run(0.1)
    assert min(lows) > h0 - 0.3, f"{vehicle.kind}: Hold sank {h0 - min(lows):.2f} m in 5 s"
    assert vehicle.command(mav.MAV_CMD_NAV_LAND) == 0
    assert vehicle.wait_until(lambda: vehicle.height() < 0.1, 20.0), f"{vehicle.kind}: did not land"
    t_down = vehicle.t
    assert vehicle.wait_until(lambda: not vehicle.armed(), 10.0), f"{vehicle.kind}: no auto-disarm after landing"
    assert vehicle.t - t_down < 8.0
    assert _landed_states(vehicle, m0) == [ON_GROUND, TAKING_OFF, IN_AIR, LANDING, ON_GROUND]


def test_land_on_the_ground_stays_on_the_ground(vehicle) -> None:
    wait_armable(vehicle)
    assert vehicle.command(ARM, 1) == 0
    assert vehicle.command(mav.MAV_CMD_NAV_LAND) == 0
    top = 0.0
    end = vehicle.t + 4.0
    while vehicle.t < end and vehicle.armed():
        top = max(top, vehicle.height())
        vehicle.run(0.1)
    assert top < 0.06, f"{vehicle.kind}: LAND on the ground climbed to {top:.2f} m"


def _hover_thrust(vehicle) -> float:
    m0 = vehicle.mark()
    vehicle.run(0.5)
    t = [m.thrust for _, m in vehicle.since(m0, "ATTITUDE_TARGET")]
    assert t, f"{vehicle.kind}: no ATTITUDE_TARGET"
    return sum(t) / len(t)


def _fly_offboard(vehicle, action: int) -> float:
    """Take off, then hover in OFFBOARD on an attitude stream, ``COM_OBL_RC_ACT`` = ``action``: the thrust."""
    set_param(vehicle, "COM_OBL_RC_ACT", action, True)
    _takeoff(vehicle)
    thrust = _hover_thrust(vehicle)
    vehicle.stream_attitude(thrust=thrust)
    vehicle.run(1.0)
    assert vehicle.set_mode(OFFBOARD) == 0
    assert vehicle.wait_mode(OFFBOARD, None, 2.0) is not None
    return thrust


@pytest.mark.parametrize("action, mode", [(4, (AUTO, LAND)), (5, (AUTO, LOITER))])
def test_offboard_loss_action_at_com_of_loss_t(vehicle, action, mode) -> None:
    _fly_offboard(vehicle, action)
    vehicle.run(1.0)
    m0 = vehicle.mark()
    t_last = vehicle.stop_streams()
    # HEARTBEAT comes at 1 Hz (PX4 refuses another interval for it): ask for one at 10 Hz
    vehicle.poll_heartbeat(10.0)
    r = vehicle.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                     and (m.custom_mode >> 16) & 0xFF != OFFBOARD, 5.0, m0)
    assert r is not None, f"{vehicle.kind}: still OFFBOARD 5 s after the last setpoint"
    t_switch, hb = r
    assert ((hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF) == mode
    t_loss = vehicle.get_param("COM_OF_LOSS_T")  # the FPR's (sitl.hil.params / the built-in's table)
    assert abs(t_switch - t_last - t_loss) <= 0.3, f"{vehicle.kind}: action after {t_switch - t_last:.2f} s"


def test_type_mask_semantics(vehicle) -> None:
    """PX4 handle_message_set_attitude_target: ignored roll/pitch rates with the attitude ignored
    → the whole message is ignored (no offboard signal); a non-unit quaternion is used;
    THROTTLE_IGNORE → thrust 0."""
    wait_armable(vehicle)
    assert vehicle.command(ARM, 1) == 0
    vehicle.stream_attitude(mask=128 | 1, rates=(0.0, 0.0, 0.0), thrust=0.0)
    vehicle.run(0.6)
    assert vehicle.set_mode(OFFBOARD) == 1, f"{vehicle.kind}: OFFBOARD accepted on ignored setpoints"
    vehicle.stop_streams()
    vehicle.stream_attitude(q=(2.0, 0.0, 0.0, 0.0), thrust=0.0, mask=0b111)
    vehicle.run(0.6)
    assert vehicle.set_mode(OFFBOARD) == 0, f"{vehicle.kind}: a non-unit quaternion was not a setpoint"
    vehicle.stop_streams()
    vehicle.stream_attitude(q=(1.0, 0.0, 0.0, 0.0), thrust=0.9, mask=0b111 | 64)
    m0 = vehicle.mark()
    vehicle.run(1.5)
    assert vehicle.height() < 0.06, f"{vehicle.kind}: THROTTLE_IGNORE kept a thrust (climbed)"
    tt = [m.thrust for _, m in vehicle.since(m0, "ATTITUDE_TARGET")][-3:]
    assert tt and max(tt) < 0.05, f"{vehicle.kind}: ATTITUDE_TARGET thrust {tt}"
    assert vehicle.mode()[0] == OFFBOARD


@pytest.mark.parametrize("land_first", [False, True])
def test_offboard_loss_fallback_clears_when_setpoints_return(vehicle, land_first) -> None:
    """PX4's offboard loss is a mode fallback (``Failsafe::checkModeFallback``): OFFBOARD stays
    the intended mode, so when setpoints return the vehicle is back in OFFBOARD — unless a
    land command made AUTO.LAND the intended mode meanwhile. (An agent whose link came back
    mid-landing and streamed again took its quadrotor out of AUTO.LAND: 31-50° on real PX4.)"""
    thrust = _fly_offboard(vehicle, 4)
    vehicle.run(0.5)
    vehicle.stop_streams()
    assert vehicle.wait_mode(AUTO, LAND, 3.0) is not None, f"{vehicle.kind}: no offboard-loss landing"
    if land_first:
        vehicle.command(mav.MAV_CMD_NAV_LAND)
        vehicle.run(0.3)
    vehicle.stream_attitude(thrust=thrust)
    vehicle.run(1.5)
    main, sub, _ = vehicle.mode()
    want = (AUTO, LAND) if land_first else (OFFBOARD, 0)
    assert (main, sub if main == AUTO else 0) == want, f"{vehicle.kind}: mode {(main, sub)} with setpoints back"
