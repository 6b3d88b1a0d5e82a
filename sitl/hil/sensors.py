"""The sensors PX4 needs, as the MAVLink messages of its simulator interface.

Per quadrotor and per autopilot step (250 Hz) :class:`Px4Sensors` turns the
plant's :class:`~sitl.simapi.HilSensor` / :class:`~sitl.simapi.HilState`
into

* ``HIL_SENSOR`` every step: accelerometer (specific force, body FRD, the
  plant's white noise plus a constant per-quadrotor bias drawn here), gyro
  (plant noise and bias), and — at their own rates, flagged in
  ``fields_updated`` exactly as PX4's parser tests them
  (``SimulatorMavlink.hpp`` ``SensorSource``: ACCEL 0b111, GYRO 0b111000,
  MAG 0b111000000, BARO 0b1101000000000) — magnetometer [gauss] (the
  configured field rotated into the body, noise) and barometer (ISA
  pressure [hPa] at home altitude + height, noise; pressure altitude;
  ISA temperature [°C]). No differential pressure (bit 10 never set: a
  multicopter has no pitot; PX4 would publish it otherwise).
* ``HIL_GPS`` at ``gps_rate_hz``: lat/lon [degE7] and altitude [mm] of the
  true position plus an Ornstein–Uhlenbeck error (``HilConfig.gps()``),
  NED velocity [cm/s], ground speed, course [cdeg], eph/epv [cm], 3D fix
  (PX4 ``SimulatorMavlink::handle_message_hil_gps``); ``time_usec`` is UTC
  (PX4 sets its UTC clock from the fix), the rest simulator time.
* ``BATTERY_STATUS`` (:meth:`Px4Sensors.battery_status`) of the plant's
  battery, which :class:`~sitl.hil.client.Px4Client` sends to PX4 SITL's
  offboard port, not on the simulator link (``simulator_mavlink`` has no
  battery message).
* ``HIL_STATE_QUATERNION`` (ground truth) at ``state_rate_hz`` or the
  interval PX4 asks for with ``MAV_CMD_SET_MESSAGE_INTERVAL``
  (``SimulatorMavlink::request_hil_state_quaternion``: 5000 µs).
* optionally ``ODOMETRY`` (external vision / motion capture, LOCAL_NED pose,
  position noise ``vision_noise_m``) as ``handle_message_odometry`` parses it:
  velocity and rates NaN (skipped by PX4), ``estimator_type`` VISION — PX4
  publishes VISION to ``vehicle_visual_odometry``, which EKF2 fuses, and
  MOCAP to ``vehicle_mocap_odometry``, which it does not.

Time: ``time_usec`` = simulator time + :data:`BOOT_USEC` (PX4 sets its
lockstep clock from it; 0 is PX4's "never" timestamp); HIL_GPS: UTC.
"""

from __future__ import annotations

import math
import time

import numpy as np
from pymavlink.dialects.v20 import common as mav

from onboard.model.rotations import quat_to_rot
from sitl.hil.config import HilConfig
from sitl.hil.frames import (
    ODOMETRY_CHILD_FRAME,
    ODOMETRY_POSE_FRAME,
    GeoOrigin,
    attitude_to_px4,
    body_to_px4,
    field_enu_gauss,
    isa_altitude_m,
    isa_pressure_hpa,
    world_to_px4,
)
from sitl.simapi import HilBattery, HilSensor, HilState

__all__ = ["Px4Sensors", "BOOT_USEC", "SENSOR_ACCEL", "SENSOR_GYRO", "SENSOR_MAG", "SENSOR_BARO", "G0"]

BOOT_USEC = 4000  #: offset of PX4's clock from the simulator's (first sample one period after boot)
G0 = 9.80665
GRAVITY_ENU = np.array([0.0, 0.0, -G0])
#: PX4 ``SensorSource`` bits of ``HIL_SENSOR.fields_updated``
SENSOR_ACCEL = 0b111
SENSOR_GYRO = 0b111000
SENSOR_MAG = 0b111000000
SENSOR_BARO = 0b1101000000000


class _Every:
    """Due every ``period_us`` of simulator time (first at the first call)."""

    def __init__(self, rate_hz: float) -> None:
        self.period_us = int(round(1e6 / rate_hz))
        self.next_us: int | None = None

    def due(self, t_us: int) -> bool:
        if self.period_us <= 0:
            return False
        if self.next_us is None or t_us >= self.next_us:
            self.next_us = t_us + self.period_us if self.next_us is None else max(self.next_us + self.period_us, t_us)
            return True
        return False


