"""Faults injected into the real-time demo's processes, and the end state they lead to.

``fpr-sitl demo --fault SPEC`` (repeatable). SPEC is ``KIND:TARGET@T[+D]``, T in
seconds of the ground station's script (the script's own clock: ``arm`` is at
its scripted time), D a duration:

======================  ==========================================================
``kill:agentK@T``       SIGKILL agent K (0-based, as the demo's process names) for good
``restart:agentK@T+D``  SIGKILL agent K, start it again D s later (as a supervisor would)
``stop:agentK@T+D``     SIGSTOP agent K, SIGCONT D s later (a stalled process)
``kill:gcs@T``          SIGKILL the ground station (its recording ends there)
``stop:gcs@T+D``        SIGSTOP the ground station for D s
``cut:agentJ-agentK@T[+D]``  cut the bus link between two processes (``agentK``, ``gcs``,
                        ``sim``) for D s (or for good): the bridge ports of their network
                        namespaces isolated from each other (needs ``--netns``)
``cut:mavlinkK@T+D``    drop agent K's MAVLink datagrams both ways for D s (its "cable")
======================  ==========================================================

A fault run needs more than the ground station's MCAP (which a killed ground
station stops): the demo keeps a **black box** of its own
(``<out>/blackbox/*.mcap``: ground truth, every agent's telemetry and acks,
the commands; through :class:`gcs.recorder.Recorder`) and each autopilot's
own word from :mod:`sitl.demo_mavtap` (``<out>/mavtap.jsonl``: armed, mode,
landed state; gaps in the setpoint stream). :func:`analyse` reads both and
writes ``<out>/faults.json``: when each fault struck, who started landing and
why, the platform's tilt, the touchdown speed, every autopilot's armed state
(a *split*: some armed, some not), teleop reaching each agent during the
fault. The checks (``lines``): no split, every quadrotor disarmed or every one
flying at the end, touchdown below 1 m/s, tilt below 30°.
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import re
import signal
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import msgspec

from sitl.demo_mavtap import GAP_S as TAP_GAP_S

log = logging.getLogger("fpr-sitl.demo")

__all__ = ["CHECKS", "BlackBox", "Fault", "FaultError", "Injector", "analyse", "parse_fault"]

#: the end-state checks of a fault run (issue 16): name -> limit
CHECKS = {"tilt_max_deg": 30.0, "touchdown_speed_mps": 1.0}
#: platform this far above its take-off height counts as flying [m]
AIRBORNE_M = 0.10
#: a pause of an agent's ζ longer than this is noted (ζ runs at 50 Hz; the peers go NC after 0.2 s) [s]
ZETA_GAP_S = 0.15
_SPEC = re.compile(r"^(?P<kind>kill|restart|stop|cut):(?P<target>[a-z0-9-]+)@(?P<at>[0-9.]+)(?:\+(?P<dur>[0-9.]+))?$")
_NODE = re.compile(r"^(agent\d+|gcs|sim)$")


class FaultError(ValueError):
    """A fault spec that cannot run (one line)."""


@dataclass(frozen=True)
class Fault:
    kind: str          # kill | restart | stop | cut
    target: str        # agentK | gcs | agentJ-agentK (cut) | mavlinkK (cut)
    at_s: float        # script time
    for_s: float | None
    text: str

    @property
    def nodes(self) -> tuple[str, ...]:
        return tuple(self.target.split("-")) if self.kind == "cut" and not self.mavlink else (self.target,)

    @property
    def mavlink(self) -> int | None:
        m = re.fullmatch(r"mavlink(\d+)", self.target)
        return int(m.group(1)) if m else None


def parse_fault(text: str, n: int, netns: bool) -> Fault:
    """One ``--fault`` SPEC; :class:`FaultError` naming it if it cannot run on a robot of ``n`` agents."""
    m = _SPEC.match(text.strip())
    if m is None:
        raise FaultError(f"--fault {text!r}: expected KIND:TARGET@T[+D], KIND kill|restart|stop|cut "
                         "(e.g. kill:agent1@10, stop:agent1@10+1.2, kill:gcs@10, cut:agent0-agent1@10+4)")
    kind, target = m.group("kind"), m.group("target")
    try:
        at = float(m.group("at"))
        dur = float(m.group("dur")) if m.group("dur") is not None else None
    except ValueError:
        raise FaultError(f"--fault {text!r}: T and D must be numbers of seconds") from None
    f = Fault(kind, target, at, dur, text.strip())

    def agent_ok(node: str) -> None:
        if node.startswith("agent") and not int(node[5:]) < n:
            raise FaultError(f"--fault {text!r}: {node}: the robot has agents agent0..agent{n - 1}")

    if kind == "cut":
        if f.mavlink is not None:
            agent_ok(f"agent{f.mavlink}")
            if dur is None:
                raise FaultError(f"--fault {text!r}: a MAVLink cut needs +D")
            return f
        nodes = target.split("-")
        if len(nodes) != 2 or not all(_NODE.match(x) for x in nodes) or nodes[0] == nodes[1]:
            raise FaultError(f"--fault {text!r}: cut needs two processes, e.g. agent0-agent1, agent2-gcs, "
                             "or mavlinkK")
        for x in nodes:
            agent_ok(x)
        if not netns:
            raise FaultError(f"--fault {text!r}: cutting a bus link needs --netns (one network namespace per process)")
        return f
    if not _NODE.match(target) or target == "sim":
        raise FaultError(f"--fault {text!r}: {kind} takes agentK or gcs")
    agent_ok(target)
    if kind in ("stop", "restart") and dur is None:
        raise FaultError(f"--fault {text!r}: {kind} needs +D (seconds until SIGCONT / the restart)")
    if kind == "restart" and target == "gcs":
        raise FaultError(f"--fault {text!r}: restart takes an agent")
    if kind == "kill" and dur is not None:
        raise FaultError(f"--fault {text!r}: kill is for good (use restart:{target}@{at:g}+D)")
    return f


def check_cuts(faults: list[Fault]) -> None:
    """Bus cuts one at a time (isolated bridge ports cannot reach each other)."""
    cuts = sorted((f for f in faults if f.kind == "cut" and f.mavlink is None), key=lambda f: f.at_s)
    for a, b in itertools.pairwise(cuts):
        if a.for_s is None or a.at_s + a.for_s > b.at_s:
            raise FaultError(f"--fault {b.text!r}: overlaps {a.text!r}: one bus link cut at a time")


@dataclass
class _Action:
    t_s: float        # script time
    fault: Fault
    what: str         # kill | stop | cont | restart | cut | join
    done: bool = False


@dataclass
class Injector:
    """Carries out the faults at their script times; every action noted with wall and monotonic time."""

    faults: list[Fault]
    children: Any                     # sitl.demo_processes.Children
    netns: Any = None                 # sitl.demo_netns.Netns (bus cuts)
    tap: subprocess.Popen | None = None
    #: with warm standbys (``--standby``): agent name -> its lock file; a fault on the agent
    #: strikes the process that holds the lock, i.e. the one commanding its PX4
    locks: dict[str, Path] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    _actions: list[_Action] = field(default_factory=list)
    _struck: dict[str, str] = field(default_factory=dict)   # fault text -> the child it struck

    def __post_init__(self) -> None:
        for f in self.faults:
            first = {"kill": "kill", "restart": "kill", "stop": "stop", "cut": "cut"}[f.kind]
            self._actions.append(_Action(f.at_s, f, first))
            if f.for_s is not None:
                second = {"restart": "restart", "stop": "cont", "cut": "join"}[f.kind]
                self._actions.append(_Action(f.at_s + f.for_s, f, second))
        self._actions.sort(key=lambda a: a.t_s)

    @property
    def pending(self) -> bool:
        return any(not a.done for a in self._actions)

    @property
    def last_s(self) -> float:
        return max((a.t_s for a in self._actions), default=0.0)

    def tick(self, t_script: float) -> None:
        for a in self._actions:
            if not a.done and t_script >= a.t_s:
                a.done = True
                try:
                    detail = self._do(a)
                except Exception as exc:  # noqa: BLE001 - a failed injection is reported, the run goes on
                    detail = f"FAILED: {exc}"
                ev = {"fault": a.fault.text, "action": a.what, "target": a.fault.target, "script_s": round(t_script, 3),
                      "planned_s": a.t_s, "t": time.time(), "mono": time.monotonic(), "detail": detail,
                      "child": self._struck.get(a.fault.text, a.fault.target), "standby": bool(self.locks)}
                self.events.append(ev)
                log.info("fault %s: %s %s at script %.2f s (%s)", a.fault.text, a.what, a.fault.target, t_script, detail)

    def _do(self, a: _Action) -> str:
        f = a.fault
        if f.kind == "cut":
            if f.mavlink is not None:
                assert self.tap is not None and self.tap.stdin is not None
                self.tap.stdin.write(f"{a.what} {f.mavlink}\n".encode())
                self.tap.stdin.flush()
                return f"MAVLink of agent {f.mavlink} {'dropped' if a.what == 'cut' else 'passing'}"
            x, y = f.nodes
            if a.what == "cut":
                self.netns.cut(x, y)
                return f"bridge ports of {x} and {y} isolated"
            self.netns.join()
            return "bridge ports joined"
        name = self._struck.setdefault(f.text, self._commanding(f.target))
        if a.what == "kill":
            return f"SIGKILL pid {self.children.signal(name, signal.SIGKILL)}"
        if a.what == "stop":
            if self.locks:  # its standby's watchdog kills it: an exit the run expects
                self.children.expected_exit.add(name)
            return f"SIGSTOP pid {self.children.signal(name, signal.SIGSTOP)}"
        if a.what == "cont":
            return f"SIGCONT pid {self.children.signal(name, signal.SIGCONT)}"
        if a.what == "restart":
            old = self.children.procs[name]
            old.wait(5)
            return f"started again: pid {self.children.restart(name).pid}"
        raise AssertionError(a.what)


    def _commanding(self, target: str) -> str:
        """The child that commands ``target``'s PX4: the lock holder among ``target`` and its standby."""
        from onboard.runtime.standby import AgentLock

        lock = self.locks.get(target)
        if lock is None:
            return target
        pid = AgentLock(lock).holder()
        for name in (target, f"{target}-standby"):
            p = self.children.procs.get(name)
            if p is not None and str(p.pid) == pid:
                return name
        raise RuntimeError(f"{lock}: held by pid {pid}, neither {target} nor {target}-standby")


