"""``fpr-sitl demo``: the real-time SITL demo, end to end, in separate processes.

n agents (n = the robot's ``n_legs``) take off, hold a configuration, are
teleoperated by a scripted operator, land, and leave an MCAP log and a report::

    fpr-sitl demo                 # full script (config/demo/script.yaml, ~55 s of flight)
    fpr-sitl demo --short         # compressed script (config/demo/script-short.yaml)
    fpr-sitl demo --robot config/robot-4legs.yaml --out DIR --port-base 30000

Processes (all on 127.0.0.1, each logging to ``<out>/logs/<name>.log``):

1. the simulator, ``python -m sitl.demo_sim``: MuJoCo plant + PX4-like
   autopilots paced to the wall clock, MAVLink on UDP (autopilot i →
   agent i), ground truth on zenoh, and each agent's synthetic camera frames
   (640x480 raw gray, 20 Hz) on zenoh (:mod:`onboard.bus.camera`);
2. n ``fpr-agent`` processes (``<out>/config/uavN.yaml``, written from
   ``config/demo/agent.yaml`` by :mod:`sitl.demo_configs`): MAVLink to their
   autopilot, the *real* estimation (ArUco detection on the received images →
   EKF → reconstruction) and ``onboard.control``, ζ to the peers;
3. once every agent reports PX4 link up and its marker tracked
   (:mod:`sitl.demo_monitor`): the ground station, ``fpr-gcs run --headless
   --script config/demo/script.yaml`` (fleet commands arm → offboard → teleop
   → land with acks, MCAP recorder).

When the script ends the agents and the simulator are stopped and
``fpr-log`` reads the MCAP: ``--assess`` checks the flight against the
script's phases (:mod:`tools.logs.assess`: took off, held, followed the
teleop, landed, disarmed, every channel present) and writes the report
(``<out>/report/report.html`` + PNGs). The demo runs ``fpr-log`` as a child
process and reads its JSON, so the simulator never imports the tools.
Exit 0 when every stage passed, else 1 with a one-line reason (2 for bad
arguments, script or config). Ctrl-C stops every child (the ground station
first, so the MCAP is closed properly).

The robot is ``config/robot.yaml`` (β = 45°); ``--robot`` overrides it.
The agents use the camera extrinsics of Table D.1 (estimation defaults).

**Faults** (issue 16, docs/failsafes.md "Real processes"): ``--fault SPEC``
(repeatable; :mod:`sitl.demo_faults`) kills, stalls or restarts an agent,
kills the ground station, cuts one bus link or one MAVLink link at a script
time, e.g. ``--fault kill:agent1@10``, ``--fault stop:agent1@10+1.2``,
``--fault kill:gcs@10``, ``--netns --fault cut:agent0-agent1@10+4``. A fault
run puts :mod:`sitl.demo_mavtap` on every MAVLink link (the autopilots' own
armed state), keeps a black box of the bus, stops once every quadrotor is
disarmed, and writes ``faults.json`` (end state) instead of the flight checks;
exit 0 only if the end-state checks pass (no split, all disarmed or all
flying, touchdown < 1 m/s, tilt < 30°). ``--netns`` runs every process in a
network namespace of its own on a private bridge (:mod:`sitl.demo_netns`,
root only).
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from onboard.configfile import ConfigError
from onboard.configpaths import resolve
from sitl.demo_ports import Ports, busy_ports
from sitl.demo_processes import Children

if TYPE_CHECKING:  # the heavier imports wait for cmd_demo: `fpr-sitl lockstep` does not pay for them
    from gcs.teleop.phases import Phases
    from sitl.config import SitlConfig
    from sitl.demo_monitor import Monitor

log = logging.getLogger("fpr-sitl.demo")

__all__ = ["add_parser", "cmd_demo", "DemoError"]

SCRIPT = "config/demo/script.yaml"
SCRIPT_SHORT = "config/demo/script-short.yaml"
#: a fault run's default: take off, hover level, land at 24 s (the tilt is the fault's doing)
SCRIPT_FAULT = "config/demo/script-hover.yaml"


class DemoError(RuntimeError):
    """A stage of the demo failed (one-line reason)."""

    def __init__(self, stage: str, reason: str) -> None:
        self.stage = stage
        super().__init__(f"{stage}: {reason}")


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``demo`` on ``fpr-sitl``'s subparsers."""
    d = sub.add_parser("demo", help="real-time demo: simulator + n fpr-agent + scripted ground station -> MCAP + report")
    d.add_argument("--short", action="store_true", help=f"the compressed script ({SCRIPT_SHORT})")
    d.add_argument("--script", type=Path, help=f"scripted operator YAML (default: {SCRIPT}; with --fault: {SCRIPT_FAULT})")
    d.add_argument("--robot", dest="demo_robot", metavar="YAML",
                   help="robot YAML (default: fpr-sitl's --robot, config/robot.yaml); one agent per leg")
    d.add_argument("--out", type=Path, help="output directory (default: ./out/demo-<UTC timestamp>/)")
    d.add_argument("--port-base", type=int, help="use ports BASE.. (zenoh BASE, BASE+1.., MAVLink BASE+100.., BASE+200..) "
                   "instead of the standard 7447/745x/14540/14580")
    d.add_argument("--robot-name", default="fpr", help="bus robot name (default: %(default)s)")
    d.add_argument("--ready-timeout", type=float, default=90.0, help="seconds for every agent to be ready")
    d.add_argument("--no-report", action="store_true", help="assess the flight without the HTML report")
    d.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject a fault: kill:agentK@T, restart:agentK@T+D, stop:agentK@T+D, kill:gcs@T, "
                   "cut:agentJ-agentK@T[+D] (--netns), cut:mavlinkK@T+D; T in script seconds (sitl/demo_faults.py)")
    d.add_argument("--netns", action="store_true",
                   help="each process in its own network namespace on a private bridge (root; sitl/demo_netns.py)")
    d.add_argument("--standby", action="store_true",
                   help="a warm standby fpr-agent beside each agent (fpr-agent --standby): it takes over the moment "
                   "the commanding one dies; a fault on agentK strikes the commanding one (docs/failsafes.md)")
    return d


