"""Every frame and unit conversion of the HIL package (the ONE place in
``sitl/hil`` that knows PX4's frames).

PX4's simulator interface is in PX4's frames: world North-East-Down, body
Forward-Right-Down. The vector and attitude maps are *not* re-implemented
here: they are the endpoint's (:mod:`sitl.autopilot.mavlink_endpoint`,
``(x, y, z)_world-PX4 = (y, x, −z)_ENU``, ``(x, y, z)_body-PX4 = (x, −y, −z)_FLU``,
attitudes ``T_w R T_b``), imported under PX4-side names so there is one
implementation on the simulator side. This module adds what only HIL needs:
the local-tangent ↔ geodetic projection PX4 uses for HIL_GPS /
HIL_STATE_QUATERNION (PX4 ``lib/geo`` ``MapProjection::project/reproject``,
azimuthal equidistant, Earth radius 6 371 000 m) and the ISA barometric
formula PX4's simulators use.

All maps here are involutions or exact inverses, so the PX4-side parser of
the tests (:mod:`sitl.hil.px4_side`) decodes with the same functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

# the single simulator-side implementation of the axis conversions (aliased to PX4-side names)
from sitl.autopilot.mavlink_endpoint import enu_to_ned as world_to_px4  # noqa: F401
from sitl.autopilot.mavlink_endpoint import ned_to_enu as px4_to_world  # noqa: F401
from sitl.autopilot.mavlink_endpoint import flu_to_frd as body_to_px4  # noqa: F401
from sitl.autopilot.mavlink_endpoint import frd_to_flu as px4_to_body  # noqa: F401
from sitl.autopilot.mavlink_endpoint import quat_enu_flu_to_ned_frd as attitude_to_px4  # noqa: F401
from sitl.autopilot.mavlink_endpoint import quat_ned_frd_to_enu_flu as px4_to_attitude  # noqa: F401

Array = NDArray[np.float64]

__all__ = [
    "world_to_px4",
    "px4_to_world",
    "body_to_px4",
    "px4_to_body",
    "attitude_to_px4",
    "px4_to_attitude",
    "EARTH_RADIUS_M",
    "GeoOrigin",
    "isa_pressure_hpa",
    "isa_altitude_m",
    "field_enu_gauss",
    "ODOMETRY_POSE_FRAME",
    "ODOMETRY_CHILD_FRAME",
]

#: ``ODOMETRY.frame_id`` / ``child_frame_id`` the simulator sends: MAVLink
#: MAV_FRAME_LOCAL_NED (1) and MAV_FRAME_BODY_FRD (12), the pair PX4's
#: ``SimulatorMavlink::handle_message_odometry`` maps to POSE_FRAME_NED.
ODOMETRY_POSE_FRAME = 1
ODOMETRY_CHILD_FRAME = 12

EARTH_RADIUS_M = 6371000.0  #: PX4 CONSTANTS_RADIUS_OF_EARTH


@dataclass(frozen=True)
class GeoOrigin:
    """Home of the local frame (world ENU origin) in WGS-84 degrees / metres AMSL."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def to_geodetic(self, position_enu: ArrayLike) -> tuple[float, float, float]:
        """ENU offset [m] → (lat°, lon°, alt m AMSL): PX4 ``MapProjection::reproject``."""
        east, north, up = (float(v) for v in np.asarray(position_enu, float))
        lat0, lon0 = math.radians(self.lat_deg), math.radians(self.lon_deg)
        xr, yr = north / EARTH_RADIUS_M, east / EARTH_RADIUS_M
        c = math.hypot(xr, yr)
        if c > 0.0:
            sc, cc = math.sin(c), math.cos(c)
            lat = math.asin(cc * math.sin(lat0) + xr * sc * math.cos(lat0) / c)
            lon = lon0 + math.atan2(yr * sc, c * math.cos(lat0) * cc - xr * math.sin(lat0) * sc)
        else:
            lat, lon = lat0, lon0
        return math.degrees(lat), math.degrees(lon), self.alt_m + up

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> Array:
        """(lat°, lon°, alt m AMSL) → ENU offset [m]: PX4 ``MapProjection::project``."""
        lat0, lon0 = math.radians(self.lat_deg), math.radians(self.lon_deg)
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        cos_d = math.cos(lon - lon0)
        arg = min(1.0, max(-1.0, math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * cos_d))
        c = math.acos(arg)
        k = c / math.sin(c) if abs(c) > 0 else 1.0
        north = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * cos_d) * EARTH_RADIUS_M
        east = k * math.cos(lat) * math.sin(lon - lon0) * EARTH_RADIUS_M
        return np.array([east, north, alt_m - self.alt_m])


def isa_pressure_hpa(alt_amsl_m: float) -> float:
    """ISA troposphere pressure [hPa] at ``alt_amsl_m`` (as PX4's simulators)."""
    return 1013.25 * (1.0 - 2.25577e-5 * alt_amsl_m) ** 5.25588


def isa_altitude_m(pressure_hpa: float) -> float:
    """Inverse of :func:`isa_pressure_hpa`."""
    return (1.0 - (pressure_hpa / 1013.25) ** (1.0 / 5.25588)) / 2.25577e-5


def field_enu_gauss(strength_gauss: float, declination_deg: float, inclination_deg: float) -> Array:
    """Earth magnetic field vector in the world frame (east, north, up) [gauss]
    from total intensity F, declination D (east of north) and inclination I
    (positive down): H = F cos I, (north, east, down) = (H cos D, H sin D, F sin I)."""
    d, i = math.radians(declination_deg), math.radians(inclination_deg)
    h = strength_gauss * math.cos(i)
    return np.array([h * math.sin(d), h * math.cos(d), -strength_gauss * math.sin(i)])
