"""The decentralized C / NC controllers of ``onboard/control`` flying the
simulated FPR through the built-in autopilots, in lockstep.

Each agent's inputs are built as its onboard sensing would give them
(thesis 4.2–4.4): its autopilot's attitude / velocity estimates and battery
voltage, and the relative pose ᵖT_bᵢ from the ground truth with the noise of
4.4.1 (Gaussian, 2 cm per axis, 2° per axis) standing in for the ArUco + EKF
pipeline. From them: platform attitude in the flat frame F_Fp (4.21), leg
angle (4.18), velocity in F_Fp (4.23), and its information vector ζ_i (4.36)
shared with the peers (C) or not (NC). Outputs go to the autopilot like
SET_ATTITUDE_TARGET (attitude in its local frame after the yaw re-basing
4.38, normalised thrust C.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from onboard.control import AgentInfo, ControlInput, Controller, Mode, make_chi
from onboard.control.config import ControlGains, Law
from onboard.model import RobotParams
from onboard.model.geometry import leg_angles_local
from onboard.model.rotations import quat_from_axis_angle, quat_to_euler_zyx, quat_to_rot, rot_to_quat, rot_z
from sitl.autopilot.autopilot import Autopilot, MainMode, MavResult
from sitl.lockstep import Simulation

Array = NDArray[np.float64]

__all__ = ["DecentralizedResult", "fly_decentralized"]


@dataclass
class DecentralizedResult:
    times_s: list[float] = field(default_factory=list)
    rows: list[np.ndarray] = field(default_factory=list)  #: [x, y, z, roll, pitch, yaw (deg), θ (deg)...]
    targets: list[np.ndarray] = field(default_factory=list)  #: [roll_d, pitch_d, θ_d...] (deg)
    modes: list[str] = field(default_factory=list)
    armed_ok: bool = False
    tau_e_hat: list[np.ndarray] = field(default_factory=list)  #: agent 0's external wrench estimate τ̂_e
    contact_est_n: list[float] = field(default_factory=list)  #: mean over agents of (3.45)
    contact_true_n: list[float] = field(default_factory=list)  #: board → platform force along the platform normal
    contact_d_n: list[float] = field(default_factory=list)
    saturated: list[int] = field(default_factory=list)  #: agents whose own thrust was saturated (3.32), per step

    def series(self, name: str, t0: float, t1: float = math.inf) -> np.ndarray:
        t = np.asarray(self.times_s)
        return np.asarray(getattr(self, name))[(t >= t0) & (t < t1)]

    def rmse(self, t0: float) -> dict[str, float]:
        t = np.asarray(self.times_s)
        w = np.asarray(self.rows)[t >= t0]
        d = np.asarray(self.targets)[t >= t0]
        n = w.shape[1] - 6
        return {
            "roll_deg": float(np.sqrt(np.mean((w[:, 3] - d[:, 0]) ** 2))),
            "pitch_deg": float(np.sqrt(np.mean((w[:, 4] - d[:, 1]) ** 2))),
            "mean_theta_deg": float(np.sqrt(np.mean((w[:, 6:].mean(axis=1) - d[:, 2 : 2 + n].mean(axis=1)) ** 2))),
        }


class DirectIO:
    """The agents talk to the autopilots in-process (deterministic lockstep)."""

    def __init__(self, autopilots: list[Autopilot]) -> None:
        self.autopilots = autopilots

    def ready(self) -> bool:
        return all(ap.estimate is not None for ap in self.autopilots)

    def own(self, i: int) -> tuple[Array, Array, float | None]:
        """Own attitude (FLU → ENU), world velocity, battery voltage, from the autopilot."""
        ap = self.autopilots[i]
        return ap.estimate.quat, ap.estimate.velocity_m_s, (ap.battery.voltage_v if ap.battery else None)

    def omega(self, i: int) -> Array:
        return self.autopilots[i].estimate.omega_rad_s

    def send(self, i: int, quat: Array, u_f: float, now: float) -> None:
        self.autopilots[i].offboard_attitude(quat, u_f)

    def start(self, sim: Simulation) -> bool:
        sim.run(0.1)  # estimates and setpoint stream exist before arming (PX4 rule)
        ok = all(ap.arm() == MavResult.ACCEPTED for ap in self.autopilots)
        return ok and all(ap.set_mode(MainMode.OFFBOARD) == MavResult.ACCEPTED for ap in self.autopilots)


def _vision_inputs(vision, io, t_s: float, last_thrust: list, n: int):
    """ζᵢ and controller inputs of every agent from its camera + AgentEstimator
    (``t_s``: simulator clock, the cameras' stamps)."""
    estimators, cameras = vision
    states = []
    for i in range(n):
        q_own, v_own, v_bat = io.own(i)
        R_i = quat_to_rot(q_own)
        est = estimators[i]
        est.on_gyro(t_s, io.omega(i))
        while (frame := cameras[i].sink.read()) is not None:
            est.on_frame(frame)
        roll = math.atan2(R_i[2, 1], R_i[2, 2])
        pitch = -math.asin(max(-1.0, min(1.0, R_i[2, 0])))
        states.append((est.agent_state(t_s, roll, pitch, R_i.T @ v_own, last_thrust[i] or 0.0), R_i, v_bat))
    if any(st is None for st, _, _ in states):
        return None
    zetas = [AgentInfo(st.theta_rad, st.v_fp_mps, st.zeta.q_fp, last_thrust[i]) for i, (st, _, _) in enumerate(states)]
    own = [(rot_to_quat(st.R_fp_p), math.atan2(R_i[1, 0], R_i[0, 0]), v_bat, st.theta_rad) for st, R_i, v_bat in states]
    return zetas, own


def _rotvec_quat(v: Array) -> Array:
    a = float(np.linalg.norm(v))
    return quat_from_axis_angle(v / a, a) if a > 1e-12 else np.array([1.0, 0.0, 0.0, 0.0])


def fly_decentralized(
    sim: Simulation,
    autopilots: list[Autopilot],
    params: RobotParams,
    gains: ControlGains,
    *,
    mode: Mode = Mode.C,
    duration_s: float = 14.0,
    theta_deg: float = 45.0,
    climb_speed: float = 0.25,
    climb_time_s: float = 3.0,
    control_rate_hz: float = 20.0,
    pose_noise_m: float = 0.02,
    pose_noise_deg: float = 2.0,
    seed: int = 11,
    schedule=None,
    comm_cut: tuple[float, float] | None = None,
    law: Law | None = None,
    contact_force=None,
    operator_target=None,
    operator_gain: float = 0.8,
    operator_max_speed: float = 0.3,
    io=None,
    battery_regulation: bool = True,
    occlusion: tuple[float, float, tuple[int, ...]] | None = None,
    vision=None,
    teleop=None,
) -> DecentralizedResult:
    """Arm, OFFBOARD, climb at ``climb_speed`` for ``climb_time_s``, then hold.

    ``schedule(t) -> (roll_d, pitch_d, θ_d)`` [rad] gives a trajectory
    (default: flat, all legs at ``theta_deg``). ``comm_cut = (t0, t1)``: no
    peer ζ reaches anyone in that window (hard cut); with ``mode=C`` the
    controllers then run in AUTO and fall back to NC (4.3.2). ``law``: PID or
    impedance (default: the gains file's). ``contact_force(t) -> f_cᵈ`` [N]
    along the platform normal (3.43), measured against the board if any.
    ``operator_target(t) -> p (world) | None``: a scripted operator who sees
    the robot (ground truth) and sends teleop velocities χᵈ towards the target
    (P-law, ``operator_gain`` 1/s, at most ``operator_max_speed``), thesis 4.4.1
    Scenario II; it overrides the climb while it returns a target.
    ``battery_regulation=False``: the agents keep the voltage they saw first,
    i.e. a fixed f_max (Appendix C without regulation, Fig. 3.5).
    ``occlusion = (t0, t1, agents)``: the marker is hidden from those agents
    (all if empty): their relative pose is not measured; they hold the last
    platform attitude seen and predict ᵖR_bᵢ with their own attitude (what the
    gyro-driven EKF prediction does, 4.10–4.13), ᵖp_i held.
    ``vision = (estimators, cameras)``: instead of truth + noise, each agent's
    relative pose comes from its synthetic camera frames through its
    ``onboard.estimation.pipeline.AgentEstimator`` (ArUco, EKF 4.4–4.16,
    reconstruction 4.17–4.23): the whole onboard pipeline in the loop.
    ``io``: how agents reach their autopilots (default :class:`DirectIO`;
    :class:`sitl.scenarios.link_io.LinkIO` goes through ``onboard.link`` and real UDP).
    ``teleop(t) -> Teleop | None``: the latest operator reference as the ground
    station publishes it (``onboard.messages.Teleop``, e.g. from
    ``gcs.teleop.TeleopShaper``); when it returns one, its χᵈ, χ̇ᵈ (4.25) are
    used as they are (its velocity added to the climb) instead of ``schedule``.
    """
    plant = sim.plant
    n = params.n
    rng = np.random.default_rng(seed)
    ctls = [Controller(params, gains, i) for i in range(n)]
    res = DecentralizedResult()
    last_thrust = [None] * n
    t_start = sim.time_s
    dt = 1.0 / control_rate_hz

    def sched(t: float) -> tuple[float, float, Array]:
        if schedule is not None:
            r, p, th = schedule(t)
            return r, p, np.broadcast_to(np.asarray(th, float), (n,)).copy()
        return 0.0, 0.0, np.full(n, math.radians(theta_deg))

    prev_ref = [sched(0.0)]
    v_first: list[float | None] = [None] * n
    last_seen: list[tuple[Array, Array] | None] = [None] * n  #: (R_p as seen, ᵖp_i)
    res_occluded = [0]
    has_board = plant.cfg.world.board is not None

    io = io or DirectIO(autopilots)

    def control(s: Simulation) -> None:
        if not io.ready():
            return  # first step: no estimate yet
        st = plant.state()
        t = s.time_s - t_start
        R_p = quat_to_rot(st.q[3:7])
        zetas: list[AgentInfo] = []
        own: list[tuple[Array, float, float, float]] = []
        if vision is not None:
            got = _vision_inputs(vision, io, s.time_s, last_thrust, n)
            if got is None:
                return  # some EKF not initialised yet: keep streaming nothing new
            zetas, own = got
        for i, ap in enumerate(autopilots):
            if vision is not None:
                break
            q_own, v_own, v_bat_own = io.own(i)
            R_i = quat_to_rot(q_own)  # own attitude (autopilot EKF)
            R_i_true = quat_to_rot(st.quad_quat[i])
            R_rel = R_p.T @ R_i_true  # ᵖR_bᵢ
            p_rel = R_p.T @ (st.quad_pos[i] - st.q[0:3])  # ᵖp_i
            R_rel = R_rel @ quat_to_rot(_rotvec_quat(rng.normal(0, math.radians(pose_noise_deg), 3)))
            p_rel = p_rel + rng.normal(0, pose_noise_m, 3)
            hidden = occlusion is not None and occlusion[0] <= t < occlusion[1] and (not occlusion[2] or i in occlusion[2])
            if hidden and last_seen[i] is not None:
                R_pi, p_rel = last_seen[i]  # prediction: platform attitude held, ᵖR_bᵢ from own attitude
                res_occluded[0] += 1
            else:
                R_pi = R_i @ R_rel.T  # platform attitude as agent i sees it
                last_seen[i] = (R_pi, p_rel)
            yaw_p = math.atan2(R_pi[1, 0], R_pi[0, 0])
            Rf = rot_z(-yaw_p)
            q_p_fp = rot_to_quat(Rf @ R_pi)
            rows = np.tile(p_rel, (n, 1))  # (4.18) row-wise; only row i is agent i's
            theta_i = float(leg_angles_local(params, rows)[i])
            v_fp = Rf @ v_own
            q_i_fp = rot_to_quat(Rf @ R_i)
            yaw_local = math.atan2(R_i[1, 0], R_i[0, 0])
            zetas.append(AgentInfo(theta_i, v_fp, q_i_fp, last_thrust[i]))
            if v_first[i] is None and v_bat_own is not None:
                v_first[i] = v_bat_own
            own.append((q_p_fp, yaw_local, v_bat_own if battery_regulation else v_first[i], theta_i))
        climbing = 0.3 <= t < 0.3 + climb_time_s
        r_d, p_d, th_d = sched(t)
        r0, p0, th0 = prev_ref[0]
        rate = np.r_[(r_d - r0) / dt, (p_d - p0) / dt, (th_d - th0) / dt]
        prev_ref[0] = (r_d, p_d, th_d)
        v_cmd = np.array([0.0, 0.0, climb_speed if climbing else 0.0])
        target = None if operator_target is None else operator_target(t)
        if target is not None:
            v_w = operator_gain * (np.asarray(target, float) - st.q[0:3])
            sp = float(np.linalg.norm(v_w))
            if sp > operator_max_speed:
                v_w *= operator_max_speed / sp
            yaw_true = math.atan2(R_p[1, 0], R_p[0, 0])
            v_cmd = rot_z(-yaw_true) @ v_w  # χᵈ velocity is in F_Fp
        chi = make_chi(v_cmd, 0.0, p_d, r_d, th_d)
        chi_dot = make_chi([0.0, 0.0, 0.0], 0.0, rate[1], rate[0], rate[2:])
        msg = None if teleop is None else teleop(t)
        if msg is not None:  # the ground station's χᵈ, χ̇ᵈ (4.25)
            chi, chi_dot = np.asarray(msg.chi(), float), np.asarray(msg.chi_dot(), float)
            chi[0:3] += v_cmd
            p_d, r_d, th_d = float(chi[4]), float(chi[5]), chi[6:].copy()
        f_c = 0.0 if contact_force is None else float(contact_force(t))
        est_sum = 0.0
        n_sat = 0
        for i, ap in enumerate(autopilots):
            q_p_fp, yaw_local, v_bat, _ = own[i]
            cut = comm_cut is not None and comm_cut[0] <= t < comm_cut[1]
            alone = mode is Mode.NC or cut
            agents = [zetas[j] if (j == i or not alone) else None for j in range(n)]
            step_mode = Mode.AUTO if (comm_cut is not None and mode is Mode.C) else mode
            out = ctls[i].step(ControlInput(
                t=t, quat_p=q_p_fp, agents=agents, chi_d=chi, chi_d_dot=chi_dot,
                yaw_local=yaw_local, battery_v=v_bat, mode=step_mode, law=law, contact_force=f_c,
            ))
            last_thrust[i] = out.thrust
            io.send(i, out.quat, out.u_f, s.time_s)
            est_sum += out.contact_force_est
            n_sat += int(out.saturated)
            if i == 0:
                res.modes.append(out.mode.value)
                res.tau_e_hat.append(out.tau_e_hat)
        res.contact_est_n.append(est_sum / n)
        res.saturated.append(n_sat)
        res.contact_d_n.append(f_c)
        if has_board:
            res.contact_true_n.append(float(-(R_p[:, 2] @ plant.contact_force("platform", "board"))))
        e = np.degrees(quat_to_euler_zyx(st.q[3:7]))
        res.times_s.append(t)
        res.rows.append(np.r_[st.q[0:3], e, np.degrees(st.q[7:])])
        res.targets.append(np.degrees(np.r_[r_d, p_d, th_d]))

    task = sim.every(dt, control, offset_s=sim.time_s)
    t0 = sim.time_s
    if vision is not None:  # the EKFs initialise from the first detections, on the ground
        sim.run(0.1)
        sim.run(3.0, until=lambda _: all(e.ekf.initialized for e in vision[0]))
    res.armed_ok = io.start(sim)
    res.occluded_steps = res_occluded  # type: ignore[attr-defined]
    sim.run(max(0.0, duration_s - (sim.time_s - t0)))
    sim.tasks.remove(task)
    return res
