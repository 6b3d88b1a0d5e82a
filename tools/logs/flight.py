"""From bus messages to time series of one flight (thesis frames, SI units)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from onboard.model.rotations import quat_to_euler_zyx

from .recording import Recording

__all__ = ["INNOVATION_FIELDS", "AgentSeries", "Flight", "extract_flight"]

#: telemetry fields that carry the EKF innovation's Mahalanobis² yᵀS⁻¹y (the agent: ekf_innovation_d2)
INNOVATION_FIELDS = ("ekf_innovation_d2", "ekf_nis", "innovation_d2")


@dataclass
class AgentSeries:
    index: int
    info_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    theta: np.ndarray = field(default_factory=lambda: np.zeros(0))            # rad, own estimate
    platform_rp: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # rad, own estimate
    thrust_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tel_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    f_max: np.ndarray = field(default_factory=lambda: np.zeros(0))
    thrust_norm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    battery_v: np.ndarray = field(default_factory=lambda: np.zeros(0))
    detection_hz: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ekf_stale: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    loop_hz: np.ndarray = field(default_factory=lambda: np.zeros(0))
    loop_period_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    overruns: np.ndarray = field(default_factory=lambda: np.zeros(0))
    armed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    state: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype="<U12"))   # telemetry state
    loop_jitter_s: np.ndarray = field(default_factory=lambda: np.zeros(0))          # p99 jitter
    marker_age_s: np.ndarray = field(default_factory=lambda: np.zeros(0))           # -1: never
    p_enu_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))           # PX4 EKF position
    #: Mahalanobis² of the EKF innovation (eq. 4.16 gate), if the telemetry carries it
    innovation_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    innovation_d2: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass
class Flight:
    robot: str
    t0: float                                   # s, log time of the first message
    agents: dict[int, AgentSeries]
    ref_t: np.ndarray                           # teleop reference
    ref_roll: np.ndarray
    ref_pitch: np.ndarray
    ref_theta: np.ndarray                       # (N, n) rad
    truth_t: np.ndarray                         # simulator ground truth (may be empty)
    truth_position: np.ndarray                  # (N, 3) m, platform P in the world frame
    truth_roll: np.ndarray
    truth_pitch: np.ndarray
    truth_theta: np.ndarray                     # (N, n)
    skipped: dict[str, int] = field(default_factory=dict)   # malformed messages, by topic kind

    @property
    def duration(self) -> float:
        ts = [x[-1] for x in (self.ref_t, self.truth_t) if x.size]
        ts += [x[-1] for a in self.agents.values() for x in (a.info_t, a.tel_t) if x.size]
        return max(ts, default=0.0)


def _roll_pitch(q: np.ndarray) -> tuple[float, float]:
    """ZYX roll and pitch (thesis A.72) of a quaternion, normalised first."""
    roll, pitch, _ = quat_to_euler_zyx(q / np.linalg.norm(q))
    return float(roll), float(pitch)


def _ragged(rows: list[list[float]]) -> np.ndarray:
    n = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), n), np.nan)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


def extract_flight(rec: Recording) -> Flight:
    """Group the recording's messages; a malformed message is skipped and counted."""
    from onboard.bus.keys import parse_agent_key

    t0 = rec.t0
    robot = ""
    agents: dict[int, dict[str, list]] = {}
    ref: list = []
    truth: list = []
    skipped: dict[str, int] = {}
    states: dict[int, list[tuple[float, str]]] = {}
    innov: dict[int, list[tuple[float, float]]] = {}

    def skip(kind: str) -> None:
        skipped[kind] = skipped.get(kind, 0) + 1

    for topic, msgs in rec.topics.items():
        parsed = parse_agent_key(topic)
        if parsed is not None:
            robot, i, leaf = parsed
            a = agents.setdefault(i, {"info": [], "telemetry": []})
            if leaf not in a:
                continue
            for t, d in msgs:
                try:
                    if leaf == "info":
                        rp = d.get("platform_rp_rad", (np.nan, np.nan))
                        a["info"].append((t - t0, float(d["theta_rad"]), float(rp[0]), float(rp[1]),
                                          float(d.get("thrust_n", np.nan))))
                    else:
                        a["telemetry"].append((
                            t - t0, float(d.get("f_max_n", np.nan)), float(d.get("thrust_norm", np.nan)),
                            float(d.get("battery_v", np.nan)), float(d.get("detection_rate_hz", np.nan)),
                            bool(d.get("ekf_stale", True)), float(d.get("loop_rate_hz", np.nan)),
                            float(d.get("loop_period_mean_s", np.nan)), float(d.get("loop_overruns", 0)),
                            bool(d.get("armed", False)), float(d.get("loop_jitter_p99_s", np.nan)),
                            float(d.get("marker_age_s", np.nan)),
                            *(float(x) for x in (list(d.get("p_enu_m", ())) + [np.nan] * 3)[:3])))
                        states.setdefault(i, []).append((t - t0, str(d.get("state", "?"))))
                        d2 = next((d[k] for k in INNOVATION_FIELDS if k in d), None)
                        if d2 is not None and float(d2) >= 0.0:   # -1: no correction yet
                            innov.setdefault(i, []).append((t - t0, float(d2)))
                except (KeyError, TypeError, ValueError, IndexError):
                    skip(leaf)
            continue
        parts = topic.split("/")
        if len(parts) >= 3 and parts[0] == "fpr":
            robot = robot or parts[1]
            if parts[2] == "teleop":
                for t, d in msgs:
                    try:
                        ref.append((t - t0, float(d.get("roll_rad", 0.0)), float(d.get("pitch_rad", 0.0)),
                                    [float(x) for x in d.get("theta_rad", [])]))
                    except (TypeError, ValueError):
                        skip("teleop")
            elif parts[2:4] == ["sim", "truth"]:
                for t, d in msgs:
                    try:
                        q = np.asarray(d["q"], dtype=float)
                        r, p = _roll_pitch(q[3:7])
                        truth.append((t - t0, r, p, list(q[7:]), q[0:3]))
                    except (KeyError, TypeError, ValueError, IndexError):
                        skip("sim/truth")

    series: dict[int, AgentSeries] = {}
    for i, a in sorted(agents.items()):
        s = AgentSeries(i)
        if a["info"]:
            arr = np.array(sorted(a["info"]), dtype=float)
            s.info_t, s.theta, s.platform_rp, s.thrust_n = arr[:, 0], arr[:, 1], arr[:, 2:4], arr[:, 4]
        if a["telemetry"]:
            arr = np.array(sorted(a["telemetry"]), dtype=float)
            (s.tel_t, s.f_max, s.thrust_norm, s.battery_v, s.detection_hz) = (arr[:, k] for k in range(5))
            s.ekf_stale = arr[:, 5] > 0.5
            s.loop_hz, s.loop_period_s, s.overruns = arr[:, 6], arr[:, 7], arr[:, 8]
            s.armed = arr[:, 9] > 0.5
            s.loop_jitter_s, s.marker_age_s, s.p_enu_m = arr[:, 10], arr[:, 11], arr[:, 12:15]
            st = sorted(states.get(i, []), key=lambda x: x[0])
            if len(st) == arr.shape[0]:
                s.state = np.array([x[1] for x in st])
        if innov.get(i):
            arr = np.array(sorted(innov[i]), dtype=float)
            s.innovation_t, s.innovation_d2 = arr[:, 0], arr[:, 1]
        series[i] = s
    ref.sort(key=lambda r: r[0])
    truth.sort(key=lambda r: r[0])
    return Flight(
        robot=robot, t0=t0, agents=series,
        ref_t=np.array([r[0] for r in ref]), ref_roll=np.array([r[1] for r in ref]),
        ref_pitch=np.array([r[2] for r in ref]), ref_theta=_ragged([r[3] for r in ref]),
        truth_t=np.array([r[0] for r in truth]), truth_position=np.array([r[4] for r in truth]).reshape(-1, 3),
        truth_roll=np.array([r[1] for r in truth]),
        truth_pitch=np.array([r[2] for r in truth]), truth_theta=_ragged([r[3] for r in truth]),
        skipped=skipped)