class Px4Sensors:
    """Encodes one quadrotor's sensor messages for PX4 (see module docstring)."""

    def __init__(self, index: int, cfg: HilConfig | None = None, *, sysid: int | None = None) -> None:
        self.cfg = cfg or HilConfig()
        c = self.cfg
        self.index = index
        sysid = 1 + index if sysid is None else sysid
        self.origin = GeoOrigin(c.home_lat_deg, c.home_lon_deg, c.home_alt_m)
        self.field_enu = field_enu_gauss(c.mag_strength_gauss, c.mag_declination_deg, c.mag_inclination_deg)
        self.rng = np.random.default_rng(c.seed * 100 + index)
        self.accel_bias = self.rng.normal(0.0, c.accel_bias_m_s2, 3)  #: body FLU
        self._gps_err = np.zeros(3)
        self._mag = _Every(c.mag_rate_hz)
        self._baro = _Every(c.baro_rate_hz)
        self._gps = _Every(c.gps_rate_hz)
        self._state = _Every(c.state_rate_hz)
        self._vision = _Every(c.vision_rate_hz)
        self._last_gps_us: int | None = None
        self._enc = mav.MAVLink(None, srcSystem=1, srcComponent=51)
        #: BATTERY_STATUS must come from PX4's own sysid and another component (PX4 drops the rest)
        self._bat_enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=mav.MAV_COMP_ID_BATTERY)
        self.gps = c.gps()
        epoch = time.time() if c.gps_utc_epoch_s is None else c.gps_utc_epoch_s
        self.utc0_usec = int(round(epoch * 1e6)) + BOOT_USEC  #: HIL_GPS.time_usec = this + simulator time

    def set_state_interval_us(self, interval_us: float) -> None:
        """PX4's ``SET_MESSAGE_INTERVAL`` for HIL_STATE_QUATERNION (−1 off, 0 default)."""
        if interval_us < 0:
            self._state.period_us = 0
        elif interval_us == 0:
            self._state.period_us = int(round(1e6 / self.cfg.state_rate_hz))
        else:
            self._state.period_us = int(round(interval_us))

    def pack(self, msgs: list, enc=None) -> bytes:
        """MAVLink 2 frames of ``msgs`` with consecutive sequence numbers (``enc``: sender ids)."""
        enc = self._enc if enc is None else enc
        out = []
        for m in msgs:
            out.append(m.pack(enc))
            enc.seq = (enc.seq + 1) % 256
        return b"".join(out)

    def pack_battery(self, b: HilBattery) -> bytes:
        """One BATTERY_STATUS frame from PX4's sysid, MAV_COMP_ID_BATTERY."""
        return self.pack([self.battery_status(b)], self._bat_enc)

    # -- messages ---------------------------------------------------------------
    def messages(self, sensor: HilSensor, state: HilState) -> list:
        """The messages of one step, HIL_SENSOR last (PX4 advances its lockstep on it)."""
        t = sensor.time_usec
        out = []
        if self._gps.due(t):
            out.append(self.hil_gps(state))
        if self._state.due(t):
            out.append(self.hil_state_quaternion(state))
        if self.cfg.vision_odometry and self._vision.due(t):
            out.append(self.odometry(state))
        out.append(self.hil_sensor(sensor, state, mag=self._mag.due(t), baro=self._baro.due(t)))
        return out

    def hil_sensor(self, s: HilSensor, x: HilState, mag: bool = True, baro: bool = True):
        c = self.cfg
        acc = body_to_px4(s.acc_m_s2 + self.accel_bias)
        gyro = body_to_px4(s.gyro_rad_s)
        fields = SENSOR_ACCEL | SENSOR_GYRO
        m = np.zeros(3)
        if mag:
            R = quat_to_rot(x.quat)  # body FLU → world ENU
            m = body_to_px4(R.T @ self.field_enu + c.mag_noise_gauss * self.rng.standard_normal(3))
            fields |= SENSOR_MAG
        p = alt = temp = 0.0
        if baro:
            h = self.cfg.home_alt_m + float(x.position_m[2])
            p = isa_pressure_hpa(h) + c.baro_noise_hpa * float(self.rng.standard_normal())
            alt = isa_altitude_m(p)
            temp = 15.0 - 0.0065 * h
            fields |= SENSOR_BARO
        return self._enc.hil_sensor_encode(
            s.time_usec + BOOT_USEC, *map(float, acc), *map(float, gyro), *map(float, m),
            p, 0.0, alt, temp, fields, 0,
        )

    def hil_gps(self, x: HilState):
        g = self.gps
        t = x.time_usec
        dt = 0.0 if self._last_gps_us is None else (t - self._last_gps_us) * 1e-6
        self._last_gps_us = t
        a = math.exp(-dt / g.corr_time_s)
        self._gps_err = a * self._gps_err + g.noise_m * math.sqrt(1.0 - a * a) * self.rng.standard_normal(3)
        if dt == 0.0:
            self._gps_err = g.noise_m * self.rng.standard_normal(3)
        lat, lon, alt = self.origin.to_geodetic(x.position_m + self._gps_err)
        v = world_to_px4(x.velocity_m_s + g.vel_noise_m_s * self.rng.standard_normal(3))
        ground = math.hypot(v[0], v[1])
        cog = int(round(math.degrees(math.atan2(v[1], v[0])) % 360.0 * 100.0)) % 36000 if ground > 0.2 else 65535
        return self._enc.hil_gps_encode(
            self.utc0_usec + t, 3, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
            int(round(g.eph_m * 100)), int(round(g.epv_m * 100)), int(round(ground * 100)),
            *(int(round(vi * 100)) for vi in v), cog, self.cfg.gps_satellites, 0, 0,
        )

    def battery_status(self, b: HilBattery):
        """BATTERY_STATUS of the plant's battery, as a smart battery would send it to PX4
        (``MavlinkReceiver::handle_message_battery_status``: per-cell mV, cA, %)."""
        cells = max(1, int(b.cells))
        mv = int(round(max(0.0, b.voltage_v) / cells * 1000.0))
        volts = [min(mv, 65534)] * min(cells, 10) + [65535] * (10 - min(cells, 10))
        cur = int(round(b.current_a * 100.0)) if math.isfinite(b.current_a) and b.current_a >= 0 else -1
        rem = int(round(100.0 * min(1.0, max(0.0, b.remaining)))) if math.isfinite(b.remaining) else -1
        return self._bat_enc.battery_status_encode(
            0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 32767, volts, min(cur, 32767), -1, -1, rem,
        )

    def hil_state_quaternion(self, x: HilState):
        q = attitude_to_px4(x.quat)
        w = body_to_px4(x.omega_rad_s)
        lat, lon, alt = self.origin.to_geodetic(x.position_m)
        v = world_to_px4(x.velocity_m_s) * 100.0  # cm/s
        # HilState.accel_m_s2 is MuJoCo's framelinacc, which includes gravity (it reads
        # +g up at rest: a − 𝔤); HIL_STATE_QUATERNION carries the kinematic acceleration
        a = world_to_px4(x.accel_m_s2 + GRAVITY_ENU) / G0 * 1000.0  # mG (MAVLink units)
        i16 = lambda f: int(max(-32768, min(32767, round(float(f)))))  # noqa: E731
        speed = int(min(65535, round(float(np.linalg.norm(x.velocity_m_s)) * 100.0)))
        return self._enc.hil_state_quaternion_encode(
            x.time_usec + BOOT_USEC, [float(v_) for v_ in q], *map(float, w),
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
            *(i16(vi) for vi in v), speed, speed, *(i16(ai) for ai in a),
        )

    def odometry(self, x: HilState):
        c = self.cfg
        p = world_to_px4(x.position_m + c.vision_noise_m * self.rng.standard_normal(3))
        q = attitude_to_px4(x.quat)
        var = c.vision_noise_m ** 2
        cov = [float("nan")] * 21
        cov[0] = cov[6] = cov[11] = var
        cov[15] = cov[18] = cov[20] = math.radians(1.0) ** 2
        nan = float("nan")
        return self._enc.odometry_encode(
            x.time_usec + BOOT_USEC, ODOMETRY_POSE_FRAME, ODOMETRY_CHILD_FRAME,
            *map(float, p), [float(v) for v in q], nan, nan, nan, nan, nan, nan,
            cov, [nan] * 21, 0, mav.MAV_ESTIMATOR_TYPE_VISION, 100,
        )