def _setup_logging(logs: Path) -> list[logging.Handler]:
    """Progress on stdout and in logs/demo.log; stderr carries only the one-line failure reason."""
    fh = logging.FileHandler(logs / "demo.log")
    fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    so = logging.StreamHandler(sys.stdout)
    so.setFormatter(logging.Formatter("%(asctime)s %(message)s", "%H:%M:%S"))
    for h in (fh, so):
        log.addHandler(h)
    log.setLevel(logging.INFO)
    log.propagate = False
    return [fh, so]


@dataclass(frozen=True)
class DemoInputs:
    """What a run flies, read and checked before anything starts."""

    robot: Path                # the robot config (absolute)
    n: int                     # its n_legs: one agent per leg
    sitl_path: Path
    sitl: SitlConfig
    script: Path               # the scripted operator (absolute)
    phases: Phases


def _inputs(args: argparse.Namespace) -> DemoInputs:
    """The robot, simulator config and script of ``args``; DemoError (config / script) if one is bad."""
    from gcs.teleop.phases import load_phases
    from onboard.model import load_robot
    from sitl.config import load_sitl_config

    if args.autopilot not in ("builtin", "px4-sitl"):
        raise DemoError("arguments", f"--autopilot {args.autopilot}: the demo runs the built-in autopilots or "
                        "PX4 SITL it starts itself (px4-sitl, with --px4 BUILD or FPR_PX4)")
    if args.autopilot == "px4-sitl":
        import os

        from sitl.hil.px4_sitl import Px4Build, Px4Error, default_build_spec

        spec = getattr(args, "px4", None) or os.environ.get("FPR_PX4", "").strip() or default_build_spec()
        if spec is None:
            raise DemoError("arguments", "--autopilot px4-sitl: no PX4 build (give --px4 DIR|TAR.GZ or set FPR_PX4)")
        try:
            Px4Build.resolve(spec).close()  # a bad build is a one-line error here, before anything starts
        except Px4Error as exc:
            raise DemoError("arguments", str(exc)) from None
        args.px4_spec = str(Path(spec).resolve())
    try:
        robot = resolve(args.demo_robot or args.robot).absolute()
        n = load_robot(robot).n
        sitl_path = resolve(args.sitl).absolute()
        sitl = load_sitl_config(sitl_path)
    except ConfigError as exc:
        raise DemoError("config", str(exc)) from None
    default = SCRIPT_FAULT if getattr(args, "fault", None) else (SCRIPT_SHORT if args.short else SCRIPT)
    script = resolve(args.script or default).absolute()
    try:
        phases = load_phases(script)
    except ConfigError as exc:
        raise DemoError("script", str(exc)) from None
    return DemoInputs(robot, n, sitl_path, sitl, script, phases)


