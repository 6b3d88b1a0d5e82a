"""MAVLink offboard endpoint of the built-in autopilot, speaking like PX4.

This is the ONE module on the simulator side that knows NED/FRD (DESIGN.md,
"Known traps"). Everything else in ``sitl`` uses the thesis frames (world
ENU z-up, body FLU). Conversion as MAVROS does it:
``(x, y, z)_NED = (y, x, −z)_ENU`` and ``(x, y, z)_FRD = (x, −y, −z)_FLU``;
attitudes are ``R_NED←FRD = T_w R_ENU←FLU T_b`` with ``T_w`` the ENU↔NED and
``T_b`` the FLU↔FRD permutation/reflection matrices (both rotations by π).

Like PX4 SITL's onboard link (``mavlink start -u 14580+i -o 14540+i``) the
autopilot of quadrotor i binds UDP ``local_port_base + i`` and sends to
``remote_host:remote_port_base + i``; any peer that sends to it is answered
too. System id ``sysid_base + i``, component 1 (autopilot), MAVLink 2.

Handled: HEARTBEAT out (PX4 autopilot, quadrotor, custom modes), streams
ATTITUDE_QUATERNION, ATTITUDE, HIGHRES_IMU, ODOMETRY (LOCAL_NED / BODY_FRD),
LOCAL_POSITION_NED, GLOBAL_POSITION_INT, GPS_RAW_INT, HOME_POSITION,
BATTERY_STATUS, SYS_STATUS (pre-arm bit), EXTENDED_SYS_STATE (the land
detector's landed state), ATTITUDE_TARGET, STATUSTEXT; COMMAND_LONG /
COMMAND_INT with COMMAND_ACK (ARM_DISARM, DO_SET_MODE, NAV_TAKEOFF, NAV_LAND,
SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, GET_HOME_POSITION,
REQUEST_AUTOPILOT_CAPABILITIES, REQUEST_PROTOCOL_VERSION); SET_MODE (msg 11,
as DO_SET_MODE: ``handle_message_set_mode``); PARAM_REQUEST_READ / _LIST /
PARAM_SET → PARAM_VALUE (integers byte-wise, as PX4) or PARAM_ERROR;
SET_ATTITUDE_TARGET (``handle_message_set_attitude_target``'s type_mask
semantics); MANUAL_CONTROL; PING; TIMESYNC; the mission protocol with an
empty mission; MAVFTP answered with NAK (not supported). Result codes are
PX4's (``mavlink_receiver.cpp``, ``Commander.cpp``), checked against real PX4
by ``tests/conformance``. Stream rates and timeouts run on the simulator
clock, so lockstep runs are reproducible.
"""

from __future__ import annotations

import logging
import math
import socket
import struct
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pymavlink.dialects.v20 import common as mav
from pymavlink.generator.mavcrc import x25crc

from onboard.model.rotations import quat_mul, quat_to_euler_zyx, quat_to_rot
from sitl.autopilot.autopilot import Autopilot, MainMode, MavResult, SubMode
from sitl.autopilot.params import INT32
from sitl.config import MavlinkConfig

Array = NDArray[np.float64]
log = logging.getLogger(__name__)

__all__ = [
    "enu_to_ned",
    "ned_to_enu",
    "flu_to_frd",
    "frd_to_flu",
    "quat_enu_flu_to_ned_frd",
    "quat_ned_frd_to_enu_flu",
    "MavlinkEndpoint",
    "DEFAULT_STREAMS_HZ",
]

# -- the frame conversion (the only place it exists on the simulator side) ---
_Q_W = np.array([0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0])  # T_w: π about (x+y)/√2
_Q_B = np.array([0.0, 1.0, 0.0, 0.0])  # T_b: π about x


def enu_to_ned(v: ArrayLike) -> Array:
    x, y, z = np.asarray(v, float)
    return np.array([y, x, -z])


ned_to_enu = enu_to_ned  # an involution


def flu_to_frd(v: ArrayLike) -> Array:
    x, y, z = np.asarray(v, float)
    return np.array([x, -y, -z])


frd_to_flu = flu_to_frd  # an involution


def quat_enu_flu_to_ned_frd(q: ArrayLike) -> Array:
    """Attitude FLU → ENU (w first) to PX4's FRD → NED (w first, w >= 0)."""
    r = quat_mul(quat_mul(_Q_W, np.asarray(q, float)), _Q_B)
    return -r if r[0] < 0 else r


