"""Commands and their COMMAND_ACK results, and the mode each leaves (PX4's Commander and
mavlink_receiver: what a ground station or MAVROS sees)."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mav

from tests.conformance.conftest import wait_armable

ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED = 0, 1, 2, 3
AUTO, LOITER, LAND, TAKEOFF = 4, 3, 6, 2
POSCTL, ALTCTL, STABILIZED, MANUAL, OFFBOARD = 3, 2, 7, 1, 6
ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM


def test_heartbeat_identifies_a_px4_quadrotor_in_hold(vehicle) -> None:
    hb = vehicle.heartbeat()
    assert hb.autopilot == mav.MAV_AUTOPILOT_PX4 and hb.type == mav.MAV_TYPE_QUADROTOR
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert ((hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF) == (AUTO, LOITER)
    assert hb.system_status == mav.MAV_STATE_STANDBY


def test_arm_and_disarm_results(vehicle) -> None:
    wait_armable(vehicle)
    assert vehicle.command(ARM, 1) == ACCEPTED and vehicle.armed()
    assert vehicle.command(ARM, 1) == ACCEPTED  # already armed
    assert vehicle.command(ARM, 0) == ACCEPTED and not vehicle.armed()
    assert vehicle.command(ARM, 0) == ACCEPTED  # already disarmed


def test_arm_refused_in_land_mode_is_temporarily_rejected(vehicle) -> None:
    wait_armable(vehicle)
    assert vehicle.command(mav.MAV_CMD_NAV_LAND) == ACCEPTED
    assert vehicle.mode() == (AUTO, LAND, False)
    assert vehicle.command(ARM, 1) == TEMP_REJECTED
    assert not vehicle.armed()


def test_target_system_0_is_executed_other_targets_get_no_ack(vehicle) -> None:
    """Measured on this PX4 build: broadcast (0/0) commands are executed; a command for another
    system or component is ignored without an ACK."""
    wait_armable(vehicle)
    assert vehicle.command(ARM, 1, target=vehicle.sysid + 1) is None
    assert vehicle.command(ARM, 1, comp=99) is None
    assert not vehicle.armed()
    assert vehicle.command(ARM, 1, target=0, comp=0) == ACCEPTED and vehicle.armed()
    assert vehicle.command(ARM, 0, target=0, comp=0) == ACCEPTED and not vehicle.armed()


def test_do_set_mode_variants(vehicle) -> None:
    """Base mode only, unknown main/sub modes, NaN: TEMPORARILY_REJECTED, mode unchanged."""
    for params in ((1,), (5,), (0, 3), (1, 99), (1, AUTO, 10), (1, AUTO, 1), (float("nan"), AUTO), (1, 0)):
        assert vehicle.command(mav.MAV_CMD_DO_SET_MODE, *params) == TEMP_REJECTED, params
    assert vehicle.mode() == (AUTO, LOITER, False)


def test_disarmed_every_mode_is_accepted(vehicle) -> None:
    """PX4 UserModeIntention: "always allow mode change while disarmed" (even without RC)."""
    for main in (STABILIZED, ALTCTL, POSCTL, MANUAL):
        assert vehicle.set_mode(main) == ACCEPTED, main
        assert vehicle.mode()[:2] == (main, 0)
    assert vehicle.set_mode(AUTO, TAKEOFF) == ACCEPTED
    assert vehicle.mode() == (AUTO, TAKEOFF, False)


def test_armed_manual_modes_refused_without_rc(vehicle) -> None:
    """COM_RC_IN_MODE 1 (MAVLink manual control) and no MANUAL_CONTROL: Position, Altitude,
    Stabilized, Manual cannot run; so cannot Offboard without setpoints."""
    wait_armable(vehicle)
    assert vehicle.command(ARM, 1) == ACCEPTED
    for main in (POSCTL, ALTCTL, STABILIZED, MANUAL, OFFBOARD):
        assert vehicle.set_mode(main) == TEMP_REJECTED, main
    assert vehicle.mode() == (AUTO, LOITER, True)


def test_set_mode_message_11(vehicle) -> None:
    """SET_MODE is DO_SET_MODE for PX4 (what MAVROS set_mode sends), acknowledged as 176."""
    assert vehicle.set_mode_msg(1, STABILIZED) == ACCEPTED
    assert vehicle.mode()[:2] == (STABILIZED, 0)
    assert vehicle.set_mode_msg(0, POSCTL) == TEMP_REJECTED  # no custom-mode flag
    assert vehicle.set_mode_msg(1, 99) == TEMP_REJECTED
    assert vehicle.set_mode_msg(1, AUTO, LOITER) == ACCEPTED
    assert vehicle.mode()[:2] == (AUTO, LOITER)


def test_unknown_command_and_request_message_results(vehicle) -> None:
    assert vehicle.command(31337) == UNSUPPORTED
    assert vehicle.command(mav.MAV_CMD_REQUEST_MESSAGE, 9999) == DENIED
    m0 = vehicle.mark()
    assert vehicle.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    av = vehicle.since(m0, "AUTOPILOT_VERSION")
    assert av and av[-1][1].capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert vehicle.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_BATTERY_STATUS, 200000) == ACCEPTED
    assert not math.isnan(vehicle.t)
