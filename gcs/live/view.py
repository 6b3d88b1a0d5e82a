"""What the live view shows, from the bus messages it has seen (no I/O, no clock).

:class:`RobotView` keeps the last message of each kind — the simulator's
:class:`~onboard.messages.SimTruth`, every agent's
:class:`~onboard.messages.AgentInfo` (ζ_i, eq. 4.36) and
:class:`~onboard.messages.AgentTelemetry`, the operator's
:class:`~onboard.messages.Teleop` — and, at most ``scene_hz`` times a second
of message time, returns a :class:`ViewFrame`:

* the **truth** robot (the simulator's q, quadrotor poses and rotor thrusts),
  when a simulator publishes it;
* the **estimate** robot, as the agents see it: θ_i of each agent's ζ_i,
  the platform's roll and pitch in the flat frame F_Fp (4.21, the mean over
  the agents whose ζ_i is valid), each quadrotor's attitude ^{Fp}q_i turned into the world by
  the platform's yaw and its commanded thrust f^d_{t,i} (4.30). The agents
  know neither the platform's position nor its yaw (4.29): those come from
  the truth when there is one, else from the PX4 positions in the telemetry
  through the IGM (2.9) (yaw 0);
* per agent, estimate vs truth, setpoints and loop timing (:class:`AgentPlot`);
* the wrench margin ζ (paper eq. 46) of the truth (else the estimate).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import msgspec
import numpy as np
from numpy.typing import NDArray

from onboard.messages import AgentInfo, AgentTelemetry, BusMessage, SimTruth, Teleop
from onboard.model.params import RobotParams
from onboard.model.rotations import euler_zyx_to_quat, quat_mul, quat_to_euler_zyx, quat_to_rot
from onboard.model.geometry import frames

from .scene import RobotScene, robot_scene

__all__ = ["AgentPlot", "MarginPlot", "ViewFrame", "RobotView", "MarginFn", "capacity_margins_fn"]

Array = NDArray[np.float64]
#: q (7 + n) -> (ζ, ζ_f, ζ_τ) [N, N, N m]
MarginFn = Callable[[Array], tuple[float, float, float]]

_NAN = math.nan


class AgentPlot(msgspec.Struct, frozen=True):
    """One agent: estimate vs truth, setpoints, loop timing (plottable; NaN: unknown).

    Angles in degrees (what an operator reads); errors are estimate − truth.
    """

    agent: int
    state: str = ""
    theta_est_deg: float = _NAN          #: θ_i of ζ_i (4.18)
    theta_true_deg: float = _NAN         #: θ_i of the simulator
    theta_err_deg: float = _NAN
    theta_ref_deg: float = _NAN          #: θ_i^d of the operator (teleop χ^d, 4.25)
    roll_est_deg: float = _NAN           #: platform roll in F_Fp as this agent computes it (4.21)
    roll_true_deg: float = _NAN
    roll_err_deg: float = _NAN
    roll_ref_deg: float = _NAN
    pitch_est_deg: float = _NAN
    pitch_true_deg: float = _NAN
    pitch_err_deg: float = _NAN
    pitch_ref_deg: float = _NAN
    thrust_cmd_n: float = _NAN           #: f^d_{t,i} commanded (4.30)
    thrust_true_n: float = _NAN          #: rotor thrust of the plant
    thrust_norm: float = _NAN            #: normalised thrust sent to PX4 (0..1)
    f_max_n: float = _NAN                #: battery-dependent max thrust (C.1–C.6)
    battery_v: float = _NAN
    valid: bool = False                  #: ζ_i valid (marker/EKF fresh)
    comm_mode: str = ""
    loop_rate_hz: float = _NAN
    loop_period_mean_ms: float = _NAN
    loop_jitter_p99_ms: float = _NAN
    loop_overruns: int = 0
    detection_rate_hz: float = _NAN
    marker_age_s: float = _NAN


class MarginPlot(msgspec.Struct, frozen=True):
    """The capacity margins of the robot drawn (paper eq. 46; thesis 5.29)."""

    zeta_n: float = _NAN
    zeta_f_n: float = _NAN
    zeta_tau_nm: float = _NAN
    threshold_n: float = _NAN
    source: str = ""                     #: truth | estimate


@dataclass(frozen=True)
class ViewFrame:
    t_ns: int
    scenes: list[RobotScene]
    agents: list[AgentPlot]
    margin: MarginPlot | None
    #: carry the fixed frames (marker, cameras) too: the first frame and one a second
    with_fixed: bool = True


def capacity_margins_fn(params: RobotParams) -> MarginFn:
    """(ζ, ζ_f, ζ_τ) of ``onboard.wrench.capacity_margin`` at q with the position
    and yaw dropped (the margin of the flat-frame configuration, as
    :func:`gcs.envelope.wrench_margin_fn`); NaNs where the package refuses q."""
    from onboard.wrench import WrenchInputError, capacity_margin, warm_up_margins

    warm_up_margins(params.n)  # n >= 6: compiled now, not at the first frame

    def fn(q: Array) -> tuple[float, float, float]:
        roll, pitch, _ = quat_to_euler_zyx(q[3:7])
        qq = np.concatenate([np.zeros(3), euler_zyx_to_quat(roll, pitch, 0.0), q[7:]])
        try:
            m = capacity_margin(params, qq)
        except WrenchInputError:
            return _NAN, _NAN, _NAN
        return float(m.zeta), float(m.zeta_f), float(m.zeta_tau)

    return fn


def _deg(x: float) -> float:
    return math.degrees(x) if math.isfinite(x) else _NAN


@dataclass
class _Seen:
    truth: SimTruth | None = None
    info: dict[int, AgentInfo] = field(default_factory=dict)
    telemetry: dict[int, AgentTelemetry] = field(default_factory=dict)
    teleop: Teleop | None = None


class RobotView:
    """Aggregate bus messages; :meth:`ingest` returns a frame every ``1/scene_hz`` s.

    ``scene_hz`` <= 0: never a frame (the caller does not draw). Thread-safe.
    """

    def __init__(self, params: RobotParams, *, scene_hz: float = 20.0, threshold_n: float = 6.0,
                 margin_fn: MarginFn | None = None) -> None:
        self.params = params
        self.period_ns = int(1e9 / scene_hz) if scene_hz > 0 else 0
        self.threshold_n = float(threshold_n)
        self.margin_fn = margin_fn
        self._seen = _Seen()
        self._next_ns: int | None = None
        self._fixed_ns: int | None = None
        self._lock = threading.Lock()
        self.frames = 0
        self.misfits = 0  # messages that do not fit this robot (agent index, q length): ignored, counted

    def ingest(self, msg: BusMessage, t_ns: int) -> ViewFrame | None:
        """Take one decoded bus message received at ``t_ns``; a frame when one is due."""
        with self._lock:
            if not self._take(msg):
                return None
            if self.period_ns <= 0:
                return None
            if self._next_ns is not None and 0 < self._next_ns - t_ns <= 10 * self.period_ns:
                return None  # not due (a clock jump of 10 periods restarts the grid)
            # frames on a grid of the period (not period after the last one): 20 Hz on 50 Hz input
            due = t_ns if self._next_ns is None else self._next_ns
            self._next_ns = due + self.period_ns if t_ns - due < self.period_ns else t_ns + self.period_ns
            self.frames += 1
            f = self.frame(t_ns)
            if self._fixed_ns is not None and 0 <= t_ns - self._fixed_ns < 1_000_000_000:
                return replace(f, with_fixed=False)
            self._fixed_ns = t_ns
            return f

    def _take(self, msg: BusMessage) -> bool:
        s, n = self._seen, self.params.n
        if isinstance(msg, SimTruth):
            if len(msg.q) != 7 + n:
                self.misfits += 1
                return False
            s.truth = msg
        elif isinstance(msg, AgentInfo):
            if msg.agent >= n:
                self.misfits += 1
                return False
            s.info[msg.agent] = msg
        elif isinstance(msg, AgentTelemetry):
            if msg.agent >= n:
                self.misfits += 1
                return False
            s.telemetry[msg.agent] = msg
        elif isinstance(msg, Teleop):
            s.teleop = msg
        else:
            return False
        return True

    # ------------------------------------------------------------------ frames
    def frame(self, t_ns: int) -> ViewFrame:
        """The frame of everything seen so far (called under the lock by :meth:`ingest`)."""
        s, p, n = self._seen, self.params, self.params.n
        scenes: list[RobotScene] = []
        truth_q: Array | None = None
        truth_rpy = (_NAN, _NAN, _NAN)
        if s.truth is not None:
            tr = s.truth
            truth_q = np.asarray(tr.q, float)
            truth_rpy = tuple(float(x) for x in quat_to_euler_zyx(truth_q[3:7] / np.linalg.norm(truth_q[3:7])))
            scenes.append(robot_scene(
                p, truth_q, name="truth",
                quad_pos=tr.quad_pos_m if len(tr.quad_pos_m) == n else None,
                quad_quat=tr.quad_quat if len(tr.quad_quat) == n else None,
                thrust_n=tr.thrust_n if len(tr.thrust_n) == n else None,
            ))
        est_q = self._estimate_q(truth_q, truth_rpy[2])
        if est_q is not None:
            yaw = truth_rpy[2] if math.isfinite(truth_rpy[2]) else 0.0
            qz = euler_zyx_to_quat(0.0, 0.0, yaw)
            quats = np.array([quat_mul(qz, s.info[i].q_fp) for i in range(n)])
            scenes.append(robot_scene(p, est_q, name="estimate", quad_quat=quats,
                                      thrust_n=[s.info[i].thrust_n for i in range(n)]))
        margin = None
        q_m, source = (truth_q, "truth") if truth_q is not None else (est_q, "estimate")
        if q_m is not None and self.margin_fn is not None:
            z, zf, zt = self.margin_fn(q_m)
            margin = MarginPlot(z, zf, zt, self.threshold_n, source)
            first = scenes[0]
            scenes[0] = _with_zeta(first, z, self.threshold_n)
        return ViewFrame(t_ns, scenes, [self._agent_plot(i, truth_q, truth_rpy) for i in range(n)], margin)

    def _estimate_q(self, truth_q: Array | None, yaw: float) -> Array | None:
        """q as the agents see it (every agent's ζ_i needed), see the module docstring."""
        s, p, n = self._seen, self.params, self.params.n
        if any(i not in s.info for i in range(n)):
            return None
        theta = np.array([s.info[i].theta_rad for i in range(n)])
        fresh = [i for i in range(n) if s.info[i].valid] or list(range(n))  # a stale ζ_i only if all are
        rp = np.array([s.info[i].platform_rp_rad for i in fresh]).mean(axis=0)
        yaw = yaw if math.isfinite(yaw) else 0.0
        quat = euler_zyx_to_quat(float(rp[0]), float(rp[1]), yaw)
        if truth_q is not None:
            pos = truth_q[0:3]
        elif all(i in s.telemetry for i in range(n)):
            q0 = np.concatenate([np.zeros(3), quat, theta])
            fr = frames(p, q0)
            p_quads = np.array([s.telemetry[i].p_enu_m for i in range(n)])
            pos = (p_quads - fr.r_pb @ quat_to_rot(quat).T).mean(axis=0)  # IGM (2.9) solved for p_p
        else:
            pos = np.zeros(3)
        return np.concatenate([pos, quat, theta])

    def _agent_plot(self, i: int, truth_q: Array | None, truth_rpy: tuple[float, ...]) -> AgentPlot:
        s = self._seen
        info, tel, tp = s.info.get(i), s.telemetry.get(i), s.teleop
        th_t = float(truth_q[7 + i]) if truth_q is not None else _NAN
        th_e = info.theta_rad if info is not None else _NAN
        r_e, p_e = info.platform_rp_rad if info is not None else (_NAN, _NAN)
        r_t, p_t = truth_rpy[0], truth_rpy[1]
        th_ref = tp.theta_rad[i] if tp is not None and len(tp.theta_rad) > i else _NAN
        thrust_true = _NAN
        if s.truth is not None and len(s.truth.thrust_n) > i:
            thrust_true = s.truth.thrust_n[i]
        kw: dict[str, object] = {}
        if tel is not None:
            kw = dict(state=tel.state, thrust_norm=tel.thrust_norm, f_max_n=tel.f_max_n, battery_v=tel.battery_v,
                      comm_mode=tel.comm_mode, loop_rate_hz=tel.loop_rate_hz,
                      loop_period_mean_ms=tel.loop_period_mean_s * 1e3, loop_jitter_p99_ms=tel.loop_jitter_p99_s * 1e3,
                      loop_overruns=tel.loop_overruns, detection_rate_hz=tel.detection_rate_hz,
                      marker_age_s=tel.marker_age_s)
        return AgentPlot(
            agent=i, theta_est_deg=_deg(th_e), theta_true_deg=_deg(th_t), theta_err_deg=_deg(th_e - th_t),
            theta_ref_deg=_deg(th_ref),
            roll_est_deg=_deg(r_e), roll_true_deg=_deg(r_t), roll_err_deg=_deg(r_e - r_t),
            roll_ref_deg=_deg(tp.roll_rad) if tp is not None else _NAN,
            pitch_est_deg=_deg(p_e), pitch_true_deg=_deg(p_t), pitch_err_deg=_deg(p_e - p_t),
            pitch_ref_deg=_deg(tp.pitch_rad) if tp is not None else _NAN,
            thrust_cmd_n=info.thrust_n if info is not None else _NAN, thrust_true_n=thrust_true,
            valid=bool(info.valid) if info is not None else False, **kw,  # type: ignore[arg-type]
        )


def _with_zeta(sc: RobotScene, zeta: float, threshold: float) -> RobotScene:
    from .scene import zeta_color

    return replace(sc, zeta_n=float(zeta), color=zeta_color(float(zeta), threshold))
