"""A small PX4-like MAVLink peer for tests (real UDP on 127.0.0.1, real protocol).

Behaves like PX4's onboard link as far as the agent can tell: binds a local
port and sends to the companion's port (``mavlink start -u L -o R``), sysid
S / component 1, MAVLink 2. It sends HEARTBEATs (PX4 autopilot, quadrotor,
custom modes, armed flag), answers COMMAND_LONG with COMMAND_ACK
(ARM_DISARM, DO_SET_MODE — OFFBOARD only while setpoints stream, like PX4 —,
NAV_LAND, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE), PARAM_REQUEST_READ with PARAM_VALUE (INT32
byte-wise, like PX4), streams ATTITUDE_QUATERNION (echoing the last attitude
setpoint: ideal tracking), HIGHRES_IMU, ODOMETRY (LOCAL_NED / BODY_FRD),
BATTERY_STATUS, SYS_STATUS, EXTENDED_SYS_STATE, and leaves OFFBOARD for
AUTO.LAND when setpoints stop for ``offboard_loss_s``.

MAVLink 2 signing as PX4 does it (``signing_key``): everything it sends is
signed, anything unsigned or badly signed it receives is ignored (counted
in ``rx.rejected``); with no key yet, a SETUP_SIGNING message provisions one
(PX4 >= 1.18 on any link, older PX4 on USB only).

It runs in its own thread on the wall clock; ``pause()`` freezes it (link
loss), ``send_raw()`` injects arbitrary bytes.
"""

from __future__ import annotations

import math
import os
import socket
import struct
import threading
import time
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav  # noqa: E402
from tests.ports import free_udp_port  # noqa: F401 - re-exported for the link tests

ARMED = mav.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED




class _Sink:
    def __init__(self, peer: "Px4Peer") -> None:
        self.peer = peer

    def write(self, buf: bytes) -> None:
        if self.peer.record_raw:
            self.peer.sent_raw.append(bytes(buf))
        try:
            self.peer.sock.sendto(bytes(buf), self.peer.remote)
        except OSError:
            pass


@dataclass
class Received:
    heartbeats: list[tuple[int, int, int, int]] = field(default_factory=list)  # (sys, comp, type, autopilot)
    setpoints: list[tuple[float, int, tuple, float, int]] = field(default_factory=list)  # (t, mask, q, thrust, target)
    commands: list[tuple[int, tuple]] = field(default_factory=list)
    param_reads: list[str] = field(default_factory=list)
    rejected: int = 0                      # frames refused (unsigned / bad signature while signing)
    signed_ok: int = 0                     # frames whose signature was verified
    datagrams: list[bytes] = field(default_factory=list)  # raw datagrams received (record_raw)


