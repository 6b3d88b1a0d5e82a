"""YAML scenarios with pass/fail criteria (``config/scenarios/*.yaml``).

Kinds: ``hover`` (take off, climb, hold a flat configuration) and
``trajectory`` (then track smooth roll / pitch / leg-angle sinusoids, thesis
4.4.1 Scenario I). Controllers: ``truth`` (centralized, ground truth,
:mod:`sitl.truth_controller`; hover only: a check of the plant) or ``C`` /
``NC``: **the shipped agent** ×n (:func:`sitl.scenarios.fly.lockstep_agents`:
the agent core, its failsafes, estimator, controller and setpoints, on
in-process ports), commanded by a scripted ground station
(:class:`sitl.scenarios.fly.Operator`: arm, OFFBOARD, teleop, land).
Sensing: ground truth with the 4.4.1 pose noise, or rendered cameras through
the agent's ArUco + EKF. ``teleop_script`` (YAML ``ground_station``): the
operator's reference comes from a script through the ground station's
shaping (``gcs.teleop``), optionally envelope protected (``gcs.envelope``).
``land_at_s``: the operator commands ``land`` then; landing criteria check the
touchdown and that every agent disarmed.
Criteria: RMS errors of roll, pitch, mean leg angle (and position, ``truth``
only) after ``after_s``, and the others of :class:`Criteria`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import msgspec

import numpy as np

from gcs.teleop.config import TeleopConfig
from gcs.teleop.script import ScriptStep
from onboard.configfile import ConfigError, FieldError, check_finite, check_nonneg, check_positive, convert, load
from onboard.control import load_gains
from onboard.control.config import ControlGains, Law
from onboard.messages import Teleop
from onboard.model import FPRModel
from onboard.model.rotations import quat_to_rot, rot_z
from sitl.autopilot.autopilot import Autopilot
from sitl.config import BoardConfig, PayloadConfig, SitlConfig, WindConfig
from sitl.faults import Fault, FaultClock
from sitl.lockstep import Simulation
from sitl.loopback import BusHub
from sitl.plant.plant import Plant
from sitl.scenarios.fly import FlightRecord, Operator, Reference, fly, lockstep_agents
from sitl.scenarios.hover import fly_hover
from sitl.world import attach_world

if TYPE_CHECKING:
    from sitl.hil.config import HilConfig
    from sitl.hil.px4_sitl import Px4Build

__all__ = ["Criteria", "Scenario", "CriterionResult", "ScenarioResult", "load_scenario", "run_scenario", "fly_scenario"]


class Criteria(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Upper limits measured after ``after_s`` (absent: not checked).

    ``payload_estimate_rel_err``: |mean(−f̂_e,z) − m_L g| / (m_L g) of agent 0's
    wrench observer (Fig. 4.14); ``contact_rmse_n``: RMS of the true contact
    force minus its desired value (Fig. 4.17).
    """

    after_s: float = 6.0
    roll_rmse_deg: float | None = None
    pitch_rmse_deg: float | None = None
    mean_theta_rmse_deg: float | None = None
    position_rmse_m: float | None = None
    payload_estimate_rel_err: float | None = None
    contact_rmse_n: float | None = None
    #: positioning tasks (target + waypoints) whose RMS error over the last 5 s
    #: of the dwell is below 5 cm (Table 4.3: "stabilises below 0.05 m") — at least
    positioning_successes_min: int | None = None
    #: the platform stays at least this high over the window [m]
    height_min_m: float | None = None
    #: the platform loses at least this much height over the window (expected sag) [m]
    height_loss_min_m: float | None = None
    #: capacity margin ζ (onboard.wrench) at the commanded χᵈ, over the whole flight, at least [N]
    margin_min_n: float | None = None
    #: fraction of control steps with some agent's thrust saturated, at most
    saturated_fraction_max: float | None = None
    #: landing (``land_at_s``): platform vertical speed at touchdown, at most [m/s]
    touchdown_speed_max_mps: float | None = None
    #: landing: from ``land_at_s`` (or the first landing) to every quadrotor disarmed, at most [s]
    landing_to_disarm_max_s: float | None = None
    #: platform tilt from level over the whole flight, at most [deg]
    tilt_max_deg: float | None = None
    #: every agent disarmed at the end (a landing, or a failsafe that lands the robot)
    all_disarmed: bool = False

    def __post_init__(self) -> None:
        for f in self.__struct_fields__:
            v = getattr(self, f)
            if v is not None and not isinstance(v, bool):
                check_finite(f, v)
                if v < 0:
                    raise FieldError(f, v, "must be >= 0")