class BlackBox:
    """The demo's own recording of a fault run: truth, telemetry, acks, commands, teleop (MCAP)."""

    def __init__(self, bus: Any, robot: str, directory: Path) -> None:
        from gcs.recorder import Recorder, RecorderConfig
        from onboard.bus import keys
        from onboard.messages import (
            AgentInfo,
            AgentTelemetry,
            Command,
            CommandAck,
            SimTruth,
            Teleop,
        )

        directory.mkdir(parents=True, exist_ok=True)
        self.rec = Recorder(RecorderConfig(directory=str(directory), prefix="fpr-blackbox", flush_interval_s=0.5)).start()
        self.t_arm_cmd: float | None = None   # monotonic time the first arm command was seen
        self.t_land_cmd: float | None = None
        #: pauses of each agent's ζ as its peers see them: (agent, wall from, wall to) when longer than ZETA_GAP_S
        self.zeta_gaps: list[tuple[int, float, float]] = []
        self._zeta_last: dict[int, float] = {}
        bus.inbox(keys.all_agents(robot, "info"), AgentInfo, on_message=self._on_info)
        for key, typ in ((keys.sim_truth(robot), SimTruth), (keys.all_agents(robot, "telemetry"), AgentTelemetry),
                         (keys.all_agents(robot, "ack"), CommandAck), (keys.command(robot), Command),
                         (keys.teleop(robot), Teleop)):
            bus.inbox(key, typ, on_message=self._on)

    def _on_info(self, r: Any) -> None:  # ζ at 50 Hz per agent: only its pauses are kept
        i, t = r.msg.agent, time.time()
        last = self._zeta_last.get(i)
        if last is not None and t - last > ZETA_GAP_S:
            self.zeta_gaps.append((i, last, t))
        self._zeta_last[i] = t

    def _on(self, r: Any) -> None:
        msg = r.msg
        action = getattr(msg, "action", None)
        if action == "arm" and self.t_arm_cmd is None and type(msg).__name__ == "Command":
            self.t_arm_cmd = time.monotonic()
        if action == "land" and self.t_land_cmd is None and type(msg).__name__ == "Command":
            self.t_land_cmd = time.monotonic()
        self.rec.record_struct(r.key, msg)

    def close(self) -> None:
        if self.rec.recording:
            self.rec.stop()


