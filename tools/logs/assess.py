"""Flight assessment: what a recording says about a scripted flight, as PASS/FAIL checks.

``fpr-log flight.mcap --assess script.yaml`` (the demo runs exactly this);
any recording of the ground station with simulator ground truth
(``fpr/<robot>/sim/truth``) and the phases of the scripted operator that flew
it (:func:`gcs.teleop.phases.script_phases`). The checks:

- every expected channel recorded (teleop, command, sim/truth; each agent's
  info, telemetry, ack, alive);
- take-off: the platform rose >= :data:`TAKEOFF_MIN_M`;
- hold: roll / pitch / mean-leg-angle RMSE within thesis Table 4.2
  (decentralized C, real flights); the reference is what the ground station
  sent (the teleop channel, i.e. its configured initial values), not a constant;
- each ``set`` followed: mean error from :data:`SET_SETTLE_S` after it within
  the same Table 4.2 figure of that axis;
- each vx / vy stick phase moved the platform >= :data:`MOVE_MIN_M`;
- landed: final height within :data:`LANDED_TOL_M` of the take-off height;
- every agent disarmed at the end; arm / offboard / land accepted by every agent.

Script time 0 is placed in log time by the first offboard command (else arm).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from gcs.teleop.phases import Phases

from .flight import Flight, extract_flight
from .recording import Recording
from .segments import script_origin

__all__ = ["HOLD_RMSE_DEG", "SET_TOL_DEG", "Assessment", "Check", "assess"]

#: roll / pitch / mean-leg-angle RMSE bounds of the hold phase [deg]: thesis Table 4.2,
#: decentralized C, real flights (what the SITL must at least match)
HOLD_RMSE_DEG = {"roll": 4.1, "pitch": 2.9, "mean_theta": 2.8}
#: a `set` is followed when, from SET_SETTLE_S after it, the mean error to the set value stays
#: within the same Table 4.2 figure of that axis [deg] (a 5 deg step not followed fails it)
SET_TOL_DEG = {"roll": 4.1, "pitch": 2.9, "theta": 2.8}
SET_SETTLE_S = 2.5
TAKEOFF_MIN_M = 0.3        # platform rose at least this much
MOVE_MIN_M = 0.15          # a vx/vy stick phase moved the platform at least this far
LANDED_TOL_M = 0.10        # final platform height within this of the take-off height

EXPECTED_LEAVES = ("teleop", "command", "sim/truth")
EXPECTED_AGENT_LEAVES = ("info", "telemetry", "ack", "alive")


@dataclass
class Check:
    name: str
    value: float
    limit: float
    passed: bool
    unit: str = ""

    def line(self) -> str:
        return f"{'PASS' if self.passed else 'FAIL'} {self.name}: {self.value:.3g}{self.unit} (limit {self.limit:.3g}{self.unit})"


@dataclass
class Assessment:
    """What the recording says about the flight."""

    robot: str
    n: int
    checks: list[Check]
    missing_topics: list[str]
    metrics: dict[str, float]
    states: dict[int, list[str]]       # each agent's state sequence (telemetry, deduplicated)
    final_states: dict[int, str]
    acks: dict[str, dict[int, str]]    # command action -> agent -> result

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks) and not self.missing_topics

    def failure(self) -> str | None:
        """One line: what failed (None if everything passed)."""
        if self.missing_topics:
            return f"recording lacks channel(s) {', '.join(self.missing_topics)}"
        bad = [c for c in self.checks if not c.passed]
        return None if not bad else "; ".join(c.line()[5:] for c in bad)

    def lines(self) -> list[str]:
        """The checks (PASS/FAIL lines), then the metrics."""
        out = [c.line() for c in self.checks]
        out += [f"FAIL channel recorded: {t}" for t in self.missing_topics]
        return out + [f"{k}: {v:.4g}" for k, v in self.metrics.items()]

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d.update(passed=self.passed, failure=self.failure(), lines=self.lines())
        return d


def _legs(fl: Flight) -> int:
    """n: one θ^d per leg in the teleop reference, else the agents heard from."""
    if fl.ref_theta.ndim == 2 and fl.ref_theta.shape[1]:
        return int(fl.ref_theta.shape[1])
    return max(fl.agents, default=-1) + 1


def assess(rec: Recording, phases: Phases, n: int | None = None) -> Assessment:
    """Check the flight in ``rec`` against ``phases`` (truth from ``sim/truth``); ``n`` legs
    (default: from the recorded teleop reference)."""
    fl = extract_flight(rec)
    robot = fl.robot
    n = n or _legs(fl)
    pre = f"fpr/{robot}/"
    ph = phases
    missing = [pre + leaf for leaf in EXPECTED_LEAVES if pre + leaf not in rec.topics]
    missing += [f"{pre}agent/{i}/{leaf}" for i in range(n) for leaf in EXPECTED_AGENT_LEAVES
                if f"{pre}agent/{i}/{leaf}" not in rec.topics]
    shift = fl.t0 - script_origin(rec, robot, ph)   # flight time + shift = script time
    T = fl.truth_t + shift
    P = fl.truth_position
    RP = np.degrees(np.column_stack([fl.truth_roll, fl.truth_pitch])) if T.size else np.zeros((0, 2))
    TH = np.degrees(np.nanmean(fl.truth_theta, axis=1)) if T.size else np.zeros(0)
    T_ref = fl.ref_t + shift
    REF = (np.degrees(np.column_stack([fl.ref_roll, fl.ref_pitch, np.nanmean(fl.ref_theta, axis=1)]))
           if T_ref.size else np.zeros((0, 3)))

    def win(t: np.ndarray, a: float, b: float) -> np.ndarray:
        return (t >= a) & (t <= b)

    checks: list[Check] = []
    metrics: dict[str, float] = {}
    nan = float("nan")
    if T.size:
        ground = win(T, -np.inf, ph.arm)
        z0 = float(np.median(P[ground, 2])) if ground.any() else float(P[0, 2])
        flying = win(T, ph.offboard, ph.land)
        z_max = float(P[flying, 2].max()) if flying.any() else nan
        metrics.update(z_ground_m=z0, z_max_m=z_max)
        checks.append(Check("take-off: platform rise", z_max - z0, TAKEOFF_MIN_M, z_max - z0 >= TAKEOFF_MIN_M, " m"))
        h, h_ref = win(T, *ph.hold), win(T_ref, *ph.hold)
        if h.any() and h_ref.any():
            ref = REF[h_ref].mean(axis=0)   # what the ground station asked for in the hold
            metrics.update(hold_ref_roll_deg=float(ref[0]), hold_ref_pitch_deg=float(ref[1]),
                           hold_ref_mean_theta_deg=float(ref[2]))
            errors = (("roll", RP[h, 0] - ref[0]), ("pitch", RP[h, 1] - ref[1]), ("mean_theta", TH[h] - ref[2]))
            for name, e in errors:
                rmse = float(np.sqrt(np.mean(e**2)))
                metrics[f"hold_{name}_rmse_deg"] = rmse
                metrics[f"hold_{name}_max_abs_deg"] = float(np.max(np.abs(e)))
                checks.append(Check(f"hold {name} RMSE (Table 4.2 C)", rmse, HOLD_RMSE_DEG[name],
                                    rmse <= HOLD_RMSE_DEG[name], " deg"))
            metrics["hold_z_m"] = float(np.mean(P[h, 2]))
        else:
            checks.append(Check("hold phase recorded (truth and teleop reference)", 0, 1, False))
        for t_s, t_next, vals in ph.sets:
            w = win(T, t_s + SET_SETTLE_S, t_next)
            if not w.any():
                continue
            got = {"roll": RP[w, 0], "pitch": RP[w, 1], "theta": TH[w]}
            for a, want in vals.items():
                if a not in got:
                    continue
                err = float(abs(np.mean(got[a]) - want))
                metrics[f"set_{a}_{want:g}_at_{t_s:g}s_err_deg"] = err
                checks.append(Check(f"teleop set {a} = {want:g} deg at t = {t_s:g} s: mean error", err,
                                    SET_TOL_DEG[a], err <= SET_TOL_DEG[a], " deg"))
        for t_s, t_stop, axes in ph.moves:
            a, b = win(T, t_s, t_s + 0.1), win(T, t_stop, t_stop + 1.5)
            if a.any() and b.any():
                d = float(np.linalg.norm(P[b, :2].mean(0) - P[a, :2][0]))
                metrics[f"move_{'_'.join(axes)}_at_{t_s:g}s_m"] = d
                checks.append(Check(f"teleop {', '.join(f'{k}={v:g}' for k, v in axes.items())} at t = {t_s:g} s: "
                                    "platform moved", d, MOVE_MIN_M, d >= MOVE_MIN_M, " m"))
        end = T >= ph.end - 1.5
        z_end = float(np.median(P[end, 2])) if end.any() else float(P[-1, 2])
        metrics["z_final_m"] = z_end
        checks.append(Check("landed: final height above take-off height", z_end - z0, LANDED_TOL_M,
                            abs(z_end - z0) <= LANDED_TOL_M, " m"))
    else:
        checks.append(Check("ground truth recorded", 0, 1, False))
    states: dict[int, list[str]] = {}
    final: dict[int, str] = {}
    for i in range(n):
        seq: list[str] = []
        for _, m in rec.topics.get(f"{pre}agent/{i}/telemetry", []):
            s = m.get("state", "?")
            if not seq or seq[-1] != s:
                seq.append(s)
        states[i] = seq
        final[i] = seq[-1] if seq else "none"
        ok = final[i] == "disarmed"
        checks.append(Check(f"agent {i} disarmed at the end (states {' > '.join(seq)})", float(ok), 1.0, ok))
    acks: dict[str, dict[int, str]] = {}
    ids = {m.get("id"): m.get("action") for _, m in rec.topics.get(pre + "command", [])}
    for i in range(n):
        for _, m in rec.topics.get(f"{pre}agent/{i}/ack", []):
            act = ids.get(m.get("id"), m.get("action", "?"))
            acks.setdefault(act, {})[i] = m.get("result", "?")
    for act in ("arm", "offboard", "land"):
        got_acks = acks.get(act, {})
        ok = all(got_acks.get(i) == "accepted" for i in range(n))
        checks.append(Check(f"'{act}' accepted by every agent ({got_acks})", float(ok), 1.0, ok))
    tele = [m for i in range(n) for _, m in rec.topics.get(f"{pre}agent/{i}/telemetry", []) if m.get("state") == "offboard"]
    if tele:
        metrics["offboard_detection_rate_hz_min"] = float(min(m.get("detection_rate_hz", 0.0) for m in tele))
        metrics["offboard_detection_rate_hz_mean"] = float(np.mean([m.get("detection_rate_hz", 0.0) for m in tele]))
        metrics["offboard_ekf_stale_fraction"] = float(np.mean([bool(m.get("ekf_stale")) for m in tele]))
        metrics["offboard_loop_rate_hz_min"] = float(min(m.get("loop_rate_hz", 0.0) for m in tele))
        metrics["offboard_c_fraction"] = float(np.mean([m.get("comm_mode") == "C" for m in tele]))
    metrics["recorded_messages"] = float(rec.messages)
    return Assessment(robot, n, checks, missing, metrics, states, final, acks)
