"""YAML scenarios with pass/fail criteria (``config/scenarios/*.yaml``).

Kinds: ``hover`` (take off, climb, hold a flat configuration) and
``trajectory`` (then track smooth roll / pitch / leg-angle sinusoids, thesis
4.4.1 Scenario I). Controllers: ``truth`` (centralized, ground truth,
:mod:`sitl.truth_controller`; hover only) or the decentralized ``C`` / ``NC``
controllers of ``onboard/control`` with 4.4.1 pose noise
(:mod:`sitl.scenarios.decentralized`). Criteria: RMS errors of roll, pitch,
mean leg angle (and position, ``truth`` only) after ``after_s``.
``ground_station``: the operator's reference comes from a scripted operator
through the ground station's shaping (``gcs.teleop``), optionally envelope
protected (``gcs.envelope``, issue 8 item 2).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import msgspec

from onboard.configfile import FieldError, check_finite, load
import numpy as np

from onboard.control import Mode, load_gains
from onboard.control.config import Law
from onboard.model import FPRModel
from sitl.autopilot.autopilot import Autopilot
from sitl.config import BoardConfig, PayloadConfig, SitlConfig, WindConfig
from sitl.lockstep import Simulation
from sitl.plant.plant import Plant
from sitl.scenarios.decentralized import fly_decentralized
from sitl.scenarios.hover import fly_hover
from sitl.world import attach_world

from gcs.teleop.config import TeleopConfig
from gcs.teleop.script import ScriptStep

__all__ = ["Criteria", "Scenario", "CriterionResult", "ScenarioResult", "load_scenario", "run_scenario"]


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

    def __post_init__(self) -> None:
        for f in self.__struct_fields__:
            v = getattr(self, f)
            if v is not None:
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
            check_finite(f, getattr(self, f))
        if not self.period_s > 0:
            raise FieldError("period_s", self.period_s, "must be > 0")


class Window(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    start_s: float
    end_s: float

    def __post_init__(self) -> None:
        check_finite("start_s", self.start_s)
        check_finite("end_s", self.end_s)
        if self.end_s <= self.start_s:
            raise FieldError("end_s", self.end_s, "must be after start_s")


class Operator(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """A scripted teleoperator who sees the robot and steers the platform to
    ``target_m`` (world), then to each of ``waypoints`` for ``dwell_s`` each
    (thesis 4.4.1 Scenario II: fine positioning to targets)."""

    target_m: tuple[float, float, float]
    start_s: float = 4.0
    gain: float = 1.5  #: [1/s]
    max_speed: float = 0.6  #: [m/s]
    waypoints: list[tuple[float, float, float]] = msgspec.field(default_factory=list)
    dwell_s: float = 15.0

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


class GroundStation(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """The ground station in the loop: ``script`` (steps of ``gcs.teleop.script``,
    times from the start) → ``gcs.teleop.TeleopShaper`` (thesis 4.3.1) at
    ``teleop.rate_hz`` on the simulator clock → χᵈ, χ̇ᵈ to the agents. With
    ``envelope_threshold_n`` the value setpoints are envelope protected
    (``gcs.envelope`` on onboard.wrench's ζ, paper 5.1)."""

    script: list[ScriptStep]
    teleop: TeleopConfig = msgspec.field(default_factory=TeleopConfig)
    envelope_threshold_n: float | None = None


class Scenario(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    name: str
    kind: Literal["hover", "trajectory"] = "hover"
    controller: Literal["truth", "C", "NC"] = "truth"
    gains: str = "config/gains.yaml"  #: onboard controller gains (C / NC)
    trajectory: Trajectory = msgspec.field(default_factory=Trajectory)
    pose_noise_m: float = 0.02  #: 4.4.1
    pose_noise_deg: float = 2.0  #: 4.4.1
    control_rate_hz: float = 20.0  #: decentralized controllers' rate
    comm_cut: Window | None = None  #: hard cut of the peer links (C falls back to NC)
    law: Literal["pid", "impedance"] | None = None  #: None: the gains file's
    operator: Operator | None = None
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
    ground_station: GroundStation | None = None  #: scripted operator through gcs.teleop (C / NC)
    criteria: Criteria = msgspec.field(default_factory=Criteria)

    def __post_init__(self) -> None:
        check_finite("duration_s", self.duration_s)
        if not self.duration_s > self.criteria.after_s:
            raise FieldError("duration_s", self.duration_s, f"must exceed criteria.after_s = {self.criteria.after_s}")
        if not 5.0 <= self.theta_deg <= 85.0:
            raise FieldError("theta_deg", self.theta_deg, "must be in [5, 85]")
        if self.kind == "trajectory" and self.controller == "truth":
            raise FieldError("controller", self.controller, "trajectory scenarios need C or NC")
        if self.controller == "truth" and (self.contact or self.operator or self.law or self.ground_station
                                           or self.sensing != "truth_noise"):
            raise FieldError("controller", self.controller, "contact, operator and law need C or NC")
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


def _contact(c: Contact | None):
    if c is None:
        return None
    return lambda t: c.force_n if t >= c.start_s else 0.0


def _operator(o: Operator | None):
    if o is None:
        return None
    return o.target


def _crit(name: str, value: float, limit: float, passed: object) -> CriterionResult:
    return CriterionResult(name, float(value), float(limit), bool(passed))


def _ground_station(gs: GroundStation, sim: Simulation, model: FPRModel):
    """Run the ground station's shaping at its rate on the simulator clock; the
    agents read its latest :class:`onboard.messages.Teleop` (``teleop`` hook)."""
    from gcs.envelope import Envelope, wrench_margin_fn
    from gcs.teleop import Script, ScriptSource, TeleopShaper

    env = None
    if gs.envelope_threshold_n is not None:
        env = Envelope(wrench_margin_fn(model.params), gs.envelope_threshold_n)
    shaper = TeleopShaper(gs.teleop, env)
    source = ScriptSource(Script(steps=list(gs.script)))
    t0, dt, latest = sim.time_s, 1.0 / gs.teleop.rate_hz, [None]

    def step(s: Simulation) -> None:
        t = s.time_s - t0
        latest[0] = shaper.step(source.poll(t), dt, t)

    sim.every(dt, step, offset_s=t0)
    return lambda _t: latest[0]


def load_scenario(path: str | Path) -> Scenario:
    return load(path, Scenario)


def run_scenario(sc: Scenario, model: FPRModel, cfg: SitlConfig, mcap_path: str | Path | None = None) -> ScenarioResult:
    """Fly ``sc``; with ``mcap_path`` the run is recorded (:mod:`sitl.recording`)."""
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
    if sc.yaw_constant_deg is not None:
        import dataclasses

        model = FPRModel(dataclasses.replace(model.params, beta=math.radians(sc.yaw_constant_deg)))
    plant = Plant(model.params, cfg)
    plant.reset_flat(sc.theta_deg)
    aps = [Autopilot(i, model.params, cfg) for i in range(model.n)]
    sim = Simulation(plant, aps, cfg.autopilot.rate_hz)
    attach_world(sim, cfg.world)
    rec = None
    if mcap_path is not None:
        from sitl.recording import McapRecorder

        rec = McapRecorder(mcap_path, model.params.name, model.n)
        rec.attach(sim, aps)
    if sc.controller == "truth":
        res = fly_hover(
            sim, aps, model, duration_s=sc.duration_s, theta_deg=sc.theta_deg, climb_m=sc.climb_m,
            climb_time_s=sc.climb_time_s,
        )
    else:
        gains = load_gains(sc.gains)
        schedule = _schedule(sc) if sc.kind == "trajectory" else None
        vision = None
        if sc.sensing == "vision":
            from onboard.estimation.config import EstimationConfig
            from onboard.estimation.pipeline import AgentEstimator
            from sitl.camera import attach_cameras

            ec = EstimationConfig()
            cam_cfg = msgspec.structs.replace(cfg.cameras, enabled=True)
            if sc.occlusion is not None:
                from sitl.config import OcclusionWindow

                cam_cfg = msgspec.structs.replace(cam_cfg, occlusions=[
                    OcclusionWindow(sc.occlusion.start_s + sim.time_s, sc.occlusion.end_s + sim.time_s, list(sc.occluded_agents))
                ])
            cams = attach_cameras(sim, [ec.camera] * model.n, ec.marker, cam_cfg)
            vision = ([AgentEstimator(model.params, i, ec) for i in range(model.n)], cams)
        teleop = _ground_station(sc.ground_station, sim, model) if sc.ground_station else None
        res = fly_decentralized(
            sim, aps, model.params, gains, mode=Mode(sc.controller), duration_s=sc.duration_s,
            theta_deg=sc.theta_deg, climb_speed=sc.climb_m / sc.climb_time_s, climb_time_s=sc.climb_time_s,
            control_rate_hz=sc.control_rate_hz, pose_noise_m=sc.pose_noise_m, pose_noise_deg=sc.pose_noise_deg,
            schedule=schedule,
            comm_cut=None if sc.comm_cut is None else (sc.comm_cut.start_s, sc.comm_cut.end_s),
            law=None if sc.law is None else Law(sc.law),
            contact_force=_contact(sc.contact),
            operator_target=_operator(sc.operator),
            operator_gain=sc.operator.gain if sc.operator else 1.5,
            operator_max_speed=sc.operator.max_speed if sc.operator else 0.6,
            battery_regulation=sc.battery_regulation,
            occlusion=None if (sc.occlusion is None or vision is not None)
            else (sc.occlusion.start_s, sc.occlusion.end_s, tuple(sc.occluded_agents)),
            vision=vision,
            teleop=teleop,
        )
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
    if cr.payload_estimate_rel_err is not None and hasattr(res, "tau_e_hat"):
        w = 0.0
        for p in cfg.world.payloads:
            if p.attach_s <= cr.after_s and (p.detach_s is None or p.detach_s >= sc.duration_s):
                w += p.mass_kg * model.params.g
        est = -float(np.mean(res.series("tau_e_hat", cr.after_s)[:, 2]))
        err = abs(est - w) / w if w > 0 else math.inf
        rmse["payload_estimate_n"] = est
        out.append(_crit("payload estimate rel. error", err, cr.payload_estimate_rel_err,
                                   err <= cr.payload_estimate_rel_err))
    if cr.contact_rmse_n is not None and hasattr(res, "contact_true_n"):
        e = res.series("contact_true_n", cr.after_s) - res.series("contact_d_n", cr.after_s)
        val = float(np.sqrt(np.mean(e**2))) if e.size else math.inf
        out.append(_crit("contact force rmse [N]", val, cr.contact_rmse_n, val <= cr.contact_rmse_n))
    if cr.height_min_m is not None or cr.height_loss_min_m is not None:
        t = np.asarray(res.times_s)
        z = np.asarray(res.rows)[t >= cr.after_s, 2]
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
        frac = float(np.mean(np.asarray(res.saturated, dtype=float) > 0)) if res.saturated else 0.0
        rmse["saturated_fraction"] = frac
        out.append(_crit("saturated fraction at most", frac, cr.saturated_fraction_max,
                         frac <= cr.saturated_fraction_max))
    if sc.comm_cut is not None and hasattr(res, "modes"):
        t = res.times_s
        in_cut = [m for ti, m in zip(t, res.modes) if sc.comm_cut.start_s + 0.1 <= ti < sc.comm_cut.end_s]
        after = [m for ti, m in zip(t, res.modes) if ti >= sc.comm_cut.end_s + 0.1]
        fell_back = float(bool(in_cut) and all(m == "NC" for m in in_cut) and bool(after) and all(m == "C" for m in after))
        out.append(_crit("C->NC fallback during the cut, C after", fell_back, 1.0, fell_back == 1.0))
    passed = res.armed_ok and all(c.passed for c in out)
    result = ScenarioResult(sc.name, passed, res.armed_ok, out, rmse)
    if rec is not None:
        rec.close(sim.time_s, result)
    return result