# -- the end state ----------------------------------------------------------------------------------

def _tilt_deg(q: list[float]) -> float:
    w, x, y, z = q[3:7]
    n2 = w * w + x * x + y * y + z * z
    r22 = 1.0 - 2.0 * (x * x + y * y) / n2 if n2 > 0 else 1.0
    return math.degrees(math.acos(max(-1.0, min(1.0, r22))))


def _read_mcaps(paths: list[Path]) -> dict[str, list[tuple[float, dict[str, Any]]]]:
    from gcs.recorder.recovery import UnreadableRecording, open_recording

    topics: dict[str, list[tuple[float, dict[str, Any]]]] = {}
    for p in paths:
        try:
            reader = open_recording(p)
        except UnreadableRecording:
            continue
        for rm in reader.messages():
            try:
                topics.setdefault(rm.topic, []).append((rm.message.log_time * 1e-9, rm.json()))
            except ValueError:
                continue
    for v in topics.values():
        v.sort(key=lambda x: x[0])
    return topics


def _read_tap(path: Path) -> list[dict[str, Any]]:
    out = []
    try:
        with open(path) as f:
            for line in f:
                try:
                    out.append(json.loads(line))
                except ValueError:
                    continue
    except OSError:
        pass
    return out


def analyse(out: Path, robot: str, n: int, faults: list[Fault], events: list[dict[str, Any]],
            script_t0_wall: float | None, zeta_gaps: list[tuple[int, float, float]] | None = None) -> dict[str, Any]:
    """The end state of a fault run from ``out/blackbox/*.mcap`` and ``out/mavtap.jsonl``; written to ``out/faults.json``."""
    topics = _read_mcaps(sorted((out / "blackbox").glob("*.mcap")))
    tap = _read_tap(out / "mavtap.jsonl")
    truth = topics.get(f"fpr/{robot}/sim/truth", [])
    res: dict[str, Any] = {"faults": [asdict(f) for f in faults], "events": events, "n": n}
    t_fault = min((e["t"] for e in events if e["action"] in ("kill", "stop", "cut")), default=None)
    res["t_fault"] = t_fault
    res["script_t0"] = script_t0_wall
    if not truth:
        res["error"] = "no ground truth recorded"
        res["lines"], res["passed"] = ["FAIL  no ground truth recorded"], False
        return _write(out, res)
    tt = [t for t, _ in truth]
    z = [m["q"][2] for _, m in truth]
    vz = [m["nu"][2] for _, m in truth]
    tilt = [_tilt_deg(m["q"]) for _, m in truth]
    z_ground = min(z[: max(1, len(z) // 20)])
    airborne = [zi - z_ground > AIRBORNE_M for zi in z]
    res["z_ground_m"] = z_ground
    res["z_max_m"] = max(z)
    res["tilt_max_deg"] = max(tilt)
    res["tilt_max_at_s"] = _rel(tt[tilt.index(max(tilt))], script_t0_wall)
    if t_fault is not None:
        after = [ti for t, ti in zip(tt, tilt) if t >= t_fault]
        res["tilt_max_after_fault_deg"] = max(after) if after else math.nan
        res["z_at_fault_m"] = next((zi for t, zi in zip(tt, z) if t >= t_fault), math.nan) - z_ground
    # the agents: states, why they land, teleop and camera during the fault
    tele = {i: topics.get(f"fpr/{robot}/agent/{i}/telemetry", []) for i in range(n)}
    agents: dict[int, dict[str, Any]] = {}
    for i, seq in tele.items():
        a: dict[str, Any] = {"states": _runs([m["state"] for _, m in seq])}
        land = next(((t, m) for t, m in seq if m["state"] == "landing" or m.get("land_reason")), None)
        if land is not None:
            a["landing_at_s"] = _rel(land[0], script_t0_wall)
            a["landing_after_fault_s"] = land[0] - t_fault if t_fault is not None else None
            a["land_reason"] = land[1].get("land_reason", "")
        reasons = sorted({m.get("land_reason", "") for _, m in seq} - {""})
        a["land_reasons"] = reasons
        a["final_state"] = seq[-1][1]["state"] if seq else None
        a["last_telemetry_at_s"] = _rel(seq[-1][0], script_t0_wall) if seq else None
        agents[i] = a
    res["agents"] = agents
    for f in faults:
        if f.for_s is None or f.kind == "kill":
            continue
        t0 = next((e["t"] for e in events if e["fault"] == f.text and e["action"] in ("stop", "cut")), None)
        if t0 is None:
            continue
        w0, w1 = t0 + 1.0, t0 + f.for_s  # after the lease (1 s), until the end of the fault
        win = {}
        for i, seq in tele.items():
            s = [m for t, m in seq if w0 <= t <= w1]
            win[i] = {"samples": len(s), "teleop_fresh": sum(bool(m.get("teleop_fresh")) for m in s),
                      "detection_rate_hz_mean": (sum(m.get("detection_rate_hz", 0.0) for m in s) / len(s)) if s else 0.0,
                      "comm_modes": sorted({m.get("comm_mode", "") for m in s}),
                      "peers_fresh": sorted({j for m in s for j in m.get("peers_fresh", [])})}
        res.setdefault("during", {})[f.text] = win
    # the autopilots' own word (the tap): armed over time, setpoint gaps
    ap_states = [e for e in tap if "armed" in e and "i" in e]
    armed_final = {}
    armed_series: dict[int, list[tuple[float, bool]]] = {i: [] for i in range(n)}
    for e in ap_states:
        armed_series.setdefault(e["i"], []).append((e["t"], bool(e["armed"])))
        armed_final[e["i"]] = {"armed": bool(e["armed"]), "main_mode": e.get("main_mode"), "sub_mode": e.get("sub_mode"),
                               "landed": e.get("landed")}
    res["autopilots_final"] = armed_final
    armed_end = [armed_final.get(i, {}).get("armed") for i in range(n)]
    res["armed_end"] = armed_end
    res["split_end"] = len({a for a in armed_end if a is not None}) > 1
    res["all_disarmed"] = all(a is False for a in armed_end)
    res["all_armed"] = all(a is True for a in armed_end)
    # a split in the air: some quadrotors disarmed while the platform flies
    split_s = 0.0
    for k in range(1, len(tt)):
        if not airborne[k]:
            continue
        st = [_at(armed_series.get(i, []), tt[k]) for i in range(n)]
        if None not in st and len(set(st)) > 1:
            split_s += tt[k] - tt[k - 1]
    res["split_in_air_s"] = split_s
    disarm_times = [s[-1][0] for s in armed_series.values() if s and not s[-1][1]]
    if t_fault is not None and res["all_disarmed"] and disarm_times:
        res["all_disarmed_after_fault_s"] = max(disarm_times) - t_fault
    zg = zeta_gaps or []
    res["zeta_gaps"] = [{"agent": i, "gap_s": round(b - a, 3), "at_s": _rel(a, script_t0_wall)} for i, a, b in zg
                        if b - a > 0.2]
    # a killed agent that came back (restarted, or its standby took over): how long its peers and
    # its autopilot went without it (kill or stop -> the first ζ / setpoint of the process after it)
    for kill in events:  # a stop too, with a standby: its watchdog kills the stopped one
        if kill["action"] not in ("kill", "stop") or not kill["target"].startswith("agent") or \
                (kill["action"] == "stop" and not kill.get("standby")):
            continue
        k = int(kill["target"][5:])
        again = next((x for x in events if x["fault"] == kill["fault"] and x["action"] == "restart"), None)
        zeta_back = next((b for i, a, b in zg if i == k and a <= kill["t"] + 0.05 and b > kill["t"]), None)
        sp_back = next((x["to_mono"] for x in tap if x.get("event") == "setpoint_gap" and x["i"] == k
                        and x["to_mono"] > kill["mono"]), None)
        if zeta_back is None and again is None and not kill.get("standby"):
            continue  # gone for good
        # None: no pause longer than the black box's ZETA_GAP_S / the tap's GAP_S was seen
        back = {"agent": k, "struck": kill.get("child", kill["target"]), "fault": kill["action"],
                "zeta_outage_s": round(zeta_back - kill["t"], 3) if zeta_back else None,
                "setpoint_outage_s": round(sp_back - kill["mono"], 3) if sp_back else None,
                "resolution_s": {"zeta": ZETA_GAP_S, "setpoint": TAP_GAP_S}}
        if again is None:
            res.setdefault("takeovers", []).append(back)
            continue
        tele = [t for t, _m in topics.get(f"fpr/{robot}/agent/{k}/telemetry", []) if t > again["t"]]
        res.setdefault("restarts", []).append({
            **back, "restart_after_kill_s": round(again["t"] - kill["t"], 3),
            "first_telemetry_after_start_s": round(tele[0] - again["t"], 3) if tele else None,
            "first_zeta_after_start_s": round(zeta_back - again["t"], 3) if zeta_back else None,
            "first_setpoint_after_start_s": round(sp_back - again["mono"], 3) if sp_back and sp_back > again["mono"]
            else None})
    gaps = [e for e in tap if e.get("event") == "setpoint_gap"]
    res["setpoint_gaps"] = [{"agent": e["i"], "gap_s": e["gap_s"],
                             "at_s": _rel(e["t"] - e["gap_s"], script_t0_wall)} for e in gaps if e["gap_s"] > 0.2]
    # landing: the first agent landing after the fault (or the commanded land), the touchdown
    starts = [a["landing_at_s"] for a in agents.values() if a.get("landing_at_s") is not None]
    t_land_rel = min(starts) if starts else None
    res["landing_start_s"] = t_land_rel
    if t_fault is not None:
        healthy = [i for i in range(n) if not any(f.target == f"agent{i}" and f.kind in ("kill", "restart", "stop")
                                                  for f in faults)]
        hs = [agents[i].get("landing_after_fault_s") for i in healthy]
        res["others_landing_after_fault_s"] = max(hs) if hs and None not in hs else None
        res["failsafe_landing"] = any(a.get("land_reason") not in (None, "", "land command") for a in agents.values())
    if t_land_rel is not None and script_t0_wall is not None:
        t_land = script_t0_wall + t_land_rel
        idx = [k for k, t in enumerate(tt) if t >= t_land]
        if idx:
            z_end = z[-1]
            near = [k for k in idx if z[k] < z_end + 0.05]
            res["touchdown_speed_mps"] = max(-vz[k] for k in near) if near else math.nan
            res["z_final_m"] = z_end - z_ground
    res["flying_end"] = bool(airborne[-1])
    res["lines"] = _lines(res)
    res["passed"] = all(ln.startswith("PASS") for ln in res["lines"])
    return _write(out, res)


def _at(series: list[tuple[float, bool]], t: float) -> bool | None:
    v = None
    for ts, a in series:
        if ts > t:
            break
        v = a
    return v


def _rel(t: float, t0: float | None) -> float | None:
    return None if t0 is None else round(t - t0, 3)


def _runs(xs: list[str]) -> list[str]:
    out: list[str] = []
    for x in xs:
        if not out or out[-1] != x:
            out.append(x)
    return out


def _lines(r: dict[str, Any]) -> list[str]:
    def line(ok: bool, text: str) -> str:
        return f"{'PASS' if ok else 'FAIL'}  {text}"

    failed = [f"{e['action']} {e['target']}: {e['detail']}" for e in r["events"] if str(e["detail"]).startswith("FAILED")]
    out = [line(not failed, "every fault injected" if not failed else "not injected: " + "; ".join(failed)),
           line(not r["split_end"] and r["split_in_air_s"] < 0.5,
                f"no split: autopilots armed at the end {r['armed_end']}, {r['split_in_air_s']:.1f} s split in the air"),
           line(r["all_disarmed"] or (r["all_armed"] and r["flying_end"]),
                "every quadrotor disarmed" if r["all_disarmed"] else
                ("every quadrotor flying" if r["all_armed"] and r["flying_end"] else "neither all disarmed nor all flying"))]
    if "touchdown_speed_mps" in r:
        v = r["touchdown_speed_mps"]
        out.append(line(v < CHECKS["touchdown_speed_mps"], f"touchdown {v:.2f} m/s < {CHECKS['touchdown_speed_mps']:g} m/s"))
    out.append(line(r["tilt_max_deg"] < CHECKS["tilt_max_deg"], f"tilt max {r['tilt_max_deg']:.1f} deg < "
                    f"{CHECKS['tilt_max_deg']:g} deg (at script {r['tilt_max_at_s']} s)"))
    return out


def _write(out: Path, res: dict[str, Any]) -> dict[str, Any]:
    (out / "faults.json").write_text(json.dumps(res, indent=1, default=_json_default))
    return res


def _json_default(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, msgspec.Struct):
        return msgspec.to_builtins(x)
    return str(x)


def summary(res: dict[str, Any]) -> str:
    """One line: what the robot did."""
    parts = []
    if res.get("failsafe_landing"):
        reasons = sorted({a.get("land_reason") for a in res.get("agents", {}).values() if a.get("land_reason")})
        parts.append(f"landed ({'; '.join(reasons)})")
        if res.get("others_landing_after_fault_s") is not None:
            parts.append(f"every live agent landing {res['others_landing_after_fault_s']:.2f} s after the fault")
    else:
        parts.append("flown through")
    if "touchdown_speed_mps" in res:
        parts.append(f"touchdown {res['touchdown_speed_mps']:.2f} m/s")
    parts.append(f"tilt max {res.get('tilt_max_deg', math.nan):.1f} deg")
    parts.append("all disarmed" if res.get("all_disarmed") else f"armed {res.get('armed_end')}")
    return ", ".join(parts)


class TapFollower:
    """Follows ``mavtap.jsonl`` as it grows: each autopilot's armed state, and since when."""

    def __init__(self, path: Path, n: int) -> None:
        self.path, self.n = path, n
        self._pos = 0
        self.armed: dict[int, bool] = {}
        self.since: dict[int, float] = {}   # monotonic time of the last armed change
        self.ever_armed = False

    def poll(self) -> None:
        try:
            with open(self.path) as f:
                f.seek(self._pos)
                chunk = f.read()
        except OSError:
            return
        end = chunk.rfind("\n") + 1
        self._pos += len(chunk[:end].encode())
        for line in chunk[:end].splitlines():
            try:
                e = json.loads(line)
            except ValueError:
                continue
            if "armed" in e and "i" in e:
                if self.armed.get(e["i"]) != e["armed"]:
                    self.since[e["i"]] = e["mono"]
                self.armed[e["i"]] = bool(e["armed"])
                self.ever_armed = self.ever_armed or bool(e["armed"])

    def all_disarmed_for(self, now: float) -> float:
        """How long every autopilot has been disarmed (0 if one is armed or unknown)."""
        if len(self.armed) < self.n or any(self.armed.values()):
            return 0.0
        return now - max(self.since.values())
