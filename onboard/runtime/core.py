"""The agent's logic, once, without I/O: :meth:`AgentCore.step` ``(now, inputs) -> outputs``.

Every agent runs this: ``fpr-agent`` on the Raspberry Pi (:mod:`onboard.agent`,
MAVLink + zenoh + the rate loop around it), the real-time SITL demo (the same
program), and the lockstep scenarios (``sitl.loopback``: in-process ports).
What it does each step, in order:

1. follow the autopilot link (up/down) and its own transitions (failsafes,
   auto-disarm), collect the answers to earlier requests;
2. ground-station commands with acknowledgements, as a state machine (only
   commands signed with the robot's command key, never a replay: :mod:`onboard.auth`;
   ``land`` and ``kill`` always act)::

       link_down -> ready -> armed -> offboard -> landing -> disarmed
           (arm)     (offboard)  (land)    (touchdown: disarm)

3. estimate (the plugged :class:`~onboard.runtime.ports.StateEstimator`: ζ_i, 4.36),
   peers' ζ_j judged fresh on arrival time (and dropped, counted, if they do not fit
   the robot), teleop χ^d (4.25): signed, for this robot's n, clamped to the agent's
   own envelope (``teleop_limits``);
4. the failsafes of :class:`~onboard.runtime.failsafe.Supervisor` (C → NC,
   teleop hold, marker hold) and the robot-level ones (docs/failsafes.md): in
   flight, a peer landing, a peer lost (ζ silent ``peer_lost_s``), the ground
   station lost (``gcs_lost_s``), the marker lost, the own controller failing,
   the own autopilot taking over or its link lost — each makes this agent land
   and say so in ζ_i, so the robot lands as one. When a quadrotor of the robot
   is in its PX4's hands (a peer lost, this agent's link lost or its autopilot
   taking over, nothing left to send), every agent hands its own to AUTO.LAND
   (``failsafe.landing`` "autopilot") and stops commanding it (a stream would take it
   back to OFFBOARD: PX4's offboard loss is a mode fallback): every PX4 holds its corner; otherwise the
   landing is a descent in OFFBOARD, then a PX4-detectable touchdown
   (:mod:`onboard.runtime.landing`);
5. control (the plugged :class:`~onboard.runtime.ports.ControlLaw`) → the
   setpoint for the autopilot; if it raises, the fallback law (a second,
   independent instance, NC) flies, ζ_i is marked invalid (the peers stop
   counting on it: NC), an alert, and the robot lands after
   ``controller_fail_s`` — never silently; with no setpoint at all the robot
   lands at once, by AUTO.LAND (docs/failsafes.md);
6. ζ_i to the peers and, at ``telemetry_hz``, the telemetry.

Time is the ``now`` argument (monotonic or simulator seconds); nothing here
reads a clock, a socket or a device (the command key file is read once, when the
core is made).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import OrderedDict
from dataclasses import dataclass

import msgspec

from onboard.auth import CommandAuth
from onboard.messages import AgentInfo, AgentTelemetry, Command, CommandAck, Teleop
from onboard.runtime.config import DESIGN_PARAMS, AgentConfig, TeleopLimits, failsafe_design_problems
from onboard.runtime.failsafe import Supervisor
from onboard.runtime.landing import Touchdown
from onboard.runtime.ports import ControlLaw, StateEstimator
from onboard.runtime.types import (
    LANDED_IN_AIR,
    LANDED_ON_GROUND,
    AutopilotAction,
    AutopilotRequest,
    CoreInputs,
    CoreOutputs,
    Estimate,
    Received,
    Reference,
    Setpoint,
    VehicleState,
)
from onboard.model.rotations import unit_f

__all__ = ["AgentCore", "STATES"]

log = logging.getLogger("fpr.agent")

STATES = ("link_down", "ready", "armed", "offboard", "landing", "disarmed")
#: MAV_LANDED_STATE in the air, taking off, landing
_AIRBORNE = (LANDED_IN_AIR, 3, 4)
_AUTO, _AUTO_LAND = 4, 6  # PX4 custom main mode AUTO, sub mode LAND
#: a refusal shows among the telemetry's alerts this long after the last one [s]
_REFUSAL_ALERT_S = 5.0
#: a HEARTBEAT received this soon after a transition may predate it: real PX4 acks a mode
#: change before it publishes the new vehicle_status, and a heartbeat 21 ms after the OFFBOARD
#: ack still said AUTO.LOITER (the agent left OFFBOARD, its PX4 then landed it alone)
MODE_SETTLE_S = 0.2
#: the alert of an agent without a command key
NO_KEY_ALERT = "no command_key: every command and teleop refused"
FALLBACK_ALERT = "flying the fallback law"
FALLBACK_ERROR_ALERT = "fallback law error"


@dataclass
class _Action:
    """A ground-station command being carried out (acked when the autopilot answers),
    or one of the agent's own (``cmd`` None: nobody to answer)."""

    cmd: Command | None
    action: str
    token: int | None                    # the request waiting for its answer; None: not sent yet
    t_start: float
    target_state: str

    @property
    def cid(self) -> tuple[int, int] | None:
        """(session, id) of the command (ids are unique within a ground-station session)."""
        return None if self.cmd is None else (self.cmd.session, self.cmd.id)


