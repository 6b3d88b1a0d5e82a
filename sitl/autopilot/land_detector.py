"""PX4's multicopter land detector (``src/modules/land_detector/MulticopterLandDetector.cpp``).

Three stages, each a hysteresis that turns true only after its condition held
for ``LNDMC_TRIG_TIME / 3`` and turns false at once (``LandDetector.cpp``,
``systemlib/hysteresis``):

1. **ground contact**: low throttle (``MPC_THR_MIN + 0.3 (hover − min)``), no
   vertical motion (``|v_z| <= LNDMC_Z_VEL_MAX``, 2.5× wider once maybe
   landed), no horizontal motion (``LNDMC_XY_VEL_MAX``); with climb-rate
   control (Hold, Land, Takeoff) also a commanded descent;
2. **maybe landed**: ground contact and throttle at the minimum
   (``MPC_THR_MIN + 0.1 (hover − min)``, or ``MPC_MANTHR_MIN + 0.01`` without
   climb-rate control, e.g. offboard attitude), no rotation (roll/pitch rate
   below ``LNDMC_ROT_MAX``, 2.5× wider once maybe landed), no free fall;
3. **landed**: maybe landed for another ``LNDMC_TRIG_TIME / 3``.

Disarmed is always landed. Pure Python scalars: it runs every autopilot step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Hysteresis", "LandDetector", "LandDetectorParams"]


class Hysteresis:
    """True after the input held true for ``time_true_us``; false at once (PX4 ``systemlib::Hysteresis``)."""

    __slots__ = ("state", "time_true_us", "_since")

    def __init__(self, state: bool, time_true_us: int) -> None:
        self.state = state
        self.time_true_us = time_true_us
        self._since: int | None = None

    def update(self, value: bool, now_us: int) -> bool:
        if not value:
            self.state, self._since = False, None
        elif not self.state:
            if self._since is None:
                self._since = now_us
            if now_us - self._since >= self.time_true_us:
                self.state = True
        return self.state

    def force(self, state: bool) -> None:
        self.state, self._since = state, None


@dataclass(frozen=True)
class LandDetectorParams:
    trig_time_s: float = 1.0  #: LNDMC_TRIG_TIME
    z_vel_max: float = 0.25  #: LNDMC_Z_VEL_MAX [m/s]
    xy_vel_max: float = 1.5  #: LNDMC_XY_VEL_MAX [m/s]
    rot_max_deg_s: float = 20.0  #: LNDMC_ROT_MAX
    thr_min: float = 0.12  #: MPC_THR_MIN
    manthr_min: float = 0.08  #: MPC_MANTHR_MIN


class LandDetector:
    """Ground contact → maybe landed → landed, from throttle and motion."""

    FREEFALL_ACC = 2.0  #: |specific force| below this: free fall (``_get_freefall_state``)

    def __init__(self, p: LandDetectorParams | None = None) -> None:
        self.p = p or LandDetectorParams()
        t = int(self.p.trig_time_s * 1e6 / 3)
        self.ground_contact = Hysteresis(True, t)
        self.maybe_landed = Hysteresis(True, t)
        self.landed_h = Hysteresis(True, t)
        self.freefall = Hysteresis(False, 300_000)  # FREEFALL_TRIGGER_TIME_US

    @property
    def landed(self) -> bool:
        return self.landed_h.state

    def reset_landed(self) -> None:
        """Disarmed: landed (PX4: every stage is true while disarmed)."""
        for h in (self.ground_contact, self.maybe_landed, self.landed_h):
            h.force(True)

    def update(self, now_us: int, *, armed: bool, throttle: float, hover_thrust: float, vz: float, vxy: float,
               rate_xy: float, acc_norm: float, climb_rate_control: bool, in_descend: bool) -> bool:
        """One step; returns ``landed``. ``vz``/``vxy`` [m/s], ``rate_xy`` [rad/s], ``acc_norm`` [m/s²]."""
        if not armed:
            self.reset_landed()
            self.freefall.force(False)
            return True
        p = self.p
        ff = self.freefall.update(acc_norm < self.FREEFALL_ACC, now_us)
        maybe = self.maybe_landed.state
        vz_max = p.z_vel_max * (2.5 if maybe else 1.0)
        low_thr = throttle <= p.thr_min + (hover_thrust - p.thr_min) * 0.3
        contact = low_thr and abs(vz) <= vz_max and vxy <= p.xy_vel_max
        if climb_rate_control and not maybe and not self.landed_h.state:
            contact = contact and in_descend  # ground contact needs a commanded descent
        gc = self.ground_contact.update(contact, now_us)
        min_thr = (p.thr_min + (hover_thrust - p.thr_min) * 0.1) if climb_rate_control else p.manthr_min + 0.01
        rot_max = math.radians(p.rot_max_deg_s) * (2.5 if maybe else 1.0)
        ml = throttle <= min_thr and not ff and rate_xy <= rot_max and gc
        self.maybe_landed.update(ml, now_us)
        return self.landed_h.update(self.maybe_landed.state, now_us)
