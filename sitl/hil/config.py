"""Configuration of the HIL simulator interface (optional YAML, all defaults usable).

Defaults follow PX4's own simulation set-up: home at PX4's default SITL
location (``PX4_HOME_LAT/LON/ALT`` = 47.397742°, 8.545594°, 488 m), IMU at
250 Hz (``px4-rc.simulator``: ``IMU_INTEG_RATE 250``), TCP port 4560 + i
(``simulator_tcp_port=$((4560+px4_instance))``), serial at 921600 baud
(PX4 HITL docs, jMAVSim ``-b 921600``).

GPS comes in two profiles (``gps_profile``): ``mocap`` (default), a lab
whose motion capture feeds a GPS-like fix — 2 cm / 1 cm/s, which PX4's EKF2
flies well with (issue 15: roll/pitch hold RMSE 0.34/0.61° against 5.1/5.7°
with the outdoor profile) — and ``outdoor``, a plain GNSS receiver (0.3 m
error with 5 s correlation, 0.05 m/s). Any ``gps_*`` value given overrides
its profile's.

The magnetic field is a constant vector for the configured location (total
intensity, declination, inclination); the defaults are the WMM-2020 values
at the default home rounded to 0.1° / 0.01 G. For another lab set the three
values from NOAA's WMM calculator so PX4's EKF2, which uses the WMM at the
GPS position, sees a consistent field.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import msgspec

from onboard.configfile import FieldError, check_finite, load

__all__ = ["HilConfig", "GpsNoise", "GPS_PROFILES", "load_hil_config"]


@dataclass(frozen=True)
class GpsNoise:
    """The HIL_GPS error model: Ornstein–Uhlenbeck position error, white velocity noise, reported accuracy."""

    noise_m: float  #: position error std, per axis
    corr_time_s: float  #: its correlation time
    vel_noise_m_s: float
    eph_m: float  #: HIL_GPS eph/epv (PX4's EKF2 uses max(eph, EKF2_GPS_P_NOISE))
    epv_m: float


GPS_PROFILES: dict[str, GpsNoise] = {
    "mocap": GpsNoise(0.02, 1.0, 0.01, 0.05, 0.05),  #: motion capture as a GPS (lab)
    "outdoor": GpsNoise(0.3, 5.0, 0.05, 0.5, 0.8),  #: a plain GNSS receiver
}


class HilConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    mag_strength_gauss: float = 0.48
    mag_declination_deg: float = 3.0
    mag_inclination_deg: float = 63.5
    mag_rate_hz: float = 125.0  #: fields_updated mag bits set at this rate
    baro_rate_hz: float = 50.0  #: abs pressure, pressure alt, temperature bits
    gps_rate_hz: float = 10.0  #: HIL_GPS
    state_rate_hz: float = 50.0  #: HIL_STATE_QUATERNION until PX4 requests a rate
    accel_bias_m_s2: float = 0.03  #: std of each quadrotor's constant accelerometer bias
    mag_noise_gauss: float = 0.002
    baro_noise_hpa: float = 0.012  #: ≈ 10 cm
    gps_profile: str = "mocap"  #: GPS_PROFILES key; the gps_* values below override it
    gps_noise_m: float | None = None  #: Ornstein–Uhlenbeck position error (std), per axis
    gps_corr_time_s: float | None = None
    gps_vel_noise_m_s: float | None = None
    gps_eph_m: float | None = None
    gps_epv_m: float | None = None
    gps_satellites: int = 12
    #: HIL_GPS.time_usec is UTC (PX4 sets its UTC clock from it): this epoch [s] plus the
    #: simulator time; None = the wall clock when the simulator starts
    gps_utc_epoch_s: float | None = None
    vision_odometry: bool = False  #: also send ODOMETRY (motion capture / external vision)
    vision_rate_hz: float = 30.0
    vision_noise_m: float = 0.02  #: thesis 4.4.1: 2 cm
    #: PX4 SITL: send the plant's battery to PX4 as BATTERY_STATUS, so the voltage the agents
    #: read from PX4 is the plant's (PX4's own simulated battery is then off: SIM_BAT_ENABLE 0,
    #: sitl.hil.params). It goes to PX4's payload MAVLink link, UDP battery_port_base + N
    #: (px4-rc.mavlink: 14280 + px4_instance), never to the offboard one: PX4 sends a link's
    #: telemetry to the first local peer it hears from, which must stay the agent
    battery_to_px4: bool = True
    battery_rate_hz: float = 5.0
    battery_port_base: int = 14280
    tcp_host: str = "127.0.0.1"  #: where the simulator listens for PX4 SITL
    tcp_port_base: int = 4560
    serial_baud: int = 921600
    #: HITL: forward the Pixhawk's other MAVLink traffic to UDP mavlink.remote_port_base + i
    #: and back from mavlink.local_port_base + i (the simulator as gateway, PX4 HITL docs)
    hitl_gateway: bool = True
    connect_timeout_s: float = 60.0  #: PX4 must connect within this (wall clock)
    startup_timeout_s: float = 60.0  #: first HIL_ACTUATOR_CONTROLS after connecting
    answer_timeout_s: float = 2.0  #: lockstep answer to one HIL_SENSOR
    seed: int = 11

    def __post_init__(self) -> None:
        for name in ("home_lat_deg", "home_lon_deg", "home_alt_m", "mag_declination_deg", "mag_inclination_deg"):
            check_finite(name, getattr(self, name))
        if not -90.0 < self.home_lat_deg < 90.0:
            raise FieldError("home_lat_deg", self.home_lat_deg, "must be in (-90, 90)")
        if self.gps_profile not in GPS_PROFILES:
            raise FieldError("gps_profile", self.gps_profile, f"expected one of {sorted(GPS_PROFILES)}")
        for name in ("mag_strength_gauss", "mag_rate_hz", "baro_rate_hz", "gps_rate_hz", "state_rate_hz",
                     "vision_rate_hz", "connect_timeout_s", "startup_timeout_s", "answer_timeout_s",
                     "battery_rate_hz"):
            v = getattr(self, name)
            check_finite(name, v)
            if not v > 0:
                raise FieldError(name, v, "must be > 0")
        for name in ("accel_bias_m_s2", "mag_noise_gauss", "baro_noise_hpa", "gps_noise_m", "gps_vel_noise_m_s",
                     "gps_eph_m", "gps_epv_m", "vision_noise_m"):
            v = getattr(self, name)
            if v is None:
                continue
            check_finite(name, v)
            if v < 0:
                raise FieldError(name, v, "must be >= 0")
        if self.gps_corr_time_s is not None:
            check_finite("gps_corr_time_s", self.gps_corr_time_s)
            if not self.gps_corr_time_s > 0:
                raise FieldError("gps_corr_time_s", self.gps_corr_time_s, "must be > 0")
        if self.gps_utc_epoch_s is not None:
            check_finite("gps_utc_epoch_s", self.gps_utc_epoch_s)
            if not 0 <= self.gps_utc_epoch_s < 2**40:
                raise FieldError("gps_utc_epoch_s", self.gps_utc_epoch_s, "must be a UNIX time in seconds")
        if not 1 <= self.battery_port_base <= 65000:
            raise FieldError("battery_port_base", self.battery_port_base, "must be in 1..65000")
        if not 1 <= self.tcp_port_base <= 65000:
            raise FieldError("tcp_port_base", self.tcp_port_base, "must be in 1..65000")
        if self.serial_baud <= 0:
            raise FieldError("serial_baud", self.serial_baud, "must be > 0")


    def gps(self) -> GpsNoise:
        """The GPS error model: ``gps_profile`` with the ``gps_*`` values given."""
        p = GPS_PROFILES[self.gps_profile]
        pick = lambda v, d: d if v is None else float(v)  # noqa: E731
        return GpsNoise(pick(self.gps_noise_m, p.noise_m), pick(self.gps_corr_time_s, p.corr_time_s),
                        pick(self.gps_vel_noise_m_s, p.vel_noise_m_s), pick(self.gps_eph_m, p.eph_m),
                        pick(self.gps_epv_m, p.epv_m))


def load_hil_config(path: str | Path) -> HilConfig:
    return load(path, HilConfig)
