"""The real-time simulator process of the demo: ``fpr-sitl realtime`` plus cameras over zenoh.

Plant + PX4-like autopilots paced to the wall clock, MAVLink on UDP
(autopilot i: 127.0.0.1:local+i → agent at remote+i, as ``fpr-sitl
realtime``), ground truth on ``fpr/<robot>/sim/truth`` and — the addition —
each agent's synthetic camera (:mod:`sitl.camera`: the marker rendered from
the true poses with that agent's intrinsics/extrinsics, noise, blur, lighting,
dropouts, latency) published raw (``mono8``) on
``fpr-camera/<robot>/agent/<i>/image`` (:mod:`onboard.bus.camera`) for the
agents' :class:`~onboard.bus.camera.ZenohCamera`.

Frame stamps: the capture instant on CLOCK_MONOTONIC (the agents' clock on
this machine), i.e. the wall time at delivery minus the simulated latency.

    python -m sitl.demo_sim --agent-config a1.yaml --agent-config a2.yaml --agent-config a3.yaml \\
        --bus-connect tcp/127.0.0.1:7447 --duration 120

(Started by ``fpr-sitl demo``; this module exists so that ``sitl/cli.py``'s
``realtime`` command stays as it is.)
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time

import msgspec

from onboard.bus.session import BusError
from onboard.configfile import ConfigError

log = logging.getLogger("fpr-sitl.demo-sim")

__all__ = ["main", "build_parser"]


class _MonotonicSink:
    """A :class:`sitl.camera.SimCamera` sink: restamps simulator time to CLOCK_MONOTONIC."""

    def __init__(self, pub, plant, speed: float) -> None:  # noqa: ANN001
        self.pub, self.plant, self.speed = pub, plant, speed

    def push(self, image, stamp_s: float, seq: int | None = None) -> None:  # noqa: ANN001
        age = max(0.0, (self.plant.time_s - stamp_s) / self.speed)
        self.pub.push(image, time.monotonic() - age, seq)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m sitl.demo_sim", description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="config/robot.yaml")
    ap.add_argument("--sitl", default="config/sitl.yaml")
    ap.add_argument("--autopilot", default="builtin", choices=["builtin", "px4-sitl"])
    ap.add_argument("--px4", metavar="DIR|TAR.GZ", help="px4-sitl: the PX4 build to start (default $FPR_PX4)")
    ap.add_argument("--px4-tcp-port-base", type=int, help="px4-sitl: PX4 i connects to TCP this + i (default 4560)")
    ap.add_argument("--px4-ready-timeout", type=float, default=60.0)
    ap.add_argument("--joint-offset", action="store_true")
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--theta", type=float, default=45.0, help="initial leg angle on the ground [deg]")
    ap.add_argument("--remote-port-base", type=int, help="agents listen on this + i")
    ap.add_argument("--local-port-base", type=int, help="autopilots bind this + i")
    ap.add_argument("--robot-name", default="fpr")
    ap.add_argument("--bus-connect", action="append", default=[], metavar="ENDPOINT")
    ap.add_argument("--bus-listen", action="append", default=[], metavar="ENDPOINT")
    ap.add_argument("--bus-no-gossip", action="store_true",
                    help="gossip scouting off (the demo's full mesh: docs/failsafes.md, Bus)")
    ap.add_argument("--bus-insecure", action="store_true",
                    help="allow a bus beyond loopback without TLS (the demo's private network namespaces)")
    ap.add_argument("--truth-hz", type=float, default=20.0)
    ap.add_argument("--agent-config", action="append", default=[], metavar="YAML",
                    help="agent i's config (its camera/marker sections give the rendered camera); one per agent")
    ap.add_argument("--no-cameras", action="store_true", help="do not render/publish camera frames")
    ap.add_argument("--camera-encoding", choices=["mono8", "png", "jpeg"], default="mono8")
    ap.add_argument("--rt-priority", type=int, default=0, metavar="N",
                    help="SCHED_FIFO priority of the plant and its autopilots (inherited by the bus threads and PX4 "
                         "SITL), 0: normal scheduling. The world and the autopilots' own computers do not wait "
                         "for a busy machine: at normal priority a loaded 2-core machine stalled the whole "
                         "simulator > 0.5 s, every agent saw its PX4 link lost")
    ap.add_argument("-v", "--verbose", action="store_true")
    return ap


def run(args: argparse.Namespace) -> int:
    from onboard.bus.camera import CameraPublisher
    from onboard.bus.session import Bus, BusConfig
    from onboard.estimation.config import CameraConfig, MarkerConfig
    from onboard.runtime.config import load_agent_config
    from sitl.autopilot.mavlink_endpoint import MavlinkEndpoint
    from sitl.camera import attach_cameras
    from onboard.model import FPRModel, load_robot
    from sitl.autopilot.autopilot import Autopilot
    from sitl.config import MavlinkConfig, load_sitl_config
    from sitl.lockstep import Simulation, run_realtime
    from sitl.plant.plant import Plant
    from sitl.recording import publish_truth

    from onboard.runtime.realtime import set_realtime

    set_realtime(args.rt_priority)  # before the bus and PX4 start: their threads inherit it
    model = FPRModel(load_robot(args.robot))
    cfg = load_sitl_config(args.sitl)
    if args.joint_offset:
        cfg = msgspec.structs.replace(cfg, physics=msgspec.structs.replace(cfg.physics, joint_offset=True))
    ml = cfg.mavlink
    cfg = msgspec.structs.replace(cfg, mavlink=MavlinkConfig(
        remote_host=ml.remote_host,
        remote_port_base=args.remote_port_base or ml.remote_port_base,
        local_port_base=args.local_port_base or ml.local_port_base,
        sysid_base=ml.sysid_base,
    ))
    plant = Plant(model.params, cfg)
    plant.reset_flat(args.theta)
    fleet = None
    eps: list = []
    if args.autopilot == "px4-sitl":  # one real PX4 SITL per quadrotor, started and stopped here
        from sitl.hil.config import HilConfig
        from sitl.hil.fleet import Px4Fleet
        from sitl.hil.px4_sitl import Px4Build, default_build_spec

        build = Px4Build.resolve(args.px4 or default_build_spec())
        hil = HilConfig() if args.px4_tcp_port_base is None else HilConfig(tcp_port_base=args.px4_tcp_port_base)
        try:
            fleet = Px4Fleet.start(build, model.params, cfg, hil)
        except BaseException:
            build.close()
            raise
        fleet.build = build
        sim = Simulation(plant, fleet.clients, cfg.autopilot.rate_hz)
        try:
            ready = fleet.wait_ready(sim, args.px4_ready_timeout)
        except BaseException:
            _close_fleet(fleet)
            raise
        log.info("PX4 x%d ready (%s s simulated); offboard ports UDP %d.. -> agents %d..", model.n,
                 ", ".join(f"{t:.1f}" for t in ready), cfg.mavlink.local_port_base, cfg.mavlink.remote_port_base)
    else:
        aps = [Autopilot(i, model.params, cfg) for i in range(model.n)]
        sim = Simulation(plant, aps, cfg.autopilot.rate_hz)
        eps = [MavlinkEndpoint(a) for a in aps]
        sim.every(1.0 / cfg.autopilot.rate_hz, lambda s: [e.poll(s.plant.time_usec) for e in eps])
        for e in eps:
            log.info("autopilot %d: sysid %d, UDP 127.0.0.1:%d -> %s:%d", e.ap.index, e.ap.sysid, e.local_port, *e.remote)
    bus = Bus(BusConfig(robot=args.robot_name, connect=list(args.bus_connect),
                        listen=list(args.bus_listen) or ["tcp/127.0.0.1:0"], gossip=not args.bus_no_gossip,
                        insecure=args.bus_insecure)).open()
    key = publish_truth(sim, bus, args.robot_name, args.truth_hz)
    log.info("ground truth on %s at %.0f Hz", key, args.truth_hz)
    pubs: list[CameraPublisher] = []
    cams = []
    if not args.no_cameras:
        if args.agent_config and len(args.agent_config) != model.n:
            raise ConfigError(f"--agent-config given {len(args.agent_config)} times for a robot with {model.n} legs")
        cam_cfgs: list[CameraConfig] = []
        marker = MarkerConfig()
        for i in range(model.n):
            if args.agent_config:
                ac = load_agent_config(args.agent_config[i])
                if ac.agent != i:
                    raise ConfigError(f"{args.agent_config[i]}: agent {ac.agent}, expected {i} (give them in order)")
                cam_cfgs.append(ac.camera or CameraConfig())
                marker = ac.marker
            else:
                cam_cfgs.append(CameraConfig())
        pubs = [CameraPublisher(bus.session, args.robot_name, i, args.camera_encoding) for i in range(model.n)]
        sinks = [_MonotonicSink(p, plant, args.speed) for p in pubs]
        cam_sim = msgspec.structs.replace(cfg.cameras, enabled=True)
        cams = attach_cameras(sim, cam_cfgs, marker, cam_sim, sinks)  # type: ignore[arg-type]
        log.info("cameras: %d x %.0f Hz %dx%d %s on %s", model.n, cam_sim.rate_hz, cam_cfgs[0].width_px,
                 cam_cfgs[0].height_px, args.camera_encoding, pubs[0].key.replace("/0/", "/<i>/"))
    stopping = {"flag": False}

    def _stop(*_: object) -> None:
        stopping["flag"] = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    t0 = time.monotonic()
    try:
        rtf = run_realtime(sim, args.duration, lambda: stopping["flag"], speed=args.speed)
    finally:
        _close_fleet(fleet)  # PX4 first, then the simulator's sockets
        for e in eps:
            e.close()
        for p in pubs:
            p.close()
        bus.close()
    wall = time.monotonic() - t0
    for cam, pub in zip(cams, pubs):
        log.info("camera %d: %d captured, %d dropped (simulated), %d occluded, %d published (%.1f MB/s), %d errors",
                 cam.index, cam.captured, cam.dropped, cam.occluded, pub.published, pub.bytes / max(wall, 1e-9) / 1e6,
                 pub.errors)
    print(f"fpr-sitl demo-sim: ran {sim.time_s:.1f} s of simulated time at {rtf:.2f}x real time", flush=True)
    return 0


def _close_fleet(fleet) -> None:  # noqa: ANN001 - Px4Fleet | None
    if fleet is not None:
        try:
            fleet.close()
        finally:
            fleet.build.close()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        return run(args)
    except (ConfigError, OSError, ValueError, BusError) as exc:
        print(f"fpr-sitl demo-sim: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
