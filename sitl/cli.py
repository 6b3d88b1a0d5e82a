"""``fpr-sitl``: the FPR simulator (MuJoCo plant + PX4-like autopilots).

Subcommands::

    fpr-sitl lockstep --duration 12 --theta 45     # hover scenario, deterministic, fast
    fpr-sitl realtime --duration 600               # autopilots on UDP 14580+i → 14540+i for fpr-agent
    fpr-sitl scenario config/scenarios/hover-45.yaml
    fpr-sitl campaign config/campaigns/hover-robustness.yaml   # many runs on Dask (sitl/campaign.py)

``--autopilot builtin`` (default, in process), ``px4-sitl`` (PX4 SITL
instances on TCP 4560+i) or ``px4-hil:/dev/ttyACM0,...`` (Pixhawks with
SYS_HITL=1): PX4's simulator MAVLink API, ``sitl.hil``, docs/hil.md. An
external PX4 runs with ``realtime`` (it serves the offboard ports itself).
With a PX4 build (``--px4 DIR|TAR.GZ`` or ``FPR_PX4``), ``px4-sitl`` starts
one PX4 per quadrotor itself (:mod:`sitl.hil.fleet`), with the FPR
parameters at boot, waits until every PX4 is ready and stops PX4 first;
``lockstep`` then flies the hover on real PX4 too.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import time

import msgspec

from onboard.configfile import ConfigError
from onboard.model import FPRModel, load_robot
from sitl.autopilot.autopilot import Autopilot
from sitl.autopilot.mavlink_endpoint import MavlinkEndpoint
from sitl.config import SitlConfig, load_sitl_config
from sitl.lockstep import Simulation, run_realtime
from sitl.plant.plant import Plant

log = logging.getLogger("fpr-sitl")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fpr-sitl", description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="config/robot.yaml", help="robot YAML (default: %(default)s)")
    ap.add_argument("--sitl", default="config/sitl.yaml", help="simulator YAML (default: %(default)s)")
    ap.add_argument("--autopilot", default="builtin", metavar="builtin|px4-sitl|px4-hil:PORT,...",
                    help="builtin (default); px4-sitl: PX4 SITL on TCP 4560+i; px4-hil:/dev/ttyACM0,...: "
                         "Pixhawks with SYS_HITL=1 (docs/hil.md)")
    ap.add_argument("--hil", metavar="YAML", help="HIL simulator-interface settings (sitl.hil.config.HilConfig)")
    ap.add_argument("--px4", metavar="DIR|TAR.GZ",
                    help="px4-sitl: start PX4 from this build (bin/px4 + etc/, `make px4_sitl_default` output, "
                         "or a .tar.gz like ../shared/px4/px4_sitl.tar.gz; default $FPR_PX4); without one, "
                         "an external PX4 is expected")
    ap.add_argument("--px4-ready-timeout", type=float, default=60.0, metavar="S",
                    help="seconds for every started PX4 to be ready (default: %(default)s)")
    ap.add_argument("--vision", action="store_true",
                    help="PX4 fuses motion capture (ODOMETRY) instead of GPS (vision_odometry, EKF2_EV_CTRL)")
    ap.add_argument("--joint-offset", action="store_true", help="model the spherical-joint offset d, beta (2.3.3)")
    ap.add_argument("-v", "--verbose", action="store_true")
    sub = ap.add_subparsers(dest="cmd", required=True)
    lk = sub.add_parser("lockstep", help="fly the hover scenario in lockstep and print the errors")
    lk.add_argument("--duration", type=float, default=12.0, help="simulated seconds (default: %(default)s)")
    lk.add_argument("--theta", type=float, default=45.0, help="leg angle to hold [deg]")
    lk.add_argument("--climb", type=float, default=0.6, help="climb above the take-off height [m]")
    lk.add_argument("--json", action="store_true", help="print JSON")
    rt = sub.add_parser("realtime", help="run plant + autopilots on the wall clock, MAVLink on UDP")
    rt.add_argument("--duration", type=float, default=3600.0, help="seconds to run (default: %(default)s)")
    rt.add_argument("--speed", type=float, default=1.0, help="x real time (default: %(default)s)")
    rt.add_argument("--theta", type=float, default=45.0, help="initial leg angle on the ground [deg]")
    rt.add_argument("--remote-port-base", type=int, help="agents listen on this + i (default: config, 14540)")
    rt.add_argument("--local-port-base", type=int, help="autopilots bind this + i (default: config, 14580)")
    rt.add_argument("--robot-name", default="fpr", help="bus robot name for fpr/<robot>/sim/truth (default: %(default)s)")
    rt.add_argument("--bus-connect", action="append", default=[], metavar="ENDPOINT",
                    help="publish ground truth on zenoh, connecting to ENDPOINT (e.g. tcp/127.0.0.1:7447)")
    rt.add_argument("--truth-hz", type=float, default=20.0, help="ground-truth publication rate (default: %(default)s)")
    sc = sub.add_parser("scenario", help="run a YAML scenario with pass/fail criteria")
    sc.add_argument("file", help="scenario YAML (config/scenarios/*.yaml)")
    sc.add_argument("--json", action="store_true", help="print JSON")
    sc.add_argument("--mcap", help="record the run to this MCAP file (simulator clock)")
    from sitl.demo import add_parser as add_demo_parser  # fpr-sitl demo (sitl/demo.py)

    add_demo_parser(sub)
    from sitl.campaign_cli import add_parser as add_campaign_parser  # fpr-sitl campaign (sitl/campaign.py)

    add_campaign_parser(sub)
    return ap


def _load(args: argparse.Namespace) -> tuple[FPRModel, SitlConfig]:
    from sitl.hil.factory import parse_autopilot

    args.autopilot_spec = parse_autopilot(args.autopilot)
    spec = args.autopilot_spec
    args.px4_build_spec = (getattr(args, "px4", None) or os.environ.get("FPR_PX4", "").strip() or None) \
        if spec.kind == "px4-sitl" else None
    if getattr(args, "px4", None) and spec.kind != "px4-sitl":
        raise ConfigError(f"--px4 {args.px4}: only with --autopilot px4-sitl")
    if not spec.builtin and args.cmd != "realtime" and not (args.cmd in ("lockstep", "scenario") and args.px4_build_spec):
        why = ("give a PX4 build (--px4 DIR|TAR.GZ or FPR_PX4) so it can start PX4 itself"
               if args.cmd in ("lockstep", "scenario") and spec.kind == "px4-sitl" else
               "it commands the built-in autopilot directly; an external PX4 runs with `fpr-sitl realtime`")
        raise ConfigError(f"--autopilot {args.autopilot}: `{args.cmd}` runs only 'builtin' here ({why})")
    params = load_robot(args.robot)
    cfg = load_sitl_config(args.sitl)
    if args.joint_offset:
        cfg = msgspec.structs.replace(cfg, physics=msgspec.structs.replace(cfg.physics, joint_offset=True))
    return FPRModel(params), cfg


def _hil_config(args: argparse.Namespace):
    from sitl.hil.config import HilConfig, load_hil_config

    hil = load_hil_config(args.hil) if getattr(args, "hil", None) else HilConfig()
    if getattr(args, "vision", False):
        hil = msgspec.structs.replace(hil, vision_odometry=True)
    return hil


def _start_px4(args: argparse.Namespace, model: FPRModel, cfg: SitlConfig, hil, speed: float | None = None):
    """Resolve the build and start one PX4 per quadrotor (sitl.hil.fleet); one-line errors."""
    from sitl.hil.fleet import Px4Fleet
    from sitl.hil.px4_sitl import Px4Build

    build = Px4Build.resolve(args.px4_build_spec)
    try:
        log.info("starting %d PX4 SITL from %s", model.n, build.source)
        fleet = Px4Fleet.start(build, model.params, cfg, hil, speed_factor=speed)
    except BaseException:
        build.close()
        raise
    fleet.build = build  # closed with the fleet (unpacked tarball)
    return fleet


def _close_px4(fleet) -> None:
    if fleet is not None:
        try:
            fleet.close()  # PX4 first, then the simulator's TCP sockets
        finally:
            fleet.build.close()


def _build(model: FPRModel, cfg: SitlConfig) -> tuple[Plant, list[Autopilot], Simulation]:
    plant = Plant(model.params, cfg)
    aps = [Autopilot(i, model.params, cfg) for i in range(model.n)]
    return plant, aps, Simulation(plant, aps, cfg.autopilot.rate_hz)


def cmd_lockstep(args: argparse.Namespace) -> int:
    from sitl.scenarios.hover import fly_hover

    model, cfg = _load(args)
    fleet = cmds = None
    ready: list[float] = []
    try:
        if args.autopilot_spec.builtin:
            plant, aps, sim = _build(model, cfg)
            plant.reset_flat(args.theta)
        else:  # real PX4 in lockstep, commanded through the agent's MAVLink link (sitl.hil.offboard)
            from sitl.hil.offboard import Px4Commander

            hil = _hil_config(args)
            fleet = _start_px4(args, model, cfg, hil)
            plant = Plant(model.params, cfg)
            plant.reset_flat(args.theta)
            sim = Simulation(plant, fleet.clients, cfg.autopilot.rate_hz)
            ready = fleet.wait_ready(sim, args.px4_ready_timeout)
            ml = cfg.mavlink
            cmds = aps = [Px4Commander(i, sim, f"udp://127.0.0.1:{ml.remote_port_base + i}", ml.sysid_base + i)
                          for i in range(model.n)]
        t0 = time.perf_counter()
        res = fly_hover(sim, aps, model, duration_s=args.duration, theta_deg=args.theta, climb_m=args.climb)
        wall = time.perf_counter() - t0
        if cmds is not None and not res.armed_ok:
            why = "; ".join(f"quadrotor {c.index}: {c.last_refusal}" for c in cmds if c.last_refusal)
            log.error("PX4 refused: %s", why or "arm/offboard not accepted")
    except KeyboardInterrupt:
        return 130
    finally:
        for c in cmds or []:
            c.close()
        _close_px4(fleet)
    err = res.rmse(t0=min(args.duration - 1.0, 6.0))
    out = {"armed": res.armed_ok, "rmse": err, "sim_s": args.duration, "wall_s": wall,
           "real_time_factor": args.duration / wall, "autopilot": args.autopilot}
    if ready:
        out["px4_boot_to_ready_s"] = ready
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"hover theta={args.theta:.0f} deg ({args.autopilot}): roll {err['roll_deg']:.2f} deg, "
            f"pitch {err['pitch_deg']:.2f} deg, mean leg {err['mean_theta_deg']:.2f} deg, "
            f"position {100 * err['position_m']:.1f} cm RMSE; "
            f"{args.duration:.0f} s simulated in {wall:.1f} s ({args.duration / wall:.1f}x real time)"
        )
    return 0 if res.armed_ok else 1


def cmd_realtime(args: argparse.Namespace) -> int:
    model, cfg = _load(args)
    ml = cfg.mavlink
    if args.remote_port_base is not None or args.local_port_base is not None:
        from sitl.config import MavlinkConfig

        ml = MavlinkConfig(
            remote_host=ml.remote_host,
            remote_port_base=args.remote_port_base or ml.remote_port_base,
            local_port_base=args.local_port_base or ml.local_port_base,
            sysid_base=ml.sysid_base,
        )
        cfg = msgspec.structs.replace(cfg, mavlink=ml)
    fleet = None
    aps: list = []
    if args.autopilot_spec.builtin:
        plant, aps, sim = _build(model, cfg)
        plant.reset_flat(args.theta)
        eps = [MavlinkEndpoint(a) for a in aps]
    else:  # PX4 serves its offboard ports 14540+i itself (docs/hil.md)
        from sitl.hil.factory import close_clients, make_clients

        hil = _hil_config(args)
        eps = []

        def _interrupt(*_: object) -> None:  # SIGTERM while PX4 boots: stop like Ctrl-C, PX4 included
            raise KeyboardInterrupt

        signal.signal(signal.SIGTERM, _interrupt)
        try:  # before the wall clock starts; Ctrl-C here just stops
            if args.px4_build_spec:  # start PX4 ourselves
                fleet = _start_px4(args, model, cfg, hil, speed=args.speed if args.speed != 1.0 else None)
                aps = fleet.clients
            else:
                aps = make_clients(args.autopilot_spec, model.params, cfg, hil)
                for c in aps:
                    log.info("autopilot %d: waiting for PX4 on %s", c.index, c.link.name)
                    c.connect()
            plant = Plant(model.params, cfg)
            plant.reset_flat(args.theta)
            sim = Simulation(plant, aps, cfg.autopilot.rate_hz)
            if fleet is not None:  # booting in lockstep, as fast as PX4 answers
                fleet.wait_ready(sim, args.px4_ready_timeout)
        except (KeyboardInterrupt, OSError) as exc:
            if fleet is not None:
                _close_px4(fleet)
            else:
                close_clients(aps)
            if isinstance(exc, KeyboardInterrupt):
                return 130
            raise
    sim.every(1.0 / cfg.autopilot.rate_hz, lambda s: [e.poll(s.plant.time_usec) for e in eps])
    for e in eps:
        log.info("autopilot %d: sysid %d, UDP 127.0.0.1:%d -> %s:%d", e.ap.index, e.ap.sysid, e.local_port, *e.remote)
    bus = None
    if args.bus_connect:
        from onboard.bus.session import Bus, BusConfig
        from sitl.recording import publish_truth

        bus = Bus(BusConfig(robot=args.robot_name, connect=list(args.bus_connect))).open()
        key = publish_truth(sim, bus, args.robot_name, args.truth_hz)
        log.info("ground truth on %s at %.0f Hz", key, args.truth_hz)
    stopping = {"flag": False}

    def _stop(*_: object) -> None:
        stopping["flag"] = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    try:
        rtf = run_realtime(sim, args.duration, lambda: stopping["flag"], speed=args.speed)
    finally:
        for e in eps:
            e.close()
        from sitl.hil.factory import close_clients

        if fleet is not None:
            _close_px4(fleet)  # PX4 first, then the simulator's TCP sockets
        else:
            close_clients(aps)
            if args.autopilot_spec.kind == "px4-sitl":
                log.warning("stop the external PX4 instances too: PX4's sim_rcv thread spins at ~100 %% CPU "
                            "once the simulator has closed its TCP port (docs/hil.md)")
        if bus is not None:
            bus.close()
    log.info("stopped at t = %.1f s (%.2fx real time)", sim.time_s, rtf)
    print(f"fpr-sitl: ran {sim.time_s:.1f} s of simulated time at {rtf:.2f}x real time", flush=True)
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    from sitl.scenarios.runner import load_scenario, run_scenario

    model, cfg = _load(args)
    sc = load_scenario(args.file)
    build = None
    if args.autopilot_spec.kind == "px4-sitl":  # real PX4 in lockstep, flown by the shipped agents
        from sitl.hil.px4_sitl import Px4Build

        build = Px4Build.resolve(args.px4_build_spec)
    try:
        result = run_scenario(sc, model, cfg, mcap_path=args.mcap, px4=build,
                              hil=_hil_config(args) if build is not None else None)
    except KeyboardInterrupt:
        return 130
    finally:
        if build is not None:
            build.close()
    if args.json:
        print(json.dumps(msgspec.to_builtins(result)))
    else:
        for c in result.criteria:
            print(f"{'PASS' if c.passed else 'FAIL'} {c.name}: {c.value:.4g} (limit {c.limit:.4g})")
        print(f"{sc.name}: {'PASSED' if result.passed else 'FAILED'}")
    return 0 if result.passed else 1


def _cmd_demo(args: argparse.Namespace) -> int:
    from sitl.demo import cmd_demo

    return cmd_demo(args)


def _cmd_campaign(args: argparse.Namespace) -> int:
    from sitl.campaign_cli import cmd_campaign

    return cmd_campaign(args)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        return {"lockstep": cmd_lockstep, "realtime": cmd_realtime, "scenario": cmd_scenario, "demo": _cmd_demo,
                "campaign": _cmd_campaign}[args.cmd](args)
    except (ConfigError, OSError, ValueError) as exc:
        print(f"fpr-sitl: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
