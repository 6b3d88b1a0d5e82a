"""The built-in PX4-like autopilot of one quadrotor.

A :class:`~sitl.simapi.SimulatorClient`: every autopilot step (250 Hz) it
takes a HIL_SENSOR-like sample from the plant and answers with normalised
motor outputs — the same boundary a real PX4 uses in SITL/HIL. Inside:
estimator (:mod:`.estimator`), commander (arming checks and result codes,
PX4 custom modes and their requirements, offboard-loss action per
``COM_OBL_RC_ACT``, auto-disarm), PX4's land detector (:mod:`.land_detector`),
position/velocity control for Hold, Takeoff, Land and Return
(:mod:`.position`), attitude control (3.39), rate PID (3.40), battery thrust
scaling (``MC_BAT_SCALE_EN``) and quad-X mixer (3.41). Behaviour follows
PX4's ``Commander.cpp``, ``failsafe.cpp``, ``MulticopterLandDetector.cpp``,
``FlightTaskAuto`` and is checked against real PX4 SITL by
``tests/conformance`` (docs/hil.md, "Conformance").

Offboard setpoints arrive through :meth:`Autopilot.offboard_attitude` in the
thesis frames (FLU in ENU, collective thrust 0..1): from the MAVLink endpoint
(``SET_ATTITUDE_TARGET``, converted there) or, in lockstep runs, directly.
"""

from __future__ import annotations

import dataclasses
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
from sitl.autopilot.land_detector import LandDetector, LandDetectorParams
from sitl.autopilot.position import PositionController, attitude_from_thrust
from sitl.autopilot.mixer import QuadMixer
from sitl.autopilot.params import ParamTable
from sitl.config import SitlConfig
from sitl.airframe import quad_rotor_layout
from sitl.simapi import HilActuatorControls, HilBattery, HilSensor, HilState

Array = NDArray[np.float64]

__all__ = ["Autopilot", "MainMode", "SubMode", "MavResult", "OffboardSetpoint", "LANDED_ON_GROUND",
           "LANDED_IN_AIR", "LANDED_TAKEOFF", "LANDED_LANDING"]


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


IDLE_THRUST = 0.0  #: armed, not flying: motors at idle (PX4: zero thrust setpoint until takeoff)
IN_AIR_HEIGHT_M = 0.25  #: kept for importers; the land detector (:mod:`.land_detector`) decides now
DESCENT_VZ = 0.3  #: a descent faster than this is "commanded descent" for the land detector [m/s]

#: MAV_LANDED_STATE values (``EXTENDED_SYS_STATE.landed_state``)
LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 1, 2, 3, 4

_MODE_NAMES = {MainMode.MANUAL: "Manual", MainMode.ALTCTL: "Altitude", MainMode.POSCTL: "Position",
               MainMode.ACRO: "Acro", MainMode.OFFBOARD: "Offboard", MainMode.STABILIZED: "Stabilized"}
_MANUAL_MODES = (MainMode.MANUAL, MainMode.ALTCTL, MainMode.POSCTL, MainMode.ACRO, MainMode.STABILIZED)
_AUTO_SUBS = {SubMode.TAKEOFF: SubMode.TAKEOFF, SubMode.LOITER: SubMode.LOITER,
              SubMode.RTL: SubMode.RTL, SubMode.LAND: SubMode.LAND}


