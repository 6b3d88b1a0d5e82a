"""The calibration flight over MAVLink: a PX4 (real, or the simulator's built-in
autopilot) in OFFBOARD, driven with ``SET_ATTITUDE_TARGET`` thrust (thesis App. C).

:class:`MavlinkVehicle` is a :class:`.flight.HoverVehicle` on top of the
agent's own link layer :class:`onboard.link.mavlink_link.MavLink` (which owns
the NED/FRD conversion; everything here is world ENU / body FLU). Its time
comes from a :class:`Clock`: :class:`WallClock` on the robot (polls the link
while it waits), or the simulator's lockstep clock
(:class:`.sitl_flight.LockstepClock`), so the same code flies both.

:func:`fly_over_mavlink` is the whole sortie: pre-flight checks (telemetry
fresh, on the ground, PX4's own battery scaling ``MC_BAT_SCALE_EN`` off — it
would corrupt u_f ↔ thrust, eq. C.1), setpoint pre-stream, arm, OFFBOARD,
:func:`.flight.fly_calibration` (PD hold, no integral), disarm. During the
flight it aborts — stops commanding and, unless the pilot has taken over,
asks PX4 to land (AUTO.LAND) — when the link is lost, the vehicle leaves
OFFBOARD or is disarmed, or it leaves the box around its start point.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from onboard.link.mavlink_link import MavLink, PendingCommand
from onboard.model.rotations import quat_to_rot

from .controller import PDGains
from .flight import FlightProfile, VehicleSample, fly_calibration
from .hoverlog import HoverLog

#: MAV_LANDED_STATE_ON_GROUND (EXTENDED_SYS_STATE.landed_state)
MAV_LANDED_STATE_ON_GROUND = 1

__all__ = ["Clock", "WallClock", "FlightAborted", "SafetyLimits", "MavlinkVehicle", "fly_over_mavlink",
           "nominal_f_max"]


class FlightAborted(RuntimeError):
    """The calibration flight stopped (one line: why, and what was done about it)."""


class Clock(Protocol):
    def now(self) -> float: ...
    def advance(self, dt: float, poll: Callable[[float], None]) -> None:
        """Let ``dt`` seconds pass, calling ``poll(now)`` often (every autopilot step in SITL)."""
        ...


class WallClock:
    """Monotonic wall time; waits in ``slice_s`` slices, polling the link in each."""

    def __init__(self, slice_s: float = 0.002) -> None:
        self.slice_s = slice_s
        self._target: float | None = None

    def now(self) -> float:
        return time.monotonic()

    def advance(self, dt: float, poll: Callable[[float], None]) -> None:
        now = time.monotonic()
        # fixed-rate schedule; if we fell behind by more than a period, resynchronise
        self._target = now + dt if self._target is None or self._target < now - dt else self._target + dt
        while True:
            poll(time.monotonic())
            left = self._target - time.monotonic()
            if left <= 0:
                return
            time.sleep(min(self.slice_s, left))


@dataclass(frozen=True)
class SafetyLimits:
    """Abort box around the start point and pre-flight limits."""

    max_horizontal_m: float = 1.5
    max_above_ref_m: float = 1.0        # above the highest altitude reference
    telemetry_timeout_s: float = 0.5    # attitude / IMU / velocity older than this -> abort
    connect_timeout_s: float = 10.0
    command_timeout_s: float = 3.0
    min_voltage_v: float = 0.0          # refuse to take off below this (0: no check)
    #: after the descent: idle thrust until PX4's land detector says landed (it refuses to disarm before)
    land_detect_s: float = 6.0


def nominal_f_max(voltage: float, a_f: float, b_f: float) -> float:
    """The controller's *fixed* normaliser: the previous calibration at take-off voltage (C.2)."""
    f = a_f * voltage + b_f
    if not (math.isfinite(f) and f > 0):
        raise FlightAborted(f"nominal f_max = {a_f:g} * {voltage:.2f} V + {b_f:g} = {f:.2f} N is not > 0; "
                            "give --f-max-nominal or a sensible prior a_f, b_f")
    return f