def quat_ned_frd_to_enu_flu(q: ArrayLike) -> Array:
    """PX4's FRD → NED attitude to FLU → ENU (the inverse map; T_w, T_b are involutions)."""
    r = quat_mul(quat_mul(_Q_W, np.asarray(q, float)), _Q_B)
    return -r if r[0] < 0 else r


def _int_as_float(v: int) -> float:
    return struct.unpack("<f", struct.pack("<i", int(v)))[0]


def _float_as_int(f: float) -> int:
    return struct.unpack("<i", struct.pack("<f", float(f)))[0]


#: Default stream rates [Hz] (PX4's onboard-mode set, battery faster so the
#: agents' thrust regulation sees the sag; change with SET_MESSAGE_INTERVAL).
DEFAULT_STREAMS_HZ: dict[int, float] = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mav.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    mav.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    mav.MAVLINK_MSG_ID_ODOMETRY: 30.0,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: 5.0,
    mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mav.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,  # PX4 onboard link: 50 Hz
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    mav.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}
#: Messages sent once on REQUEST_MESSAGE, not streamed by default.
PROTOCOL_VERSION_ID = 300  #: PROTOCOL_VERSION (not in pymavlink's common dialect: packed by hand)
_PROTOCOL_VERSION_CRC_EXTRA = 217
_ON_REQUEST = (mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, PROTOCOL_VERSION_ID)

#: Home of the local frame (PX4 SITL's default home, ``PX4_HOME_LAT/LON/ALT``; sitl/hil/config.py).
HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M = 47.397742, 8.545594, 488.0
_R_EARTH = 6371000.0  #: lib/geo CONSTANTS_RADIUS_OF_EARTH


def reproject(north_m: float, east_m: float, lat0_deg: float = HOME_LAT_DEG, lon0_deg: float = HOME_LON_DEG
              ) -> tuple[float, float]:
    """Local NED north/east [m] → latitude/longitude [deg] (PX4 ``MapProjection::reproject``,
    azimuthal equidistant)."""
    x, y = north_m / _R_EARTH, east_m / _R_EARTH
    c = math.hypot(x, y)
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    if c < 1e-12:
        return lat0_deg, lon0_deg
    sc, cc = math.sin(c), math.cos(c)
    lat = math.asin(cc * math.sin(lat0) + x * sc * math.cos(lat0) / c)
    lon = lon0 + math.atan2(y * sc, c * math.cos(lat0) * cc - x * math.sin(lat0) * sc)
    return math.degrees(lat), math.degrees(lon)

# MAVFTP (mavlink.io/en/services/ftp.html): header fields and codes used for the NAK answer
_FTP_ACK, _FTP_NAK = 128, 129
_FTP_ERR_FAIL, _FTP_ERR_UNKNOWN_COMMAND, _FTP_ERR_FILE_NOT_FOUND = 1, 7, 10
_FTP_RESET_SESSIONS, _FTP_TERMINATE_SESSION = 2, 1

_FORCE_MAGIC = 21196  # PX4: force arm/disarm
_PX4_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255  # "v1.14.0 official"


class _Sink:
    """pymavlink writes packed frames here; they go to every known peer."""

    def __init__(self, sock: socket.socket, peers: list[tuple[str, int]]) -> None:
        self.sock, self.peers = sock, peers
        self.send_errors = 0

    def write(self, buf: bytes) -> None:
        for p in self.peers:
            try:
                self.sock.sendto(buf, p)
            except OSError:
                self.send_errors += 1


@dataclass
class _Stream:
    interval_usec: int
    next_usec: int = 0


@dataclass
class EndpointStats:
    received: int = 0
    dropped: int = 0  #: undecodable or malformed messages (SYS_STATUS errors_comm)
    ignored: int = 0  #: well-formed messages this autopilot does not handle, or for another vehicle
    setpoints: int = 0
    sent: int = 0
    by_type: dict[str, int] = field(default_factory=dict)