def _assessment(py: str, mcap: Path, script: Path, out: Path, report: Path | None, logs: Path,
                children: Children) -> dict[str, Any]:
    """``fpr-log MCAP --assess SCRIPT`` (+ the report): its JSON assessment; DemoError if it could not run."""
    result = out / "assessment.json"
    argv = [py, "-m", "tools.logs.cli", str(mcap), "--assess", str(script), "--assessment", str(result),
            "--progress", "off"] + (["--out", str(report)] if report is not None else [])
    with open(logs / "fpr-log.log", "w") as f:
        rc = subprocess.call(argv, cwd=out, stdout=f, stderr=subprocess.STDOUT)
    if rc not in (0, 1) or not result.is_file():
        raise DemoError("report", f"fpr-log exit {rc}: {children.tail('fpr-log')}")
    if report is not None and not (report / "report.html").is_file():
        raise DemoError("report", f"fpr-log wrote no {report / 'report.html'}: {children.tail('fpr-log')}")
    return json.loads(result.read_text())


def _wait_ready(monitor: Monitor, timeout_s: float, checkpoint: Callable[[str], None]) -> None:
    """Until every agent is ready (PX4 link up, marker tracked by the real pipeline); DemoError after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    why = ["starting"]
    while time.monotonic() < end:
        checkpoint("start-up")
        monitor.progress()
        why = monitor.not_ready(need_marker=True)
        if not why:
            return
        time.sleep(0.2)
    raise DemoError("ready", f"not ready after {timeout_s:.0f} s: {'; '.join(why)}")


#: SCHED_FIFO priority of the simulator process (sitl.demo_sim --rt-priority; refused without root)
SIM_RT_PRIORITY = 15
#: SCHED_FIFO priority of the ground station (gcs.cli run --rt-priority): it has its own computer
#: in the field; here, under the simulator and the agents, it starved (script 3.7 s late, teleop
#: silent > 1 s) while three real PX4s ran
GCS_RT_PRIORITY = 10


def _wait_standbys(children: Children, n: int, timeout_s: float, checkpoint: Callable[[str], None]) -> None:
    """Until every standby says it is prepared (its log's "standby, ready"); DemoError if one exits or after
    ``timeout_s``."""
    end = time.monotonic() + timeout_s
    waiting = [f"agent{i}-standby" for i in range(n)]
    while waiting:
        checkpoint("start-up")
        for name in list(waiting):
            if children.procs[name].poll() is not None:
                raise DemoError("ready", f"{name} exited ({children.procs[name].returncode}): {children.tail(name)}")
            if "standby, ready" in (children.log_dir / f"{name}.log").read_text(errors="replace"):
                waiting.remove(name)
        if waiting and time.monotonic() > end:
            raise DemoError("ready", f"standbys not prepared after {timeout_s:.0f} s: {', '.join(waiting)}")
        time.sleep(0.1)


@dataclass
class _Net:
    """Where the processes run: their bus addresses, their namespaces (``--netns``), the MAVLink tap."""

    hosts: Any                      # sitl.demo_configs.Hosts
    netns: Any = None               # sitl.demo_netns.Netns
    tap_spec: Path | None = None

    def prefix(self, node: str) -> list[str]:
        return self.netns.exec_prefix(node) if self.netns is not None else []


def _network(args: argparse.Namespace, n: int, ports: Ports, out: Path, tapped: bool, use_netns: bool,
             tap_ports: list[tuple[int, int]]) -> tuple[_Net, int]:
    """The run's network and the port the autopilots send to (the agents', or the tap's)."""
    import os

    from sitl.demo_configs import Hosts

    if not tapped:
        return _Net(Hosts()), ports.agent_mavlink
    if use_netns:
        from sitl.demo_netns import Netns, NetnsError, cleanup_stale

        cleanup_stale()
        ns = Netns(f"fpr{os.getpid()}", ["sim", *[f"agent{i}" for i in range(n)], "gcs", "mon"])
        try:
            ns.create()
        except NetnsError as exc:
            ns.close()
            raise DemoError("network", str(exc)) from None
        log.info("demo: %d network namespaces %s-* on a private bridge: %s", len(ns.nodes), ns.prefix,
                 ", ".join(f"{k} {a}" for k, a in ns.addresses.items()))
        hosts = Hosts(gcs=ns.address("gcs"), sim=ns.address("sim"),
                      agents=tuple(ns.address(f"agent{i}") for i in range(n)))
        # each link's two ends: the ports the autopilot and the agent use anyway, each in its own namespace
        spec = [{"i": i, "ap_ns": ns.name("sim"), "ap_bind": ["127.0.0.1", ports.agent_mavlink + i],
                 "ap_addr": ["127.0.0.1", ports.autopilot_mavlink + i], "agent_ns": ns.name(f"agent{i}"),
                 "agent_bind": ["127.0.0.1", ports.autopilot_mavlink + i],
                 "agent_addr": ["127.0.0.1", ports.agent_mavlink + i]} for i in range(n)]
        net, remote = _Net(hosts, ns), ports.agent_mavlink
    else:
        hosts = Hosts(autopilot_ports=tuple(b for _, b in tap_ports))
        spec = [{"i": i, "ap_ns": None, "ap_bind": ["127.0.0.1", a], "ap_addr": ["127.0.0.1", ports.autopilot_mavlink + i],
                 "agent_ns": None, "agent_bind": ["127.0.0.1", b], "agent_addr": ["127.0.0.1", ports.agent_mavlink + i]}
                for i, (a, b) in enumerate(tap_ports)]
        net, remote = _Net(hosts), tap_ports[0][0]
    net.tap_spec = out / "config" / "mavtap.json"
    net.tap_spec.parent.mkdir(parents=True, exist_ok=True)
    net.tap_spec.write_text(json.dumps(spec, indent=1))
    return net, remote


def _fault_flight(args: argparse.Namespace, out: Path, n: int, faults: list[Any], phases: Phases, children: Children,
                  monitor: Monitor, blackbox: Any, netns: Any, checkpoint: Callable[[str], None]) -> int:
    """The flight of a fault run: inject at script times, stop once every quadrotor is disarmed, the end state."""
    from sitl.demo_configs import agent_lock
    from sitl.demo_faults import Injector, TapFollower, analyse, summary

    locks = {f"agent{i}": agent_lock(out, i) for i in range(n)} if args.standby else {}
    inj = Injector(faults, children, netns, children.procs.get("mavtap"), locks)
    follow = TapFollower(out / "mavtap.jsonl", n)
    gcs = children.procs["gcs"]
    children.expected_exit.add("gcs")  # its script may fail once the robot has landed on its own
    t_gcs = time.monotonic()
    t_gcs_end: float | None = None
    t0: float | None = None  # monotonic time of script time 0 (from the first arm command seen)
    why = f"time limit ({phases.end + 60:.0f} s)"
    while time.monotonic() - t_gcs < phases.end + 60:
        checkpoint("flight")
        monitor.progress()
        follow.poll()
        now = time.monotonic()
        if t0 is None and blackbox.t_arm_cmd is not None:
            t0 = blackbox.t_arm_cmd - phases.arm
        if t0 is not None:
            inj.tick(now - t0)
        settled = not inj.pending and (not inj.events or now - inj.events[-1]["mono"] >= 6.0)
        if settled and follow.ever_armed and follow.all_disarmed_for(now) >= 2.0:
            why = "every quadrotor disarmed"
            break
        if gcs.poll() is not None and t_gcs_end is None:
            t_gcs_end = now
        if t_gcs_end is not None and settled and now - t_gcs_end > (20.0 if follow.ever_armed else 2.0):
            why = "ground station gone" + (" for 20 s" if follow.ever_armed else ", nothing armed")
            break
        time.sleep(0.05)
    log.info("demo: fault run over (%s)", why)
    children.stop(["gcs"])  # SIGINT: it closes its MCAP
    children.stop([f"agent{i}" for i in range(n)] + ["sim", "mavtap"])
    blackbox.close()
    t0_wall = None if t0 is None else time.time() - (time.monotonic() - t0)
    res = analyse(out, args.robot_name, n, faults, inj.events, t0_wall, blackbox.zeta_gaps)
    for line in res["lines"]:
        log.info("%s", line)
    print(f"fpr-sitl demo: fault run {', '.join(f.text for f in faults)}: {summary(res)}")
    print(f"fpr-sitl demo: end state {out / 'faults.json'}; black box {out / 'blackbox'}/; logs {out / 'logs'}/")
    if not res["passed"]:
        raise DemoError("checks", next(ln for ln in res["lines"] if not ln.startswith("PASS")))
    print("fpr-sitl demo: fault run PASSED: " + "; ".join(ln[6:] for ln in res["lines"]), flush=True)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the demo; 0 if every stage passed, 1 with a one-line reason otherwise (2: bad input)."""
    from sitl.demo_configs import write_configs
    from sitl.demo_faults import FaultError, check_cuts, parse_fault
    from sitl.demo_monitor import Monitor

    t_start = time.monotonic()
    out = args.out or Path("out") / f"demo-{datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')}"
    out = Path(out).absolute()
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    handlers = _setup_logging(logs)
    children = Children(logs, cwd=out)
    monitor: Monitor | None = None
    netns = None
    blackbox = None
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
        inp = _inputs(args)
        robot, n, script, phases = inp.robot, inp.n, inp.script, inp.phases
        use_netns = bool(getattr(args, "netns", False))
        try:
            faults = [parse_fault(f, n, use_netns) for f in getattr(args, "fault", [])]
            check_cuts(faults)
        except FaultError as exc:
            raise DemoError("arguments", str(exc)) from None
        if use_netns:
            from sitl.demo_netns import unavailable

            why = unavailable()
            if why:
                raise DemoError("arguments", f"--netns: {why}")
        tapped = bool(faults) or use_netns  # the MAVLink links go through sitl.demo_mavtap
        ports = Ports.from_base(args.port_base, n) if args.port_base else Ports.standard(n)
        tap_ports = [(ports.agent_mavlink + 20 + i, ports.autopilot_mavlink + 20 + i) for i in range(n)]
        if not use_netns:  # in namespaces of their own the ports are all free
            busy = busy_ports(ports)
            if tapped:
                from sitl.demo_ports import port_free

                busy += [f"udp/{q}" for pair in tap_ports for q in pair if not port_free("udp", q)]
            if busy:
                raise DemoError("ports", f"{', '.join(busy)} already in use (another demo, PX4 or fpr-agent?): "
                                "try --port-base N")
        hosts, sim_mav_remote = _network(args, n, ports, out, tapped, use_netns, tap_ports)
        if use_netns:
            netns = hosts.netns
        try:
            agent_cfgs, gcs_cfg = write_configs(out, ports, args.robot_name, robot, n, inp.sitl, inp.sitl_path, out,
                                                hosts.hosts)
        except ConfigError as exc:
            raise DemoError("config", str(exc)) from None
        log.info("demo: output in %s; robot %s (n = %d); script %s (%.0f s)", out, robot, n, script, phases.end)
        py = sys.executable
        life_s = phases.end + args.ready_timeout + 120
        h = hosts.hosts
        if tapped:  # first, so that its sockets are there when the autopilots and agents start
            children.start("mavtap", [py, "-m", "sitl.demo_mavtap", "--spec", str(hosts.tap_spec), "--log",
                                      str(out / "mavtap.jsonl"), "--duration", str(life_s)], stdin=subprocess.PIPE)
        sim = hosts.prefix("sim") + [
               py, "-m", "sitl.demo_sim", "--robot", str(robot), "--sitl", str(inp.sitl_path), "--autopilot", args.autopilot,
               "--duration", str(life_s), "--robot-name", args.robot_name,
               "--remote-port-base", str(sim_mav_remote), "--local-port-base", str(ports.autopilot_mavlink),
               "--bus-listen", f"tcp/{h.sim}:{ports.sim_bus}",  # dials nobody: the agents and the GCS dial it
               "--bus-no-gossip",
               # just below the agents' loops (realtime_priority 20): a busy machine must not stall the
               # world and the autopilots (real ones run on their own computers), the agents still preempt it
               "--rt-priority", str(SIM_RT_PRIORITY)] + (["--bus-insecure"] if use_netns else [])
        sim += [x for p in agent_cfgs for x in ("--agent-config", str(p))]
        if args.joint_offset:
            sim.append("--joint-offset")
        if args.autopilot == "px4-sitl":
            sim += ["--px4", args.px4_spec, "--px4-tcp-port-base", str(ports.px4_tcp)]
        children.start("sim", sim)
        for i, p in enumerate(agent_cfgs):
            # --duration bounds an orphan's life should the demo itself be killed (SIGKILL)
            argv = hosts.prefix(f"agent{i}") + [py, "-m", "onboard.agent", "--config", str(p), "--duration", str(life_s)]
            children.start(f"agent{i}", argv + (["--standby"] if args.standby else []))
        if netns is not None:  # this thread, and zenoh's threads started from now on, join the monitor's namespace
            from sitl.demo_netns import enter

            enter(netns.name("mon"))
        watch = [f"tcp/{h.agent(i)}:{p}" for i, p in enumerate(ports.agent_bus)]
        if faults:  # the black box also records the truth and the ground station's commands
            watch += [f"tcp/{h.sim}:{ports.sim_bus}", f"tcp/{h.gcs}:{ports.gcs}"]
        monitor = Monitor(args.robot_name, ports.monitor_bus, watch, n, insecure=use_netns)
        if faults:
            from sitl.demo_faults import BlackBox

            blackbox = BlackBox(monitor.bus, args.robot_name, out / "blackbox")
        # ---- stage: every agent ready
        _wait_ready(monitor, args.ready_timeout, checkpoint)
        # the standbys once every agent commands its PX4 (holds its lock): the same program, the same config
        for i in range(n if args.standby else 0):
            children.start(f"agent{i}-standby", children.argv[f"agent{i}"])
        if args.standby:  # their imports starve the agents on a small machine: take off once they are done
            _wait_standbys(children, n, args.ready_timeout, checkpoint)
        log.info("demo: all %d agents ready (%.1f s after start); starting the ground station", n, time.monotonic() - t_start)
        # ---- stage: the ground station plays the script and records
        gcs = children.start("gcs", hosts.prefix("gcs") + [py, "-m", "gcs.cli", "--config", str(gcs_cfg), "run",
                                                            "--headless", "--script", str(script),
                                                            "--duration", str(phases.end + 60),
                                                            "--rt-priority", str(GCS_RT_PRIORITY)])
        t_gcs = time.monotonic()
        if faults:
            assert blackbox is not None
            return _fault_flight(args, out, n, faults, phases, children, monitor, blackbox, netns, checkpoint)
        children.expected_exit.add("gcs")  # its exit ends this loop (a checkpoint between the two: a race)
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
        # ---- stage: what the recording says (fpr-log --assess, + the report)
        report = None if args.no_report else out / "report"
        a = _assessment(py, mcap, script, out, report, logs, children)  # + out/assessment.txt
        for line in a["lines"]:
            if line.startswith(("PASS", "FAIL")):
                log.info("%s", line)
        wall = time.monotonic() - t_start
        print(f"fpr-sitl demo: MCAP {mcap}")
        if report is not None:
            print(f"fpr-sitl demo: report {report / 'report.html'} (+ PNGs in {report})")
        print(f"fpr-sitl demo: logs {logs}/ ; checks {out / 'assessment.txt'}")
        if not a["passed"]:
            raise DemoError("checks", a["failure"] or "failed")
        hm = a["metrics"]
        nan = float("nan")
        print(f"fpr-sitl demo: PASSED in {wall:.0f} s ({n} agents): rose "
              f"{hm.get('z_max_m', 0) - hm.get('z_ground_m', 0):.2f} m, hold RMSE "
              f"roll {hm.get('hold_roll_rmse_deg', nan):.2f} / pitch {hm.get('hold_pitch_rmse_deg', nan):.2f}"
              f" / mean leg {hm.get('hold_mean_theta_rmse_deg', nan):.2f} deg, landed and disarmed", flush=True)
        return 0
    except DemoError as exc:
        handlers[0].handle(logging.makeLogRecord({"name": log.name, "levelno": logging.ERROR, "levelname": "ERROR",
                                                  "msg": f"demo failed at {exc}"}))
        children.stop_all()  # first, so that the ground station closes its MCAP
        for m in sorted(out.glob("*.mcap")):
            print(f"fpr-sitl demo: MCAP so far {m}; logs {logs}/", flush=True)
        print(f"fpr-sitl demo: FAILED at {exc}", file=sys.stderr, flush=True)
        return 2 if exc.stage in ("arguments", "script", "config") else 1
    finally:
        if blackbox is not None:
            blackbox.close()
        if monitor is not None:
            monitor.close()
        children.stop_all()
        if netns is not None:
            netns.close()
        signal.signal(signal.SIGINT, old[0])
        signal.signal(signal.SIGTERM, old[1])
        for h in handlers:
            log.removeHandler(h)
            h.close()
        log.propagate = True