class MavlinkVehicle:
    """:class:`.flight.HoverVehicle` over an :class:`onboard.link.mavlink_link.MavLink`."""

    def __init__(self, link: MavLink, clock: Clock, limits: SafetyLimits = SafetyLimits()) -> None:
        self.link, self.clock, self.limits = link, clock, limits
        self.flying = False                  # checks of sample() are active
        self.origin: np.ndarray | None = None
        self.max_ref_z = math.inf
        self.setpoints_refused = 0

    # -- HoverVehicle -------------------------------------------------------
    def poll(self, now: float | None = None) -> None:
        self.link.poll(self.clock.now() if now is None else now)

    def sample(self) -> VehicleSample:
        now = self.clock.now()
        st = self.link.state
        if self.flying:
            self._check(now)
        return VehicleSample(now, np.array(st.p_enu, float), np.array(st.v_enu, float),
                             np.array(st.q_enu_flu, float), float(st.accel_flu[2]), float(st.battery_v))

    def command(self, u_f: float, quat: np.ndarray) -> None:
        if not self.link.send_attitude_target(self.clock.now(), tuple(float(c) for c in quat), float(u_f)):
            self.setpoints_refused += 1

    def wait(self, dt: float) -> None:
        self.clock.advance(dt, self.link.poll)

    # -- checks -------------------------------------------------------------
    def _check(self, now: float) -> None:
        st, lim = self.link.state, self.limits
        if not st.alive:
            raise FlightAborted(f"autopilot link lost at t = {now:.2f} s")
        if not st.armed:
            raise FlightAborted(f"vehicle disarmed during the flight (t = {now:.2f} s)")
        if not st.offboard:
            raise FlightAborted(f"vehicle left OFFBOARD (now {st.mode or st.main_mode}); pilot has control")
        stale = [n for n, t in (("attitude", st.t_attitude), ("IMU", st.t_imu), ("velocity", st.t_velocity))
                 if now - t > lim.telemetry_timeout_s]
        if stale:
            raise FlightAborted(f"telemetry stale ({', '.join(stale)}) at t = {now:.2f} s")
        if self.origin is not None:
            d = np.asarray(st.p_enu) - self.origin
            if math.hypot(d[0], d[1]) > lim.max_horizontal_m:
                raise FlightAborted(f"left the {lim.max_horizontal_m:g} m box around the start point "
                                    f"({math.hypot(d[0], d[1]):.2f} m)")
            if d[2] > self.max_ref_z + lim.max_above_ref_m:
                raise FlightAborted(f"climbed to {d[2]:.2f} m above the start, more than "
                                    f"{lim.max_above_ref_m:g} m above the highest reference")

    # -- sortie steps -------------------------------------------------------
    def wait_until(self, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
        end = self.clock.now() + timeout_s
        while not cond():
            if self.clock.now() >= end:
                raise FlightAborted(f"timed out after {timeout_s:g} s waiting for {what}")
            self.wait(0.01)

    def _await(self, make: Callable[[], PendingCommand], what: str, stream: Callable[[], None] | None = None) -> None:
        p = make()
        end = self.clock.now() + self.limits.command_timeout_s
        while not p.done and self.clock.now() < end:
            if stream is not None:
                stream()
            self.wait(0.01)
        if not p.accepted:
            raise FlightAborted(f"{what} refused: {p.describe()}")

    def connect(self) -> None:
        """Wait for the autopilot, fresh telemetry, battery and MC_BAT_SCALE_EN."""
        lk, lim = self.link, self.limits

        def ready() -> bool:
            st = lk.state
            now = self.clock.now()
            return (st.alive and now - st.t_attitude < lim.telemetry_timeout_s
                    and now - st.t_imu < lim.telemetry_timeout_s and now - st.t_velocity < lim.telemetry_timeout_s
                    and st.battery_v > 0 and "MC_BAT_SCALE_EN" in st.params)

        self.poll()
        try:
            self.wait_until(ready, lim.connect_timeout_s, "the autopilot's heartbeat, attitude, IMU, "
                            "velocity, battery and MC_BAT_SCALE_EN")
        except FlightAborted:
            st = lk.state
            missing = [n for n, ok in (("heartbeat", st.alive), ("attitude", st.t_attitude > -math.inf),
                                       ("IMU", st.t_imu > -math.inf), ("velocity", st.t_velocity > -math.inf),
                                       ("battery", st.battery_v > 0), ("MC_BAT_SCALE_EN", "MC_BAT_SCALE_EN" in st.params))
                       if not ok]
            raise FlightAborted(f"autopilot not ready after {lim.connect_timeout_s:g} s: no "
                                f"{', '.join(missing) or 'fresh telemetry'}") from None

    def preflight(self) -> None:
        st, lim = self.link.state, self.limits
        if st.params.get("MC_BAT_SCALE_EN", 0.0) != 0:
            raise FlightAborted("PX4 MC_BAT_SCALE_EN=1 scales thrust with the battery voltage itself, so u_f "
                                "would not be thrust / f_max (eq. C.1); set it to 0 (as in operation) first")
        if st.armed:
            raise FlightAborted("vehicle is already armed; start the calibration from the ground, disarmed")
        if st.landed_state not in (0, 1):
            raise FlightAborted(f"vehicle is not on the ground (landed_state {st.landed_state})")
        if st.battery_v < lim.min_voltage_v:
            raise FlightAborted(f"battery at {st.battery_v:.2f} V, below the {lim.min_voltage_v:g} V needed")
        r33 = quat_to_rot(np.asarray(st.q_enu_flu))[2, 2]   # cos(tilt)
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, r33))))
        if tilt > 10.0:
            raise FlightAborted(f"vehicle tilted {tilt:.0f} deg on the ground")

    def take_control(self, yaw: float) -> None:
        """Pre-stream idle setpoints, arm, switch to OFFBOARD (PX4's required order)."""
        q0 = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])

        def idle() -> None:
            self.command(0.0, q0)

        end = self.clock.now() + self.limits.command_timeout_s
        while not self.link.setpoint_stream_running(self.clock.now()):
            if self.clock.now() > end:
                raise FlightAborted("could not stream setpoints (link down?)")
            idle()
            self.wait(0.02)
        self._await(lambda: self.link.arm(self.clock.now()), "arming", idle)
        self._await(lambda: self.link.set_offboard(self.clock.now()), "OFFBOARD", idle)
        self.wait_until(lambda: (idle(), self.link.state.offboard and self.link.state.armed)[1],
                        self.limits.command_timeout_s, "the heartbeat to show OFFBOARD and armed")

    def release(self, aborted: bool) -> str:
        """After the flight: disarm if landed, else ask PX4 to land. Returns what was done."""
        st = self.link.state
        self.flying = False
        if not st.alive:
            return "link lost: PX4's offboard-loss failsafe takes over"
        if aborted and not st.offboard:
            return "pilot has control; nothing commanded"
        if not st.armed:
            return "vehicle already disarmed"
        if aborted:  # possibly in the air: never cut the thrust, let PX4 land
            self.link.land(self.clock.now())
            self.wait(0.1)
            return "PX4 asked to land (AUTO.LAND)"
        end = self.clock.now() + self.limits.land_detect_s
        while st.landed_state != MAV_LANDED_STATE_ON_GROUND and self.clock.now() < end:
            self.command(0.0, np.asarray(st.q_enu_flu))   # PX4: "Disarming denied: not landed"
            self.wait(0.01)
        p = self.link.disarm(self.clock.now())
        end = self.clock.now() + self.limits.command_timeout_s
        while not p.done and self.clock.now() < end:
            self.command(0.0, np.asarray(st.q_enu_flu))
            self.wait(0.01)
        if p.accepted:
            return "disarmed"
        self.link.land(self.clock.now())
        self.wait(0.1)
        return f"disarm refused ({p.describe()}): PX4 asked to land (AUTO.LAND)"


