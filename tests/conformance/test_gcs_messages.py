"""What a ground station asks for: home, GPS, global position, ping, time sync, protocol
version, the mission protocol, MAVFTP, parameters, SYS_STATUS."""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mav

import pytest

from sitl.config import load_sitl_config
from tests.conformance.conftest import wait_armable
from tests.sitl.conftest import SITL_YAML

HOME_LAT, HOME_LON, HOME_ALT = 47.397742, 8.545594, 488.0


def test_home_position_on_request(vehicle) -> None:
    for cmd, args in ((mav.MAV_CMD_GET_HOME_POSITION, ()), (mav.MAV_CMD_REQUEST_MESSAGE, (mav.MAVLINK_MSG_ID_HOME_POSITION,))):
        m0 = vehicle.mark()
        assert vehicle.command(cmd, *args) == 0
        homes = vehicle.since(m0, "HOME_POSITION")
        assert homes, f"{vehicle.kind}: no HOME_POSITION after {cmd}"
        h = homes[-1][1]
        assert abs(h.latitude * 1e-7 - HOME_LAT) < 1e-4 and abs(h.longitude * 1e-7 - HOME_LON) < 1e-4
        assert abs(h.altitude * 1e-3 - HOME_ALT) < 3.0


def test_global_position_and_gps_streams(vehicle) -> None:
    m0 = vehicle.mark()
    vehicle.run(2.0)
    assert vehicle.since(m0, "GPS_RAW_INT"), f"{vehicle.kind}: no GPS_RAW_INT stream"
    gp = [m for _, m in vehicle.since(m0, "GLOBAL_POSITION_INT")]
    assert len(gp) >= 2.0 * 40, f"{vehicle.kind}: GLOBAL_POSITION_INT at {len(gp) / 2.0:.0f} Hz"
    g = gp[-1]
    assert abs(g.lat * 1e-7 - HOME_LAT) < 1e-4 and abs(g.lon * 1e-7 - HOME_LON) < 1e-4
    assert abs(g.alt * 1e-3 - HOME_ALT) < 3.0 and abs(g.relative_alt * 1e-3) < 1.0
    gps = vehicle.since(m0, "GPS_RAW_INT")
    assert gps and gps[-1][1].fix_type >= mav.GPS_FIX_TYPE_3D_FIX
    assert abs(gps[-1][1].lat * 1e-7 - HOME_LAT) < 1e-4


def test_ping_timesync_protocol_version(vehicle) -> None:
    m0 = vehicle.mark()
    vehicle.send(vehicle.mav.ping_encode(123456, 7, 0, 0))
    r = vehicle.wait(lambda m: m.get_type() == "PING" and m.target_system == 245, 1.0, m0)
    assert r is not None and (r[1].seq, r[1].time_usec, r[1].target_component) == (7, 123456, 190)
    vehicle.send(vehicle.mav.timesync_encode(0, 987654321))
    r = vehicle.wait(lambda m: m.get_type() == "TIMESYNC" and m.ts1 == 987654321, 1.0, m0)
    assert r is not None and r[1].tc1 > 0
    assert vehicle.command(mav.MAV_CMD_REQUEST_PROTOCOL_VERSION) == 0
    assert any(m.get_type() in ("PROTOCOL_VERSION", "UNKNOWN_300") for _, m in vehicle.since(m0)), \
        f"{vehicle.kind}: no PROTOCOL_VERSION"


def test_empty_mission_protocol(vehicle) -> None:
    for mtype in (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE):
        m0 = vehicle.mark()
        vehicle.send(vehicle.mav.mission_request_list_encode(vehicle.sysid, 1, mtype))
        r = vehicle.wait(lambda m: m.get_type() == "MISSION_COUNT", 1.0, m0)
        assert r is not None and (r[1].count, r[1].mission_type) == (0, mtype), r


def _ftp(vehicle, seq: int, opcode: int, data: bytes = b""):
    p = bytearray(251)
    struct.pack_into("<HBBBBBBI", p, 0, seq, 0, opcode, len(data), 0, 0, 0, 0)
    p[12:12 + len(data)] = data
    m0 = vehicle.mark()
    vehicle.send(vehicle.mav.file_transfer_protocol_encode(0, vehicle.sysid, 1, list(p)))
    r = vehicle.wait(lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL", 1.0, m0)
    assert r is not None, f"{vehicle.kind}: MAVFTP opcode {opcode} not answered within 1 s"
    pl = bytes(r[1].payload)
    rseq, _, op, size, req = struct.unpack_from("<HBBBB", pl, 0)
    return rseq, op, req, pl[12:12 + size]


def test_mavftp_is_answered_at_once(vehicle) -> None:
    """MAVProxy / MAVSDK ask for @PARAM/param.pck first: a NAK FileNotFound sends them to the
    parameter protocol at once (no ~10 s wait)."""
    seq, op, req, data = _ftp(vehicle, 11, 4, b"@PARAM/param.pck\0")
    assert (seq, op, req, data[:1]) == (12, 129, 4, bytes([10]))  # NAK, OpenFileRO, FileNotFound
    seq, op, req, _ = _ftp(vehicle, 12, 2)  # ResetSessions
    assert (seq, op, req) == (13, 128, 2)


def test_parameters(vehicle) -> None:
    ap = load_sitl_config(SITL_YAML).autopilot  # both targets get the FPR's parameters (sitl.hil.params)
    assert vehicle.get_param("COM_OF_LOSS_T") == pytest.approx(ap.offboard_loss_timeout_s)
    assert vehicle.get_param("COM_OBL_RC_ACT") == 4
    assert vehicle.get_param("COM_RC_IN_MODE") == 1
    assert abs(vehicle.get_param("MPC_LAND_SPEED") - ap.land_speed_mps) < 1e-6
    m0 = vehicle.mark()
    vehicle.send(vehicle.mav.param_request_read_encode(vehicle.sysid, 1, b"NOPE_PARAM", -1))
    r = vehicle.wait(lambda m: m.get_type() in ("PARAM_ERROR", "PARAM_VALUE"), 1.0, m0)
    assert r is not None and r[1].get_type() == "PARAM_ERROR" and r[1].error == 1  # DOES_NOT_EXIST


def test_sys_status_prearm_bit_and_no_comm_errors_for_unhandled(vehicle) -> None:
    wait_armable(vehicle)
    for _ in range(5):  # well-formed messages the autopilot does not handle are no comm errors
        vehicle.send(vehicle.mav.named_value_int_encode(0, b"fpr", 1))
    m0 = vehicle.mark()
    r = vehicle.wait(lambda m: m.get_type() == "SYS_STATUS", 2.0, m0)
    assert r is not None and r[1].errors_comm == 0
    assert r[1].onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
    ext = vehicle.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE", 2.0, m0)
    assert ext is not None and ext[1].landed_state == mav.MAV_LANDED_STATE_ON_GROUND
