"""The calibration flight (thesis App. C): one quadrotor hovering on a PD hold.

:func:`fly_calibration` is the loop: read a :class:`VehicleSample`, compute
the PD setpoint (:func:`.controller.pd_hover_setpoint`, no integral term,
thrust normalised by a *fixed* nominal f_max so the battery's effect shows),
send it, wait one control period — idle, take off, hover, land — and returns
the recorded :class:`HoverLog`.  The vehicle is anything implementing
:class:`HoverVehicle`: the synthetic point mass of :mod:`.synthetic`, or a
PX4 over MAVLink (:class:`.mavlink_vehicle.MavlinkVehicle`, whose ``wait``
steps the lockstep simulator of :mod:`.sitl_flight` or sleeps on the wall
clock on the robot; :func:`.mavlink_vehicle.fly_over_mavlink` wraps this loop
with the checks, arming, OFFBOARD and disarming).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from onboard.model.rotations import quat_to_rot

from .controller import PDGains, pd_hover_setpoint
from .hoverlog import HoverLog

__all__ = ["VehicleSample", "HoverVehicle", "FlightProfile", "fly_calibration"]


@dataclass(frozen=True)
class VehicleSample:
    t: float                 # s
    position: np.ndarray     # world z-up, m
    velocity: np.ndarray     # world z-up, m/s
    quat: np.ndarray         # body FLU in world, w first
    acc_z: float             # accelerometer body-z specific force, m/s^2
    voltage: float           # V


class HoverVehicle(Protocol):
    def sample(self) -> VehicleSample: ...
    def command(self, u_f: float, quat: np.ndarray) -> None: ...
    def wait(self, dt: float) -> None: ...


@dataclass(frozen=True)
class FlightProfile:
    idle_s: float = 2.0
    takeoff_s: float = 3.0
    hover_s: float = 120.0       # thesis Fig. C.1: 120 s
    land_s: float = 3.0
    altitude: float = 1.5        # m above the start point
    yaw: float = 0.0

    @property
    def duration(self) -> float:
        return self.idle_s + self.takeoff_s + self.hover_s + self.land_s + 1.0

    def reference(self, t: float, z0: float) -> tuple[float, bool]:
        """(altitude reference, motors active) at time t since the start."""
        t1 = self.idle_s
        t2 = t1 + self.takeoff_s
        t3 = t2 + self.hover_s
        if t < t1:
            return z0, False
        if t < t2:
            return z0 + self.altitude * (t - t1) / self.takeoff_s, True
        if t < t3:
            return z0 + self.altitude, True
        s = (t - t3) / self.land_s
        return z0 + max(self.altitude * (1.0 - s), -0.2), t < t3 + self.land_s


def fly_calibration(vehicle: HoverVehicle, mass: float, f_max_nominal: float,
                    profile: FlightProfile = FlightProfile(), rate_hz: float = 100.0,
                    gains: PDGains = PDGains()) -> HoverLog:
    """Fly the profile with the PD hold and record what the calibration needs."""
    dt = 1.0 / rate_hz
    n = int(round(profile.duration * rate_hz))
    rows = []
    first = vehicle.sample()
    t0, p0 = first.t, first.position.copy()
    for _ in range(n):
        s = vehicle.sample()
        z_ref, active = profile.reference(s.t - t0, float(p0[2]))
        if active:
            body_z = quat_to_rot(s.quat)[:, 2]
            sp = pd_hover_setpoint(s.position, s.velocity, np.array([p0[0], p0[1], z_ref]), profile.yaw,
                                   mass, f_max_nominal, gains, body_z)
            u, q = sp.u_f, sp.quat
        else:
            u, q = 0.0, np.array([np.cos(profile.yaw / 2), 0.0, 0.0, np.sin(profile.yaw / 2)])
        vehicle.command(u, q)
        rows.append((s.t - t0, u, s.acc_z, *s.quat, *s.velocity, s.voltage, s.position[2]))
        vehicle.wait(dt)
    a = np.asarray(rows, dtype=float)
    return HoverLog(t=a[:, 0], u_f=a[:, 1], acc_z=a[:, 2], quat=a[:, 3:7], v_world=a[:, 7:10],
                    voltage=a[:, 10], z=a[:, 11], mass=mass, source="<calibration flight>")