class Trajectory(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """``x(t) = x₀ + A sin(2π (t − start_s) / period_s)`` for roll, pitch, θ (after ``start_s``)."""

    start_s: float = 6.0
    period_s: float = 8.0
    roll_amp_deg: float = 10.0
    pitch_amp_deg: float = 10.0
    theta_amp_deg: float = 10.0

    def __post_init__(self) -> None:
        for f in self.__struct_fields__:
            check_nonneg(f, getattr(self, f))  # times after take-off, amplitudes
        if not self.period_s > 0:
            raise FieldError("period_s", self.period_s, "must be > 0")


class Window(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    start_s: float
    end_s: float

    def __post_init__(self) -> None:
        check_nonneg("start_s", self.start_s)  # after take-off
        check_finite("end_s", self.end_s)
        if self.end_s <= self.start_s:
            raise FieldError("end_s", self.end_s, "must be after start_s")


class TargetOperator(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """A scripted teleoperator who sees the robot and steers the platform to
    ``target_m`` (world), then to each of ``waypoints`` for ``dwell_s`` each
    (thesis 4.4.1 Scenario II: fine positioning to targets)."""

    target_m: tuple[float, float, float]
    start_s: float = 4.0
    gain: float = 1.5  #: [1/s]
    max_speed: float = 0.6  #: [m/s]
    waypoints: list[tuple[float, float, float]] = msgspec.field(default_factory=list)
    dwell_s: float = 15.0

    def __post_init__(self) -> None:
        check_finite("target_m", self.target_m)
        check_finite("waypoints", self.waypoints)
        check_nonneg("start_s", self.start_s)
        for f in ("gain", "max_speed", "dwell_s"):
            check_positive(f, getattr(self, f))

    def target(self, t: float) -> tuple[float, float, float] | None:
        if t < self.start_s:
            return None
        if not self.waypoints:
            return self.target_m
        k = int((t - self.start_s) // self.dwell_s)
        return self.target_m if k == 0 else self.waypoints[min(k - 1, len(self.waypoints) - 1)]


class Contact(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Desired contact force along the platform normal (3.43) from ``start_s``."""

    force_n: float = 5.0
    start_s: float = 6.0

    def __post_init__(self) -> None:
        check_nonneg("force_n", self.force_n)  # a contact force pushes (Teleop refuses < 0)
        check_nonneg("start_s", self.start_s)


class TeleopScript(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """The ground station's shaping in the loop: ``script`` (steps of ``gcs.teleop.script``,
    times from take-off) → ``gcs.teleop.TeleopShaper`` (thesis 4.3.1) at
    ``teleop.rate_hz`` on the simulator clock → χᵈ, χ̇ᵈ to the agents. With
    ``envelope_threshold_n`` the value setpoints are envelope protected
    (``gcs.envelope`` on onboard.wrench's ζ, paper 5.1)."""

    script: list[ScriptStep]
    teleop: TeleopConfig = msgspec.field(default_factory=TeleopConfig)
    envelope_threshold_n: float | None = None

    def __post_init__(self) -> None:
        if self.envelope_threshold_n is not None:
            check_nonneg("envelope_threshold_n", self.envelope_threshold_n)


class Scenario(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    name: str
    kind: Literal["hover", "trajectory"] = "hover"
    controller: Literal["truth", "C", "NC"] = "truth"
    gains: str = "config/gains.yaml"  #: onboard controller gains (C / NC)
    trajectory: Trajectory = msgspec.field(default_factory=Trajectory)
    pose_noise_m: float = 0.02  #: 4.4.1
    pose_noise_deg: float = 2.0  #: 4.4.1
    control_rate_hz: float = 20.0  #: the agents' loop rate (rate_hz)
    seed: int = 11  #: pose-noise seed (truth sensing)
    comm_cut: Window | None = None  #: hard cut of the peer links (C falls back to NC)
    law: Literal["pid", "impedance"] | None = None  #: None: the gains file's
    operator: TargetOperator | None = None
    contact: Contact | None = None
    payloads: list[PayloadConfig] = msgspec.field(default_factory=list)  #: attached mid-flight
    board: BoardConfig | None = None  #: stiff board for contact (Exp. IV)
    wind: WindConfig | None = None
    battery_regulation: bool = True  #: f_max = a_f V + b_f with the live voltage (App. C)
    #: ``truth_noise``: relative pose = truth + 4.4.1 noise; ``vision``: synthetic
    #: cameras → ArUco → EKF → reconstruction (onboard/estimation) in the loop
    sensing: Literal["truth_noise", "vision"] = "truth_noise"
    #: override of robot.yaml's yaw constant β [deg] (the yaw rule 3.37)
    yaw_constant_deg: float | None = None
    occlusion: Window | None = None  #: marker hidden from ``occluded_agents`` (all if empty)
    occluded_agents: list[int] = msgspec.field(default_factory=list)
    battery_capacity_mah: float | None = None  #: override (small: fast sag)
    duration_s: float = 12.0
    theta_deg: float = 45.0  #: leg angle on the ground and in the air
    climb_m: float = 0.6
    climb_time_s: float = 4.0
    joint_offset: bool | None = None  #: override physics.joint_offset
    ground_station: TeleopScript | None = None  #: scripted operator through gcs.teleop (C / NC)
    #: the operator commands ``land`` at this time after take-off (C / NC); None: never
    land_at_s: float | None = None
    #: faults of one part (an agent's process, its autopilot link, controller or
    #: marker, the links between agents, the ground station), sitl.faults.Fault
    faults: list[Fault] = msgspec.field(default_factory=list)
    #: fields of the agents' config (onboard.runtime.config.AgentConfig), e.g.
    #: ``{failsafe: {landing: offboard, peer_lost_s: 1.5}}``; validated when the agents start
    agent: dict[str, Any] = msgspec.field(default_factory=dict)
    #: override of the autopilots' COM_OF_LOSS_T (config/sitl.yaml autopilot.offboard_loss_timeout_s)
    offboard_loss_timeout_s: float | None = None
    criteria: Criteria = msgspec.field(default_factory=Criteria)

    def __post_init__(self) -> None:
        check_finite("duration_s", self.duration_s)
        for f in ("pose_noise_m", "pose_noise_deg", "climb_m", "seed"):
            check_nonneg(f, getattr(self, f))
        for f in ("control_rate_hz", "climb_time_s"):
            check_positive(f, getattr(self, f))
        if self.battery_capacity_mah is not None:
            check_positive("battery_capacity_mah", self.battery_capacity_mah)
        if self.yaw_constant_deg is not None:
            check_finite("yaw_constant_deg", self.yaw_constant_deg)
        if self.offboard_loss_timeout_s is not None:
            check_positive("offboard_loss_timeout_s", self.offboard_loss_timeout_s)
        if self.agent:
            from onboard.runtime.config import AgentConfig

            try:  # convert's one line names the field inside the override
                convert({"agent": 0, "gains_config": None, **self.agent}, AgentConfig, "the override")
            except ConfigError as exc:
                raise FieldError("agent", self.agent, str(exc).replace("`", "'")) from None
        if any(i < 0 for i in self.occluded_agents):
            raise FieldError("occluded_agents", self.occluded_agents, "must be agent indices >= 0")
        if not self.duration_s > self.criteria.after_s:
            raise FieldError("duration_s", self.duration_s, f"must exceed criteria.after_s = {self.criteria.after_s}")
        if not 5.0 <= self.theta_deg <= 85.0:
            raise FieldError("theta_deg", self.theta_deg, "must be in [5, 85]")
        if self.kind == "trajectory" and self.controller == "truth":
            raise FieldError("controller", self.controller, "trajectory scenarios need C or NC")
        if self.controller == "truth" and (self.contact or self.operator or self.law or self.ground_station
                                           or self.sensing != "truth_noise" or self.land_at_s is not None):
            raise FieldError("controller", self.controller, "contact, operator, law and landing need C or NC")
        if self.land_at_s is not None and not 0 < self.land_at_s < self.duration_s:
            raise FieldError("land_at_s", self.land_at_s, f"must be in (0, duration_s = {self.duration_s:g})")
        if self.criteria.position_rmse_m is not None and self.controller != "truth":
            raise FieldError("criteria.position_rmse_m", self.criteria.position_rmse_m,
                             "the decentralized controllers do not control position (Table 4.1)")


class CriterionResult(msgspec.Struct, frozen=True):
    name: str
    value: float
    limit: float
    passed: bool


class ScenarioResult(msgspec.Struct, frozen=True):
    name: str
    passed: bool
    armed: bool
    criteria: list[CriterionResult]
    rmse: dict[str, float]


#: the climb starts this long after take-off (OFFBOARD accepted by every agent)
CLIMB_START_S = 0.2


def _schedule(sc: Scenario):
    tr = sc.trajectory
    th0 = math.radians(sc.theta_deg)

    def f(t: float) -> tuple[float, float, float]:
        if t < tr.start_s:
            return 0.0, 0.0, th0
        s = math.sin(2 * math.pi * (t - tr.start_s) / tr.period_s)
        c = math.sin(2 * math.pi * (t - tr.start_s) / tr.period_s + math.pi / 2) - 1.0  # starts at 0
        return math.radians(tr.roll_amp_deg) * s, math.radians(tr.pitch_amp_deg) * c / 2, th0 + math.radians(tr.theta_amp_deg) * s

    return f


def _crit(name: str, value: float, limit: float, passed: object) -> CriterionResult:
    return CriterionResult(name, float(value), float(limit), bool(passed))


def scenario_reference(sc: Scenario, model: FPRModel, gains: ControlGains, rate_hz: float) -> Reference:
    """What the scenario's operator asks for, as the ground station's :class:`Teleop` (4.25).

    Climb at ``climb_m / climb_time_s`` from take-off + ``CLIMB_START_S``; the
    trajectory schedule (``kind: trajectory``) with χ̇ᵈ by finite differences; a
    target operator who sees the robot (truth) and steers it at most
    ``max_speed`` (4.4.1 Scenario II); or a script through the ground
    station's shaping (``ground_station``), the climb added to its velocity.
    Called at ``rate_hz`` on the simulator clock.
    """
    n = model.n
    th0 = math.radians(sc.theta_deg)
    schedule = _schedule(sc) if sc.kind == "trajectory" else None
    climb = sc.climb_m / sc.climb_time_s
    law = Law(sc.law) if sc.law is not None else gains.law
    controller = "impedance" if law is Law.IMPEDANCE else "motion"
    comm = "NC" if sc.controller == "NC" else "auto"
    op, contact, dt = sc.operator, sc.contact, 1.0 / rate_hz
    shaper = source = None
    if sc.ground_station is not None:
        from gcs.envelope import Envelope, wrench_margin_fn
        from gcs.teleop import Script, ScriptSource, TeleopShaper

        gs = sc.ground_station
        env = None if gs.envelope_threshold_n is None else Envelope(wrench_margin_fn(model.params), gs.envelope_threshold_n)
        tcfg = gs.teleop if gs.teleop.n_legs == n else msgspec.structs.replace(gs.teleop, n_legs=n)  # the robot's n
        shaper, source = TeleopShaper(tcfg, env), ScriptSource(Script(steps=list(gs.script)))
    prev: list[tuple[float, float, np.ndarray]] = []

    def reference(t: float, sim: Simulation) -> Teleop:
        flying = t >= 0.0
        t = max(0.0, t)
        if schedule is not None:
            r, p, th_s = schedule(t)
        else:
            r, p, th_s = 0.0, 0.0, th0
        th = np.broadcast_to(np.asarray(th_s, float), (n,)).copy()
        r0, p0, th_0 = prev[0] if prev else (r, p, th)
        prev[:] = [(r, p, th)]
        v = np.array([0.0, 0.0, climb if flying and CLIMB_START_S <= t < CLIMB_START_S + sc.climb_time_s else 0.0])
        target = op.target(t) if (op is not None and flying) else None
        if target is not None:
            st = sim.plant.state()
            v_w = op.gain * (np.asarray(target, float) - st.q[0:3])  # type: ignore[union-attr]
            speed = float(np.linalg.norm(v_w))
            if speed > op.max_speed:  # type: ignore[union-attr]
                v_w *= op.max_speed / speed  # type: ignore[union-attr]
            R_p = quat_to_rot(st.q[3:7])
            v = rot_z(-math.atan2(R_p[1, 0], R_p[0, 0])) @ v_w  # χᵈ velocity is in F_Fp
        f_c = contact.force_n if (contact is not None and t >= contact.start_s) else 0.0
        if shaper is not None and source is not None:
            msg = shaper.step(source.poll(t), dt, t) if flying else shaper.step(source.poll(0.0), dt, 0.0)
            reference.limited_steps += int(shaper.status.limited)  # type: ignore[attr-defined]
            vx, vy, vz = msg.v_p_mps
            return msgspec.structs.replace(msg, v_p_mps=(vx + v[0], vy + v[1], vz + v[2]), contact_force_n=f_c,
                                           controller=controller if msg.controller == "motion" else msg.controller,
                                           comm_mode=comm if msg.comm_mode == "auto" else msg.comm_mode)
        return Teleop(
            v_p_mps=(float(v[0]), float(v[1]), float(v[2])), pitch_rad=p, roll_rad=r, theta_rad=th.tolist(),
            pitch_rate_rps=(p - p0) / dt, roll_rate_rps=(r - r0) / dt, theta_rate_rps=((th - th_0) / dt).tolist(),
            contact_force_n=f_c, controller=controller, comm_mode=comm,  # type: ignore[arg-type]
        )

    reference.limited_steps = 0  # type: ignore[attr-defined] - shaper steps the envelope cut back
    return reference


def load_scenario(path: str | Path) -> Scenario:
    return load(path, Scenario)


def _sitl_config(sc: Scenario, cfg: SitlConfig) -> SitlConfig:
    """The simulator config with the scenario's world, battery and physics overrides."""
    world = cfg.world
    world = msgspec.structs.replace(
        world,
        payloads=list(world.payloads) + list(sc.payloads),
        board=sc.board if sc.board is not None else world.board,
        wind=sc.wind if sc.wind is not None else world.wind,
    )
    cfg = msgspec.structs.replace(cfg, world=world)
    if sc.battery_capacity_mah is not None:
        cfg = msgspec.structs.replace(
            cfg, battery=msgspec.structs.replace(cfg.battery, capacity_mah=sc.battery_capacity_mah)
        )
    if sc.joint_offset is not None:
        cfg = msgspec.structs.replace(cfg, physics=msgspec.structs.replace(cfg.physics, joint_offset=sc.joint_offset))
    if sc.offboard_loss_timeout_s is not None:
        cfg = msgspec.structs.replace(cfg, autopilot=msgspec.structs.replace(
            cfg.autopilot, offboard_loss_timeout_s=sc.offboard_loss_timeout_s))
    return cfg


def fly_scenario(
    sc: Scenario, model: FPRModel, cfg: SitlConfig, mcap_path: str | Path | None = None,
    *, px4: Px4Build | None = None, hil: HilConfig | None = None, px4_ready_timeout_s: float = 60.0,
) -> tuple[FlightRecord, SitlConfig, Simulation, object]:
    """Fly ``sc`` with the shipped agents (C / NC) and return the record (and the run's
    simulator config, simulation and recorder, for :func:`run_scenario`).

    ``px4``: fly real PX4 SITL instead of the built-in autopilots, in lockstep
    (one PX4 per quadrotor, :class:`sitl.hil.fleet.Px4Fleet`); each agent then
    reaches its PX4 through its own MAVLink link, as on the robot.
    """
    cfg = _sitl_config(sc, cfg)
    if sc.yaw_constant_deg is not None:
        import dataclasses

        model = FPRModel(dataclasses.replace(model.params, beta=math.radians(sc.yaw_constant_deg)))
    if px4 is not None and sc.controller == "truth":
        raise ConfigError(f"scenario {sc.name}: the truth controller commands the built-in autopilots directly; "
                          "fly a C or NC scenario on PX4")
    if px4 is not None and not sc.battery_regulation:
        raise ConfigError(f"scenario {sc.name}: battery_regulation false needs the built-in autopilots "
                          "(the agents' voltage is frozen in their in-process port)")
    plant = Plant(model.params, cfg)
    plant.reset_flat(sc.theta_deg)
    fleet = None
    if px4 is None:
        aps: list = [Autopilot(i, model.params, cfg) for i in range(model.n)]
    else:
        from sitl.hil.config import HilConfig as _Hil
        from sitl.hil.fleet import Px4Fleet

        fleet = Px4Fleet.start(px4, model.params, cfg, hil or _Hil())
        aps = list(fleet.clients)
    links: list = []
    try:
        sim = Simulation(plant, aps, cfg.autopilot.rate_hz)
        if fleet is not None:
            fleet.wait_ready(sim, px4_ready_timeout_s)
        rec = None
        if mcap_path is not None:
            from sitl.recording import McapRecorder

            rec = McapRecorder(mcap_path, model.params.name, model.n)
            rec.attach(sim, aps if fleet is None else [])
        if sc.controller == "truth":
            attach_world(sim, cfg.world)
            res = fly_hover(
                sim, aps, model, duration_s=sc.duration_s, theta_deg=sc.theta_deg, climb_m=sc.climb_m,
                climb_time_s=sc.climb_time_s,
            )
            return res, cfg, sim, rec  # type: ignore[return-value]
        world = attach_world(sim, cfg.world, origin_s=math.inf)  # payloads count from take-off
        if fleet is not None:
            from onboard.link.mavlink_link import LinkConfig, MavLink

            ml = cfg.mavlink
            links = [MavLink(LinkConfig(url=f"udp://127.0.0.1:{ml.remote_port_base + i}", sysid=ml.sysid_base + i))
                     for i in range(model.n)]
        res = _fly_agents(sc, model, cfg, sim, aps, world, links or None)
        return res, cfg, sim, rec
    finally:
        for lk in links:
            lk.close()
        if fleet is not None:
            fleet.close()  # PX4 first, then the simulator's sockets


def _fly_agents(sc: Scenario, model: FPRModel, cfg: SitlConfig, sim: Simulation, aps: list, world,
                links: list | None) -> FlightRecord:
    """The shipped agents ×n and a scripted ground station fly ``sc`` (faults, cuts, teleop)."""
    gains = load_gains(sc.gains)
    hub = BusHub(model.n, lambda: sim.time_s, model.params.name)
    anchor: list[float] = []  # simulator time of the take-off: fault windows are relative to it

    def window(w: Window | None, t_sim: float) -> bool:
        return w is not None and bool(anchor) and w.start_s <= t_sim - anchor[0] < w.end_s

    faults = FaultClock(sc.faults)

    def link_up(kind: str, src: int, dst: int, now: float) -> bool:
        if kind == "info" and src >= 0 and dst >= 0 and (window(sc.comm_cut, now) or faults.on("peers", None, now)):
            return False
        return not ((src < 0 or dst < 0) and faults.on("gcs", None, now))  # the ground station is gone

    hub.link = link_up
    camera_sim = None
    if sc.sensing == "vision":
        camera_sim = msgspec.structs.replace(cfg.cameras, enabled=True)
    agents = lockstep_agents(
        sim, aps, model.params, gains, hub, rate_hz=sc.control_rate_hz, theta_deg=sc.theta_deg,
        sensing="vision" if sc.sensing == "vision" else "truth",
        pose_noise_m=sc.pose_noise_m, pose_noise_deg=sc.pose_noise_deg, seed=sc.seed,
        occluded=lambda i, t: window(sc.occlusion, t) and (not sc.occluded_agents or i in sc.occluded_agents),
        frozen_battery=not sc.battery_regulation, camera_sim=camera_sim, faults=faults, autopilot_ports=links,
        agent_overrides=sc.agent or None,
    )
    rate = sc.ground_station.teleop.rate_hz if sc.ground_station else sc.control_rate_hz
    reference = scenario_reference(sc, model, gains, rate)

    def on_takeoff(t: float) -> None:
        anchor.append(t)
        faults.t0 = t
        world.origin_s = t

    operator = Operator(hub, reference, rate_hz=rate, land_at_s=sc.land_at_s, on_takeoff=on_takeoff,
                        ready_timeout_s=10.0 if links is None else 30.0)
    res = fly(sim, agents, operator, sc.duration_s, board=cfg.world.board is not None, faults=faults)
    res.operator_failure = operator.why
    res.envelope_limited_steps = reference.limited_steps  # type: ignore[attr-defined]
    return res


def run_scenario(
    sc: Scenario, model: FPRModel, cfg: SitlConfig, mcap_path: str | Path | None = None,
    *, px4: Px4Build | None = None, hil: HilConfig | None = None,
) -> ScenarioResult:
    """Fly ``sc`` and judge it by its criteria; with ``mcap_path`` the run is recorded
    (:mod:`sitl.recording`); with ``px4`` on real PX4 SITL (:func:`fly_scenario`)."""
    res, cfg, sim, rec = fly_scenario(sc, model, cfg, mcap_path, px4=px4, hil=hil)
    result = assess(sc, res, model, cfg)
    if rec is not None:
        rec.close(sim.time_s, result)  # type: ignore[attr-defined]
    return result


def assess(sc: Scenario, res: FlightRecord, model: FPRModel, cfg: SitlConfig) -> ScenarioResult:
    """The scenario's criteria on a flight record."""
    if not res.armed_ok or not res.times_s:
        return ScenarioResult(sc.name, False, res.armed_ok, [], {})
    if isinstance(res, FlightRecord):
        rmse = res.rmse(sc.criteria.after_s, sc.land_at_s if sc.land_at_s is not None else math.inf)
    else:  # the truth controller's hover
        rmse = res.rmse(sc.criteria.after_s)
    out = []
    for key, lim in (
        ("roll_deg", sc.criteria.roll_rmse_deg),
        ("pitch_deg", sc.criteria.pitch_rmse_deg),
        ("mean_theta_deg", sc.criteria.mean_theta_rmse_deg),
        ("position_m", sc.criteria.position_rmse_m),
    ):
        if lim is not None and key in rmse:
            out.append(_crit(f"{key} rmse", rmse[key], lim, rmse[key] <= lim))
    cr = sc.criteria
    t_end = sc.land_at_s if sc.land_at_s is not None else math.inf
    if cr.payload_estimate_rel_err is not None and hasattr(res, "tau_e_hat"):
        w = 0.0
        for p in cfg.world.payloads:
            if p.attach_s <= cr.after_s and (p.detach_s is None or p.detach_s >= sc.duration_s):
                w += p.mass_kg * model.params.g
        est = -float(np.mean(res.series("tau_e_hat", cr.after_s, t_end)[:, 2]))
        err = abs(est - w) / w if w > 0 else math.inf
        rmse["payload_estimate_n"] = est
        out.append(_crit("payload estimate rel. error", err, cr.payload_estimate_rel_err,
                         err <= cr.payload_estimate_rel_err))
    if cr.contact_rmse_n is not None and hasattr(res, "contact_true_n"):
        e = res.series("contact_true_n", cr.after_s, t_end) - res.series("contact_d_n", cr.after_s, t_end)
        val = float(np.sqrt(np.mean(e**2))) if e.size else math.inf
        out.append(_crit("contact force rmse [N]", val, cr.contact_rmse_n, val <= cr.contact_rmse_n))
    if cr.height_min_m is not None or cr.height_loss_min_m is not None:
        t = np.asarray(res.times_s)
        z = np.asarray(res.rows)[(t >= cr.after_s) & (t < t_end), 2]
        rmse["height_min_m"] = float(z.min())
        rmse["height_loss_m"] = float(z.max() - z[-1])
        if cr.height_min_m is not None:
            out.append(_crit("height min [m] at least", float(z.min()), cr.height_min_m, z.min() >= cr.height_min_m))
        if cr.height_loss_min_m is not None:
            loss = float(z[0] - z.min())
            out.append(_crit("height lost [m] at least", loss, cr.height_loss_min_m, loss >= cr.height_loss_min_m))
    if cr.positioning_successes_min is not None and sc.operator is not None:
        o = sc.operator
        t = np.asarray(res.times_s)
        pos = np.asarray(res.rows)[:, 0:3]
        ok = 0
        for k, tgt in enumerate([o.target_m, *o.waypoints]):
            t1 = o.start_s + (k + 1) * o.dwell_s
            sel = (t >= t1 - 5.0) & (t < t1)
            err = np.linalg.norm(pos[sel] - np.asarray(tgt), axis=1)
            if sel.any() and float(np.sqrt(np.mean(err**2))) < 0.05:
                ok += 1
        rmse["positioning_successes"] = float(ok)
        out.append(_crit("positioning successes", float(ok), float(cr.positioning_successes_min),
                         ok >= cr.positioning_successes_min))
    if cr.margin_min_n is not None and hasattr(res, "targets"):
        from gcs.envelope import wrench_margin_fn

        fn = wrench_margin_fn(model.params)
        m = min(fn(math.radians(d[0]), math.radians(d[1]), np.radians(d[2:])) for d in res.targets)
        rmse["margin_min_n"] = float(m)
        out.append(_crit("margin at the command [N] at least", m, cr.margin_min_n, m >= cr.margin_min_n))
    if cr.saturated_fraction_max is not None and hasattr(res, "saturated"):
        sat = res.series("saturated", -math.inf, t_end)
        frac = float(np.mean(np.asarray(sat, dtype=float) > 0)) if len(sat) else 0.0
        rmse["saturated_fraction"] = frac
        out.append(_crit("saturated fraction at most", frac, cr.saturated_fraction_max,
                         frac <= cr.saturated_fraction_max))
    if sc.comm_cut is not None and hasattr(res, "modes"):
        t = res.times_s
        # the agents see the cut once their peers' ζ is older than failsafe.peer_timeout_s (0.2 s)
        in_cut = [m for ti, m in zip(t, res.modes) if sc.comm_cut.start_s + 0.3 <= ti < sc.comm_cut.end_s]
        after = [m for ti, m in zip(t, res.modes) if ti >= sc.comm_cut.end_s + 1.0 and ti < t_end]
        fell_back = float(bool(in_cut) and all(m == "NC" for m in in_cut) and bool(after) and all(m == "C" for m in after))
        out.append(_crit("C->NC fallback during the cut, C after", fell_back, 1.0, fell_back == 1.0))
    if isinstance(res, FlightRecord):
        rmse["tilt_max_deg"] = float(max(res.tilt_deg)) if res.tilt_deg else math.nan
        if cr.tilt_max_deg is not None:
            out.append(_crit("tilt max [deg] at most", rmse["tilt_max_deg"], cr.tilt_max_deg,
                             rmse["tilt_max_deg"] <= cr.tilt_max_deg))
        out += _landing_criteria(sc, res, rmse)
    passed = res.armed_ok and all(c.passed for c in out)
    return ScenarioResult(sc.name, passed, res.armed_ok, out, {k: float(v) for k, v in rmse.items()})


def _landing_criteria(sc: Scenario, res: FlightRecord, rmse: dict[str, float]) -> list[CriterionResult]:
    """Never a split (every quadrotor disarmed, or every one armed, at the end: the
    autopilots' word, a dead agent's state being stale); with ``land_at_s`` or
    ``all_disarmed``: every quadrotor disarmed; with a landing (commanded, or a
    failsafe that lands the robot): the touchdown speed (platform, truth) and
    when the faults were answered."""
    out = []
    final = res.states[-1] if res.states else ()
    armed = res.armed[-1] if res.armed else ()
    split = bool(armed) and len(set(armed)) > 1
    out.append(_crit(f"no split: every quadrotor disarmed or every one armed at the end (armed: {list(armed)})",
                     float(not split), 1.0, not split))
    if sc.land_at_s is not None or sc.criteria.all_disarmed:
        ok = float(bool(armed) and not any(armed))
        out.append(_crit(f"every quadrotor disarmed after landing (agents: {', '.join(final)})", ok, 1.0, ok == 1.0))
    t = np.asarray(res.times_s)
    landing = [ti for ti, st in zip(t, res.states) if any(s in ("landing", "link_down") for s in st)]
    t_land = sc.land_at_s if sc.land_at_s is not None else (landing[0] if landing else None)
    if t_land is None:
        return out
    rmse["landing_start_s"] = float(t_land)
    if sc.faults:
        t_fault = min(f.start_s for f in sc.faults)
        rmse["landing_after_fault_s"] = float(t_land - t_fault)
        healthy = [i for i in range(len(final)) if not any(f.agent == i and f.kind != "peers" for f in sc.faults)]
        others = [ti for ti, st in zip(t, res.states) if healthy and all(st[i] == "landing" for i in healthy)]
        rmse["others_landing_after_fault_s"] = float(others[0] - t_fault) if others else math.nan
    disarmed_at = next((float(ti) for ti, a in zip(t, res.armed) if not any(a)), math.nan)
    rmse["landing_to_disarm_s"] = disarmed_at - float(t_land)
    if sc.criteria.landing_to_disarm_max_s is not None:
        dt = rmse["landing_to_disarm_s"]
        out.append(_crit("landing to every quadrotor disarmed [s] at most", dt, sc.criteria.landing_to_disarm_max_s,
                         dt <= sc.criteria.landing_to_disarm_max_s))
    vz = np.asarray(res.vz_mps)
    z = np.asarray(res.rows)[:, 2]
    after = t >= t_land
    if after.any():
        near = after & (z < float(z[-1]) + 0.05)  # the last 5 cm of the descent and the touchdown
        v_td = float(-vz[near].min()) if near.any() else math.nan
        rmse["touchdown_speed_mps"] = v_td
        if sc.criteria.touchdown_speed_max_mps is not None:
            out.append(_crit("touchdown speed [m/s] at most", v_td, sc.criteria.touchdown_speed_max_mps,
                             v_td <= sc.criteria.touchdown_speed_max_mps))
    return out
