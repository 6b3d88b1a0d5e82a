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
LOCAL_POSITION_NED, BATTERY_STATUS, SYS_STATUS, EXTENDED_SYS_STATE,
ATTITUDE_TARGET, STATUSTEXT; COMMAND_LONG / COMMAND_INT with COMMAND_ACK
(ARM_DISARM, DO_SET_MODE, NAV_LAND, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE,
REQUEST_AUTOPILOT_CAPABILITIES); PARAM_REQUEST_READ / _LIST / PARAM_SET →
PARAM_VALUE (integers byte-wise, as PX4); SET_ATTITUDE_TARGET. Stream rates
and timeouts run on the simulator clock, so lockstep runs are reproducible.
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
}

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
    dropped: int = 0  #: undecodable, wrong target or unsupported messages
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

    # -- incoming --------------------------------------------------------------
    def _handle(self, m) -> None:
        t = m.get_type()
        self.stats.received += 1
        self.stats.by_type[t] = self.stats.by_type.get(t, 0) + 1
        if t == "BAD_DATA":
            self.stats.dropped += 1
            return
        target = getattr(m, "target_system", None)
        if target is not None and target not in (0, self.ap.sysid):
            return  # for another vehicle on a shared link
        try:
            if t == "SET_ATTITUDE_TARGET":
                self._on_attitude_target(m)
            elif t in ("COMMAND_LONG", "COMMAND_INT"):
                self._on_command(m)
            elif t == "PARAM_REQUEST_READ":
                self._on_param_read(m)
            elif t == "PARAM_REQUEST_LIST":
                for k in range(len(self.ap.params)):
                    self._param_value(k)
            elif t == "PARAM_SET":
                self._on_param_set(m)
            elif t == "HEARTBEAT":
                pass
            else:
                self.stats.dropped += 1
        except (ValueError, ArithmeticError, TypeError) as exc:  # a bad message is dropped and counted
            log.debug("autopilot %d: dropped %s: %s", self.ap.index, t, exc)
            self.stats.dropped += 1

    def _on_attitude_target(self, m) -> None:
        mask = int(m.type_mask)
        q = np.asarray(m.q, float)
        rates = np.array([m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate], float)
        ignore_att = bool(mask & 128)
        ignore_thr = bool(mask & 64)
        if not ignore_att and (not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-2):
            raise ValueError(f"bad quaternion {q.tolist()}")
        thrust = float(m.thrust)
        if ignore_thr:
            thrust = self.ap.setpoint.thrust if self.ap.setpoint is not None else 0.0
        if not math.isfinite(thrust):
            raise ValueError(f"bad thrust {thrust}")
        quat = None if ignore_att else quat_ned_frd_to_enu_flu(q / np.linalg.norm(q))
        body_rates = None if (mask & 7) == 7 else frd_to_flu(np.nan_to_num(rates))
        if quat is None and body_rates is None:
            raise ValueError("SET_ATTITUDE_TARGET ignores both attitude and rates")
        self.ap.offboard_attitude(quat, thrust, body_rates)
        self.stats.setpoints += 1

    def _ack(self, m, command: int, result: int) -> None:
        self._send(self.mav.command_ack_encode(command, int(result), 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def _on_command(self, m) -> None:
        c = int(m.command)
        ap = self.ap
        if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            force = math.isfinite(m.param2) and int(round(m.param2)) == _FORCE_MAGIC
            res = ap.arm(force) if m.param1 > 0.5 else ap.disarm(force)
        elif c == mav.MAV_CMD_DO_SET_MODE:
            if not (math.isfinite(m.param1) and math.isfinite(m.param2)):
                res = MavResult.DENIED
            elif not int(m.param1) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                res = MavResult.UNSUPPORTED
            else:
                res = ap.set_mode(int(m.param2), int(m.param3) if math.isfinite(m.param3) else 0)
        elif c == mav.MAV_CMD_NAV_LAND:
            ap.land()
            res = MavResult.ACCEPTED
        elif c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            res = self._set_interval(int(m.param1), float(m.param2))
        elif c == mav.MAV_CMD_REQUEST_MESSAGE:
            res = self._send_one(int(m.param1))
        elif c == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            res = self._send_one(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        else:
            res = MavResult.UNSUPPORTED
        self._ack(m, c, res)

    def _set_interval(self, msg_id: int, interval_us: float) -> MavResult:
        if msg_id not in self.streams and msg_id not in DEFAULT_STREAMS_HZ:
            return MavResult.UNSUPPORTED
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
        else:
            self.stats.dropped += 1  # PX4 stays silent on unknown names

    def _on_param_set(self, m) -> None:
        name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id.decode().rstrip("\x00")
        if name not in self.ap.params:
            self.stats.dropped += 1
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
            self._send(self.mav.sys_status_encode(sensors, sensors, sensors, 200, v_mv, i_ca, rem,
                                                  0, self.stats.dropped & 0xFFFF, 0, 0, 0, 0))
            return MavResult.ACCEPTED
        if mid == mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            if not ap.armed:
                ls = mav.MAV_LANDED_STATE_ON_GROUND
            elif ap.main_mode == MainMode.AUTO and ap.sub_mode == SubMode.LAND:
                ls = mav.MAV_LANDED_STATE_LANDING
            else:
                ls = mav.MAV_LANDED_STATE_ON_GROUND if ap.landed else mav.MAV_LANDED_STATE_IN_AIR
            self._send(self.mav.extended_sys_state_encode(0, ls))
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
        elif mid == mav.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            q_t = quat_enu_flu_to_ned_frd(ap.attitude_target)
            r_t = flu_to_frd(ap.rate_target)
            self._send(self.mav.attitude_target_encode(boot_ms, 0, q_t.tolist(), *r_t.tolist(), ap.thrust_u))
        else:
            return MavResult.UNSUPPORTED
        return MavResult.ACCEPTED
