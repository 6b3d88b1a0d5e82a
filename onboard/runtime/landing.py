"""The agent's landing: a descent that ends in a touchdown the autopilot can detect.

PX4's land detector (``MulticopterLandDetector``) declares "landed" only with
low throttle and no vertical motion; an agent that keeps asking for a descent
speed on the ground keeps its thrust near hover and is never seen landed
(issue 15: with real PX4 the agents never disarmed). So, pure and with time as
an argument:

1. **descent** at the failsafe section's ``descent_rate_mps``, slowed to ``slow_rate_mps`` in the last
   ``slow_below_m`` above the ground (the height at arming, from the
   autopilot's local position) for a soft touchdown; a failsafe landing
   descends at the autopilot's ``MPC_LAND_SPEED`` instead, as its AUTO.LAND;
2. **contact**, from the agent's own estimate: the vertical speed stays below
   ``contact_speed_mps`` for ``contact_time_s`` while a descent is commanded
   (at least ``min_descent_s`` into the landing, and not higher than
   ``contact_max_height_m`` above the ground when that height is known);
3. **together**: the agent says so in its ζ_i (``touchdown``) and keeps
   descending until every peer says so too (after ``ramp_wait_s`` it goes on
   alone): no quadrotor cuts its thrust while another still carries the
   platform. A lost peer cannot say so, and its autopilot's AUTO.LAND may
   still hold its leg up (a kill -9 in the real demo: the two live agents
   ramped at once and the platform fell 0.6 m, 1.29 m/s), so it holds the
   ramp back for the whole ``ramp_wait_s``;
4. **thrust ramp** to zero over ``ramp_s`` at a level attitude (own yaw): the
   autopilot's land detector now sees low throttle and no motion;
5. **disarm** once the autopilot reports ``ON_GROUND`` after the ramp began
   (retried every second).
"""

from __future__ import annotations

import math

import msgspec

from onboard.configfile import FieldError
from onboard.model.rotations import level_with_yaw_f
from onboard.runtime.types import LANDED_IN_AIR, LANDED_ON_GROUND, Setpoint, VehicleState

__all__ = ["LandingConfig", "Touchdown"]


class LandingConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """How the agent lands (section ``landing`` of the agent config)."""

    slow_below_m: float = 0.3            # slow down this close to the ground (height known)
    slow_rate_mps: float = 0.15          # descent speed there: the touchdown speed
    contact_speed_mps: float = 0.06      # |v_z| below this while descending = stopped by the ground
    contact_time_s: float = 0.4          # ... for this long
    min_descent_s: float = 1.0           # no contact decision in the first second of a landing
    contact_max_height_m: float = 0.5    # no contact decision higher than this above the ground
    ramp_s: float = 1.0                  # thrust ramp to zero after contact
    ramp_wait_s: float = 3.0             # longest wait, after contact, for the peers' touchdown

    def __post_init__(self) -> None:
        for name in self.__struct_fields__:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise FieldError(name, v, "must be a finite number > 0")


class Touchdown:
    """The landing of one agent (see the module docstring); the core calls it each step."""

    def __init__(self, cfg: LandingConfig, descent_rate_mps: float) -> None:
        self.cfg = cfg
        self.descent_rate_mps = descent_rate_mps
        self.z_ground: float | None = None  #: the autopilot's local height on the ground [m]
        self.t_start: float | None = None
        self.t_contact: float | None = None
        self.t_ramp: float | None = None
        self._still_since: float | None = None
        self._t_disarm = -math.inf

    def on_ground(self, vs: VehicleState) -> None:
        """Note the ground height (called while disarmed or armed on the ground)."""
        if vs.alive and vs.landed_state != LANDED_IN_AIR and vs.t_velocity > -math.inf:
            self.z_ground = float(vs.p_enu[2])

    def start(self, now: float) -> None:
        self.t_start = now
        self.t_contact = self.t_ramp = None
        self._still_since = None

    @property
    def contact(self) -> bool:
        return self.t_contact is not None

    def height(self, vs: VehicleState) -> float | None:
        """Height above the ground noted before take-off, if known."""
        if self.z_ground is None or vs.t_velocity == -math.inf:
            return None
        return float(vs.p_enu[2]) - self.z_ground

    def descent_rate(self, vs: VehicleState, failsafe: bool = False) -> float:
        """The commanded descent speed now [m/s] (kept after contact: the ground stops it).

        A failsafe landing descends at the autopilot's own land speed
        (``MPC_LAND_SPEED``, read from it) all the way, as its AUTO.LAND does, so
        that a quadrotor its autopilot lands and the others descend together.
        """
        if failsafe:
            v = vs.params.get("MPC_LAND_SPEED", math.nan)
            return float(v) if math.isfinite(v) and 0.05 <= v <= 3.0 else self.descent_rate_mps
        h = self.height(vs)
        c = self.cfg
        fast = self.descent_rate_mps
        return min(c.slow_rate_mps, fast) if h is not None and h < c.slow_below_m else fast

    def update(self, now: float, vs: VehicleState, peers_down: bool) -> str | None:
        """Detect contact from the vertical speed (step 2); start the ramp when
        ``peers_down`` (every peer, fresh, reports touchdown) or after ``ramp_wait_s``
        (step 3). Returns an event to log, if any."""
        if self.t_start is None or self.t_ramp is not None:
            return None
        if self.t_contact is not None:
            if peers_down:
                self.t_ramp = now
                return "touchdown: every agent on the ground, thrust ramping down"
            if now - self.t_contact >= self.cfg.ramp_wait_s:
                self.t_ramp = now
                return f"touchdown: peers still descending after {self.cfg.ramp_wait_s:g} s, thrust ramping down"
            return None
        c = self.cfg
        h = self.height(vs)
        still = abs(float(vs.v_enu[2])) < c.contact_speed_mps and (h is None or h < c.contact_max_height_m)
        if not still or now - self.t_start < c.min_descent_s:
            self._still_since = None
            return
        if self._still_since is None:
            self._still_since = now
        if now - self._still_since >= c.contact_time_s:
            self.t_contact = now
            return "ground contact"
        return None

    def shape(self, now: float, sp: Setpoint, vs: VehicleState) -> Setpoint:
        """Once the ramp began: level attitude, thrust ramped to zero (step 4)."""
        if self.t_ramp is None:
            return sp
        k = max(0.0, 1.0 - (now - self.t_ramp) / self.cfg.ramp_s)
        return Setpoint(level_with_yaw_f(vs.q_enu_flu), sp.thrust_n * k, sp.thrust_norm * k, sp.f_max_n,
                        sp.comm_mode, [*sp.flags, "touchdown"])

    def disarm_due(self, now: float, vs: VehicleState) -> bool:
        """Time to (re)send a disarm: the ramp began and the autopilot says on ground (step 5)."""
        if self.t_ramp is None or vs.landed_state != LANDED_ON_GROUND or now - self._t_disarm < 1.0:
            return False
        self._t_disarm = now
        return True