def level_with_yaw(q: Array) -> Array:
    """Level attitude keeping the heading of ``q``."""
    x = quat_to_rot(q)[:, 0]
    yaw = math.atan2(x[1], x[0])
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _yaw_of(q: Array) -> float:
    x = quat_to_rot(q)[:, 0]
    return math.atan2(x[1], x[0])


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
        #: in the offboard-loss fallback, OFFBOARD still the intended mode (PX4's user_intended_mode)
        self._offboard_fallback = False
        self.now_usec = 0
        self.setpoint: OffboardSetpoint | None = None
        self.battery: HilBattery | None = None
        self.estimate: Estimate | None = None
        self.controls = np.zeros(4)
        self.thrust_u = 0.0  #: collective actually commanded (after scaling)
        self.attitude_target = np.array([1.0, 0.0, 0.0, 0.0])
        self.rate_target = np.zeros(3)
        self.status_texts: deque[tuple[int, str]] = deque(maxlen=32)  #: (severity, text)
        self.home_m: Array | None = None  #: ENU position at arming (PX4 sets home on arming)
        self._home_z = 0.0
        self._hover_thrust = float(self.params.value("MPC_THR_HOVER"))
        self._saturated = False
        self._last_usec: int | None = None
        self._gains_version = -1
        self._ld_version = -1
        self.land_detector = LandDetector()
        self.posctl = PositionController(hover_thrust=self._hover_thrust)
        self._flying = False  #: takeoff state "flight" (PX4 TakeoffHandling)
        self._taken_off = False  #: since arming (COM_DISARM_LAND vs COM_DISARM_PRFLT)
        self._armed_usec = 0
        self._landed_usec = 0
        self._pos_sp = np.full(3, np.nan)  #: AUTO position setpoint (NaN: velocity-controlled axis)
        self._yaw_sp = 0.0
        self._vz_sp = 0.0
        self._terminated = False
        self._manual_usec: int | None = None
        self.manual_input = np.array([0.0, 0.0, 0.5, 0.0])  #: MANUAL_CONTROL x, y, z (0..1), r

    # -- commander ----------------------------------------------------------
    def custom_mode(self) -> int:
        """HEARTBEAT ``custom_mode`` as PX4 packs it (main << 16 | sub << 24)."""
        return (int(self.main_mode) << 16) | (int(self.sub_mode) << 24)

    @property
    def landed(self) -> bool:
        """On the ground: disarmed, or the land detector says landed (PX4 ``vehicle_land_detected.landed``)."""
        return not self.armed or self.land_detector.landed

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE as PX4's EXTENDED_SYS_STATE stream derives it: ON_GROUND (1) when landed,
        else TAKEOFF (3) / LANDING (4) in AUTO.TAKEOFF / AUTO.LAND, else IN_AIR (2)."""
        if self.landed:
            return LANDED_ON_GROUND
        if self.main_mode == MainMode.AUTO and self.sub_mode == SubMode.TAKEOFF:
            return LANDED_TAKEOFF
        if self.main_mode == MainMode.AUTO and self.sub_mode == SubMode.LAND:
            return LANDED_LANDING
        return LANDED_IN_AIR

    def _text(self, severity: int, text: str) -> None:
        self.status_texts.append((severity, text))

    def _offboard_signal(self) -> bool:
        sp = self.setpoint
        return sp is not None and self.now_usec - sp.time_usec <= self.params.value("COM_OF_LOSS_T") * 1e6

    def manual_control(self, x: float, y: float, z: float, r: float) -> None:
        """A MANUAL_CONTROL sample (x, y, r in −1..1, z throttle 0..1): the manual-control source
        PX4 accepts from MAVLink when ``COM_RC_IN_MODE`` is 1, 2 or 3."""
        v = np.array([x, y, z, r], float)
        if not np.all(np.isfinite(v)):
            raise ValueError("non-finite manual control")
        self.manual_input = np.clip(v, [-1, -1, 0, -1], [1, 1, 1, 1])
        self._manual_usec = self.now_usec

    def _manual_ok(self) -> bool:
        """Manual control present (PX4 ``manual_control_signal_lost`` false)."""
        if int(self.params.value("COM_RC_IN_MODE")) not in (1, 2, 3) or self._manual_usec is None:
            return False
        return self.now_usec - self._manual_usec <= self.params.value("COM_RC_LOSS_T") * 1e6

    def _can_run(self, mm: MainMode, sm: SubMode) -> str:
        """Why mode (mm, sm) cannot run now ("" if it can), as PX4's mode requirements."""
        if mm == MainMode.OFFBOARD and not self._offboard_signal():
            return "no offboard signal"
        if mm in _MANUAL_MODES and not self._manual_ok():
            return "no manual control"
        if mm == MainMode.AUTO and self.estimate is None:
            return "no position estimate"
        return ""

    def arm(self, force: bool = False) -> MavResult:
        """Arm after PX4-like pre-arm checks (``force`` skips them, as 21196 does).
        Refused: TEMPORARILY_REJECTED (Commander ``arm``: TRANSITION_DENIED)."""
        if self.armed:
            return MavResult.ACCEPTED
        if not force:
            reason = self._prearm_failure()
            if reason:
                self._text(4, f"Arming denied: {reason}")
                return MavResult.TEMPORARILY_REJECTED
        self.armed = True
        self.failsafe = self._offboard_fallback = False
        self._terminated = False
        est = self.estimate
        self.home_m = est.position_m.copy() if est is not None else np.zeros(3)
        self._home_z = float(self.home_m[2])
        self._armed_usec = self.now_usec
        self._taken_off = False
        self._flying = False
        self.land_detector.reset_landed()
        self.pid.reset()
        self.posctl.reset(self._hover_thrust)
        self._enter(self.main_mode, self.sub_mode)
        self._text(6, "Armed by external command")
        return MavResult.ACCEPTED

    def prearm_ok(self) -> bool:
        """All pre-arm checks pass (SYS_STATUS ``MAV_SYS_STATUS_PREARM_CHECK`` health bit)."""
        return not self._prearm_failure()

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
        why = self._can_run(self.main_mode, self.sub_mode)
        return why

    def disarm(self, force: bool = False) -> MavResult:
        """Disarm; in the air only when forced (Commander: "Disarming denied: not landed")."""
        if not self.armed:
            return MavResult.ACCEPTED
        if not force and not self.landed:
            self._text(4, "Disarming denied: not landed")
            return MavResult.TEMPORARILY_REJECTED
        self._disarm("Disarmed by external command")
        return MavResult.ACCEPTED

    def _disarm(self, text: str) -> None:
        self.armed = False
        self._flying = False
        self.controls = np.zeros(4)
        self.thrust_u = 0.0
        self.land_detector.reset_landed()
        self._text(6, text)

    def set_mode(self, main: int, sub: int = 0) -> MavResult:
        """Switch PX4 custom mode (Commander ``handle_command`` DO_SET_MODE + ``UserModeIntention``).

        Disarmed, every mode PX4 knows is accepted; armed, the mode must be able to run:
        OFFBOARD needs a live setpoint stream, the manual modes manual control
        (``COM_RC_IN_MODE``). Refusals and unknown modes: TEMPORARILY_REJECTED.
        """
        try:
            mm = MainMode(int(main))
        except (ValueError, TypeError, OverflowError):
            self._text(4, "Unsupported main mode")
            return MavResult.TEMPORARILY_REJECTED
        sm = SubMode.NONE
        if mm == MainMode.AUTO:
            try:
                sm = _AUTO_SUBS[SubMode(int(sub))]
            except (ValueError, KeyError, TypeError, OverflowError):
                self._text(4, "Unsupported auto mode")
                return MavResult.TEMPORARILY_REJECTED
        if self.armed:
            why = self._can_run(mm, sm)
            if why:
                name = _MODE_NAMES.get(mm, "Auto")
                self._text(4, f"Switching to {name} is currently not available")
                return MavResult.TEMPORARILY_REJECTED
        self.failsafe = self._offboard_fallback = False  # a new intended mode
        self._terminated = False
        self._enter(mm, sm)
        return MavResult.ACCEPTED

    def _enter(self, mm: MainMode, sm: SubMode) -> None:
        """Become mode (mm, sm) and set its setpoints (FlightTaskAuto / navigator on activation)."""
        was = (self.main_mode, self.sub_mode)
        self.main_mode, self.sub_mode = mm, sm
        est = self.estimate
        if est is None or (was == (mm, sm) and self.armed and self._flying):
            return
        p = est.position_m
        self._yaw_sp = _yaw_of(est.quat)
        home = self.home_m if self.home_m is not None else p
        if mm == MainMode.AUTO and sm == SubMode.TAKEOFF:
            self._pos_sp = np.array([p[0], p[1], max(p[2], float(home[2]) + self.params.value("MIS_TAKEOFF_ALT"))])
        elif mm == MainMode.AUTO and sm == SubMode.LAND:
            self._pos_sp = np.array([p[0], p[1], np.nan])
        elif mm == MainMode.AUTO and sm == SubMode.RTL:
            self._pos_sp = np.array([home[0], home[1], max(p[2], float(home[2]) + self.params.value("RTL_RETURN_ALT"))])
        else:  # Hold and the position/altitude modes: here, braking to the current position
            self._pos_sp = p.copy()
        if self._flying:  # from the hover thrust learned so far (in OFFBOARD too: line ~420)
            self.posctl.reset(self._hover_thrust)

    def land(self) -> None:
        """AUTO.LAND: descend at MPC_LAND_SPEED under vertical-speed control; the land detector
        then disarms (COM_DISARM_LAND)."""
        if not (self.main_mode == MainMode.AUTO and self.sub_mode == SubMode.LAND):
            self._enter(MainMode.AUTO, SubMode.LAND)
        self.failsafe = self.failsafe and self.main_mode == MainMode.AUTO
        self._offboard_fallback = False  # AUTO.LAND is now the intended mode

    def offboard_attitude(
        self, quat: ArrayLike | None, thrust: float, body_rates: ArrayLike | None = None
    ) -> None:
        """Attitude (FLU → ENU) / body-rate setpoint with collective thrust 0..1.
        The quaternion is normalised, not checked (PX4 ``handle_message_set_attitude_target``)."""
        q = None
        if quat is not None:
            q = np.asarray(quat, float)
            n = float(np.linalg.norm(q))
            if not (math.isfinite(n) and n > 1e-6):
                raise ValueError(f"quaternion {q.tolist()} cannot be normalised")
            q = q / n
        r = None if body_rates is None else np.asarray(body_rates, float)
        if not math.isfinite(thrust):
            raise ValueError(f"non-finite thrust {thrust}")
        self.setpoint = OffboardSetpoint(self.now_usec, q, float(np.clip(thrust, 0.0, 1.0)), r)

    def _offboard_lost(self) -> None:
        """Offboard loss at COM_OF_LOSS_T: the COM_OBL_RC_ACT action at once (failsafe.cpp
        ``fromOffboardLossActParam``; no COM_FAIL_ACT_T hold for this failsafe). Position, Altitude
        and Stabilized fall back to Hold without manual control (``Action::FallbackPosCtrl`` chain).
        As in PX4 (``Failsafe::checkModeFallback``), OFFBOARD stays the intended mode: the fallback
        clears and the vehicle is back in OFFBOARD once setpoints return, unless a mode or land
        command came in between (:meth:`handle_sensors`)."""
        act = int(self.params.value("COM_OBL_RC_ACT"))
        self.failsafe = True
        self._offboard_fallback = act not in (6, 7)  # a mode fallback: it clears when setpoints return
        manual = self._manual_ok()
        if act in (0, 1, 2) and manual:
            mm = (MainMode.POSCTL, MainMode.ALTCTL, MainMode.STABILIZED)[act]
            self._text(2, f"Failsafe: offboard control lost, {_MODE_NAMES[mm].lower()} mode")
            self._enter(mm, SubMode.NONE)
        elif act in (0, 1, 2, 5):
            self._text(2, "Failsafe: offboard control lost, holding")
            self._enter(MainMode.AUTO, SubMode.LOITER)
        elif act == 3:
            self._text(2, "Failsafe: offboard control lost, returning")
            self._enter(MainMode.AUTO, SubMode.RTL)
        elif act == 6:
            self._text(0, "Failsafe: offboard control lost, flight termination")
            self._terminated = True
            self.main_mode, self.sub_mode = MainMode.MANUAL, SubMode.NONE
        elif act == 7:
            self._text(2, "Failsafe: offboard control lost, disarming")
            self._disarm("Disarmed by failsafe (offboard control lost)")
        else:
            self._text(2, "Failsafe: offboard control lost, landing")
            self._enter(MainMode.AUTO, SubMode.LAND)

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

        if self._offboard_fallback and self._offboard_signal() and self.armed:
            self._offboard_fallback = self.failsafe = False
            self._text(6, "Offboard control regained")
            self._enter(MainMode.OFFBOARD, SubMode.NONE)
        if self.main_mode == MainMode.OFFBOARD and not self._offboard_signal():
            self._offboard_lost()
            if not self.armed:
                return HilActuatorControls(self.now_usec, self.controls.copy(), False)
        if self._terminated:
            self.controls = np.zeros(4)
            self.thrust_u = 0.0
            return HilActuatorControls(self.now_usec, self.controls.copy(), True)

        rates_sp: Array | None = None
        climb_ctl = False
        mm = self.main_mode
        if mm == MainMode.OFFBOARD and self.setpoint is not None:
            sp = self.setpoint
            thrust = sp.thrust
            if sp.quat is not None:
                q_d = sp.quat
            else:
                q_d = est.quat
                rates_sp = sp.body_rates
            if thrust > 0.15:
                self._hover_thrust = 0.98 * self._hover_thrust + 0.02 * thrust
        elif mm == MainMode.AUTO or mm in (MainMode.POSCTL, MainMode.ALTCTL):
            climb_ctl = True
            q_d, thrust = self._auto(est, dt)
        else:  # Manual / Stabilized / Acro with manual control: level, stick throttle
            q_d = level_with_yaw(est.quat)
            thrust = float(self.manual_input[2]) if self._manual_ok() else 0.0

        self._detect_land(est, climb_ctl)
        if not self.armed:
            return HilActuatorControls(self.now_usec, self.controls.copy(), False)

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

    def _auto(self, est: Estimate, dt: float) -> tuple[Array, float]:
        """Hold / Takeoff / Land / Return (and POSCTL/ALTCTL as position hold): attitude, thrust."""
        sm = self.sub_mode if self.main_mode == MainMode.AUTO else SubMode.LOITER
        p, v = est.position_m, est.velocity_m_s
        home_z = self._home_z
        vz_lim = None
        vel_ff = np.zeros(3)
        pos_sp = self._pos_sp
        if sm == SubMode.TAKEOFF:
            if not self._flying:
                self._flying = True
                self.posctl.reset(self._hover_thrust)
            vz_lim = (self.params.value("MPC_LAND_SPEED"), self.params.value("MPC_TKO_SPEED"))
            if abs(p[2] - pos_sp[2]) < 0.8:  # NAV_MC_ALT_RAD: takeoff done, loiter there
                target = pos_sp.copy()
                self._enter(MainMode.AUTO, SubMode.LOITER)
                self._pos_sp = target
        elif sm == SubMode.LAND:
            h = p[2] - home_z
            land, fast = self.params.value("MPC_LAND_SPEED"), self.posctl.gains.z_vel_max_dn
            alt1, alt2 = 10.0, 5.0  # MPC_LAND_ALT1, MPC_LAND_ALT2: slow down below them
            vz = land if h <= alt2 else (fast if h >= alt1 else land + (fast - land) * (h - alt2) / (alt1 - alt2))
            vel_ff = np.array([0.0, 0.0, -vz])
            pos_sp = np.array([pos_sp[0], pos_sp[1], np.nan])
        elif sm == SubMode.RTL and math.hypot(p[0] - pos_sp[0], p[1] - pos_sp[1]) < 1.0 and abs(p[2] - pos_sp[2]) < 1.0:
            self._enter(MainMode.AUTO, SubMode.LAND)
            return self._auto(est, dt)
        self._vz_sp = float(vel_ff[2]) if not np.isfinite(pos_sp[2]) else 0.0
        if not self._flying:
            return level_with_yaw(est.quat), IDLE_THRUST  # on the ground: no takeoff in Hold/Land
        ld = self.land_detector
        if ld.ground_contact.state and not ld.landed and sm != SubMode.TAKEOFF:
            # MulticopterPositionControl: flying but ground contact: no thrust, no integrator windup
            self.posctl.reset()
            return level_with_yaw(est.quat), self.posctl.gains.thr_min
        thrust, z_b = self.posctl.update(p, v, dt, pos_sp=pos_sp, vel_ff=vel_ff, vz_limits=vz_lim)
        self._hover_thrust = self.posctl.effective_hover()
        return attitude_from_thrust(z_b, self._yaw_sp), thrust

    def _detect_land(self, est: Estimate, climb_ctl: bool) -> None:
        """Land detector step, takeoff/landing bookkeeping, auto-disarm (Commander
        ``COM_DISARM_LAND`` after a flight, ``COM_DISARM_PRFLT`` if no takeoff)."""
        if self._ld_version != self.params.version:
            pv = self.params.value
            self.land_detector.p = LandDetectorParams(
                pv("LNDMC_TRIG_TIME"), pv("LNDMC_Z_VEL_MAX"), pv("LNDMC_XY_VEL_MAX"), pv("LNDMC_ROT_MAX"),
                pv("MPC_THR_MIN"), pv("MPC_MANTHR_MIN"))
            t = int(pv("LNDMC_TRIG_TIME") * 1e6 / 3)
            for h in (self.land_detector.ground_contact, self.land_detector.maybe_landed, self.land_detector.landed_h):
                h.time_true_us = t
            self._ld_version = self.params.version
        v = est.velocity_m_s
        w = est.omega_rad_s
        a = est.acc_m_s2
        was = self.land_detector.landed
        landed = self.land_detector.update(
            self.now_usec, armed=True, throttle=self.thrust_u, hover_thrust=self._hover_thrust, vz=float(v[2]),
            vxy=math.hypot(v[0], v[1]), rate_xy=math.hypot(w[0], w[1]),
            acc_norm=math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), climb_rate_control=climb_ctl,
            in_descend=self._vz_sp < -DESCENT_VZ)
        if not landed:
            if was:
                self._taken_off = True
                self._flying = True
            return
        if not was:
            self._landed_usec = self.now_usec
            self._flying = False
        pv = self.params.value
        if self._taken_off:
            t = pv("COM_DISARM_LAND")
            if t > 0 and self.now_usec - self._landed_usec >= t * 1e6:
                self._disarm("Disarmed by landing")
        else:
            t = pv("COM_DISARM_PRFLT")
            if t > 0 and self.now_usec - self._armed_usec >= t * 1e6:
                self._disarm("Disarmed by auto preflight disarming")

    def _refresh_gains(self) -> None:
        """Attitude/rate and horizontal position gains from the PX4-named parameters
        (MC_*_P = 1/τ, MC_*RATE_*, MPC_XY_P, MPC_XY_VEL_P_ACC)."""
        p = self.params
        self._tau = np.array([1.0 / max(1e-6, p.value(k)) for k in ("MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P")])
        self._rate_max = np.array(self.cfg.autopilot.gains.rate_max)
        axes = ("ROLL", "PITCH", "YAW")
        self.pid.kp = np.array([p.value(f"MC_{a}RATE_P") for a in axes])
        self.pid.ki = np.array([p.value(f"MC_{a}RATE_I") for a in axes])
        self.pid.kd = np.array([p.value(f"MC_{a}RATE_D") for a in axes])
        self.posctl.gains = dataclasses.replace(self.posctl.gains, xy_p=p.value("MPC_XY_P"),
                                                xy_vel_p=p.value("MPC_XY_VEL_P_ACC"))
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
