"""Lockstep flights of the shipped agent: every part injected, nothing of the agent rewritten.

:func:`lockstep_agents` builds, per quadrotor, the agent we ship — an
:class:`onboard.runtime.core.AgentCore` with its estimator and control law,
behind the :class:`onboard.runtime.driver.AgentDriver` that ``fpr-agent``
runs — on in-process ports (:mod:`sitl.loopback`): its built-in autopilot and
the in-process bus. Sensing is a choice:

* ``"truth"`` — ᵖT_bᵢ from the plant with the 4.4.1 noise
  (:class:`sitl.sensing.TruthPose`), reconstructed by the agent's own
  :class:`~onboard.runtime.sensing.ZetaEstimator`;
* ``"vision"`` — rendered camera frames (:mod:`sitl.camera`) through the
  agent's ArUco + EKF (:class:`~onboard.runtime.sensing.MarkerPose`).

:class:`Operator` is the ground station of a lockstep flight: it waits for
every agent ready, arms, switches to OFFBOARD (commands with acks, over the
bus, as ``fpr-gcs`` does, signed with the hub's command key), then streams the teleop reference of
``reference(t, sim)`` — t in seconds since every agent is in OFFBOARD, the
"take-off" — and optionally commands ``land``. :func:`fly` runs it all and
records the flight from the plant's ground truth (:class:`FlightRecord`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import msgspec
import numpy as np

from onboard.auth import CommandAuth, Signer
from onboard.configfile import convert
from onboard.control.config import BatteryThrust, ControlGains
from onboard.estimation.camera import QueueCamera
from onboard.estimation.config import EstimationConfig
from onboard.messages import Command, Teleop
from onboard.model.params import RobotParams
from onboard.model.rotations import quat_to_euler_zyx, quat_to_rot
from onboard.runtime.config import AgentConfig
from onboard.runtime.control_law import DecentralizedControl
from onboard.runtime.core import AgentCore
from onboard.runtime.driver import AgentDriver
from onboard.runtime.ports import AutopilotPort, ControlLaw
from onboard.runtime.sensing import MarkerPose, RelativePoseSource, ZetaEstimator
from sitl.autopilot.autopilot import Autopilot
from sitl.config import CameraSimConfig
from sitl.faults import CutLink, FailingLaw, FaultClock
from sitl.lockstep import Simulation
from sitl.loopback import BusHub, LoopbackAutopilot
from sitl.sensing import TruthPose

__all__ = ["FlightRecord", "Operator", "Fleet", "lockstep_agents", "fly"]

Sensing = Literal["truth", "vision"]


@dataclass
class FlightRecord:
    """One flight, sampled at each agent tick after take-off (t = 0 at OFFBOARD)."""

    times_s: list[float] = field(default_factory=list)
    rows: list[np.ndarray] = field(default_factory=list)  #: [x, y, z, roll, pitch, yaw (deg), θ (deg)...], truth
    targets: list[np.ndarray] = field(default_factory=list)  #: [roll_d, pitch_d, θ_d...] (deg), as commanded
    modes: list[str] = field(default_factory=list)  #: agent 0's scheme (C / NC)
    states: list[tuple[str, ...]] = field(default_factory=list)  #: every agent's state
    armed: list[tuple[bool, ...]] = field(default_factory=list)  #: every quadrotor armed (its autopilot, truth)
    armed_ok: bool = False  #: every agent armed and in OFFBOARD (acknowledged)
    t_takeoff_s: float = math.nan  #: simulator time of the take-off
    tau_e_hat: list[np.ndarray] = field(default_factory=list)  #: agent 0's external wrench estimate τ̂_e
    contact_est_n: list[float] = field(default_factory=list)  #: mean over agents of (3.45)
    contact_true_n: list[float] = field(default_factory=list)  #: board → platform force along the platform normal
    contact_d_n: list[float] = field(default_factory=list)
    saturated: list[int] = field(default_factory=list)  #: agents whose own thrust was saturated (3.32), per step
    vz_mps: list[float] = field(default_factory=list)  #: platform vertical speed (truth)
    tilt_deg: list[float] = field(default_factory=list)  #: platform tilt from level (truth)
    operator_failure: str = ""  #: why the operator could not take off, if it could not
    envelope_limited_steps: int = 0  #: ground-station shaping steps the envelope cut back

    def series(self, name: str, t0: float, t1: float = math.inf) -> np.ndarray:
        t = np.asarray(self.times_s)
        return np.asarray(getattr(self, name))[(t >= t0) & (t < t1)]

    def rmse(self, t0: float, t1: float = math.inf) -> dict[str, float]:
        t = np.asarray(self.times_s)
        sel = (t >= t0) & (t < t1)
        w = np.asarray(self.rows)[sel]
        d = np.asarray(self.targets)[sel]
        n = w.shape[1] - 6
        return {
            "roll_deg": float(np.sqrt(np.mean((w[:, 3] - d[:, 0]) ** 2))),
            "pitch_deg": float(np.sqrt(np.mean((w[:, 4] - d[:, 1]) ** 2))),
            "mean_theta_deg": float(np.sqrt(np.mean((w[:, 6:].mean(axis=1) - d[:, 2 : 2 + n].mean(axis=1)) ** 2))),
        }


#: the teleop reference at t [s since take-off; -inf before] (None: keep the last one)
Reference = Callable[[float, Simulation], Teleop | None]


class Operator:
    """The ground station of a lockstep flight (see the module docstring).

    ``land_at_s``: command ``land`` at that time after take-off (None: never).
    ``on_takeoff(t_sim)``: called once at take-off (e.g. to anchor fault windows).
    """

    def __init__(
        self,
        hub: BusHub,
        reference: Reference,
        *,
        rate_hz: float = 50.0,
        land_at_s: float | None = None,
        ready_timeout_s: float = 10.0,
        on_takeoff: Callable[[float], None] | None = None,
    ) -> None:
        self.hub = hub
        self.reference = reference
        self.rate_hz = rate_hz
        self.land_at_s = land_at_s
        self.ready_timeout_s = ready_timeout_s
        self.on_takeoff = on_takeoff
        self.phase = "wait"  #: wait, arming, offboard, flying, landing, failed
        self.why = ""
        self.t_takeoff: float | None = None
        self.teleop: Teleop | None = None
        self.signer = Signer(hub.command_key)
        self._t0: float | None = None
        self._cid = 0
        self._seq = 0

    def _command(self, action: str) -> int:
        self._cid += 1
        self.hub.send_command(self.signer.sign(Command(id=self._cid, action=action)))  # type: ignore[arg-type]
        return self._cid

    def _acks(self, cid: int) -> tuple[bool, str]:
        """(all accepted, reason of a refusal if any)."""
        got = self.hub.acks_for(cid)
        bad = [f"agent {a.agent}: {a.result} ({a.reason})" for a in got.values() if a.result != "accepted"]
        if bad:
            return False, "; ".join(bad)
        return len(got) == self.hub.n, ""

    def t(self, sim: Simulation) -> float:
        """Seconds since take-off (negative before)."""
        return sim.time_s - self.t_takeoff if self.t_takeoff is not None else -math.inf

    def step(self, sim: Simulation) -> None:
        now = sim.time_s
        if self._t0 is None:
            self._t0 = now
        if self.phase == "wait":
            tel = self.hub.telemetry
            if all(m is not None and m.state == "ready" and not m.ekf_stale for m in tel):
                self._arm = self._command("arm")
                self.phase = "arming"
            elif now - self._t0 > self.ready_timeout_s:
                self._fail(f"agents not ready after {self.ready_timeout_s:g} s: "
                           f"{[(m.state, m.ekf_stale) if m else None for m in tel]}")
        elif self.phase == "arming":
            ok, why = self._acks(self._arm)
            if why:
                self._fail(f"arm refused: {why}")
            elif ok:
                self._offboard = self._command("offboard")
                self.phase = "offboard"
        elif self.phase == "offboard":
            ok, why = self._acks(self._offboard)
            if why:
                self._fail(f"offboard refused: {why}")
            elif ok:
                self.phase, self.t_takeoff = "flying", now
                if self.on_takeoff is not None:
                    self.on_takeoff(now)
        if self.phase == "flying" and self.land_at_s is not None and self.t(sim) >= self.land_at_s:
            self._command("land")
            self.phase = "landing"
        msg = self.reference(self.t(sim), sim)
        if msg is not None:
            self._seq += 1
            self.teleop = msgspec.structs.replace(msg, seq=self._seq, stamp_s=now)
        if self.teleop is not None:  # every send signed afresh (its own seq): a repeat is no replay
            self.hub.publish_teleop(self.signer.sign(self.teleop))

    def _fail(self, why: str) -> None:
        self.phase, self.why = "failed", why


def lockstep_agents(
    sim: Simulation,
    autopilots: list[Autopilot],
    params: RobotParams,
    gains: ControlGains,
    hub: BusHub,
    *,
    rate_hz: float = 50.0,
    theta_deg: float = 45.0,
    sensing: Sensing = "truth",
    pose_noise_m: float = 0.02,
    pose_noise_deg: float = 2.0,
    seed: int = 11,
    occluded: Callable[[int, float], bool] | None = None,
    frozen_battery: bool = False,
    camera_sim: CameraSimConfig | None = None,
    agent_overrides: dict | None = None,
    autopilot_ports: list[AutopilotPort] | None = None,
    control_laws: list[ControlLaw] | None = None,
    faults: FaultClock | None = None,
) -> Fleet:
    """The shipped agent ×n on in-process ports (their driver ticked by :func:`fly`).

    ``occluded(i, t_sim)``: the marker is hidden from agent i (no camera frame
    shows it; with truth sensing the pose is the EKF-like prediction).
    ``agent_overrides``: fields of the agents' config (``failsafe``, ``landing``, ...).
    ``autopilot_ports``: how each agent reaches its autopilot (default: in
    process, :class:`~sitl.loopback.LoopbackAutopilot`; or the agent's own
    MAVLink link, :class:`onboard.link.mavlink_link.MavLink`, to the built-in
    autopilots' endpoints or to real PX4). ``control_laws``: instead of the
    decentralized controller. ``faults``: the agents' links to their autopilots
    cut, their controllers raising, their markers hidden (:mod:`sitl.faults`).
    The :class:`Fleet` can also start agent i afresh (a restarted process).
    """
    rng = np.random.default_rng(seed)
    if faults is not None and any(f.kind == "marker" for f in faults.faults):
        base = occluded
        occluded = lambda i, t: (base is not None and base(i, t)) or faults.on("marker", i, t)  # noqa: E731
    cams = None
    ec = EstimationConfig()
    if sensing == "vision":
        from sitl.camera import attach_cameras

        sinks = [QueueCamera(maxlen=4, latest_only=True, name=f"sim-camera-{i}") for i in range(params.n)]
        cam_cfg = msgspec.structs.replace(camera_sim or CameraSimConfig(), enabled=True)
        cams = attach_cameras(sim, [ec.camera] * params.n, ec.marker, cam_cfg, sinks, occluded)
    def make(i: int) -> AgentDriver:
        ap = autopilots[i]
        raw = {"agent": i, "rate_hz": rate_hz, "theta0_deg": theta_deg, "gains_config": None,
               **(agent_overrides or {})}
        cfg = convert(raw, AgentConfig, f"lockstep agent {i}")
        pose: RelativePoseSource
        if sensing == "vision":
            pose = MarkerPose(params, i, ec)
        else:
            hidden = None if occluded is None else (lambda t: occluded(i, t))  # type: ignore[misc]
            pose = TruthPose(sim.plant, i, rng, pose_noise_m, pose_noise_deg, hidden,
                             cfg.ekf.stale_after_s, rate_hz)
        battery = gains.setpoints.battery[i] if i < len(gains.setpoints.battery) else BatteryThrust(
            cfg.battery.a_f, cfg.battery.b_f)
        control: ControlLaw = (control_laws[i] if control_laws is not None
                               else DecentralizedControl(params, gains, i, battery))
        fallback = control.backup() if isinstance(control, DecentralizedControl) else None
        port: AutopilotPort = (autopilot_ports[i] if autopilot_ports is not None
                               else LoopbackAutopilot(ap, frozen_battery=frozen_battery))
        if faults is not None:
            fc = faults
            if any(f.kind == "controller" and f.agent == i for f in fc.faults):
                control = FailingLaw(control, lambda t: fc.on("controller", i, t))
                if fallback is not None and any(f.kind == "controller" and f.agent == i and f.fallback_too
                                                for f in fc.faults):
                    fallback = FailingLaw(fallback, lambda t: fc.on("controller", i, t))
            if any(f.kind == "autopilot_link" and f.agent == i for f in fc.faults):
                port = CutLink(port, lambda t: fc.since("autopilot_link", i, t), cfg.link.timeout_s)
        core = AgentCore(cfg, params.n, ZetaEstimator(params, i, pose), control,
                         auth=CommandAuth(hub.command_key), fallback=fallback)
        camera = None if cams is None else cams[i].sink
        return AgentDriver(core, port, hub.port(i), camera)

    return Fleet([make(i) for i in range(len(autopilots))], make)


class Fleet(list):
    """The agents of a lockstep flight; :meth:`restart` starts agent i afresh (a new
    process: new core, estimator and controller state), as ``systemd`` would."""

    def __init__(self, drivers: list[AgentDriver], make: Callable[[int], AgentDriver]) -> None:
        super().__init__(drivers)
        self.make = make

    def restart(self, i: int) -> None:
        self[i] = self.make(i)


def _targets(msg: Teleop | None, theta0: float, n: int) -> np.ndarray:
    if msg is None:
        return np.degrees(np.r_[0.0, 0.0, [theta0] * n])
    th = msg.theta_rad if msg.theta_rad else [theta0] * n
    return np.degrees(np.r_[msg.roll_rad, msg.pitch_rad, th])


def fly(
    sim: Simulation,
    agents: list[AgentDriver],
    operator: Operator,
    duration_s: float,
    *,
    board: bool = False,
    faults: FaultClock | None = None,
) -> FlightRecord:
    """Run the flight until ``duration_s`` after take-off (or the operator fails) and record it.

    ``faults``: an agent whose process is down (``agent`` faults) is not ticked.
    """
    plant = sim.plant
    rate = agents[0].core.cfg.rate_hz
    theta0 = math.radians(agents[0].core.cfg.theta0_deg)
    n = len(agents)
    rec = FlightRecord()
    restarting: set[int] = set()

    def tick(s: Simulation) -> None:
        now = s.time_s
        for i, d in enumerate(agents):
            down = faults is not None and faults.on("agent", i, now)
            if faults is not None and isinstance(agents, Fleet):
                if down:
                    restarting.add(i)
                elif i in restarting:
                    restarting.discard(i)
                    if faults.restarts(i):
                        agents.restart(i)  # the process comes back as a new one
                        d = agents[i]
            if not down:
                d.tick(now)
        if operator.t_takeoff is None:
            return
        st = plant.state()
        R_p = quat_to_rot(st.q[3:7])
        outs = [d.core.control.last for d in agents]  # type: ignore[attr-defined]
        c0 = outs[0]
        rec.times_s.append(now - operator.t_takeoff)
        rec.rows.append(np.r_[st.q[0:3], np.degrees(quat_to_euler_zyx(st.q[3:7])), np.degrees(st.q[7:])])
        rec.targets.append(_targets(operator.teleop, theta0, n))
        rec.modes.append(agents[0].core.comm_mode)
        rec.states.append(tuple(d.core.state for d in agents))
        rec.armed.append(plant.armed)
        rec.tau_e_hat.append(np.zeros(6 + n) if c0 is None else c0.tau_e_hat)
        rec.contact_est_n.append(float(np.mean([o.contact_force_est for o in outs if o is not None] or [0.0])))
        rec.saturated.append(sum(int(o.saturated) for o in outs if o is not None))
        rec.contact_d_n.append(operator.teleop.contact_force_n if operator.teleop is not None else 0.0)
        if board:
            rec.contact_true_n.append(float(-(R_p[:, 2] @ plant.contact_force("platform", "board"))))
        rec.vz_mps.append(float(st.nu[2]))
        rec.tilt_deg.append(math.degrees(math.acos(max(-1.0, min(1.0, R_p[2, 2])))))

    t_op = sim.every(1.0 / operator.rate_hz, operator.step, offset_s=sim.time_s)
    t_ag = sim.every(1.0 / rate, tick, offset_s=sim.time_s)
    try:
        sim.run(operator.ready_timeout_s + 5.0, until=lambda _: operator.phase in ("flying", "failed"))
        rec.armed_ok = operator.phase == "flying"
        if rec.armed_ok:
            rec.t_takeoff_s = operator.t_takeoff  # type: ignore[assignment]
            sim.run(duration_s - (sim.time_s - operator.t_takeoff))  # type: ignore[operator]
    finally:
        sim.tasks.remove(t_op)
        sim.tasks.remove(t_ag)
    return rec
