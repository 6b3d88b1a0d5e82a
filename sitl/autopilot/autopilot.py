"""The built-in PX4-like autopilot of one quadrotor.

A :class:`~sitl.simapi.SimulatorClient`: every autopilot step (250 Hz) it
takes a HIL_SENSOR-like sample from the plant and answers with normalised
motor outputs — the same boundary a real PX4 uses in SITL/HIL. Inside:
estimator (:mod:`.estimator`), commander (arming checks, PX4 custom modes,
offboard-loss failsafe → land), attitude control (3.39), rate PID (3.40),
battery thrust scaling (``MC_BAT_SCALE_EN``) and quad-X mixer (3.41).

Offboard setpoints arrive through :meth:`Autopilot.offboard_attitude` in the
thesis frames (FLU in ENU, collective thrust 0..1): from the MAVLink endpoint
(``SET_ATTITUDE_TARGET``, converted there) or, in lockstep runs, directly.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.model.params import RobotParams
from onboard.model.rotations import quat_to_rot
from sitl.autopilot.attitude import RatePID, rate_setpoint
from sitl.autopilot.estimator import Estimate, Estimator
from sitl.autopilot.mixer import QuadMixer
from sitl.autopilot.params import ParamTable
from sitl.config import SitlConfig
from sitl.airframe import quad_rotor_layout
from sitl.simapi import HilActuatorControls, HilBattery, HilSensor, HilState

Array = NDArray[np.float64]

__all__ = ["Autopilot", "MainMode", "SubMode", "MavResult", "OffboardSetpoint"]


class MainMode(IntEnum):
    """PX4 custom main modes (``px4_custom_mode.h``)."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class SubMode(IntEnum):
    """PX4 AUTO sub-modes."""

    NONE = 0
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


class MavResult(IntEnum):
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


@dataclass(frozen=True)
class OffboardSetpoint:
    time_usec: int  #: autopilot time when it arrived
    quat: Array | None  #: desired attitude FLU → ENU (None: rates only)
    thrust: float  #: collective 0..1
    body_rates: Array | None  #: FLU [rad/s] (None: from attitude)


IDLE_THRUST = 0.05  #: armed on the ground, motors at idle
IN_AIR_HEIGHT_M = 0.25  #: above the arming height: in air (land detector stand-in)