class _Envelope:
    """The agent's own teleop envelope (:class:`~onboard.runtime.config.TeleopLimits`):
    :meth:`clamp` returns the reference within it and what was clamped ("" if nothing).
    A clamped value's rate is zeroed (the reference stops at the boundary)."""

    def __init__(self, lim: TeleopLimits) -> None:
        self.roll, self.pitch = math.radians(lim.roll_deg), math.radians(lim.pitch_deg)
        self.th_lo, self.th_hi = math.radians(lim.theta_min_deg), math.radians(lim.theta_max_deg)
        self.vxy, self.vz, self.yaw_rate = lim.vxy_mps, lim.vz_mps, lim.yaw_rate_rps
        self.force, self.wf, self.wt = lim.contact_force_n, lim.wrench_force_n, lim.wrench_torque_nm

    def clamp(self, m: Teleop) -> tuple[Teleop, str]:
        vx, vy, vz = m.v_p_mps
        w = m.wrench_d
        lo, hi = self.th_lo, self.th_hi
        if (abs(vx) <= self.vxy and abs(vy) <= self.vxy and abs(vz) <= self.vz and abs(m.yaw_rate_rps) <= self.yaw_rate
                and abs(m.roll_rad) <= self.roll and abs(m.pitch_rad) <= self.pitch
                and m.contact_force_n <= self.force and all(lo <= t <= hi for t in m.theta_rad)
                and all(abs(f) <= self.wf for f in w[:3]) and all(abs(t) <= self.wt for t in w[3:])):
            return m, ""  # the common case: nothing to do
        what: list[str] = []

        def lim(name: str, x: float, a: float, b: float, unit: str = "", scale: float = 1.0) -> float:
            if a <= x <= b:
                return x
            y = min(b, max(a, x))
            what.append(f"{name} {x * scale:.3g}{unit} -> {y * scale:.3g}{unit}")
            return y

        deg = math.degrees(1.0)
        v = (lim("vx", vx, -self.vxy, self.vxy, " m/s"), lim("vy", vy, -self.vxy, self.vxy, " m/s"),
             lim("vz", vz, -self.vz, self.vz, " m/s"))
        a = tuple(ai if vi == v0 else 0.0 for ai, vi, v0 in zip(m.a_p_mps2, v, m.v_p_mps))
        yaw = lim("yaw rate", m.yaw_rate_rps, -self.yaw_rate, self.yaw_rate, " rad/s")
        roll = lim("roll", m.roll_rad, -self.roll, self.roll, " deg", deg)
        pitch = lim("pitch", m.pitch_rad, -self.pitch, self.pitch, " deg", deg)
        theta = [lim(f"theta[{k}]", t, lo, hi, " deg", deg) for k, t in enumerate(m.theta_rad)]
        rates = list(m.theta_rate_rps)
        if rates:
            rates = [r if t == t0 else 0.0 for r, t, t0 in zip(rates, theta, m.theta_rad)]
        wrench = tuple(lim(f"wrench[{k}]", x, -b, b) for k, (x, b) in
                       enumerate(zip(w, (self.wf,) * 3 + (self.wt,) * 3)))
        out = msgspec.structs.replace(
            m, v_p_mps=v, a_p_mps2=a, yaw_rate_rps=yaw, yaw_acc_rps2=m.yaw_acc_rps2 if yaw == m.yaw_rate_rps else 0.0,
            roll_rad=roll, roll_rate_rps=m.roll_rate_rps if roll == m.roll_rad else 0.0,
            pitch_rad=pitch, pitch_rate_rps=m.pitch_rate_rps if pitch == m.pitch_rad else 0.0,
            theta_rad=theta, theta_rate_rps=rates, wrench_d=wrench,
            contact_force_n=lim("contact force", m.contact_force_n, 0.0, self.force, " N"),
        )
        return out, ", ".join(what)


