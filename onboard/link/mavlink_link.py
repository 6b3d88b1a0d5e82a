"""MAVLink offboard link to PX4 (pymavlink), driven by the agent's loop.

No thread and no clock of its own: the agent calls :meth:`MavLink.poll`
with ``now`` (monotonic or simulator seconds) once per tick; everything —
heartbeats, telemetry parsing, command retries and acknowledgements,
link-loss detection — happens there and never blocks. This keeps lockstep
simulation deterministic.

What it does (issue 6):
- heartbeats as MAV_TYPE_ONBOARD_CONTROLLER with the vehicle's sysid
  (component MAV_COMP_ID_ONBOARD_COMPUTER); detects the autopilot (first
  HEARTBEAT from sysid/compid 1) and its loss (nothing valid for
  ``timeout_s``);
- MAV_CMD_SET_MESSAGE_INTERVAL for ATTITUDE_QUATERNION, HIGHRES_IMU,
  ODOMETRY, LOCAL_POSITION_NED, BATTERY_STATUS, SYS_STATUS,
  EXTENDED_SYS_STATE once the autopilot is detected (PX4 streams battery at
  only 0.5 Hz on the onboard link by default);
- SET_ATTITUDE_TARGET: attitude FLU-in-ENU converted to FRD-in-NED by
  :mod:`onboard.link.frames`, body rates ignored (type_mask 7), thrust 0..1;
- arm/disarm (MAV_CMD_COMPONENT_ARM_DISARM) and OFFBOARD
  (MAV_CMD_DO_SET_MODE, custom main mode 6) with COMMAND_ACK; OFFBOARD is
  refused locally until the setpoint stream has run ``offboard_prestream_s``;
- reads MC_BAT_SCALE_EN and warns when PX4 compensates battery voltage
  itself (the agent's u_f would compensate twice, App. C);
- drops and counts garbage bytes, messages from another sysid, another
  component, or addressed to another target;
- talks to one autopilot endpoint only (issue 17): a bound UDP link pins the
  configured ``autopilot_address`` or the source of the first valid autopilot
  HEARTBEAT; datagrams from anywhere else are dropped (``foreign_source``);
- MAVLink 2 signing with the key file ``signing_key`` (onboard.link.signing):
  everything sent is signed, anything read unsigned, badly signed or replayed
  is dropped (``bad_signature``);
- every field read from the autopilot is checked (finite, physically
  plausible, a known enum value; only the parameters it asked for): a
  rejected message is dropped and counted (``invalid``, by type in
  ``invalid_by_type``), never raised, never stored.

The :class:`~onboard.runtime.types.VehicleState` it fills (the agent's own
type) is in the thesis' z-up frames only (world ENU, body FLU): nothing above
this module sees NED. It is the agent's
:class:`~onboard.runtime.ports.AutopilotPort` on a real autopilot.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from collections import Counter
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mav  # noqa: E402

from onboard.link import frames  # noqa: E402
from onboard.link.px4 import MAIN_MODE_OFFBOARD, decode_custom_mode, param_int_from_float  # noqa: E402
from onboard.link.signing import load_key, timestamp_now  # noqa: E402
from onboard.link.transport import Transport, open_transport  # noqa: E402
from onboard.link.config import STREAM_NAMES, LinkConfig  # noqa: E402
from onboard.model.rotations import rotate_f, rotate_inv_f  # noqa: E402
from onboard.runtime.types import VehicleState  # noqa: E402

__all__ = ["LinkConfig", "PendingCommand", "MavLink", "STREAM_IDS", "FORCE_MAGIC"]

log = logging.getLogger(__name__)

#: Messages whose rate the link requests, by name (LinkConfig.streams_hz).
STREAM_IDS: dict[str, int] = {
    "ATTITUDE_QUATERNION": mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "HIGHRES_IMU": mav.MAVLINK_MSG_ID_HIGHRES_IMU,
    "ODOMETRY": mav.MAVLINK_MSG_ID_ODOMETRY,
    "LOCAL_POSITION_NED": mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "BATTERY_STATUS": mav.MAVLINK_MSG_ID_BATTERY_STATUS,
    "SYS_STATUS": mav.MAVLINK_MSG_ID_SYS_STATUS,
    "EXTENDED_SYS_STATE": mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
}
assert set(STREAM_IDS) == set(STREAM_NAMES)
FORCE_MAGIC = 21196  # PX4: param2 of ARM_DISARM forcing (flight termination on disarm)
_TYPE_MASK_IGNORE_RATES = (
    mav.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mav.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mav.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
#: a gap this long between setpoints means the stream stopped (PX4 needs > 2 Hz)
_STREAM_GAP_S = 0.5
_NOT_AUTOPILOT = (mav.MAV_TYPE_GCS, mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_TYPE_GIMBAL, mav.MAV_TYPE_CAMERA)

# Plausibility of what the autopilot reports (beyond any quadrotor that carries an FPR):
_MAX_RATE_RPS = 50.0              # body rates; a 2000 deg/s gyro saturates at 35 rad/s
_MAX_ACCEL_MPS2 = 20 * 9.80665    # a 16 g accelerometer saturates at 157 m/s^2
_MAX_SPEED_MPS = 60.0
_MAX_POSITION_M = 1e5             # EKF local frame
_MAX_PACK_V = 60.0                # a 14S LiPo is 58.8 V full (the FPR's are 3-cell, 12.6 V: thesis Appendix B)
_LANDED_STATES = frozenset(mav.enums["MAV_LANDED_STATE"]) - {mav.MAV_LANDED_STATE_ENUM_END}
_RESULTS = frozenset(mav.enums["MAV_RESULT"]) - {mav.MAV_RESULT_ENUM_END}
_INT_PARAMS = (mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_UINT32, mav.MAV_PARAM_TYPE_INT8,
               mav.MAV_PARAM_TYPE_UINT8, mav.MAV_PARAM_TYPE_INT16, mav.MAV_PARAM_TYPE_UINT16)
#: value ranges of the parameters the agent reads (others: finite only)
PARAM_RANGES: dict[str, tuple[float, float]] = {
    "MC_BAT_SCALE_EN": (0, 1),
    "MPC_LAND_SPEED": (0.0, 10.0),
    "COM_OF_LOSS_T": (0.0, 60.0),
    "MPC_THR_HOVER": (0.0, 1.0),
    "MPC_XY_P": (0.0, 2.0),
    "MPC_XY_VEL_P_ACC": (0.0, 15.0),
}


def _finite_within(name: str, values: tuple[float, ...], limit: float) -> None:
    """Raise ValueError unless every value is finite and |value| <= limit."""
    for v in values:
        if not (math.isfinite(v) and -limit <= v <= limit):
            raise ValueError(f"{name} {values} not finite within +-{limit:g}")


def _norm_within(name: str, values: tuple[float, ...], limit: float) -> None:
    if not all(math.isfinite(v) for v in values) or math.sqrt(sum(v * v for v in values)) > limit:
        raise ValueError(f"{name} {values} not finite with norm <= {limit:g}")


@dataclass
class PendingCommand:
    """A COMMAND_LONG waiting for its COMMAND_ACK (retried by :meth:`MavLink.poll`)."""

    command: int
    params: tuple[float, ...]
    name: str
    t_sent: float
    attempts: int = 1
    result: int | None = None            # MAV_RESULT once acknowledged
    failed: str = ""                     # "timeout", "link lost", local refusal

    @property
    def done(self) -> bool:
        return self.result is not None or bool(self.failed)

    @property
    def accepted(self) -> bool:
        return self.result == mav.MAV_RESULT_ACCEPTED

    def describe(self) -> str:
        if self.failed:
            return f"{self.name}: {self.failed}"
        if self.result is None:
            return f"{self.name}: waiting"
        return f"{self.name}: {mav.enums['MAV_RESULT'][self.result].name if self.result in mav.enums['MAV_RESULT'] else self.result}"


class _Sink:
    def __init__(self) -> None:
        self.transport: Transport | None = None

    def write(self, buf: bytes) -> None:
        if self.transport is not None:
            self.transport.write(bytes(buf))


class MavLink:
    """One agent's MAVLink link to its PX4. Call :meth:`poll` every tick."""

    def __init__(self, cfg: LinkConfig, transport: Transport | None = None) -> None:
        self.cfg = cfg
        self._sink = _Sink()
        key = load_key(cfg.signing_key) if cfg.signing_key is not None else None  # before opening anything
        self.transport: Transport = (transport if transport is not None
                                     else open_transport(cfg.url, cfg.autopilot_address))
        self._sink.transport = self.transport
        self._framed = bool(getattr(self.transport, "datagrams", False))
        self.mav = mav.MAVLink(self._sink, srcSystem=cfg.sysid, srcComponent=cfg.compid)
        self.mav.robust_parsing = True
        self.signed = key is not None
        if key is not None:
            sg = self.mav.signing
            sg.secret_key = key
            sg.link_id = cfg.signing_link_id
            sg.timestamp = timestamp_now()     # then the max of what PX4 signs with
            sg.sign_outgoing = True
            sg.allow_unsigned_callback = None  # nothing unsigned is accepted
        self.state = VehicleState()
        self.drops: Counter[str] = Counter()
        self.invalid_by_type: Counter[str] = Counter()
        self._foreign_seen = 0
        self._hb_ok = False
        # the autopilot's UDP endpoint (bound link without autopilot_address): "open" until the
        # first valid autopilot HEARTBEAT, "provisional" for autopilot_pin_s (another source
        # claiming the autopilot then: "ambiguous", nobody is talked to), then "locked"
        t = self.transport
        self._pin_mode: str | None = "open" if hasattr(t, "lock") and not getattr(t, "locked", True) else None
        self._pin_src: tuple[str, int] = ("", 0)
        self._pin_t = -math.inf
        self._amb_t0 = -math.inf
        self._amb_alert = -math.inf
        self._amb_seen: dict[tuple[str, int], float] = {}
        self._scout = mav.MAVLink(None, srcSystem=cfg.sysid, srcComponent=cfg.compid)
        self._scout.robust_parsing = True
        if key is not None:
            self._scout.signing.secret_key, self._scout.signing.timestamp = key, timestamp_now()
        self.rx_count = 0
        self.tx_setpoints = 0
        self._t0: float | None = None
        self._t_hb = -math.inf
        self._t_hello = -math.inf
        self._pending: dict[int, PendingCommand] = {}
        self._intervals_todo: dict[int, float] = {}
        self._params_todo: dict[str, tuple[float, int]] = {}
        self._stream_start: float | None = None
        self._t_last_sp = -math.inf
        self._warned_bat_scale = False
        self.events: list[str] = []      # human-readable link events since last take_events()

    # -- lifecycle -----------------------------------------------------------
    def _reset_parser(self) -> None:
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mav.HEADER_LEN_V1 + 2
        self.mav.have_prefix_error = False

    def close(self) -> None:
        self.transport.close()

    @property
    def autopilot_endpoint(self) -> tuple[str, int] | None:
        """The UDP endpoint read from and sent to once it is locked (None: not yet,
        or not UDP: a serial link has one peer by construction)."""
        t = self.transport
        return t.remote if getattr(t, "locked", False) else None  # type: ignore[attr-defined]

    @property
    def autopilot_ambiguous(self) -> bool:
        """Several UDP sources claim to be the autopilot: the link talks to none."""
        return self._pin_mode == "ambiguous"

    def take_events(self) -> list[str]:
        ev, self.events = self.events, []
        return ev

    # -- the tick ------------------------------------------------------------
    def poll(self, now: float) -> VehicleState:
        """Read and handle everything received, then do what is due at ``now``."""
        if self._t0 is None:
            self._t0 = now
        t = self.transport
        chunks = t.read()
        sources = getattr(t, "sources", None)
        for k, chunk in enumerate(chunks):
            src = sources[k] if sources is not None and k < len(sources) else None
            mode = self._pin_mode
            if mode is None or mode == "locked" or src is None:
                self._take(chunk, now)
            elif mode == "open":
                self._hb_ok = False
                self._take(chunk, now)
                if self._hb_ok:  # the first valid autopilot HEARTBEAT: its source, provisionally
                    t.pin(src)  # type: ignore[attr-defined]
                    self._pin_mode, self._pin_src, self._pin_t = "provisional", src, now
            elif mode == "provisional":
                if src == self._pin_src:
                    self._take(chunk, now)
                elif self._scout_heartbeat(chunk):
                    self._conflict(now, src)
                else:
                    self.drops["foreign_source"] += 1
            else:  # ambiguous: nobody is talked to until one source alone claims the autopilot
                self.drops["foreign_source"] += 1
                if self._scout_heartbeat(chunk):
                    self._amb_seen[src] = now
        self._pin_timers(now)
        foreign = getattr(t, "foreign", 0)
        if foreign != self._foreign_seen:
            self.drops["foreign_source"] += foreign - self._foreign_seen
            self._foreign_seen = foreign
        st = self.state
        was_alive = st.alive
        # alive only once the autopilot's endpoint is certain (locked, configured, udpout, serial)
        st.alive = st.detected and (now - st.t_rx) <= self.cfg.timeout_s and self._pin_mode in (None, "locked")
        if was_alive and not st.alive:
            self._on_lost(now)
        if now - self._t_hb >= 1.0 / self.cfg.heartbeat_hz and self.transport.can_send:
            self._t_hb = now
            self.mav.heartbeat_send(
                mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE
            )
        if not st.detected and self.transport.can_send and now - self._t_hello >= 1.0:
            self._hello(now)
        if st.alive:
            self._service_commands(now)
            self._service_requests(now)
        if now - self._t_last_sp > _STREAM_GAP_S:
            self._stream_start = None  # the setpoint stream stopped
        return st

    def _take(self, chunk: bytes, now: float) -> None:
        """Parse and handle one chunk of the autopilot's."""
        try:
            msgs = self.mav.parse_buffer(chunk) or []
        except Exception:  # noqa: BLE001 - garbage is dropped and counted
            self.drops["garbage"] += 1
            return
        for m in msgs:
            self._handle(m, now)
        if self._framed and self.mav.buf_len() > 0:
            # a UDP datagram holds whole frames: a leftover is a truncated or
            # garbage frame and must not swallow the next datagram's bytes
            self.drops["garbage"] += 1
            self._reset_parser()

    # -- which UDP source is the autopilot (bound link, no autopilot_address) --
    def _is_autopilot_heartbeat(self, m: Any) -> bool:
        return (m.get_type() == "HEARTBEAT" and m.get_srcSystem() == self.cfg.sysid
                and m.get_srcComponent() == self.cfg.autopilot_compid
                and m.type not in _NOT_AUTOPILOT and m.autopilot != mav.MAV_AUTOPILOT_INVALID)

    def _scout_heartbeat(self, chunk: bytes) -> bool:
        """Whether a datagram of another source holds a valid autopilot HEARTBEAT
        (its own parser: the link's parser and signing streams stay untouched)."""
        sc = self._scout
        try:
            msgs = sc.parse_buffer(chunk) or []
        except Exception:  # noqa: BLE001
            msgs = []
        sc.buf, sc.buf_index, sc.expected_length = bytearray(), 0, mav.HEADER_LEN_V1 + 2
        return any(self._is_autopilot_heartbeat(m) for m in msgs)

    def _conflict(self, now: float, other: tuple[str, int]) -> None:
        """Two sources claim to be the autopilot: talk to neither."""
        a = self._pin_src
        msg = (f"two UDP sources claim to be autopilot sysid {self.cfg.sysid}: {a[0]}:{a[1]} and "
               f"{other[0]}:{other[1]}; talking to neither (set link.autopilot_address)")
        log.warning(msg)
        self.events.append(msg)
        self.transport.pin(None)  # type: ignore[attr-defined]
        fresh = VehicleState()
        for f in dataclasses.fields(VehicleState):
            setattr(self.state, f.name, getattr(fresh, f.name))
        for p in self._pending.values():
            if not p.done:
                p.failed = "autopilot ambiguous"
        self._intervals_todo.clear()
        self._params_todo.clear()
        self._stream_start = None
        self._pin_mode, self._pin_src, self._amb_t0 = "ambiguous", None, now
        self._amb_seen = {a: self._pin_t, other: now}

    def _pin_timers(self, now: float) -> None:
        window = self.cfg.autopilot_pin_s
        if self._pin_mode == "provisional" and now - self._pin_t >= window:
            self.transport.lock()  # type: ignore[attr-defined]
            self._pin_mode = "locked"
            src = self._pin_src
            self.events.append(f"autopilot endpoint {src[0]}:{src[1]}: datagrams from anywhere else are dropped")
            self._on_detected(now)  # streams and parameters are asked for now that it is certain
        elif self._pin_mode == "ambiguous" and now - self._amb_t0 >= window:
            seen = [src for src, t in self._amb_seen.items() if now - t < 2 * window]
            if len(seen) == 1:
                src = seen[0]
                self.transport.pin(src)  # type: ignore[attr-defined]
                self.transport.lock()  # type: ignore[attr-defined]
                self._pin_mode, self._pin_src = "locked", src
                self.events.append(f"autopilot endpoint {src[0]}:{src[1]} (alone for {window:g} s): "
                                   "datagrams from anywhere else are dropped")
            else:
                if len(seen) > 1 and now - self._amb_alert >= 10.0:
                    self._amb_alert = now
                    self.events.append(f"still {len(seen)} UDP sources claiming to be autopilot sysid "
                                       f"{self.cfg.sysid}; talking to none (set link.autopilot_address)")
                self._amb_t0, self._amb_seen = now, {}

    # -- incoming ------------------------------------------------------------
    def _handle(self, m: Any, now: float) -> None:
        t = m.get_type()
        if t == "BAD_DATA":
            self.drops["bad_signature" if "signature" in str(getattr(m, "reason", "")) else "garbage"] += 1
            return
        if m.get_srcSystem() != self.cfg.sysid:
            self.drops["wrong_sysid"] += 1
            return
        tgt = getattr(m, "target_system", 0)
        tcomp = getattr(m, "target_component", 0)
        if tgt not in (0, self.cfg.sysid) or tcomp not in (0, self.cfg.compid):
            self.drops["wrong_target"] += 1
            return
        if m.get_srcComponent() != self.cfg.autopilot_compid:
            self.drops["other_component"] += 1
            return
        st = self.state
        try:
            handler = getattr(self, f"_on_{t.lower()}", None)
            if t == "HEARTBEAT":
                if m.type in _NOT_AUTOPILOT or m.autopilot == mav.MAV_AUTOPILOT_INVALID:
                    self.drops["not_autopilot"] += 1
                    return
                self._on_heartbeat(m, now)
                self._hb_ok = True
            elif not st.detected:
                self.drops["before_heartbeat"] += 1
                return
            elif handler is not None:
                handler(m, now)
            else:
                self.drops["unhandled"] += 1
        except (ValueError, ArithmeticError, TypeError, KeyError, OverflowError) as exc:
            self.drops["invalid"] += 1
            self.invalid_by_type[t] += 1
            log.debug("dropped %s: %s", t, exc)
            return
        if st.detected:
            st.t_rx = now
            self.rx_count += 1

    def _on_heartbeat(self, m: Any, now: float) -> None:
        st = self.state
        certain = self._pin_mode in (None, "locked")  # else: provisional, alive once locked
        if not st.detected:
            st.detected = True
            self.events.append(f"autopilot detected (sysid {self.cfg.sysid}, autopilot {m.autopilot})")
            if certain:
                self._on_detected(now)
        elif not st.alive and certain:
            self.events.append("autopilot link back")
            self._on_detected(now)
        st.autopilot, st.vehicle_type = int(m.autopilot), int(m.type)
        st.armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        if m.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            st.main_mode, st.sub_mode, st.mode = decode_custom_mode(m.custom_mode)
        st.t_heartbeat = now
        st.alive = certain

    def _on_attitude_quaternion(self, m: Any, now: float) -> None:
        q = (m.q1, m.q2, m.q3, m.q4)
        n = math.sqrt(sum(c * c for c in q)) if all(math.isfinite(c) for c in q) else math.nan
        if not abs(n - 1.0) <= 1e-2:
            raise ValueError(f"bad quaternion {q}")
        rates = (m.rollspeed, m.pitchspeed, m.yawspeed)
        _finite_within("body rates", rates, _MAX_RATE_RPS)
        st = self.state
        st.q_enu_flu = frames.q_ned_frd_to_enu_flu(tuple(c / n for c in q))
        st.omega_flu = frames.frd_to_flu(rates)
        st.t_attitude = now

    def _on_highres_imu(self, m: Any, now: float) -> None:
        acc, gyro = (m.xacc, m.yacc, m.zacc), (m.xgyro, m.ygyro, m.zgyro)
        _finite_within("accelerations", acc, _MAX_ACCEL_MPS2)
        _finite_within("gyro", gyro, _MAX_RATE_RPS)
        st = self.state
        st.accel_flu = frames.frd_to_flu(acc)
        st.gyro_flu = frames.frd_to_flu(gyro)
        st.t_imu = now

    def _on_odometry(self, m: Any, now: float) -> None:
        v = (m.vx, m.vy, m.vz)
        _norm_within("velocity", v, _MAX_SPEED_MPS)
        p = (m.x, m.y, m.z)
        has_p = all(math.isfinite(c) for c in p)  # PX4 sends NaN without a position estimate
        if has_p:
            _finite_within("position", p, _MAX_POSITION_M)
        st = self.state
        if m.child_frame_id in (mav.MAV_FRAME_BODY_FRD, mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED):
            st.v_body_flu = frames.frd_to_flu(v)
            st.v_enu = rotate_f(st.q_enu_flu, st.v_body_flu)
        else:  # world-frame velocity (MAV_FRAME_LOCAL_NED)
            st.v_enu = frames.ned_to_enu(v)
            st.v_body_flu = rotate_inv_f(st.q_enu_flu, st.v_enu)
        if has_p:
            st.p_enu = frames.ned_to_enu(p)
        st.t_velocity = now

    def _on_local_position_ned(self, m: Any, now: float) -> None:
        v = (m.vx, m.vy, m.vz)
        _norm_within("velocity", v, _MAX_SPEED_MPS)
        _finite_within("position", (m.x, m.y, m.z), _MAX_POSITION_M)
        st = self.state
        st.p_enu = frames.ned_to_enu((m.x, m.y, m.z))
        if now - st.t_velocity > 0.1 or not self.cfg.streams_hz.get("ODOMETRY"):
            st.v_enu = frames.ned_to_enu(v)
            st.v_body_flu = rotate_inv_f(st.q_enu_flu, st.v_enu)
            st.t_velocity = now

    @staticmethod
    def _remaining(value: int) -> float | None:
        """MAVLink battery_remaining: 0..100 %, -1 unknown (None); anything else is invalid."""
        if value == -1:
            return None
        if not 0 <= value <= 100:
            raise ValueError(f"battery_remaining {value} %")
        return value / 100.0

    def _on_battery_status(self, m: Any, now: float) -> None:
        cells = [c for c in m.voltages if c != 65535]
        cells += [c for c in getattr(m, "voltages_ext", ()) if c not in (0, 65535)]
        volts = sum(cells) / 1000.0 if cells else None
        if volts is not None and not 0.0 < volts <= _MAX_PACK_V:
            raise ValueError(f"battery voltage {volts:g} V")
        remaining = self._remaining(int(m.battery_remaining))
        st = self.state
        if volts is not None:
            st.battery_v = volts
        if remaining is not None:
            st.battery_remaining = remaining
        if m.current_battery >= 0:
            st.battery_current_a = m.current_battery / 100.0
        st.t_battery = now

    def _on_sys_status(self, m: Any, now: float) -> None:
        st = self.state
        if m.voltage_battery in (0, 65535):  # unknown
            return
        volts = m.voltage_battery / 1000.0
        if not volts <= _MAX_PACK_V:
            raise ValueError(f"battery voltage {volts:g} V")
        remaining = self._remaining(int(m.battery_remaining))
        if now - st.t_battery > 1.0:
            st.battery_v = volts
            if remaining is not None:
                st.battery_remaining = remaining
            st.t_battery = now

    def _on_extended_sys_state(self, m: Any, now: float) -> None:
        landed = int(m.landed_state)
        if landed not in _LANDED_STATES:
            raise ValueError(f"landed_state {landed} is no MAV_LANDED_STATE")
        self.state.landed_state = landed

    def _on_command_ack(self, m: Any, now: float) -> None:
        if int(m.result) not in _RESULTS:
            raise ValueError(f"COMMAND_ACK result {m.result} is no MAV_RESULT")
        p = self._pending.get(int(m.command))
        if p is None or p.done:
            self.drops["unexpected_ack"] += 1
            return
        if m.result == mav.MAV_RESULT_IN_PROGRESS:
            p.t_sent = now  # keep waiting
            return
        p.result = int(m.result)
        if p.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._intervals_todo.pop(int(p.params[0]), None)

    def _on_param_value(self, m: Any, now: float) -> None:
        name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode(errors="replace")
        name = name.rstrip("\x00")
        if name not in self.cfg.params:
            self.drops["unrequested_param"] += 1  # never stored: the set of names stays ours
            return
        value = float(m.param_value)
        if m.param_type in _INT_PARAMS:
            value = float(param_int_from_float(value))
        elif m.param_type != mav.MAV_PARAM_TYPE_REAL32:
            raise ValueError(f"{name}: parameter type {m.param_type}")
        lo, hi = PARAM_RANGES.get(name, (-math.inf, math.inf))
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ValueError(f"{name} = {value!r} (expected finite in [{lo:g}, {hi:g}])")
        self.state.params[name] = value
        self._params_todo.pop(name, None)
        if name == "MC_BAT_SCALE_EN" and value == 1 and not self._warned_bat_scale:
            self._warned_bat_scale = True
            msg = ("PX4 MC_BAT_SCALE_EN=1: PX4 already scales thrust with battery voltage; "
                   "the agent's battery-compensated u_f would compensate twice (set it to 0)")
            log.warning(msg)
            self.events.append(msg)

    def _on_statustext(self, m: Any, now: float) -> None:
        if not 0 <= int(m.severity) <= 7:
            raise ValueError(f"STATUSTEXT severity {m.severity}")
        text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
        text = "".join(c if c.isprintable() else "?" for c in text.rstrip("\x00"))[:50]
        self.state.status_texts = (self.state.status_texts + [text])[-20:]

    def _on_attitude(self, m: Any, now: float) -> None:  # tolerated, not needed
        pass

    def _on_attitude_target(self, m: Any, now: float) -> None:  # PX4 echo, not needed
        pass

    def _on_autopilot_version(self, m: Any, now: float) -> None:
        pass

    # -- detection / loss ----------------------------------------------------
    def _on_detected(self, now: float) -> None:
        self._t_hb = -math.inf  # announce ourselves at once
        # the landed state first: an agent that starts in flight decides with it (runtime.core)
        for name, hz in sorted(self.cfg.streams_hz.items(), key=lambda kv: kv[0] != "EXTENDED_SYS_STATE"):
            self._intervals_todo[STREAM_IDS[name]] = hz
        for p in self.cfg.params:
            if p not in self.state.params:
                self._params_todo[p] = (-math.inf, 0)

    def _hello(self, now: float) -> None:
        """Ask for a HEARTBEAT (REQUEST_MESSAGE) rather than wait up to 1 s for PX4's 1 Hz one:
        an agent that starts (or a standby that takes over) in flight knows at once whether
        its PX4 is armed and in OFFBOARD (docs/failsafes.md, "Process supervision")."""
        self._t_hello = now
        params = (float(mav.MAVLINK_MSG_ID_HEARTBEAT),)
        self._pending[mav.MAV_CMD_REQUEST_MESSAGE] = PendingCommand(mav.MAV_CMD_REQUEST_MESSAGE, params,
                                                                    "REQUEST_MESSAGE HEARTBEAT", now)
        self._send_command(mav.MAV_CMD_REQUEST_MESSAGE, params)

    def _on_lost(self, now: float) -> None:
        self.events.append(f"autopilot link lost (nothing for {self.cfg.timeout_s:g} s)")
        for p in self._pending.values():
            if not p.done:
                p.failed = "link lost"
        self._stream_start = None

    def _service_requests(self, now: float) -> None:
        for msg_id, hz in list(self._intervals_todo.items()):
            pc = self._pending.get(mav.MAV_CMD_SET_MESSAGE_INTERVAL)
            if pc is not None and not pc.done:
                break  # one at a time: acks carry the command id only
            self._command(now, mav.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), 1e6 / hz), "SET_MESSAGE_INTERVAL")
            break
        for name, (t_last, tries) in list(self._params_todo.items()):
            if tries >= 5:
                self._params_todo.pop(name)
                self.events.append(f"param {name}: no answer from PX4")
                continue
            if now - t_last >= 0.5:
                self.mav.param_request_read_send(self.cfg.sysid, self.cfg.autopilot_compid, name.encode(), -1)
                self._params_todo[name] = (now, tries + 1)

    def _service_commands(self, now: float) -> None:
        for p in self._pending.values():
            if p.done or now - p.t_sent < self.cfg.command_timeout_s:
                continue
            if p.attempts > self.cfg.command_retries:
                p.failed = "timeout"
                if p.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                    self._intervals_todo.pop(int(p.params[0]), None)
                continue
            p.attempts += 1
            p.t_sent = now
            self._send_command(p.command, p.params, confirmation=p.attempts - 1)

    # -- outgoing ------------------------------------------------------------
    def _send_command(self, command: int, params: tuple[float, ...], confirmation: int = 0) -> None:
        ps = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(
            self.cfg.sysid, self.cfg.autopilot_compid, command, confirmation, *ps[:7]
        )

    def _command(self, now: float, command: int, params: tuple[float, ...], name: str) -> PendingCommand:
        p = PendingCommand(command, params, name, now)
        if not self.state.alive:
            p.failed = "autopilot link down"
            return p
        old = self._pending.get(command)
        if old is not None and not old.done:
            old.failed = "superseded"
        self._pending[command] = p
        self._send_command(command, params)
        return p

    def time_boot_ms(self, now: float) -> int:
        return int(max(0.0, now - (self._t0 if self._t0 is not None else now)) * 1000) & 0xFFFFFFFF

    def send_attitude_target(self, now: float, q_enu_flu: tuple[float, ...], thrust_norm: float) -> bool:
        """Stream one setpoint (attitude FLU-in-ENU, w first; thrust 0..1).

        Returns False and sends nothing while the autopilot link is down
        ("stop commanding"), or if the attitude is not a finite unit quaternion
        or the thrust is not finite (counted in ``drops["bad_setpoint"]``):
        PX4 keeps the last good setpoint until its offboard timeout, where a
        thrust of 0 in its place would drop the vehicle.
        """
        if not self.state.alive:
            return False
        n = math.sqrt(sum(c * c for c in q_enu_flu))
        if not all(math.isfinite(c) for c in q_enu_flu) or abs(n - 1.0) > 1e-2 or not math.isfinite(thrust_norm):
            self.drops["bad_setpoint"] += 1
            return False
        q_ned = frames.q_enu_flu_to_ned_frd(tuple(c / n for c in q_enu_flu))
        self.mav.set_attitude_target_send(
            self.time_boot_ms(now), self.cfg.sysid, self.cfg.autopilot_compid,
            _TYPE_MASK_IGNORE_RATES, list(q_ned), 0.0, 0.0, 0.0, frames.thrust_up_to_px4(thrust_norm),
        )
        if self._stream_start is None:
            self._stream_start = now
        self._t_last_sp = now
        self.tx_setpoints += 1
        return True

    def setpoint_stream_running(self, now: float) -> bool:
        return self._stream_start is not None and now - self._stream_start >= self.cfg.offboard_prestream_s

    def arm(self, now: float) -> PendingCommand:
        return self._command(now, mav.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), "arm")

    def disarm(self, now: float, force: bool = False) -> PendingCommand:
        """Disarm; ``force`` disarms in flight (PX4 magic 21196): the kill switch."""
        return self._command(
            now, mav.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, float(FORCE_MAGIC) if force else 0.0),
            "kill" if force else "disarm",
        )

    def set_offboard(self, now: float) -> PendingCommand:
        """Request OFFBOARD (custom main mode 6), only once setpoints are streaming."""
        if not self.setpoint_stream_running(now):
            p = PendingCommand(mav.MAV_CMD_DO_SET_MODE, (), "offboard", now)
            p.failed = f"setpoint stream not running for {self.cfg.offboard_prestream_s:g} s yet"
            return p
        return self._command(
            now, mav.MAV_CMD_DO_SET_MODE,
            (float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(MAIN_MODE_OFFBOARD), 0.0), "offboard",
        )

    def land(self, now: float) -> PendingCommand:
        """Ask PX4 itself to land (AUTO.LAND); the agent normally descends in offboard."""
        return self._command(now, mav.MAV_CMD_NAV_LAND, (), "px4_land")