class Px4Peer:
    def __init__(
        self,
        remote_port: int,
        sysid: int = 1,
        local_port: int | None = None,
        *,
        params: dict[str, int | float] | None = None,
        battery_v: float = 16.0,
        velocity_frd: tuple[float, float, float] = (0.0, 0.0, 0.0),
        heartbeat_hz: float = 5.0,
        offboard_loss_s: float = 0.5,
        refuse_arm: bool = False,
        answer_commands: bool = True,
        signing_key: bytes | None = None,
        record_raw: bool = False,
    ) -> None:
        self.sysid = sysid
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", local_port or 0))
        self.sock.settimeout(0.002)
        self.local_port = self.sock.getsockname()[1]
        self.remote = ("127.0.0.1", remote_port)
        self.mav = mav.MAVLink(_Sink(self), srcSystem=sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.record_raw = record_raw
        self.sent_raw: list[bytes] = []    # what this peer sent (record_raw), for replays
        if signing_key is not None:
            self.set_signing_key(signing_key)
        self.params: dict[str, int | float] = {"MC_BAT_SCALE_EN": 0, "MPC_THR_HOVER": 0.5}
        self.params.update(params or {})
        self.battery_v = battery_v
        self.velocity_frd = velocity_frd
        self.heartbeat_hz = heartbeat_hz
        self.offboard_loss_s = offboard_loss_s
        self.refuse_arm = refuse_arm
        self.answer_commands = answer_commands
        #: after acking a mode change, one heartbeat with the previous mode (as real PX4 may send)
        self.stale_heartbeat_after_mode_ack = False
        self._stale_heartbeat: tuple[float, tuple[int, int]] | None = None
        self.armed = False
        self.main_mode, self.sub_mode = 3, 0  # POSCTL
        self.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
        self.q_ned = (1.0, 0.0, 0.0, 0.0)
        self.thrust = 0.0
        self.rx = Received()
        self.rates_hz: dict[int, float] = {
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
            mav.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
            mav.MAVLINK_MSG_ID_ODOMETRY: 30.0,
            mav.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,  # PX4's onboard default
            mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        }
        self._next: dict[int, float] = {}
        self._t_hb = 0.0
        self.heartbeats_sent = 0
        self._t_sp = -math.inf
        self._t0 = time.monotonic()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"px4peer-{sysid}", daemon=True)

    # -- control -------------------------------------------------------------
    def start(self) -> "Px4Peer":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.sock.close()

    def __enter__(self) -> "Px4Peer":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def pause(self, paused: bool = True) -> None:
        """Freeze the peer: no sending, no receiving (a lost link)."""
        if paused:
            self._paused.set()
        else:
            self._paused.clear()

    def set_signing_key(self, key: bytes, link_id: int = 0) -> None:
        sg = self.mav.signing
        sg.secret_key, sg.link_id, sg.sign_outgoing = bytes(key), link_id, True
        sg.timestamp = int((time.time() - 1420070400) * 100_000)
        sg.allow_unsigned_callback = None

    @property
    def signing_key(self) -> bytes | None:
        return self.mav.signing.secret_key

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.remote)

    def send_as(self, sysid: int, compid: int, msg) -> None:
        """Send ``msg`` with another source system/component."""
        other = mav.MAVLink(_Sink(self), srcSystem=sysid, srcComponent=compid)
        other.send(msg)

    @property
    def mode_name(self) -> str:
        return {3: "POSCTL", 6: "OFFBOARD", 4: "AUTO"}.get(self.main_mode, str(self.main_mode))

    # -- loop ----------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            if self._paused.is_set():
                time.sleep(0.005)
                self._drain()
                continue
            try:
                data, _ = self.sock.recvfrom(65535)
            except (TimeoutError, BlockingIOError):
                data = b""
            except OSError:
                if self._stop.is_set():
                    return
                data = b""
            now = time.monotonic()
            with self._lock:
                if data:
                    if self.record_raw:
                        self.rx.datagrams.append(data)
                    for m in self.mav.parse_buffer(data) or []:
                        self._handle(m, now)
                self._periodic(now)

    def _drain(self) -> None:
        try:
            while True:
                self.sock.recvfrom(65535)
        except (TimeoutError, BlockingIOError, OSError):
            return

    def _heartbeat(self, now: float) -> None:
        self._t_hb = now
        self.heartbeats_sent += 1
        base = CUSTOM | (ARMED if self.armed else 0)
        custom = (self.main_mode << 16) | (self.sub_mode << 24)
        self.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base, custom, mav.MAV_STATE_ACTIVE)

    def _periodic(self, now: float) -> None:
        if self._stale_heartbeat is not None and now >= self._stale_heartbeat[0]:
            after, (self.main_mode, self.sub_mode) = (self.main_mode, self.sub_mode), self._stale_heartbeat[1]
            self._heartbeat(now)
            self.main_mode, self.sub_mode = after
            self._stale_heartbeat = None
        if now - self._t_hb >= 1.0 / self.heartbeat_hz:
            self._heartbeat(now)
        if self.main_mode == 6 and now - self._t_sp > self.offboard_loss_s:
            self.main_mode, self.sub_mode = 4, 6  # failsafe: AUTO.LAND
        for mid, hz in self.rates_hz.items():
            if now >= self._next.get(mid, 0.0):
                self._next[mid] = now + 1.0 / hz
                self._send_stream(mid, now)

    def _send_stream(self, mid: int, now: float) -> None:
        tb = int((now - self._t0) * 1000)
        if mid == mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            self.mav.attitude_quaternion_send(tb, *self.q_ned, 0.0, 0.0, 0.0)
        elif mid == mav.MAVLINK_MSG_ID_HIGHRES_IMU:
            self.mav.highres_imu_send(tb * 1000, 0.0, 0.0, -9.81, 0.01, -0.02, 0.03, 0, 0, 0, 1013, 0, 0, 20, 0x3F)
        elif mid == mav.MAVLINK_MSG_ID_ODOMETRY:
            nan = float("nan")
            self.mav.odometry_send(
                tb * 1000, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD, 1.0, 2.0, -3.0, list(self.q_ned),
                *self.velocity_frd, 0.0, 0.0, 0.0, [nan] * 21, [nan] * 21,
            )
        elif mid == mav.MAVLINK_MSG_ID_BATTERY_STATUS:
            mv = int(self.battery_v * 1000)
            cells = [min(mv, 65534)] + [65535] * 9
            self.mav.battery_status_send(0, 0, 0, 2500, cells, 1000, -1, -1, 80)
        elif mid == mav.MAVLINK_MSG_ID_SYS_STATUS:
            self.mav.sys_status_send(0, 0, 0, 100, int(self.battery_v * 1000), 1000, 80, 0, 0, 0, 0, 0, 0)
        elif mid == mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            self.mav.extended_sys_state_send(0, self.landed_state)

    def _handle(self, m, now: float) -> None:
        t = m.get_type()
        if t == "BAD_DATA":
            if "signature" in str(getattr(m, "reason", "")):
                self.rx.rejected += 1
            return
        if self.mav.signing.secret_key is not None:
            self.rx.signed_ok += 1
        if t == "SETUP_SIGNING":
            if self.mav.signing.secret_key is None and not self.armed:  # provisioning (PX4 >= 1.18)
                self.set_signing_key(bytes(m.secret_key))
            return
        if getattr(m, "target_system", 0) not in (0, self.sysid):
            return
        if t == "HEARTBEAT":
            self.rx.heartbeats.append((m.get_srcSystem(), m.get_srcComponent(), m.type, m.autopilot))
        elif t == "SET_ATTITUDE_TARGET":
            self.rx.setpoints.append((now, int(m.type_mask), tuple(m.q), float(m.thrust), int(m.target_system)))
            self._t_sp = now
            if not m.type_mask & 128:
                self.q_ned = tuple(m.q)
            self.thrust = float(m.thrust)
            if self.armed and self.thrust > 0.3:
                self.landed_state = mav.MAV_LANDED_STATE_IN_AIR
        elif t == "COMMAND_LONG":
            self.rx.commands.append((int(m.command), (m.param1, m.param2, m.param3)))
            if self.answer_commands:
                before = (self.main_mode, self.sub_mode)
                res = self._command(m, now)
                self.mav.command_ack_send(m.command, res, 0, 0, m.get_srcSystem(), m.get_srcComponent())
                if self.stale_heartbeat_after_mode_ack and (self.main_mode, self.sub_mode) != before:
                    # real PX4 acks a mode change before it publishes the new vehicle_status: a
                    # heartbeat 21 ms after the ack still said the old mode
                    self._stale_heartbeat = (now + 0.021, before)
        elif t == "PARAM_REQUEST_READ":
            name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id.decode().rstrip("\x00")
            self.rx.param_reads.append(name)
            if name in self.params:
                v = self.params[name]
                if isinstance(v, int):
                    fv, typ = struct.unpack("<f", struct.pack("<i", v))[0], mav.MAV_PARAM_TYPE_INT32
                else:
                    fv, typ = float(v), mav.MAV_PARAM_TYPE_REAL32
                idx = list(self.params).index(name)
                self.mav.param_value_send(name.encode(), fv, typ, len(self.params), idx)

    def _command(self, m, now: float) -> int:
        c = int(m.command)
        if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if m.param1 > 0.5:
                if self.refuse_arm:
                    return mav.MAV_RESULT_DENIED
                self.armed = True
            else:
                if self.landed_state == mav.MAV_LANDED_STATE_IN_AIR and int(m.param2) != 21196:
                    return mav.MAV_RESULT_DENIED
                self.armed = False
                self.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
            return mav.MAV_RESULT_ACCEPTED
        if c == mav.MAV_CMD_DO_SET_MODE:
            main = int(m.param2)
            if main == 6 and now - self._t_sp > 0.5:
                return mav.MAV_RESULT_DENIED  # PX4: no offboard signal
            self.main_mode, self.sub_mode = main, int(m.param3)
            return mav.MAV_RESULT_ACCEPTED
        if c == mav.MAV_CMD_NAV_LAND:
            self.main_mode, self.sub_mode = 4, 6
            return mav.MAV_RESULT_ACCEPTED
        if c == mav.MAV_CMD_REQUEST_MESSAGE:  # PX4: the message once, now (HEARTBEAT included)
            mid = int(m.param1)
            if mid == mav.MAVLINK_MSG_ID_HEARTBEAT:
                self._heartbeat(now)
                return mav.MAV_RESULT_ACCEPTED
            if mid not in self.rates_hz:
                return mav.MAV_RESULT_DENIED
            self._send_stream(mid, now)
            return mav.MAV_RESULT_ACCEPTED
        if c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, us = int(m.param1), float(m.param2)
            if us > 0:
                self.rates_hz[mid] = 1e6 / us
            elif us < 0:
                self.rates_hz.pop(mid, None)
            return mav.MAV_RESULT_ACCEPTED
        return mav.MAV_RESULT_UNSUPPORTED