class MavlinkEndpoint:
    """PX4-like offboard MAVLink port of one :class:`Autopilot`."""

    def __init__(self, autopilot: Autopilot, cfg: MavlinkConfig | None = None, *, bind_host: str = "127.0.0.1"):
        self.ap = autopilot
        self.cfg = cfg or autopilot.cfg.mavlink
        i = autopilot.index
        self.local_port = self.cfg.local_port_base + i
        self.remote = (self.cfg.remote_host, self.cfg.remote_port_base + i)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((bind_host, self.local_port))
        except OSError as exc:
            self.sock.close()
            raise OSError(f"autopilot {i}: cannot bind UDP {bind_host}:{self.local_port}: {exc.strerror}") from None
        self.sock.setblocking(False)
        self.peers: list[tuple[str, int]] = [self.remote]
        self.sink = _Sink(self.sock, self.peers)
        self.mav = mav.MAVLink(self.sink, srcSystem=autopilot.sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.streams = {mid: _Stream(int(1e6 / hz)) for mid, hz in DEFAULT_STREAMS_HZ.items()}
        self.stats = EndpointStats()
        self._texts_sent = 0

    def close(self) -> None:
        self.sock.close()

    # -- main entry ------------------------------------------------------------
    def poll(self, now_usec: int | None = None) -> None:
        """Handle everything received, then send the streams that are due."""
        now = self.ap.now_usec if now_usec is None else now_usec
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if addr not in self.peers and len(self.peers) < 8:
                self.peers.append(addr)
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a bad datagram is dropped and counted
                self.stats.dropped += 1
                continue
            for m in msgs:
                self._handle(m)
        self._send_streams(now)
        self._send_texts()

    def _send(self, msg) -> None:
        self.mav.send(msg)
        self.stats.sent += 1

    def _send_protocol_version(self) -> None:
        """PROTOCOL_VERSION (300): MAVLink 2.0, versions 1.0..2.0, as PX4 ``send_protocol_version``."""
        payload = struct.pack("<HHH8s8s", 200, 100, 200, bytes(8), bytes(8)).rstrip(b"\0") or b"\0"
        m = self.mav
        hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, m.seq, m.srcSystem, m.srcComponent,
                          PROTOCOL_VERSION_ID & 0xFFFF, PROTOCOL_VERSION_ID >> 16)
        crc = x25crc(hdr[1:] + payload)
        crc.accumulate(bytes([_PROTOCOL_VERSION_CRC_EXTRA]))
        m.seq = (m.seq + 1) % 256
        self.sink.write(hdr + payload + struct.pack("<H", crc.crc))
        self.stats.sent += 1

    # -- incoming --------------------------------------------------------------
    def _handle(self, m) -> None:
        t = m.get_type()
        self.stats.received += 1
        self.stats.by_type[t] = self.stats.by_type.get(t, 0) + 1
        if t == "BAD_DATA":
            self.stats.dropped += 1
            return
        target = getattr(m, "target_system", None)
        if target is not None and target not in (0, self.ap.sysid) and t != "PING":
            self.stats.ignored += 1
            return  # for another vehicle on a shared link
        handler = self._handlers.get(t)
        if handler is None:
            self.stats.ignored += 1
            return
        try:
            handler(m)
        except (ValueError, ArithmeticError, TypeError, OverflowError) as exc:  # bad input: dropped, counted
            log.debug("autopilot %d: dropped %s: %s", self.ap.index, t, exc)
            self.stats.dropped += 1

    @property
    def _handlers(self):
        h = self.__dict__.get("_handler_table")
        if h is None:
            h = {
                "SET_ATTITUDE_TARGET": self._on_attitude_target,
                "COMMAND_LONG": self._on_command,
                "COMMAND_INT": self._on_command,
                "SET_MODE": self._on_set_mode,
                "PARAM_REQUEST_READ": self._on_param_read,
                "PARAM_REQUEST_LIST": lambda m: [self._param_value(k) for k in range(len(self.ap.params))],
                "PARAM_SET": self._on_param_set,
                "MANUAL_CONTROL": self._on_manual_control,
                "PING": self._on_ping,
                "TIMESYNC": self._on_timesync,
                "MISSION_REQUEST_LIST": self._on_mission_request_list,
                "MISSION_CLEAR_ALL": self._on_mission_clear_all,
                "MISSION_COUNT": self._on_mission_count,
                "FILE_TRANSFER_PROTOCOL": self._on_ftp,
                "HEARTBEAT": lambda m: None,
            }
            self.__dict__["_handler_table"] = h
        return h

    def _on_attitude_target(self, m) -> None:
        """PX4 ``handle_message_set_attitude_target``: attitude unless ATTITUDE_IGNORE (rates then
        ignored, yaw rate aside); else body rates if neither roll nor pitch rate is ignored; else the
        whole message is ignored (no setpoint, no offboard signal). THROTTLE_IGNORE: thrust 0. The
        quaternion is used as sent (normalised, no norm check)."""
        mask = int(m.type_mask)
        thrust = 0.0 if mask & 64 else float(m.thrust)
        if not math.isfinite(thrust):
            raise ValueError(f"bad thrust {thrust}")
        if not mask & 128:
            q = np.asarray(m.q, float)
            n = float(np.linalg.norm(q))
            if not (math.isfinite(n) and n > 1e-6):
                raise ValueError(f"bad quaternion {q.tolist()}")
            self.ap.offboard_attitude(quat_ned_frd_to_enu_flu(q / n), thrust, None)
        elif not mask & 3:
            rates = np.array([m.body_roll_rate, m.body_pitch_rate, 0.0 if mask & 4 else m.body_yaw_rate], float)
            if not np.all(np.isfinite(rates)):
                raise ValueError(f"bad body rates {rates.tolist()}")
            self.ap.offboard_attitude(None, thrust, frd_to_flu(rates))
        else:
            self.stats.ignored += 1  # PX4 publishes nothing for this type_mask
            return
        self.stats.setpoints += 1

    def _on_set_mode(self, m) -> None:
        """SET_MODE (11) is DO_SET_MODE for PX4 (``handle_message_set_mode``), acknowledged as 176."""
        res = self._set_mode(float(m.base_mode), float((m.custom_mode >> 16) & 0xFF), float((m.custom_mode >> 24) & 0xFF))
        self._ack(m, mav.MAV_CMD_DO_SET_MODE, res)

    def _set_mode(self, base: float, main: float, sub: float) -> MavResult:
        if not (math.isfinite(base) and math.isfinite(main)) or not int(base) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.ap._text(4, "Unsupported base mode")
            return MavResult.TEMPORARILY_REJECTED
        return self.ap.set_mode(int(main), int(sub) if math.isfinite(sub) else 0)

    def _on_manual_control(self, m) -> None:
        self.ap.manual_control(m.x / 1000.0, m.y / 1000.0, m.z / 1000.0, m.r / 1000.0)

    def _on_ping(self, m) -> None:
        """A PING to everyone (target 0/0) is answered to its sender (``handle_message_ping``)."""
        if m.target_system == 0 and m.target_component == 0:
            self._send(self.mav.ping_encode(m.time_usec, m.seq, m.get_srcSystem(), m.get_srcComponent()))
        else:
            self.stats.ignored += 1

    def _on_timesync(self, m) -> None:
        """TIMESYNC request (tc1 = 0): answer tc1 = our time [ns], ts1 echoed (``MavlinkTimesync``)."""
        if m.tc1 == 0:
            self._send(self.mav.timesync_encode(int(self.ap.now_usec) * 1000, m.ts1))

    def _on_mission_request_list(self, m) -> None:
        """The empty mission (and fence, rally): MISSION_COUNT 0 of the requested type."""
        self._send(self.mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(), 0,
                                                 int(getattr(m, "mission_type", 0))))

    def _on_mission_clear_all(self, m) -> None:
        self._send(self.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(), mav.MAV_MISSION_ACCEPTED,
                                               int(getattr(m, "mission_type", 0))))

    def _on_mission_count(self, m) -> None:
        """An upload: only the empty mission is stored; any item is refused (no mission storage)."""
        res = mav.MAV_MISSION_ACCEPTED if m.count == 0 else mav.MAV_MISSION_UNSUPPORTED
        self._send(self.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(), res,
                                               int(getattr(m, "mission_type", 0))))

    def _on_ftp(self, m) -> None:
        """MAVFTP is not supported: every request gets a NAK at once (FileNotFound for open and
        list, so MAVProxy / MAVSDK fall back to the parameter protocol without waiting)."""
        if m.target_system not in (0, self.ap.sysid):
            return
        req = bytes(m.payload)
        if len(req) < 12:
            raise ValueError("short MAVFTP payload")
        seq, session, opcode = struct.unpack_from("<HBB", req, 0)
        if opcode in (_FTP_RESET_SESSIONS, _FTP_TERMINATE_SESSION):
            out_op, data = _FTP_ACK, b""
        else:
            err = _FTP_ERR_FILE_NOT_FOUND if opcode in (3, 4, 5, 6, 7, 11, 12, 13, 14) else _FTP_ERR_UNKNOWN_COMMAND
            out_op, data = _FTP_NAK, bytes([err])
        p = bytearray(251)
        struct.pack_into("<HBBBBBBI", p, 0, (seq + 1) & 0xFFFF, session, out_op, len(data), opcode, 0, 0, 0)
        p[12:12 + len(data)] = data
        self._send(self.mav.file_transfer_protocol_encode(0, m.get_srcSystem(), m.get_srcComponent(), list(p)))

    def _ack(self, m, command: int, result: int) -> None:
        self._send(self.mav.command_ack_encode(command, int(result), 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def _on_command(self, m) -> None:
        """COMMAND_LONG / COMMAND_INT (``handle_message_command_both``, Commander ``handle_command``).
        A command for another component is ignored without an ACK, as PX4 does."""
        if int(m.target_component) not in (0, 1):
            self.stats.ignored += 1
            return
        c = int(m.command)
        ap = self.ap
        if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            force = math.isfinite(m.param2) and int(round(m.param2)) == _FORCE_MAGIC
            if not math.isfinite(m.param1):
                res = MavResult.DENIED
            else:
                res = ap.arm(force) if m.param1 > 0.5 else ap.disarm(force)
        elif c == mav.MAV_CMD_DO_SET_MODE:
            res = self._set_mode(m.param1, m.param2, m.param3)
        elif c == mav.MAV_CMD_NAV_TAKEOFF:
            res = ap.set_mode(MainMode.AUTO, SubMode.TAKEOFF)
        elif c == mav.MAV_CMD_NAV_LAND:
            ap.land()
            res = MavResult.ACCEPTED
        elif c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            res = self._set_interval(int(round(m.param1)), float(m.param2))
        elif c == mav.MAV_CMD_REQUEST_MESSAGE:
            res = self._request(int(round(m.param1)))
        elif c == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            res = self._request(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        elif c == mav.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            res = self._request(PROTOCOL_VERSION_ID)
        elif c == mav.MAV_CMD_GET_HOME_POSITION:
            res = self._request(mav.MAVLINK_MSG_ID_HOME_POSITION)
        else:
            res = MavResult.UNSUPPORTED
        self._ack(m, c, res)

    def _request(self, msg_id: int) -> MavResult:
        """REQUEST_MESSAGE: ACCEPTED once sent, DENIED for a message we cannot send
        (``handle_request_message_command``)."""
        if msg_id not in DEFAULT_STREAMS_HZ and msg_id not in _ON_REQUEST:
            return MavResult.DENIED
        res = self._send_one(msg_id)
        return MavResult.ACCEPTED if res == MavResult.ACCEPTED else MavResult.DENIED

    def _set_interval(self, msg_id: int, interval_us: float) -> MavResult:
        """SET_MESSAGE_INTERVAL; a message we cannot stream: FAILED (``set_message_interval``)."""
        if not math.isfinite(interval_us):
            raise ValueError("non-finite interval")
        if msg_id not in self.streams and msg_id not in DEFAULT_STREAMS_HZ:
            return MavResult.FAILED
        if interval_us == 0:
            hz = DEFAULT_STREAMS_HZ.get(msg_id, 1.0)
            self.streams[msg_id] = _Stream(int(1e6 / hz))
        elif interval_us < 0:
            self.streams.pop(msg_id, None)
        else:
            self.streams[msg_id] = _Stream(max(1000, int(interval_us)), self.ap.now_usec)
        return MavResult.ACCEPTED

    def _on_param_read(self, m) -> None:
        name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id.decode().rstrip("\x00")
        if int(m.param_index) >= 0:
            if int(m.param_index) < len(self.ap.params):
                self._param_value(int(m.param_index))
            return
        if name in self.ap.params:
            self._param_value(self.ap.params.index(name))
        else:  # PX4 answers PARAM_ERROR (MAV_PARAM_ERROR_DOES_NOT_EXIST)
            self.stats.ignored += 1
            enc = getattr(self.mav, "param_error_encode", None)
            if enc is not None:
                self._send(enc(m.get_srcSystem(), m.get_srcComponent(), name.encode()[:16], int(m.param_index), 1))

    def _on_param_set(self, m) -> None:
        name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id.decode().rstrip("\x00")
        if name not in self.ap.params:
            self.stats.ignored += 1
            return
        p = self.ap.params.get(name)
        value = _float_as_int(m.param_value) if p.type == INT32 else float(m.param_value)
        if not math.isfinite(value):
            raise ValueError(f"non-finite value for {name}")
        self.ap.params.set(name, value)
        self._param_value(self.ap.params.index(name))

    def _param_value(self, index: int) -> None:
        p = self.ap.params.by_index(index)
        v = _int_as_float(int(p.value)) if p.type == INT32 else float(p.value)
        self._send(self.mav.param_value_encode(p.name.encode(), v, p.type, len(self.ap.params), index))

    # -- outgoing --------------------------------------------------------------
    def _send_streams(self, now: int) -> None:
        for mid, s in self.streams.items():
            if now >= s.next_usec:
                self._send_one(mid, now)
                s.next_usec = now + s.interval_usec

    def _send_texts(self) -> None:
        texts = self.ap.status_texts
        while texts:
            sev, text = texts.popleft()
            self._send(self.mav.statustext_encode(sev, text.encode()[:50]))

    def _send_one(self, mid: int, now: int | None = None) -> MavResult:
        ap = self.ap
        now = ap.now_usec if now is None else now
        boot_ms = int(now // 1000) & 0xFFFFFFFF
        est = ap.estimate
        if mid == mav.MAVLINK_MSG_ID_HEARTBEAT:
            base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
            if ap.armed:
                base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
            if ap.main_mode in (MainMode.OFFBOARD, MainMode.AUTO):
                base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_AUTO_ENABLED
            state = mav.MAV_STATE_CRITICAL if ap.failsafe else (mav.MAV_STATE_ACTIVE if ap.armed else mav.MAV_STATE_STANDBY)
            self._send(self.mav.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base, ap.custom_mode(), state))
            return MavResult.ACCEPTED
        if mid == PROTOCOL_VERSION_ID:
            self._send_protocol_version()
            return MavResult.ACCEPTED
        if mid == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (
                mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            )
            self._send(self.mav.autopilot_version_encode(
                caps, _PX4_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1000 + ap.sysid))
            return MavResult.ACCEPTED
        bat = ap.battery
        if mid == mav.MAVLINK_MSG_ID_BATTERY_STATUS:
            if bat is None:
                return MavResult.TEMPORARILY_REJECTED
            cell_mv = min(65534, int(round(bat.voltage_v / bat.cells * 1000)))
            volts = [cell_mv] * min(bat.cells, 10) + [65535] * (10 - min(bat.cells, 10))
            self._send(self.mav.battery_status_encode(
                0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 32767, volts,
                int(round(bat.current_a * 100)), -1, -1, int(round(bat.remaining * 100))))
            return MavResult.ACCEPTED
        if mid == mav.MAVLINK_MSG_ID_SYS_STATUS:
            sensors = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                       | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                       | mav.MAV_SYS_STATUS_SENSOR_BATTERY)
            v_mv = int(round(bat.voltage_v * 1000)) if bat else 65535
            i_ca = int(round(bat.current_a * 100)) if bat else -1
            rem = int(round(bat.remaining * 100)) if bat else -1
            # PX4 sets the pre-arm bit in enabled/health (not present) when arming checks pass
            pre = mav.MAV_SYS_STATUS_PREARM_CHECK if ap.prearm_ok() else 0
            self._send(self.mav.sys_status_encode(sensors, sensors | pre, sensors | pre, 200, v_mv, i_ca, rem,
                                                  0, self.stats.dropped & 0xFFFF, 0, 0, 0, 0))
            return MavResult.ACCEPTED
        if mid == mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            self._send(self.mav.extended_sys_state_encode(mav.MAV_VTOL_STATE_UNDEFINED, ap.landed_state))
            return MavResult.ACCEPTED
        if est is None:
            return MavResult.TEMPORARILY_REJECTED
        q_ned = quat_enu_flu_to_ned_frd(est.quat)
        w_frd = flu_to_frd(est.omega_rad_s)
        if mid == mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            self._send(self.mav.attitude_quaternion_encode(boot_ms, *q_ned.tolist(), *w_frd.tolist()))
        elif mid == mav.MAVLINK_MSG_ID_ATTITUDE:
            r, p, y = quat_to_euler_zyx(q_ned)
            self._send(self.mav.attitude_encode(boot_ms, r, p, y, *w_frd.tolist()))
        elif mid == mav.MAVLINK_MSG_ID_HIGHRES_IMU:
            a, g, mg = flu_to_frd(est.acc_m_s2), flu_to_frd(est.gyro_rad_s), flu_to_frd(est.mag_gauss)
            self._send(self.mav.highres_imu_encode(
                now, *a.tolist(), *g.tolist(), *mg.tolist(), est.pressure_hpa, 0.0, est.pressure_alt_m,
                est.temperature_c, 0x1FFF))
        elif mid in (mav.MAVLINK_MSG_ID_ODOMETRY, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            p_ned = enu_to_ned(est.position_m)
            v_ned = enu_to_ned(est.velocity_m_s)
            if mid == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                self._send(self.mav.local_position_ned_encode(boot_ms, *p_ned.tolist(), *v_ned.tolist()))
            else:
                v_frd = quat_to_rot(q_ned).T @ v_ned  # ODOMETRY velocity in the child frame (BODY_FRD)
                cov = [0.0] * 21
                self._send(self.mav.odometry_encode(
                    now, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD, *p_ned.tolist(), q_ned.tolist(),
                    *v_frd.tolist(), *w_frd.tolist(), cov, cov, 0, mav.MAV_ESTIMATOR_TYPE_VISION, 100))
        elif mid in (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mav.MAVLINK_MSG_ID_GPS_RAW_INT,
                     mav.MAVLINK_MSG_ID_HOME_POSITION):
            self._send_geo(mid, boot_ms, est, q_ned)
        elif mid == mav.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            q_t = quat_enu_flu_to_ned_frd(ap.attitude_target)
            r_t = flu_to_frd(ap.rate_target)
            self._send(self.mav.attitude_target_encode(boot_ms, 0, q_t.tolist(), *r_t.tolist(), ap.thrust_u))
        else:
            return MavResult.UNSUPPORTED
        return MavResult.ACCEPTED

    def _send_geo(self, mid: int, boot_ms: int, est, q_ned: Array) -> None:
        """GLOBAL_POSITION_INT / GPS_RAW_INT / HOME_POSITION from the local estimate about PX4's
        default home (the local origin); altitudes AMSL [mm], relative to home for relative_alt."""
        ap = self.ap
        p_ned = enu_to_ned(est.position_m)
        v_ned = enu_to_ned(est.velocity_m_s)
        home = ap.home_m if ap.home_m is not None else np.zeros(3)
        h_ned = enu_to_ned(home)
        if mid == mav.MAVLINK_MSG_ID_HOME_POSITION:
            lat, lon = reproject(h_ned[0], h_ned[1])
            q = [1.0, 0.0, 0.0, 0.0]
            self._send(self.mav.home_position_encode(
                int(round(lat * 1e7)), int(round(lon * 1e7)), int(round((HOME_ALT_M - h_ned[2]) * 1000)),
                *h_ned.tolist(), q, 0.0, 0.0, 0.0, int(est.time_usec)))
            return
        lat, lon = reproject(p_ned[0], p_ned[1])
        alt_mm = int(round((HOME_ALT_M - p_ned[2]) * 1000))
        if mid == mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            yaw = math.degrees(math.atan2(2 * (q_ned[0] * q_ned[3] + q_ned[1] * q_ned[2]),
                                          1 - 2 * (q_ned[2] ** 2 + q_ned[3] ** 2))) % 360.0
            vx, vy, vz = (int(round(c * 100)) for c in v_ned)
            self._send(self.mav.global_position_int_encode(
                boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), alt_mm,
                int(round((h_ned[2] - p_ned[2]) * 1000)), vx, vy, vz, int(round(yaw * 100)) % 36000))
        else:
            vel = int(round(math.hypot(v_ned[0], v_ned[1]) * 100))
            cog = int(round(math.degrees(math.atan2(v_ned[1], v_ned[0])) % 360.0 * 100)) % 36000
            self._send(self.mav.gps_raw_int_encode(
                int(est.time_usec), mav.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)), int(round(lon * 1e7)), alt_mm,
                50, 80, vel, cog, 12))