class AgentCore:
    """One agent's logic; :meth:`step` is the whole tick."""

    def __init__(
        self, cfg: AgentConfig, n_agents: int, estimator: StateEstimator, control: ControlLaw,
        *, auth: CommandAuth | None = None, fallback: ControlLaw | None = None,
    ) -> None:
        """``auth``: how commands and teleop are verified; default: with the key file
        ``cfg.command_key`` (read here, once), or refusing everything without one.
        ``fallback``: a second, independent law flown in NC while ``control`` raises
        (docs/failsafes.md, fault table); None: no setpoint then."""
        self.cfg = cfg
        self.i = cfg.agent
        self.n = n_agents
        if not 0 <= self.i < n_agents:
            raise ValueError(f"agent index {self.i} out of range for a robot with {n_agents} legs")
        self.estimator = estimator
        self.control = control
        self.fallback = fallback
        self.on_fallback = False          #: the fallback law flies this quadrotor
        self.sup = Supervisor(cfg.failsafe, n_agents, self.i, math.radians(cfg.theta0_deg))
        self.touchdown = Touchdown(cfg.landing, cfg.failsafe.descent_rate_mps)
        self.state = "link_down"
        self.alerts: set[str] = set()
        self.estimator_label = str(getattr(estimator, "label", type(estimator).__name__))
        for label in (self.estimator_label, str(getattr(control, "label", ""))):  # stand-ins shown to the operator
            if "placeholder" in label.lower():
                self.alerts.add(label.split(" (")[0])
        # counters (telemetry, tests)
        self.controller_errors = 0
        self.fallback_errors = 0
        self.estimator_errors = 0
        self.mismatched_info = 0
        self.setpoints_sent = 0
        #: inputs refused, "<kind>_<reason>" -> count (telemetry ``refused``)
        self.refused: dict[str, int] = {}
        self.teleop_clamped = 0
        self.auth = auth if auth is not None else CommandAuth.from_file(cfg.command_key)
        if not self.auth.has_key:
            self.alerts.add(NO_KEY_ALERT)
            log.warning("agent %d: %s (set command_key in its config: docs/security.md)", self.i, NO_KEY_ALERT)
        self.envelope = _Envelope(cfg.teleop_limits)
        # what the last step saw and did
        self.own: Estimate | None = None
        self.last_own: Estimate | None = None
        self.peers: list[AgentInfo | None] = [None] * n_agents
        self.reference: Reference | None = None
        self.setpoint: Setpoint | None = None
        self.comm_mode = "NC"
        self.holding = False
        self.teleop_fresh = False
        #: why this agent, and so the robot, is landing ("" when it is not)
        self.land_reason = ""
        self.failsafe = False             #: the landing is a failsafe (descent at the autopilot's land speed)
        #: the landing is flown by the autopilot's AUTO.LAND (a quadrotor of the robot is in its
        #: PX4's hands; failsafe.landing "autopilot")
        self.autopilot_land = False
        # internal
        self._actions: list[_Action] = []
        self._acked: OrderedDict[tuple[int, int], CommandAck] = OrderedDict()
        self._teleop: Received[Teleop] | None = None   # the last teleop accepted (signed, fits, clamped)
        self._teleop_seen: Teleop | None = None        # the last one looked at (the port repeats its latest)
        self._peer_seen: list[AgentInfo | None] = [None] * n_agents
        self._refused_at: dict[str, float] = {}
        self._clamp_what = ""
        self._tokens = 0
        self._seq_info = self._seq_telem = self._seq_ack = 0
        self._t_telem = -math.inf
        self._t_state = 0.0
        self._last_thrust = 0.0
        self._flight_t0: float | None = None
        self._ctrl_fail_since: float | None = None
        self._design_seen: tuple[float | None, ...] | None = None  # PX4's failsafe parameters last judged
        self._design_alerts: set[str] = set()
        self._t_autopilot_land = -math.inf
        self._out = CoreOutputs()

    # -- state ---------------------------------------------------------------
    def _set_state(self, now: float, new: str, why: str) -> None:
        if new != self.state:
            log.info("agent %d: %s -> %s (%s)", self.i, self.state, new, why)
            if new == "offboard":
                self.control.reset()  # no integrator wound up on the ground
                self._flight_t0 = now
            if new == "landing":
                self.touchdown.start(now)
            if new in ("ready", "disarmed"):
                self.land_reason, self.failsafe, self.autopilot_land = "", False, False
                self._flight_t0 = None
                self.alerts = {a for a in self.alerts if not a.startswith("landing: ")}
            self.state = new
            self._t_state = now

    def _event(self, text: str, level: int = logging.WARNING) -> None:
        log.log(level, "agent %d: %s", self.i, text)

    def _land(self, now: float, reason: str, *, failsafe: bool, autopilot: bool = False) -> None:
        """Land this agent (and, through ζ_i, the robot). ``autopilot``: a quadrotor of the
        robot is in its PX4's hands, so (failsafe.landing "autopilot") this one is handed to
        its AUTO.LAND too, also when it was already landing in OFFBOARD."""
        by_autopilot = autopilot and self.cfg.failsafe.landing == "autopilot"
        if not self.land_reason:
            self.land_reason, self.failsafe = reason, failsafe
            if failsafe:
                self.alerts.add(f"landing: {reason}")
                self._event(f"robot failsafe: {reason}: landing" + (" (AUTO.LAND)" if by_autopilot else ""))
        elif by_autopilot and not self.autopilot_land:
            self._event(f"{reason}: handing the landing to AUTO.LAND")
        if by_autopilot and not self.autopilot_land:
            self.autopilot_land, self.failsafe = True, True
            self._t_autopilot_land = -math.inf  # ask at once
        if self.state not in ("landing", "link_down"):
            self._set_state(now, "landing", reason)

    def _request(self, action: AutopilotAction) -> int:
        self._tokens += 1
        self._out.requests.append(AutopilotRequest(action, self._tokens))
        return self._tokens

    # -- the step ------------------------------------------------------------
    def step(self, now: float, inp: CoreInputs) -> CoreOutputs:
        """One step at ``now``. Raises only on a bug; the caller counts it and goes on."""
        self._out = out = CoreOutputs()
        vs = inp.vehicle
        for ev in inp.link_events:
            self._event(ev)
        self._track_link(now, vs)
        for cmd in inp.commands:
            self._on_command(now, cmd, vs)
        tele = self._accept_teleop(now, inp.teleop)
        self._service_actions(now, inp)
        self._track_autopilot(now, vs)

        own = self._estimate(now, inp)
        peers = self._fresh_peers(now, inp.peers)
        escalate = self.state == "landing" and not self.autopilot_land and self.cfg.failsafe.landing == "autopilot"
        if self.state == "offboard" or escalate:
            why, failsafe, autopilot = self._robot_failsafe(now, inp)
            if why and (self.state == "offboard" or autopilot):
                self._land(now, why, failsafe=failsafe, autopilot=autopilot)
        if self.state == "landing":
            self._autopilot_landing(now, vs)
        if self.state in ("ready", "armed", "disarmed"):
            self.touchdown.on_ground(vs)
        elif self.state == "landing":
            # a stale peer may still be carried down by its autopilot's AUTO.LAND:
            # it holds the ramp back until ramp_wait_s (landing.py, step 3); peers[i] is us (None)
            peers_down = all(p is not None and p.touchdown for j, p in enumerate(peers) if j != self.i)
            ev = self.touchdown.update(now, vs, peers_down)
            if ev:
                self._event(ev, logging.INFO)
        ref, self.teleop_fresh = self.sup.reference(
            now, tele.msg if tele else None, tele.t_rx if tele else None, own, peers
        )
        ref = self._failsafe_reference(now, own, ref, vs)
        self.comm_mode = self.sup.comm_mode(now, peers, ref.comm_mode)
        ref.comm_mode = self.comm_mode
        for ev in self.sup.take_events():
            self._event(ev)
        self.own, self.peers, self.reference = own, peers, ref
        out.setpoint = self._control(now, own, peers, ref, vs)
        out.info = self._info(now, own)
        if now - self._t_telem >= 1.0 / self.cfg.telemetry_hz:
            self._t_telem = now
            out.telemetry = self.telemetry(now, inp)
        return out

    # -- autopilot -----------------------------------------------------------
    def _track_link(self, now: float, vs: VehicleState) -> None:
        if not vs.alive:
            if self.state in ("offboard", "landing"):  # its offboard-loss failsafe will land it
                self._land(now, "PX4 link lost", failsafe=True, autopilot=True)
            if self.state != "link_down":
                self._set_state(now, "link_down", "autopilot link lost: stopped commanding")
            self.alerts.add("PX4 link down")
            return
        self.alerts.discard("PX4 link down")
        if self.state == "link_down":
            # a restarted agent (or a standby taking over) that finds its PX4 armed in OFFBOARD
            # resumes at once, what the one before it did, even before EXTENDED_SYS_STATE says
            # whether it flies (that may come after the first HEARTBEAT)
            unknown = vs.landed_state == 0
            airborne = vs.armed and (vs.landed_state in _AIRBORNE or (unknown and vs.offboard))
            if self.land_reason and airborne:
                self._set_state(now, "landing", f"autopilot link up, {vs.mode}: still landing ({self.land_reason})")
            elif airborne and vs.offboard:  # a restarted agent in flight: take over again at once
                self._set_state(now, "offboard", "autopilot link up in OFFBOARD flight: resuming")
            else:
                self._set_state(now, "armed" if vs.armed else "ready", "autopilot link up")
        if vs.params.get("MC_BAT_SCALE_EN") == 1:
            self.alerts.add("MC_BAT_SCALE_EN=1: double battery compensation")
        self._check_params(vs.params)

    def _check_params(self, params: dict[str, float]) -> None:
        """Alerts for PX4 parameters that break the failsafe design (docs/failsafes.md);
        judged again only when one of them changes (this runs every tick)."""
        seen = tuple(params.get(k) for k in DESIGN_PARAMS)
        if seen == self._design_seen:
            return
        self._design_seen = seen
        self.alerts.difference_update(self._design_alerts)
        self._design_alerts = {why for _field, why in failsafe_design_problems(self.cfg.failsafe, params)}
        self.alerts.update(self._design_alerts)

    def _track_autopilot(self, now: float, vs: VehicleState) -> None:
        """Follow what the autopilot does on its own (failsafes, auto-disarm)."""
        # only a heartbeat received after our last transition has settled tells its new state
        if not vs.alive or vs.t_heartbeat <= self._t_state + MODE_SETTLE_S or self._actions:
            return
        if self.state in ("armed", "offboard", "landing") and not vs.armed:
            self._set_state(now, "disarmed", "PX4 disarmed")
        elif self.state == "offboard" and not vs.offboard:
            self._event(f"PX4 left OFFBOARD (now {vs.mode})")
            if vs.landed_state in _AIRBORNE:  # its own failsafe (or a pilot) took over in flight
                self._land(now, f"autopilot took over ({vs.mode})", failsafe=True, autopilot=True)
            else:
                self._set_state(now, "armed", f"PX4 mode {vs.mode}")
        elif self.state in ("ready", "disarmed") and vs.armed:
            self._set_state(now, "armed", "PX4 armed")
        elif self.state == "armed" and vs.landed_state in _AIRBORNE and not vs.offboard:
            # flying without an agent (its failsafe took over while this process was not there,
            # e.g. a restart after COM_OF_LOSS_T): join the robot's landing, by AUTO.LAND
            self._land(now, f"its PX4 flies it alone ({vs.mode})", failsafe=True, autopilot=True)
        if self.state == "landing" and self.touchdown.disarm_due(now, vs):
            self._actions.append(_Action(None, "disarm", self._request("disarm"), now, "disarmed"))
            self._event("touchdown: disarming", logging.INFO)

    def _robot_failsafe(self, now: float, inp: CoreInputs) -> tuple[str, bool, bool]:
        """In flight: why the robot must land now ("" if it need not), whether as a
        failsafe, and whether a quadrotor is in its PX4's hands (a peer lost, or a peer
        landing so): the robot then lands by AUTO.LAND (:meth:`_land`)."""
        fs = self.cfg.failsafe
        t0 = self._flight_t0 if self._flight_t0 is not None else now
        for j in range(self.n):
            rec = inp.peers[j] if j < len(inp.peers) else None
            if j == self.i:
                continue
            if rec is not None and rec.msg.agent == j and now - rec.t_rx <= fs.peer_timeout_s and rec.msg.landing:
                return f"agent {j} is landing", True, rec.msg.autopilot_land
            heard = rec.t_rx if rec is not None else -math.inf
            if now - max(heard, t0) > fs.peer_lost_s:
                return f"agent {j} lost (no zeta for {now - max(heard, t0):.1f} s)", True, True
        tele = self._teleop  # only the ground station's (signed) teleop says it is there
        heard = tele.t_rx if tele is not None else -math.inf
        if now - max(heard, t0) > fs.gcs_lost_s:
            return f"ground station lost (no teleop for {now - max(heard, t0):.1f} s)", True, False
        return "", False, False

    def _autopilot_landing(self, now: float, vs: VehicleState) -> None:
        """Make sure the autopilot lands this quadrotor: in a failsafe landing flown by AUTO.LAND
        (asked again every 0.5 s until it is in it), or whenever it is not in OFFBOARD."""
        if not (vs.alive and vs.armed):
            return
        if vs.offboard and not self.autopilot_land:
            return
        retry = 0.5 if self.autopilot_land else 2.0
        if (vs.main_mode, vs.sub_mode) != (_AUTO, _AUTO_LAND) and now - self._t_autopilot_land >= retry:
            self._t_autopilot_land = now
            self._request("land")
            self._event(f"robot landing ({self.land_reason}): asking the autopilot ({vs.mode}) to land")

    def _estimate(self, now: float, inp: CoreInputs) -> Estimate | None:
        try:
            ref = self.reference  # last tick's: χᵈ starts with the platform's velocity in F_Fp (4.25)
            v_p = (0.0, 0.0, 0.0) if ref is None else tuple(ref.chi_d[0:3])
            own = self.estimator.update(now, inp.vehicle, inp.frames, v_p)
        except Exception as exc:  # noqa: BLE001 - estimation errors must not kill the loop
            self.estimator_errors += 1
            if self.estimator_errors == 1 or self.estimator_errors % 100 == 0:
                log.exception("agent %d: estimator failed (%d): %s", self.i, self.estimator_errors, exc)
            own = None
        if own is not None:
            self.last_own = own
        return own

    def _fresh_peers(self, now: float, received: "list[Received[AgentInfo] | None] | tuple") -> list[AgentInfo | None]:
        out: list[AgentInfo | None] = []
        timeout = self.cfg.failsafe.peer_timeout_s
        for j in range(self.n):
            rec = received[j] if j < len(received) else None
            if j == self.i or rec is None or now - rec.t_rx > timeout:
                out.append(None)
                continue
            z = rec.msg
            new, self._peer_seen[j] = z is not self._peer_seen[j], z  # count each arrival once
            if z.agent != j:
                if new:
                    self.mismatched_info += 1
                    self._refuse(now, "info", "mismatched", f"zeta of agent {z.agent} on agent {j}'s key")
                out.append(None)
                continue
            why = z.misfit(self.n)
            if why is not None:  # a ζ no controller of this robot can use
                if new:
                    self._refuse(now, "info", "misfit", f"agent {j}: {why}")
                out.append(None)
                continue
            out.append(z if z.valid else None)
        return out

    # -- what the ground station sends: signed, for this robot, within the envelope --
    def _refuse(self, now: float, kind: str, reason: str, detail: str) -> None:
        """Drop one input: counted (telemetry ``refused``), logged (the first of a kind
        and reason, then every 100th), an alert for a few seconds."""
        key = f"{kind}_{reason}"
        n = self.refused[key] = self.refused.get(key, 0) + 1
        self._refused_at[key] = now
        if n == 1 or n % 100 == 0:
            log.warning("agent %d: refused %s (%s, %d so far): %s", self.i, kind, reason, n, detail)

    def _accept_teleop(self, now: float, rec: Received[Teleop] | None) -> Received[Teleop] | None:
        """The teleop to fly: the latest that is signed, not a replay and for this
        robot, clamped to the agent's envelope; else the last such one."""
        if rec is None or rec.msg is self._teleop_seen:
            return self._teleop
        m = self._teleop_seen = rec.msg
        why = self.auth.check(m, "teleop")
        if why is None and (mis := m.misfit(self.n)) is not None:
            why = "misfit"
            self._refuse(now, "teleop", why, mis)
            return self._teleop
        if why is not None:
            if why != "no_key":
                self._refuse(now, "teleop", why, f"seq {m.seq}, session {m.session:#x}")
            else:
                self.refused["teleop_no_key"] = self.refused.get("teleop_no_key", 0) + 1
            return self._teleop
        clamped, what = self.envelope.clamp(m)
        if what:
            self.teleop_clamped += 1
            self.alerts.add("teleop clamped to the agent's envelope")
            if not self._clamp_what:
                self._event(f"teleop beyond the agent's envelope (teleop_limits), clamped: {what}")
            rec = Received(clamped, rec.key, rec.t_rx)
        elif self._clamp_what:
            self.alerts.discard("teleop clamped to the agent's envelope")
            self._event("teleop back within the agent's envelope", logging.INFO)
        self._clamp_what = what
        self._teleop = rec
        return rec

    def _failsafe_reference(self, now: float, own: Estimate | None, ref: Reference, vs: VehicleState) -> Reference:
        action = self.sup.marker(now, own)
        self.holding = action != "ok"
        if action == "ok":
            self.alerts.discard("marker stale")
        else:
            self.alerts.add("marker stale")
        if action == "descend" and self.state == "offboard":
            self._land(now, f"marker lost > {self.cfg.failsafe.descent_after_s:g} s", failsafe=True)
        if self.state == "landing":
            if action == "ok":
                self.sup.hold_reference(ref)
            return self.sup.descent_reference(ref, self.touchdown.descent_rate(vs, self.failsafe))
        if action in ("hold", "descend"):
            return self.sup.hold_reference(ref)
        return ref

    def _control(
        self, now: float, own: Estimate | None, peers: list[AgentInfo | None], ref: Reference, vs: VehicleState
    ) -> Setpoint | None:
        if not vs.alive or own is None or self.state == "link_down":
            return None
        if self.autopilot_land or (self.state == "armed" and vs.armed and not vs.offboard and vs.landed_state
                                   != LANDED_ON_GROUND and not any(a.action == "offboard" for a in self._actions)):
            # its PX4 flies it: the landing is handed to AUTO.LAND, or a (restarted) agent finds it
            # armed outside OFFBOARD and not known to be on the ground (EXTENDED_SYS_STATE is 1 Hz).
            # A stream would hand it back to OFFBOARD — PX4's offboard loss is a mode fallback that
            # clears once setpoints return (failsafe.cpp checkModeFallback) — mid-landing: a lost
            # link back tipped 31-50°, a standby streaming before the landed state came 71°.
            # (The mode it knows may be a heartbeat old, 1 Hz: not judged from it in a landing.)
            return None
        try:
            sp = _checked(self.control.step(now, own, peers if self.comm_mode == "C" else [None] * self.n, ref, vs))
        except Exception as exc:  # noqa: BLE001 - count, alert, ζ invalid, the fallback law (or no setpoint)
            self.controller_errors += 1
            self.alerts.add("controller error")
            if self.controller_errors == 1 or self.controller_errors % 100 == 0:
                log.exception("agent %d: controller failed (%d): %s", self.i, self.controller_errors, exc)
            if self._ctrl_fail_since is None:
                self._ctrl_fail_since = now
            if self.state == "offboard" and now - self._ctrl_fail_since >= self.cfg.failsafe.controller_fail_s:
                self._land(now, "controller failing", failsafe=True)
            sp = self._fallback_step(now, own, ref, vs)
            if sp is None:  # nothing to fly: its PX4 takes over at COM_OF_LOSS_T; the robot lands now
                if self.state in ("offboard", "landing"):
                    self._land(now, "controller failing, no setpoint", failsafe=True, autopilot=True)
                return None
        else:
            if self._ctrl_fail_since is not None:
                self._event("controller back: flying it again", logging.INFO)
            self._ctrl_fail_since = None
            self.on_fallback = False
            self.alerts.difference_update(("controller error", FALLBACK_ALERT, FALLBACK_ERROR_ALERT))
        if self.state == "landing":
            sp = self.touchdown.shape(now, sp, vs)
        self.setpoints_sent += 1
        self._last_thrust = sp.thrust_n
        self.setpoint = sp
        return sp

    def _fallback_step(self, now: float, own: Estimate, ref: Reference, vs: VehicleState) -> Setpoint | None:
        """The fallback law's setpoint while the controller raises: NC (the peers see
        this agent's ζ invalid and fly NC too), from a fresh state; None if there is
        none or it raises as well."""
        if self.fallback is None:
            return None
        if not self.on_fallback:
            self.on_fallback = True
            self.fallback.reset()
            self.alerts.add(FALLBACK_ALERT)
            self._event("controller error: flying the fallback law (NC)")
        try:
            sp = _checked(self.fallback.step(now, own, [None] * self.n, dataclasses.replace(ref, comm_mode="NC"), vs))
        except Exception as exc:  # noqa: BLE001 - no setpoint: its PX4 holds the last one
            self.fallback_errors += 1
            self.alerts.add(FALLBACK_ERROR_ALERT)
            if self.fallback_errors == 1 or self.fallback_errors % 100 == 0:
                log.exception("agent %d: fallback law failed too (%d): %s", self.i, self.fallback_errors, exc)
            return None
        self.alerts.discard(FALLBACK_ERROR_ALERT)
        return sp

    # -- commands ------------------------------------------------------------
    def _ack(self, now: float, cmd: Command, result: str, reason: str = "") -> None:
        self._seq_ack += 1
        ack = CommandAck(
            id=cmd.id, agent=self.i, action=cmd.action, result=result,  # type: ignore[arg-type]
            state=self.state, reason=reason, stamp_s=now, seq=self._seq_ack,  # type: ignore[arg-type]
            session=cmd.session,
        )
        key = (cmd.session, cmd.id)
        self._acked[key] = ack
        self._acked.move_to_end(key)
        if len(self._acked) > 256:
            self._acked.popitem(last=False)
        self._out.acks.append(ack)
        level = logging.INFO if result == "accepted" else logging.WARNING
        log.log(level, "agent %d: command %d %s %s%s", self.i, cmd.id, cmd.action, result, f" ({reason})" if reason else "")

    def _on_command(self, now: float, cmd: Command, vs: VehicleState) -> None:
        # who sent it first: a command that is not the ground station's (unsigned, badly
        # signed, a replay) or not for this robot is dropped, counted, never answered
        why = self.auth.check(cmd, "command")
        if why is None and (mis := cmd.misfit(self.n)) is not None:
            return self._refuse(now, "command", "misfit", f"{cmd.action} (id {cmd.id}): {mis}")
        if why is not None:
            return self._refuse(now, "command", why, f"{cmd.action} (id {cmd.id}, seq {cmd.seq}, "
                                f"session {cmd.session:#x})")
        if not cmd.addresses(self.i):
            return None
        key = (cmd.session, cmd.id)
        st, a = self.state, cmd.action
        cached = self._acked.get(key)
        # the GCS resent it: answer again (new seq), do not redo; but land and kill
        # always act (nothing answered before may make them no-ops), unless nothing is left to do
        if cached is not None and (a not in ("land", "kill") or (a == "land" and st in ("ready", "disarmed"))):
            self._seq_ack += 1
            self._out.acks.append(msgspec.structs.replace(cached, seq=self._seq_ack, stamp_s=now))
            return None
        if any(x.cid == key for x in self._actions):
            return None
        if st == "link_down":
            return self._ack(now, cmd, "rejected", "PX4 link down")
        if a == "kill":
            for x in self._actions:
                if x.cmd is not None:
                    self._ack(now, x.cmd, "failed", "superseded by kill")
            self._actions = [_Action(cmd, a, self._request("force_disarm"), now, "disarmed")]
            return None
        if a == "land":  # land supersedes an arm or an offboard on its way (not a land, disarm or kill)
            gone = [x for x in self._actions if x.cmd is not None and x.action in ("arm", "offboard")]
            for x in gone:
                self._ack(now, x.cmd, "failed", "superseded by land")  # type: ignore[arg-type]
                self._actions.remove(x)
            if gone and st in ("ready", "disarmed"):  # an arm was on its way to the autopilot: undo it
                self._actions.append(_Action(cmd, a, self._request("disarm"), now, "disarmed"))
                return None
        if any(x.cmd is not None for x in self._actions):
            busy = next(x for x in self._actions if x.cmd is not None)
            return self._ack(now, cmd, "rejected", f"busy with {busy.action}")
        if a == "arm":
            if st not in ("ready", "disarmed"):
                return self._ack(now, cmd, "rejected", f"cannot arm in state {st}")
            self._actions.append(_Action(cmd, a, self._request("arm"), now, "armed"))
        elif a == "offboard":
            if st != "armed":
                return self._ack(now, cmd, "rejected", f"offboard needs state armed, not {st}")
            self._actions.append(_Action(cmd, a, None, now, "offboard"))  # sent once the stream runs
        elif a == "land":
            if st == "offboard":
                self._land(now, "land command", failsafe=False)
                return self._ack(now, cmd, "accepted")
            if st == "landing":
                return self._ack(now, cmd, "accepted", "already landing")
            if st == "armed" and vs.landed_state != LANDED_IN_AIR:  # on the ground: just disarm
                self._actions.append(_Action(cmd, a, self._request("disarm"), now, "disarmed"))
                return None
            if st == "armed":  # flying but not in OFFBOARD (the autopilot took over): it lands itself
                self._actions.append(_Action(cmd, a, self._request("land"), now, "landing"))
                return None
            return self._ack(now, cmd, "rejected", f"cannot land in state {st}")
        elif a == "disarm":
            if st in ("ready", "disarmed"):
                return self._ack(now, cmd, "accepted", "already disarmed")
            if vs.landed_state == LANDED_IN_AIR:
                return self._ack(now, cmd, "rejected", "in the air: use land (or kill)")
            self._actions.append(_Action(cmd, a, self._request("disarm"), now, "disarmed"))
        return None

    def _service_actions(self, now: float, inp: CoreInputs) -> None:
        results = {r.token: r for r in inp.results}
        keep: list[_Action] = []
        for act in self._actions:
            if act.token is None:  # offboard waiting for the setpoint stream
                if inp.stream_running:
                    act.token = self._request("offboard")
                elif now - act.t_start > self.cfg.failsafe.offboard_wait_s:
                    self._answer(now, act, "failed", "setpoint stream did not start")
                    continue
                keep.append(act)
                continue
            res = results.get(act.token)
            if res is None:
                keep.append(act)
                continue
            if res.accepted:
                self._set_state(now, act.target_state, f"{act.action} acknowledged by PX4")
                self._answer(now, act, "accepted")
            else:
                self._answer(now, act, "failed", f"PX4: {res.detail}")
        self._actions = keep

    def _answer(self, now: float, act: _Action, result: str, reason: str = "") -> None:
        if act.cmd is not None:
            self._ack(now, act.cmd, result, reason)
        else:
            level = logging.INFO if result == "accepted" else logging.WARNING
            log.log(level, "agent %d: own %s %s%s", self.i, act.action, result, f" ({reason})" if reason else "")

    # -- output --------------------------------------------------------------
    def _info(self, now: float, own: Estimate | None) -> AgentInfo | None:
        """ζ_i (4.36) for the peers: the estimate with the last commanded thrust."""
        if own is None:
            return None
        self._seq_info += 1
        try:
            return msgspec.structs.replace(
                own.zeta, agent=self.i, thrust_n=max(0.0, self._last_thrust),
                valid=own.zeta.valid and not self.holding and self._ctrl_fail_since is None,
                landing=bool(self.land_reason), autopilot_land=self.autopilot_land,
                touchdown=self.state == "landing" and self.touchdown.contact,
                stamp_s=now, seq=self._seq_info,
            )
        except (ValueError, TypeError, msgspec.ValidationError) as exc:  # an estimate that is not a valid ζ
            self.estimator_errors += 1
            log.debug("agent %d: invalid zeta not published: %s", self.i, exc)
            return None

    def telemetry(self, now: float, inp: CoreInputs) -> AgentTelemetry:
        own, vs = self.own or self.last_own, inp.vehicle
        self._seq_telem += 1
        alerts = sorted(self.alerts)
        peers = self.peers
        if any(p is None for j, p in enumerate(peers) if j != self.i):
            alerts.append("peers stale: NC")
        if not self.teleop_fresh:
            alerts.append("teleop silent: holding chi")
        for key, t in self._refused_at.items():
            if now - t <= _REFUSAL_ALERT_S:
                alerts.append(f"refusing {key.replace('_', ' ', 1)}")
        sp = self.setpoint
        scale_en = vs.params.get("MC_BAT_SCALE_EN", -1)
        return AgentTelemetry(
            agent=self.i, state=self.state, link_ok=vs.alive, px4_mode=vs.mode, armed=vs.armed,  # type: ignore[arg-type]
            battery_v=_finite(vs.battery_v), battery_remaining=_finite(vs.battery_remaining, -1.0),
            mc_bat_scale_en=int(scale_en) if math.isfinite(scale_en) else -1,
            link_rx_dropped=inp.link_rx_dropped,
            f_max_n=_finite(sp.f_max_n if sp else 0.0),
            detection_rate_hz=_finite(own.detection_rate_hz if own else 0.0),
            marker_age_s=_finite(own.marker_age_s if own else -1.0, -1.0),
            ekf_stale=bool(own.ekf_stale) if own else True,
            ekf_innovation_d2=_finite(own.innovation_d2 if own else -1.0, -1.0), estimator=self.estimator_label,
            comm_mode=self.comm_mode,  # type: ignore[arg-type]
            peers_fresh=[j for j, p in enumerate(peers) if p is not None],
            holding=self.holding, teleop_fresh=self.teleop_fresh, thrust_norm=_finite(sp.thrust_norm if sp else 0.0),
            quat_enu_flu=unit_f(vs.q_enu_flu), acc_z_mps2=_finite(vs.accel_flu[2]),
            v_enu_mps=_vec3(vs.v_enu), p_enu_m=_vec3(vs.p_enu),
            loop_rate_hz=inp.loop.rate_hz, loop_period_mean_s=inp.loop.period_mean_s,
            loop_jitter_p99_s=inp.loop.jitter_p99_s, loop_overruns=inp.loop.overruns,
            bus_rx_dropped=inp.bus_rx_dropped, alerts=alerts, land_reason=self.land_reason,
            refused=dict(self.refused), teleop_clamped=self.teleop_clamped,
            stamp_s=now, seq=self._seq_telem,
        )


def _checked(sp: Setpoint) -> Setpoint:
    """A setpoint the autopilot can take: finite thrust (a NaN would be sent as 0)."""
    if not (math.isfinite(sp.thrust_norm) and math.isfinite(sp.thrust_n)):
        raise ValueError(f"non-finite thrust {sp.thrust_n!r} N / u_f {sp.thrust_norm!r}")
    return sp


def _finite(x: float, default: float = 0.0) -> float:
    return float(x) if isinstance(x, (int, float)) and math.isfinite(x) else default


def _vec3(v: tuple[float, ...]) -> tuple[float, float, float]:
    return (_finite(v[0]), _finite(v[1]), _finite(v[2]))

