"""PX4's side of the simulator MAVLink interface, in Python, for tests and CI.

:class:`Px4Side` does what PX4 SITL's ``simulator_mavlink`` module does
(``SimulatorMavlink.cpp``, as read for this issue):

* ``run``: connect to the simulator's TCP port (``-c 4560+i``), then
  ``send_heartbeat`` and ``request_hil_state_quaternion``
  (``COMMAND_LONG`` SET_MESSAGE_INTERVAL, HIL_STATE_QUATERNION, 5000 µs);
* ``handle_message_hil_sensor`` / ``update_sensors``: decode HIL_SENSOR
  honouring ``fields_updated`` with PX4's ``SensorSource`` masks (a
  sensor's fields are used only if *all* its bits are set; temperature only
  with BARO; baro hPa → Pa ×100), set the clock from ``time_usec``;
* ``handle_message_hil_gps``: degE7 / mm / cm / cm/s / cdeg → SI;
* ``handle_message_hil_state_quaternion``: ground truth (quaternion FRD→NED,
  body rates, degE7, mm, cm/s);
* ``send_controls`` / ``actuator_controls_from_outputs``: answer each
  HIL_SENSOR with HIL_ACTUATOR_CONTROLS (16 outputs, ``mode`` = custom flag
  1 | armed 128, ``flags`` bit 0 = lockstep, ``time_usec`` = its clock).

What it decodes is kept (:attr:`Px4Side.decoded`) so the protocol test can
check every field. With ``autopilot`` = a built-in
:class:`~sitl.autopilot.autopilot.Autopilot`, the decoded samples are turned
back into the simulator API's types and the built-in autopilot flies the
quadrotor *through the wire protocol* — the same path a real PX4 uses.
PX4's SITL battery is its own simulation (``battery_simulator``), not the
plant's, so the built-in autopilot sees a full battery here.
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sitl.hil.frames import GeoOrigin, px4_to_attitude, px4_to_body, px4_to_world
from sitl.hil.sensors import BOOT_USEC, GRAVITY_ENU, SENSOR_ACCEL, SENSOR_BARO, SENSOR_GYRO, SENSOR_MAG
from sitl.simapi import HilBattery, HilSensor, HilState

__all__ = ["Px4Side", "DecodedSensor", "DecodedGps", "DecodedState"]


@dataclass
class DecodedSensor:
    """One HIL_SENSOR as PX4's ``update_sensors`` uses it (PX4 frames, SI; None = not updated)."""

    time_usec: int
    accel: np.ndarray | None
    gyro: np.ndarray | None
    mag_gauss: np.ndarray | None
    baro_pa: float | None
    temperature_c: float | None
    pressure_alt_m: float
    fields_updated: int
    sensor_id: int
    answers_before: int  #: HIL_ACTUATOR_CONTROLS sent before this arrived (lockstep check)


@dataclass
class DecodedGps:
    time_usec: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    eph_m: float
    epv_m: float
    vel_m_s: float
    vel_px4: np.ndarray  #: (north, east, down) m/s
    cog_rad: float
    fix_type: int
    satellites: int


@dataclass
class DecodedState:
    time_usec: int
    q: np.ndarray  #: FRD → NED, w first
    rates: np.ndarray  #: body FRD rad/s
    lat_deg: float
    lon_deg: float
    alt_m: float
    vel_px4: np.ndarray  #: m/s
    acc_mg: np.ndarray


@dataclass
class _Decoded:
    sensors: list[DecodedSensor] = field(default_factory=list)
    gps: list[DecodedGps] = field(default_factory=list)
    states: list[DecodedState] = field(default_factory=list)
    odometry: list = field(default_factory=list)
    other: int = 0