def fly_over_mavlink(vehicle: MavlinkVehicle, mass: float, profile: FlightProfile = FlightProfile(),
                     *, f_max_nominal: float | None = None, prior: tuple[float, float] = (8.02, -61.66),
                     rate_hz: float = 100.0, gains: PDGains = PDGains(),
                     log: Callable[[str], None] = lambda s: None) -> HoverLog:
    """The sortie: connect, checks, arm, OFFBOARD, PD hover (no integral), land, disarm.

    ``f_max_nominal`` is the fixed normaliser of u_f (eq. C.1); by default the
    ``prior`` calibration (a_f, b_f, Table C.1 quadrotor 1) at the take-off
    voltage. Raises :class:`FlightAborted` (after stopping safely).
    """
    if not (math.isfinite(mass) and mass > 0):
        raise FlightAborted(f"mass = {mass!r}: must be finite and > 0")
    vehicle.connect()
    vehicle.preflight()
    st = vehicle.link.state
    f_nom = f_max_nominal if f_max_nominal is not None else nominal_f_max(st.battery_v, *prior)
    log(f"connected: battery {st.battery_v:.2f} V, nominal f_max {f_nom:.2f} N, hover u_f ≈ {mass * 9.81 / f_nom:.2f}")
    if mass * 9.81 / f_nom > 0.8:
        raise FlightAborted(f"hover would need u_f = {mass * 9.81 / f_nom:.2f} of the nominal f_max {f_nom:.1f} N; "
                            "check --mass and the prior / --f-max-nominal")
    vehicle.origin = np.array(st.p_enu, float)
    vehicle.max_ref_z = profile.altitude
    vehicle.take_control(profile.yaw)
    log("armed, OFFBOARD: flying")
    vehicle.flying = True
    try:
        hl = fly_calibration(vehicle, mass, f_nom, profile, rate_hz, gains)
    except FlightAborted as exc:
        what = vehicle.release(aborted=True)
        raise FlightAborted(f"{exc}; {what}") from None
    except BaseException:
        vehicle.release(aborted=True)
        raise
    log(vehicle.release(aborted=False))
    hl.mass = mass
    return hl