def level_with_yaw(q: Array) -> Array:
    """Level attitude keeping the heading of ``q``."""
    x = quat_to_rot(q)[:, 0]
    yaw = math.atan2(x[1], x[0])
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class Autopilot:
    """PX4-like autopilot of quadrotor ``index`` (sysid = sysid_base + index)."""

    def __init__(self, index: int, params: RobotParams, cfg: SitlConfig | None = None, *, seed: int | None = None):
        self.index = index
        self.cfg = cfg or SitlConfig()
        c = self.cfg
        self.sysid = c.mavlink.sysid_base + index
        self.params = ParamTable(c.autopilot, c.battery, self.sysid)
        pos, spin = quad_rotor_layout(params.arm_length)
        self.mixer = QuadMixer(pos, spin, c.rotors.drag_to_thrust, params.thrust_max)
        g = c.autopilot.gains
        self.pid = RatePID(np.array(g.kp), np.array(g.ki), np.array(g.kd), np.array(g.integrator_limit))
        rng = np.random.default_rng((c.noise.seed if seed is None else seed) * 1000 + 17 + index)
        self.estimator = Estimator(c.noise, rng)
        self.armed = False
        self.main_mode = MainMode.AUTO
        self.sub_mode = SubMode.LOITER
        self.failsafe = False
        self.now_usec = 0
        self.setpoint: OffboardSetpoint | None = None
        self.battery: HilBattery | None = None
        self.estimate: Estimate | None = None
        self.controls = np.zeros(4)
        self.thrust_u = 0.0  #: collective actually commanded (after scaling)
        self.attitude_target = np.array([1.0, 0.0, 0.0, 0.0])
        self.rate_target = np.zeros(3)
        self.status_texts: deque[tuple[int, str]] = deque(maxlen=32)  #: (severity, text)
        self._home_z = 0.0
        self._land_start_usec = 0
        self._land_thrust = 0.0
        self._hover_thrust = 0.4
        self._saturated = False
        self._last_usec: int | None = None
        self._gains_version = -1

    # -- commander ----------------------------------------------------------
    def custom_mode(self) -> int:
        """HEARTBEAT ``custom_mode`` as PX4 packs it (main << 16 | sub << 24)."""
        return (int(self.main_mode) << 16) | (int(self.sub_mode) << 24)

    @property
    def landed(self) -> bool:
        if not self.armed:
            return True
        est = self.estimate
        return est is None or est.position_m[2] < self._home_z + IN_AIR_HEIGHT_M

    def _text(self, severity: int, text: str) -> None:
        self.status_texts.append((severity, text))

    def _offboard_signal(self) -> bool:
        sp = self.setpoint
        return sp is not None and self.now_usec - sp.time_usec <= self.params.value("COM_OF_LOSS_T") * 1e6

    def arm(self, force: bool = False) -> MavResult:
        """Arm after PX4-like pre-arm checks (``force`` skips them, as 21196 does)."""
        if self.armed:
            return MavResult.ACCEPTED
        if not force:
            reason = self._prearm_failure()
            if reason:
                self._text(4, f"Arming denied: {reason}")
                return MavResult.DENIED
        self.armed = True
        self.failsafe = False
        self._home_z = float(self.estimate.position_m[2]) if self.estimate is not None else 0.0
        self.pid.reset()
        self._text(6, "Armed by external command")
        return MavResult.ACCEPTED

    def _prearm_failure(self) -> str:
        est, bat = self.estimate, self.battery
        if est is None:
            return "no estimate yet"
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, quat_to_rot(est.quat)[2, 2]))))
        if tilt > self.cfg.autopilot.max_tilt_deg:
            return f"attitude tilted {tilt:.0f} deg"
        if bat is None or bat.remaining < 0.1:
            return "battery low"
        if self.main_mode == MainMode.AUTO and self.sub_mode == SubMode.LAND:
            return "in land mode"
        if self.main_mode == MainMode.OFFBOARD and not self._offboard_signal():
            return "no offboard signal"
        return ""

    def disarm(self, force: bool = False) -> MavResult:
        if not self.armed:
            return MavResult.ACCEPTED
        if not force and not self.landed:
            self._text(4, "Disarming denied: not landed")
            return MavResult.DENIED
        self.armed = False
        self.controls = np.zeros(4)
        self._text(6, "Disarmed by external command")
        return MavResult.ACCEPTED

    def set_mode(self, main: int, sub: int = 0) -> MavResult:
        """Switch PX4 custom mode; OFFBOARD needs a live setpoint stream (PX4)."""
        try:
            mm = MainMode(main)
        except ValueError:
            return MavResult.UNSUPPORTED
        if mm == MainMode.OFFBOARD:
            if not self._offboard_signal():
                self._text(4, "Switching to Offboard is currently not available")
                return MavResult.TEMPORARILY_REJECTED
            self.main_mode, self.sub_mode = mm, SubMode.NONE
            self.failsafe = False
            return MavResult.ACCEPTED
        if mm == MainMode.AUTO:
            try:
                sm = SubMode(sub)
            except ValueError:
                return MavResult.UNSUPPORTED
            if sm == SubMode.LAND:
                self.land()
                return MavResult.ACCEPTED
            if sm in (SubMode.LOITER, SubMode.READY):
                self.main_mode, self.sub_mode = mm, SubMode.LOITER
                return MavResult.ACCEPTED
            return MavResult.UNSUPPORTED
        if mm in (MainMode.MANUAL, MainMode.STABILIZED, MainMode.POSCTL, MainMode.ALTCTL):
            # without RC these behave like hold: level attitude, idle (documented)
            self.main_mode, self.sub_mode = mm, SubMode.NONE
            return MavResult.ACCEPTED
        return MavResult.UNSUPPORTED

    def land(self) -> None:
        """AUTO.LAND: level attitude, thrust ramped down from the hover value, then disarm."""
        if not (self.main_mode == MainMode.AUTO and self.sub_mode == SubMode.LAND):
            self._land_start_usec = self.now_usec
            self._land_thrust = self.cfg.autopilot.land_descent_thrust * self._hover_thrust
        self.main_mode, self.sub_mode = MainMode.AUTO, SubMode.LAND

    def offboard_attitude(
        self, quat: ArrayLike | None, thrust: float, body_rates: ArrayLike | None = None
    ) -> None:
        """Attitude (FLU → ENU) / body-rate setpoint with collective thrust 0..1."""
        q = None if quat is None else np.asarray(quat, float) / np.linalg.norm(quat)
        r = None if body_rates is None else np.asarray(body_rates, float)
        self.setpoint = OffboardSetpoint(self.now_usec, q, float(np.clip(thrust, 0.0, 1.0)), r)

    # -- simulator client -----------------------------------------------------
    def handle_sensors(self, sensor: HilSensor, state: HilState, battery: HilBattery) -> HilActuatorControls:
        """One autopilot step (the simulator's lockstep answer)."""
        dt = 1.0 / self.cfg.autopilot.rate_hz if self._last_usec is None else (sensor.time_usec - self._last_usec) * 1e-6
        dt = max(dt, 1e-6)
        self._last_usec = sensor.time_usec
        self.now_usec = sensor.time_usec
        est = self.estimator.update(sensor, state)
        self.estimate = est
        self.battery = battery
        if not self.armed:
            self.pid.reset()
            self.controls = np.zeros(4)
            self.thrust_u = 0.0
            return HilActuatorControls(self.now_usec, self.controls.copy(), False)

        if self.main_mode == MainMode.OFFBOARD and not self._offboard_signal():
            self.failsafe = True
            self._text(2, "Failsafe: offboard control lost, landing")
            self.land()

        rates_sp: Array | None = None
        if self.main_mode == MainMode.OFFBOARD and self.setpoint is not None:
            sp = self.setpoint
            thrust = sp.thrust
            if sp.quat is not None:
                q_d = sp.quat
            else:
                q_d = est.quat
                rates_sp = sp.body_rates
            if sp.body_rates is not None and sp.quat is not None:
                rates_sp = None  # attitude wins (PX4: rates ignored when attitude given)
            if thrust > 0.15:
                self._hover_thrust = 0.98 * self._hover_thrust + 0.02 * thrust
        elif self.main_mode == MainMode.AUTO and self.sub_mode == SubMode.LAND:
            q_d = level_with_yaw(est.quat)
            T = self.cfg.autopilot.land_duration_s
            elapsed = (self.now_usec - self._land_start_usec) * 1e-6
            thrust = self._land_thrust * max(0.0, 1.0 - elapsed / T)
            if elapsed >= T:
                self.armed = False
                self._text(6, "Landing complete, disarmed")
                self.controls = np.zeros(4)
                return HilActuatorControls(self.now_usec, self.controls.copy(), False)
        else:
            q_d = level_with_yaw(est.quat)
            thrust = IDLE_THRUST

        if self._gains_version != self.params.version:
            self._refresh_gains()
        if rates_sp is None:
            rates_sp = rate_setpoint(est.quat, q_d, self._tau, self._rate_max)
        self.attitude_target = q_d
        self.rate_target = rates_sp
        torque = self.pid.update(rates_sp, est.omega_rad_s, dt, integrate=(thrust > 0.15 and not self._saturated))
        scale = self._battery_scale()
        self.thrust_u = min(1.0, thrust * scale)
        u, self._saturated = self.mixer.mix(self.thrust_u, torque * scale)
        self.controls = u
        return HilActuatorControls(self.now_usec, u.copy(), True)

    def _refresh_gains(self) -> None:
        """Attitude/rate gains from the PX4-named parameters (MC_*_P = 1/τ, MC_*RATE_*)."""
        p = self.params
        self._tau = np.array([1.0 / max(1e-6, p.value(k)) for k in ("MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P")])
        self._rate_max = np.array(self.cfg.autopilot.gains.rate_max)
        axes = ("ROLL", "PITCH", "YAW")
        self.pid.kp = np.array([p.value(f"MC_{a}RATE_P") for a in axes])
        self.pid.ki = np.array([p.value(f"MC_{a}RATE_I") for a in axes])
        self.pid.kd = np.array([p.value(f"MC_{a}RATE_D") for a in axes])
        self._gains_version = p.version

    def _battery_scale(self) -> float:
        """PX4's battery thrust scaling (MC_BAT_SCALE_EN): V_charged / V_cell, 1..1.3."""
        if int(self.params.value("MC_BAT_SCALE_EN")) == 0 or self.battery is None:
            return 1.0
        b = self.battery
        v_cell = b.voltage_v / max(1, b.cells)
        if v_cell <= 0:
            return 1.0
        return float(np.clip(self.params.value("BAT1_V_CHARGED") / v_cell, 1.0, 1.3))
