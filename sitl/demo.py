"""``fpr-sitl demo``: the real-time SITL demo, end to end, in separate processes.

Three agents take off, hold a configuration, are teleoperated by a scripted
operator, land, and leave an MCAP log and a report::

    fpr-sitl demo                 # full script (config/demo/script.yaml, ~55 s of flight)
    fpr-sitl demo --short         # compressed script (config/demo/script-short.yaml)
    fpr-sitl demo --out DIR --port-base 30000

Processes (all on 127.0.0.1, each logging to ``<out>/logs/<name>.log``):

1. the simulator, ``python -m sitl.demo_sim``: MuJoCo plant + PX4-like
   autopilots paced to the wall clock, MAVLink on UDP (autopilot i →
   agent i), ground truth on zenoh, and each agent's synthetic camera frames
   (640x480 raw gray, 20 Hz) on zenoh (:mod:`onboard.bus.camera`);
2. three ``fpr-agent`` processes (``config/demo/uavN.yaml``): MAVLink to
   their autopilot, the *real* estimation (ArUco detection on the received
   images → EKF → reconstruction) and ``onboard.control``, ζ to the peers;
3. once every agent reports PX4 link up and its marker tracked: the ground
   station, ``fpr-gcs run --headless --script config/demo/script.yaml``
   (fleet commands arm → offboard → teleop → land with acks, MCAP recorder).

When the script ends the agents and the simulator are stopped, the MCAP is
checked (:func:`assess`: took off, held, followed the teleop, landed,
disarmed, every channel present) and ``fpr-log`` writes the report
(``<out>/report/report.html`` + PNGs). Exit 0 when every stage passed,
else 1 with a one-line reason (2 for bad arguments, script or config). Ctrl-C stops every
child (the ground station first, so the MCAP is closed properly).

The robot is ``config/robot.yaml`` (β = 45°); ``--robot`` overrides it.
The agents use the camera extrinsics of Table D.1 (estimation defaults).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import yaml

log = logging.getLogger("fpr-sitl.demo")

ROOT = Path(__file__).resolve().parents[1]
DEMO_DIR = ROOT / "config" / "demo"

__all__ = ["add_parser", "cmd_demo", "DemoError", "Ports", "Assessment", "assess", "script_phases"]


class DemoError(RuntimeError):
    """A stage of the demo failed (one-line reason)."""

    def __init__(self, stage: str, reason: str) -> None:
        self.stage = stage
        super().__init__(f"{stage}: {reason}")


# ---------------------------------------------------------------------------- ports
@dataclass(frozen=True)
class Ports:
    """Every port of one demo run."""

    gcs: int = 7447                               # GCS zenoh listen
    agent_bus: tuple[int, ...] = (7451, 7452, 7453)
    sim_bus: int = 7449
    monitor_bus: int = 7448
    agent_mavlink: int = 14540                    # agent i listens on this + i (PX4's offboard port)
    autopilot_mavlink: int = 14580                # autopilot i binds this + i

    @classmethod
    def from_base(cls, base: int, n: int) -> Ports:
        return cls(base, tuple(base + 1 + i for i in range(n)), base + 90, base + 91, base + 100, base + 200)

    def all(self, n: int) -> list[tuple[str, int]]:
        out = [("tcp", self.gcs), ("tcp", self.sim_bus), ("tcp", self.monitor_bus)]
        out += [("tcp", p) for p in self.agent_bus]
        out += [("udp", self.agent_mavlink + i) for i in range(n)] + [("udp", self.autopilot_mavlink + i) for i in range(n)]
        return out


def _port_free(kind: str, port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM if kind == "tcp" else socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def check_ports(ports: Ports, n: int) -> None:
    busy = [f"{k}/{p}" for k, p in ports.all(n) if not _port_free(k, p)]
    if busy:
        raise DemoError("ports", f"{', '.join(busy)} already in use (another demo, PX4 or fpr-agent?): try --port-base N")


def _ep(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


# ---------------------------------------------------------------------------- script phases
@dataclass
class Phases:
    """Times [s of script time] read from a scripted-operator file."""

    arm: float
    offboard: float
    land: float
    end: float
    climb: tuple[float, float]                    # first vz > 0 after offboard .. vz back to 0
    hold: tuple[float, float]                     # 2 s after the climb .. first set / move
    sets: list[tuple[float, float, dict[str, float]]] = field(default_factory=list)   # (t, next step, values)
    moves: list[tuple[float, float, dict[str, float]]] = field(default_factory=list)  # (t, stop, axes)


def script_phases(path: str | Path) -> Phases:
    """The phases of a script (see config/demo/script.yaml); DemoError if one is missing."""
    raw = yaml.safe_load(Path(path).read_text())
    steps = raw["steps"] if isinstance(raw, dict) else raw
    if not isinstance(steps, list) or not steps:
        raise DemoError("script", f"{path}: not a list of timed steps")
    ev: dict[str, float] = {}
    for s in steps:
        if s.get("event") and s["event"] not in ev:
            ev[s["event"]] = float(s["t"])
    for need in ("arm", "offboard", "land"):
        if need not in ev:
            raise DemoError("script", f"{path}: no '{need}' event (the demo needs arm, offboard, land)")
    times = [float(s["t"]) for s in steps]
    end = max(times)
    climb0 = next((float(s["t"]) for s in steps if s.get("axes", {}).get("vz", 0) > 0 and s["t"] >= ev["offboard"]), None)
    if climb0 is None:
        raise DemoError("script", f"{path}: no climb (axes vz > 0) after offboard")
    climb1 = next((float(s["t"]) for s in steps if s["t"] > climb0 and "vz" in s.get("axes", {})
                   and s["axes"]["vz"] == 0), ev["land"])
    nxt = [float(s["t"]) for s in steps if s["t"] > climb1
           and (s.get("set") or any(s.get("axes", {}).values()) or s.get("event") == "land")]
    hold_end = min(nxt) if nxt else ev["land"]
    sets, moves = [], []
    for k, s in enumerate(steps):
        t = float(s["t"])
        if s.get("set") and t < ev["land"]:
            t_next = next((float(x["t"]) for x in steps[k + 1:] if x["t"] > t), end)
            sets.append((t, t_next, {a: float(v) for a, v in s["set"].items()}))
        axes = {a: float(v) for a, v in s.get("axes", {}).items() if a in ("vx", "vy") and v}
        if axes and t < ev["land"]:
            stop = next((float(x["t"]) for x in steps[k + 1:] if x["t"] > t and any(
                a in x.get("axes", {}) for a in axes)), ev["land"])
            moves.append((t, stop, axes))
    return Phases(ev["arm"], ev["offboard"], ev["land"], end, (climb0, climb1), (climb1 + 2.0, hold_end), sets, moves)


# ---------------------------------------------------------------------------- assessment
#: roll / pitch / mean-leg-angle RMSE bounds of the hold phase [deg]: thesis Table 4.2,
#: decentralized C, real flights (what the SITL must at least match)
HOLD_RMSE_DEG = {"roll": 4.1, "pitch": 2.9, "mean_theta": 2.8}
#: a `set` is followed when, from 2.5 s after it, the mean error to the set value stays within
#: the same Table 4.2 figure of that axis [deg] (a 5 deg step not followed fails it)
SET_TOL_DEG = {"roll": 4.1, "pitch": 2.9, "theta": 2.8}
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
        if self.missing_topics:
            return f"recording lacks channel(s) {', '.join(self.missing_topics)}"
        bad = [c for c in self.checks if not c.passed]
        return None if not bad else "; ".join(c.line()[5:] for c in bad)


def _rp(q: list[float]) -> tuple[float, float]:
    w, x, y, z = (float(c) for c in q) if len(q) == 4 else (1.0, 0.0, 0.0, 0.0)
    nrm = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / nrm, x / nrm, y / nrm, z / nrm
    return math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)), math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))


def assess(mcap: str | Path, script: str | Path, robot: str = "fpr", n: int = 3) -> Assessment:
    """Check the flight in ``mcap`` against the phases of ``script`` (truth from ``sim/truth``)."""
    import numpy as np

    from tools.logs.recording import read_recording

    rec = read_recording(mcap)
    ph = script_phases(script)
    pre = f"fpr/{robot}/"
    missing = [pre + leaf for leaf in EXPECTED_LEAVES if pre + leaf not in rec.topics]
    missing += [f"{pre}agent/{i}/{leaf}" for i in range(n) for leaf in EXPECTED_AGENT_LEAVES
                if f"{pre}agent/{i}/{leaf}" not in rec.topics]
    # script time 0 in log time: the offboard command was sent at script time ph.offboard
    cmds = [(t, m) for t, m in rec.topics.get(pre + "command", []) if m.get("action") == "offboard"]
    arm = [(t, m) for t, m in rec.topics.get(pre + "command", []) if m.get("action") == "arm"]
    if cmds:
        t0 = cmds[0][0] - ph.offboard
    elif arm:
        t0 = arm[0][0] - ph.arm
    else:
        t0 = min((v[0][0] for v in rec.topics.values() if v), default=0.0)
    truth = rec.topics.get(pre + "sim/truth", [])
    T = np.array([t - t0 for t, _ in truth]) if truth else np.zeros(0)
    if truth:
        Q = [m["q"] for _, m in truth]
        P = np.array([q[0:3] for q in Q])
        RP = np.degrees(np.array([_rp(q[3:7]) for q in Q]))
        TH = np.degrees(np.array([np.mean(q[7:]) for q in Q]))
    else:
        P, RP, TH = np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0)

    def win(a: float, b: float) -> np.ndarray:
        return (T >= a) & (T <= b)

    checks: list[Check] = []
    metrics: dict[str, float] = {}
    nan = float("nan")
    if T.size:
        ground = win(-1e9, ph.arm)
        z0 = float(np.median(P[ground, 2])) if ground.any() else float(P[0, 2])
        flying = win(ph.offboard, ph.land)
        z_max = float(P[flying, 2].max()) if flying.any() else nan
        metrics.update(z_ground_m=z0, z_max_m=z_max)
        checks.append(Check("take-off: platform rise", z_max - z0, TAKEOFF_MIN_M, z_max - z0 >= TAKEOFF_MIN_M, " m"))
        h = win(*ph.hold)
        th_ref = 45.0
        if h.any():
            roll_e, pitch_e = RP[h, 0], RP[h, 1]
            th_e = TH[h] - th_ref
            for name, e in (("roll", roll_e), ("pitch", pitch_e), ("mean_theta", th_e)):
                rmse = float(np.sqrt(np.mean(e**2)))
                metrics[f"hold_{name}_rmse_deg"] = rmse
                metrics[f"hold_{name}_max_abs_deg"] = float(np.max(np.abs(e)))
                checks.append(Check(f"hold {name} RMSE (Table 4.2 C)", rmse, HOLD_RMSE_DEG[name],
                                    rmse <= HOLD_RMSE_DEG[name], " deg"))
            metrics["hold_z_m"] = float(np.mean(P[h, 2]))
        else:
            checks.append(Check("hold phase recorded", 0, 1, False))
        ref = {"roll": 0.0, "pitch": 0.0, "theta": th_ref}
        for t_s, t_next, vals in ph.sets:
            ref.update(vals)
            w = win(t_s + 2.5, t_next)
            if not w.any():
                continue
            for a in vals:
                got = {"roll": RP[w, 0], "pitch": RP[w, 1], "theta": TH[w]}.get(a)
                if got is None:
                    continue
                err = float(abs(np.mean(got) - ref[a]))
                metrics[f"set_{a}_{ref[a]:g}_at_{t_s:g}s_err_deg"] = err
                checks.append(Check(f"teleop set {a} = {ref[a]:g} deg at t = {t_s:g} s: mean error", err,
                                    SET_TOL_DEG[a], err <= SET_TOL_DEG[a], " deg"))
        for t_s, t_stop, axes in ph.moves:
            a, b = win(t_s, t_s + 0.1), win(t_stop, t_stop + 1.5)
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
        got = acks.get(act, {})
        ok = all(got.get(i) == "accepted" for i in range(n))
        checks.append(Check(f"'{act}' accepted by every agent ({got})", float(ok), 1.0, ok))
    tele = [m for i in range(n) for _, m in rec.topics.get(f"{pre}agent/{i}/telemetry", []) if m.get("state") == "offboard"]
    if tele:
        metrics["offboard_detection_rate_hz_min"] = float(min(m.get("detection_rate_hz", 0.0) for m in tele))
        metrics["offboard_detection_rate_hz_mean"] = float(np.mean([m.get("detection_rate_hz", 0.0) for m in tele]))
        metrics["offboard_ekf_stale_fraction"] = float(np.mean([bool(m.get("ekf_stale")) for m in tele]))
        metrics["offboard_loop_rate_hz_min"] = float(min(m.get("loop_rate_hz", 0.0) for m in tele))
        metrics["offboard_c_fraction"] = float(np.mean([m.get("comm_mode") == "C" for m in tele]))
    metrics["recorded_messages"] = float(rec.messages)
    return Assessment(checks, missing, metrics, states, final, acks)


# ---------------------------------------------------------------------------- processes
class Children:
    """Child processes of the demo, each logging to its own file; stopped by pid."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.t_start: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self._files: list[Any] = []

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        f = open(self.log_dir / f"{name}.log", "w")
        self._files.append(f)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        # own session: a Ctrl-C reaches the demo only, which then stops the children in order
        p = subprocess.Popen(argv, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        self.procs[name] = p
        self.t_start[name] = time.monotonic()
        log.info("started %s (pid %d): %s", name, p.pid, " ".join(argv[1:]))
        return p

    def dead(self) -> list[tuple[str, int]]:
        return [(n, p.returncode) for n, p in self.procs.items() if p.poll() is not None]

    def cpu_s(self, name: str) -> float | None:
        """CPU time (user + system) the child used so far, from /proc (None if gone)."""
        p = self.procs.get(name)
        if p is None or p.poll() is not None:
            return None
        try:
            f = Path(f"/proc/{p.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError):
            return None

    def stop(self, names: list[str], timeout_s: float = 10.0) -> None:
        ps = [(n, self.procs[n]) for n in names if n in self.procs]
        for n, p in ps:
            cpu = self.cpu_s(n)
            if cpu is not None:
                self.cpu[n] = cpu
                log.info("%s: %.1f s CPU over %.0f s (%.2f core)", n, cpu, time.monotonic() - self.t_start[n],
                         cpu / max(1e-9, time.monotonic() - self.t_start[n]))
        for n, p in ps:
            if p.poll() is None:  # fpr-gcs closes its MCAP on SIGINT (KeyboardInterrupt), the others on SIGTERM
                p.send_signal(signal.SIGINT if n == "gcs" else signal.SIGTERM)
        end = time.monotonic() + timeout_s
        for n, p in ps:
            try:
                p.wait(max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s (pid %d) ignored SIGTERM: killed", n, p.pid)
                p.kill()
                p.wait()

    def stop_all(self) -> None:
        order = [n for n in ("gcs",) if n in self.procs] + [n for n in self.procs if n.startswith("agent")]
        order += [n for n in self.procs if n not in order]
        self.stop(order)
        for f in self._files:
            f.close()
        self._files = []

    def tail(self, name: str, lines: int = 3) -> str:
        try:
            txt = (self.log_dir / f"{name}.log").read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(t.strip() for t in txt[-lines:])


class Monitor:
    """The demo's own zenoh session: every agent's telemetry (readiness, progress)."""

    def __init__(self, robot: str, listen: int, connect: list[str], n: int) -> None:
        from onboard.bus import keys
        from onboard.messages import AgentTelemetry
        from onboard.bus.session import Bus, BusConfig

        self.n = n
        self.bus = Bus(BusConfig(robot=robot, listen=[_ep(listen)], connect=connect)).open()
        self.inbox = self.bus.inbox(keys.all_agents(robot, "telemetry"), AgentTelemetry)
        self.keys = [keys.agent_telemetry(robot, i) for i in range(n)]
        self._last_state: dict[int, str] = {}

    def telemetry(self) -> list[Any]:
        out = []
        for k in self.keys:
            r = self.inbox.latest(k)
            out.append(None if r is None or time.monotonic() - r.t_rx > 2.0 else r.msg)
        return out

    def progress(self) -> None:
        for i, t in enumerate(self.telemetry()):
            if t is not None and self._last_state.get(i) != t.state:
                log.info("agent %d: %s (PX4 %s, marker %.0f Hz, %s)", i, t.state, t.px4_mode, t.detection_rate_hz,
                         t.comm_mode)
                self._last_state[i] = t.state

    def not_ready(self, need_marker: bool) -> list[str]:
        why = []
        for i, t in enumerate(self.telemetry()):
            if t is None:
                why.append(f"agent {i}: no telemetry")
            elif not t.link_ok or t.state not in ("ready", "disarmed"):
                why.append(f"agent {i}: state {t.state}, PX4 link {'up' if t.link_ok else 'down'}")
            elif need_marker and (t.ekf_stale or t.detection_rate_hz < 5.0):
                why.append(f"agent {i}: marker not tracked ({t.detection_rate_hz:.0f} detections/s, "
                           f"EKF {'stale' if t.ekf_stale else 'ok'})")
        return why

    def close(self) -> None:
        self.bus.close()


# ---------------------------------------------------------------------------- configuration
def _write_configs(out: Path, ports: Ports, robot: str, robot_cfg: str, n: int, record_dir: Path) -> tuple[list[Path], Path]:
    cfg_dir = out / "config"
    cfg_dir.mkdir(parents=True, exist_ok=True)
    agents = []
    for i in range(n):
        src = DEMO_DIR / f"uav{i + 1}.yaml"
        if not src.is_file():
            raise DemoError("config", f"{src}: missing (the demo needs one agent config per leg)")
        c = yaml.safe_load(src.read_text())
        c["agent"] = i
        c["robot_config"] = robot_cfg
        c["gains_config"] = str((ROOT / c.get("gains_config", "config/gains.yaml")).resolve())
        c.setdefault("link", {})["url"] = f"udp://127.0.0.1:{ports.agent_mavlink + i}"
        b = c.setdefault("bus", {})
        b["robot"] = robot
        b["listen"] = [_ep(ports.agent_bus[i])]
        b["connect"] = [_ep(ports.gcs)] + [_ep(ports.agent_bus[j]) for j in range(n) if j != i]
        p = cfg_dir / f"uav{i + 1}.yaml"
        p.write_text(yaml.safe_dump(c, sort_keys=False))
        agents.append(p)
    g = yaml.safe_load((DEMO_DIR / "gcs.yaml").read_text())
    # the GCS starts last: it connects to everyone at once (no wait for the others' connect retries)
    g["bus"].update(robot=robot, listen=[_ep(ports.gcs)], connect=[_ep(p) for p in ports.agent_bus] + [_ep(ports.sim_bus)])
    g["agents"] = list(range(n))
    g["recorder"]["directory"] = str(record_dir)
    g.setdefault("envelope", {})["robot"] = robot_cfg
    g.setdefault("teleop", {})["n_legs"] = n
    gp = cfg_dir / "gcs.yaml"
    gp.write_text(yaml.safe_dump(g, sort_keys=False))
    return agents, gp


# ---------------------------------------------------------------------------- the run
def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``demo`` on ``fpr-sitl``'s subparsers."""
    d = sub.add_parser("demo", help="real-time demo: simulator + 3 fpr-agent + scripted ground station -> MCAP + report")
    d.add_argument("--short", action="store_true", help="the compressed script (config/demo/script-short.yaml)")
    d.add_argument("--script", type=Path, help="scripted operator YAML (default: config/demo/script.yaml)")
    d.add_argument("--out", type=Path, help="output directory (default: out/demo-<UTC timestamp>/)")
    d.add_argument("--port-base", type=int, help="use ports BASE.. (zenoh BASE, BASE+1.., MAVLink BASE+100.., BASE+200..) "
                   "instead of the standard 7447/745x/14540/14580")
    d.add_argument("--robot-name", default="fpr", help="bus robot name (default: %(default)s)")
    d.add_argument("--ready-timeout", type=float, default=90.0, help="seconds for every agent to be ready")
    d.add_argument("--no-report", action="store_true", help="skip fpr-log")
    return d


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the demo; 0 if every stage passed, 1 with a one-line reason otherwise."""
    t_start = time.monotonic()
    out = args.out or ROOT / "out" / f"demo-{datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')}"
    out = Path(out).resolve()
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    # progress on stdout and in logs/demo.log; stderr carries only the one-line failure reason
    fh = logging.FileHandler(logs / "demo.log")
    fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    so = logging.StreamHandler(sys.stdout)
    so.setFormatter(logging.Formatter("%(asctime)s %(message)s", "%H:%M:%S"))
    for h in (fh, so):
        log.addHandler(h)
    log.setLevel(logging.INFO)
    log.propagate = False
    script = Path(args.script) if args.script else DEMO_DIR / ("script-short.yaml" if args.short else "script.yaml")
    children = Children(logs)
    monitor: Monitor | None = None
    interrupted = {"flag": False}

    def _sigint(*_: object) -> None:
        interrupted["flag"] = True

    old = [signal.signal(signal.SIGINT, _sigint), signal.signal(signal.SIGTERM, _sigint)]

    def checkpoint(stage: str) -> None:
        if interrupted["flag"]:
            raise DemoError(stage, "interrupted (Ctrl-C / SIGTERM)")
        dead = children.dead()
        if dead:
            name, rc = dead[0]
            raise DemoError(stage, f"{name} exited with code {rc}: {children.tail(name)}")

    try:
        from onboard.model import load_robot

        if args.autopilot != "builtin":
            raise DemoError("arguments", f"--autopilot {args.autopilot}: the demo runs the built-in autopilots only")
        robot_cfg = str((ROOT / args.robot).resolve()) if not Path(args.robot).is_absolute() else args.robot
        n = load_robot(robot_cfg).n
        phases = script_phases(script)
        ports = Ports.from_base(args.port_base, n) if args.port_base else Ports()
        check_ports(ports, n)
        agent_cfgs, gcs_cfg = _write_configs(out, ports, args.robot_name, robot_cfg, n, out)
        log.info("demo: output in %s; script %s (%.0f s)", out, script, phases.end)
        py = sys.executable
        life_s = phases.end + args.ready_timeout + 120
        sim = [py, "-m", "sitl.demo_sim", "--robot", robot_cfg, "--sitl", str(ROOT / args.sitl), "--autopilot", args.autopilot,
               "--duration", str(life_s), "--robot-name", args.robot_name,
               "--remote-port-base", str(ports.agent_mavlink), "--local-port-base", str(ports.autopilot_mavlink),
               "--bus-listen", _ep(ports.sim_bus), "--bus-connect", _ep(ports.gcs)]
        sim += [x for i in range(n) for x in ("--bus-connect", _ep(ports.agent_bus[i]))]
        sim += [x for p in agent_cfgs for x in ("--agent-config", str(p))]
        if args.joint_offset:
            sim.append("--joint-offset")
        children.start("sim", sim)
        for i, p in enumerate(agent_cfgs):
            # --duration bounds an orphan's life should the demo itself be killed (SIGKILL)
            children.start(f"agent{i}", [py, "-m", "onboard.agent", "--config", str(p), "--duration", str(life_s)])
        monitor = Monitor(args.robot_name, ports.monitor_bus, [_ep(p) for p in ports.agent_bus], n)
        # ---- stage: every agent ready (PX4 link up, marker tracked by the real pipeline)
        end = time.monotonic() + args.ready_timeout
        why = ["starting"]
        while time.monotonic() < end:
            checkpoint("start-up")
            monitor.progress()
            why = monitor.not_ready(need_marker=True)
            if not why:
                break
            time.sleep(0.2)
        if why:
            raise DemoError("ready", f"not ready after {args.ready_timeout:.0f} s: {'; '.join(why)}")
        log.info("demo: all %d agents ready (%.1f s after start); starting the ground station", n, time.monotonic() - t_start)
        # ---- stage: the ground station plays the script and records
        gcs = children.start("gcs", [py, "-m", "gcs.cli", "--config", str(gcs_cfg), "run", "--headless",
                                     "--script", str(script), "--duration", str(phases.end + 60)])
        t_gcs = time.monotonic()
        while gcs.poll() is None:
            checkpoint("flight")
            monitor.progress()
            if time.monotonic() - t_gcs > phases.end + 90:
                raise DemoError("flight", f"ground station still running {phases.end + 90:.0f} s after start")
            time.sleep(0.2)
        monitor.progress()
        rc_gcs = gcs.returncode
        children.stop([f"agent{i}" for i in range(n)] + ["sim"])
        mcaps = sorted(out.glob("*.mcap"))
        if not mcaps:
            raise DemoError("record", f"no MCAP written (ground station exit {rc_gcs}): {children.tail('gcs')}")
        mcap = mcaps[-1]
        if rc_gcs != 0:
            fails = [ln for ln in (logs / "gcs.log").read_text(errors="replace").splitlines()
                     if "not" in ln and ("answer" in ln or "accepted" in ln or "fail" in ln)]
            raise DemoError("fleet", f"ground station exit {rc_gcs}: {fails[-1].strip() if fails else children.tail('gcs')}"
                            f" (MCAP {mcap})")
        # ---- stage: what the recording says
        a = assess(mcap, script, args.robot_name, n)
        (out / "assessment.txt").write_text("\n".join(c.line() for c in a.checks) + "\n" + "\n".join(
            f"{k}: {v:.4g}" for k, v in a.metrics.items()) + "\n")
        for c in a.checks:
            log.info("%s", c.line())
        report = out / "report"
        if not args.no_report:
            with open(logs / "fpr-log.log", "w") as f:
                rc = subprocess.call([py, "-m", "tools.logs.cli", str(mcap), "--out", str(report), "--progress", "off"],
                                     cwd=ROOT, stdout=f, stderr=subprocess.STDOUT)
            if rc != 0 or not (report / "report.html").is_file():
                raise DemoError("report", f"fpr-log exit {rc}: {children.tail('fpr-log')}")
        wall = time.monotonic() - t_start
        print(f"fpr-sitl demo: MCAP {mcap}")
        if not args.no_report:
            print(f"fpr-sitl demo: report {report / 'report.html'} (+ PNGs in {report})")
        print(f"fpr-sitl demo: logs {logs}/ ; checks {out / 'assessment.txt'}")
        if not a.passed:
            raise DemoError("checks", a.failure() or "failed")
        hm = a.metrics
        print(f"fpr-sitl demo: PASSED in {wall:.0f} s: rose {hm.get('z_max_m', 0) - hm.get('z_ground_m', 0):.2f} m, hold RMSE "
              f"roll {hm.get('hold_roll_rmse_deg', float('nan')):.2f} / pitch {hm.get('hold_pitch_rmse_deg', float('nan')):.2f}"
              f" / mean leg {hm.get('hold_mean_theta_rmse_deg', float('nan')):.2f} deg, landed and disarmed", flush=True)
        return 0
    except DemoError as exc:
        fh.handle(logging.makeLogRecord({"name": log.name, "levelno": logging.ERROR, "levelname": "ERROR",
                                         "msg": f"demo failed at {exc}"}))
        children.stop_all()  # first, so that the ground station closes its MCAP
        for m in sorted(out.glob("*.mcap")):
            print(f"fpr-sitl demo: MCAP so far {m}; logs {logs}/", flush=True)
        print(f"fpr-sitl demo: FAILED at {exc}", file=sys.stderr, flush=True)
        return 2 if exc.stage in ("arguments", "script", "config") else 1
    finally:
        if monitor is not None:
            monitor.close()
        children.stop_all()
        signal.signal(signal.SIGINT, old[0])
        signal.signal(signal.SIGTERM, old[1])
        for h in (fh, so):
            log.removeHandler(h)
        log.propagate = True
        fh.close()