class Px4Side:
    """Plays PX4 SITL instance ``index`` against the simulator on ``host:port`` (a thread)."""

    def __init__(
        self, host: str, port: int, *, autopilot=None, origin: GeoOrigin | None = None,
        state_interval_us: float = 5000.0, answer: bool = True, answer_limit: int | None = None,
        sysid: int = 1, keep: bool = True,
    ) -> None:
        self.host, self.port = host, port
        self.autopilot = autopilot
        self.origin = origin
        self.state_interval_us = state_interval_us
        self.answer = answer  #: False: never answer (a hung PX4)
        self.answer_limit = answer_limit  #: stop answering after this many (lockstep lost)
        self.keep = keep
        self.decoded = _Decoded()
        self.answers = 0
        self.clock_usec = 0
        self.error: BaseException | None = None
        self._mav = mav.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._mav.robust_parsing = True
        self._stop = threading.Event()
        self._sock: socket.socket | None = None
        self._thread = threading.Thread(target=self._run, name=f"px4-side-{port}", daemon=True)
        self._last_state: HilState | None = None

    # -- life cycle ---------------------------------------------------------------
    def start(self) -> "Px4Side":
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop and close the connection (a PX4 that exits)."""
        self._stop.set()
        self._thread.join(timeout=5.0)

    def disconnect(self) -> None:
        """Drop the TCP connection now, mid-flight (PX4 crash)."""
        self._stop.set()
        s = self._sock
        if s is not None:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._thread.join(timeout=5.0)

    def _send(self, msg) -> None:
        assert self._sock is not None
        self._sock.sendall(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256

    def _run(self) -> None:
        try:
            deadline = time.monotonic() + 10.0
            while True:  # SimulatorMavlink::run: connect, retry until accepted
                s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                try:
                    s.connect((self.host, self.port))
                    break
                except OSError:
                    s.close()
                    if time.monotonic() > deadline or self._stop.is_set():
                        return
                    time.sleep(0.01)
            self._sock = s
            s.settimeout(0.1)
            self._send(self._mav.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, 12, 0, 0, 0))  # send_heartbeat
            self._send(self._mav.command_long_encode(  # request_hil_state_quaternion
                0, 0, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                mav.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, self.state_interval_us, 0, 0, 0, 0, 0))
            while not self._stop.is_set():
                try:
                    data = s.recv(65536)
                except socket.timeout:
                    continue
                except OSError:
                    break
                if not data:
                    break
                for m in self._mav.parse_buffer(data) or []:
                    self._handle(m)
        except BaseException as exc:  # noqa: BLE001 - reported to the test
            self.error = exc
        finally:
            if self._sock is not None:
                try:
                    self._sock.close()
                except OSError:
                    pass

    # -- PX4's parsers --------------------------------------------------------------
    def _handle(self, m) -> None:
        mid = m.get_msgId()
        if mid == mav.MAVLINK_MSG_ID_HIL_SENSOR:
            self._on_sensor(m)
        elif mid == mav.MAVLINK_MSG_ID_HIL_GPS:
            cog = float("nan") if m.cog == 65535 else np.radians(m.cog * 1e-2) % (2 * np.pi)
            g = DecodedGps(m.time_usec, m.lat / 1e7, m.lon / 1e7, m.alt / 1e3, m.eph * 1e-2, m.epv * 1e-2,
                           m.vel / 100.0, np.array([m.vn, m.ve, m.vd]) / 100.0, cog, m.fix_type,
                           m.satellites_visible)
            if self.keep:
                self.decoded.gps.append(g)
        elif mid == mav.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
            st = DecodedState(m.time_usec, np.array(m.attitude_quaternion, float),
                              np.array([m.rollspeed, m.pitchspeed, m.yawspeed]), m.lat / 1e7, m.lon / 1e7,
                              m.alt / 1e3, np.array([m.vx, m.vy, m.vz]) / 100.0,
                              np.array([m.xacc, m.yacc, m.zacc], float))
            if self.keep:
                self.decoded.states.append(st)
            if self.origin is not None:
                self._last_state = HilState(
                    time_usec=st.time_usec - BOOT_USEC,
                    quat=px4_to_attitude(st.q),
                    omega_rad_s=px4_to_body(st.rates),
                    position_m=self.origin.to_local(st.lat_deg, st.lon_deg, st.alt_m),
                    velocity_m_s=px4_to_world(st.vel_px4),
                    accel_m_s2=px4_to_world(st.acc_mg * 9.80665e-3) - GRAVITY_ENU,  # plant convention: a − 𝔤
                )
        elif mid == mav.MAVLINK_MSG_ID_ODOMETRY:
            if self.keep:
                self.decoded.odometry.append(m)
        else:
            self.decoded.other += 1

    def _on_sensor(self, m) -> None:
        f = m.fields_updated
        has = lambda mask: (f & mask) == mask  # noqa: E731 - PX4: (fields_updated & X) == X
        d = DecodedSensor(
            time_usec=m.time_usec,
            accel=np.array([m.xacc, m.yacc, m.zacc]) if has(SENSOR_ACCEL) else None,
            gyro=np.array([m.xgyro, m.ygyro, m.zgyro]) if has(SENSOR_GYRO) else None,
            mag_gauss=np.array([m.xmag, m.ymag, m.zmag]) if has(SENSOR_MAG) else None,
            baro_pa=m.abs_pressure * 100.0 if has(SENSOR_BARO) else None,  # hPa to Pa
            temperature_c=m.temperature if has(SENSOR_BARO) else None,
            pressure_alt_m=m.pressure_alt,
            fields_updated=f,
            sensor_id=m.id,
            answers_before=self.answers,
        )
        if m.id == 0:
            self.clock_usec = m.time_usec  # px4_clock_settime
        if self.keep:
            self.decoded.sensors.append(d)
        if not self.answer or (self.answer_limit is not None and self.answers >= self.answer_limit):
            return
        controls = [0.0] * 16
        armed = False
        if self.autopilot is not None and self._last_state is not None and d.accel is not None:
            ctl = self.autopilot.handle_sensors(self._sample(d), self._last_state, self._battery(d.time_usec))
            armed = bool(ctl.armed)
            if armed:
                controls[:4] = [float(v) for v in ctl.controls]
        mode = 1 | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        self._send(self._mav.hil_actuator_controls_encode(self.clock_usec, controls, mode, 1))
        self.answers += 1

    def _sample(self, d: DecodedSensor) -> HilSensor:
        self._mag = px4_to_body(d.mag_gauss) if d.mag_gauss is not None else getattr(self, "_mag", np.zeros(3))
        if d.baro_pa is not None:
            self._baro = (d.baro_pa / 100.0, d.pressure_alt_m, d.temperature_c or 15.0)
        p, alt, temp = getattr(self, "_baro", (1013.25, 0.0, 15.0))
        return HilSensor(
            time_usec=d.time_usec - BOOT_USEC,
            acc_m_s2=px4_to_body(d.accel),
            gyro_rad_s=px4_to_body(d.gyro),
            mag_gauss=self._mag,
            abs_pressure_hpa=p,
            diff_pressure_hpa=0.0,
            pressure_alt_m=alt,
            temperature_c=temp,
        )

    @staticmethod
    def _battery(t: int) -> HilBattery:
        return HilBattery(t - BOOT_USEC, 12.6, 0.0, 1.0, 3)
