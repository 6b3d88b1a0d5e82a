"""The onboard agent: one process per Raspberry Pi (``fpr-agent``).

A thin shell around the agent's logic, :class:`onboard.runtime.core.AgentCore`
(state machine, failsafes, estimator, controller, setpoints, ζ_i; no I/O):
PX4 over MAVLink (:class:`onboard.link.mavlink_link.MavLink`), peers and the
ground station over zenoh (:class:`onboard.bus.port.ZenohBusPort`), the
camera, and a fixed-rate loop (:mod:`onboard.runtime.loop`). Each tick is
:meth:`onboard.runtime.driver.AgentDriver.tick` — the same the lockstep
simulator runs with in-process ports.

    fpr-agent --config config/agents/uav1.yaml
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import math
import signal
import sys
import time
from dataclasses import dataclass

import msgspec

from onboard.bus.port import ZenohBusPort
from onboard.bus.session import Bus, BusError
from onboard.configfile import ConfigError
from onboard.estimation.camera import CameraError, CameraSource
from onboard.link.mavlink_link import MavLink
from onboard.link.transport import TransportError
from onboard.model import FPRModel, load_robot
from onboard.estimation.config import EstimationConfig
from onboard.runtime.config import AgentConfig, estimation_config, load_agent_config
from onboard.runtime.control_law import HoverHoldControl
from onboard.runtime.core import STATES, AgentCore
from onboard.runtime.driver import AgentDriver
from onboard.runtime.loop import Clock, ManualClock, MonotonicClock, RateLoop
from onboard.runtime.ports import ControlLaw, StateEstimator
from onboard.runtime.realtime import limit_blas_threads, lock_memory, set_realtime
from onboard.runtime.sensing import PlaceholderEstimator
from onboard.runtime.standby import AgentLock, LockHeld, default_lock_path
from onboard.runtime.types import LoopFigures

__all__ = ["Agent", "AgentParts", "build_agent", "prepare_agent", "main", "STATES"]

log = logging.getLogger("fpr.agent")

#: how often the loop writes its beat into the lock file [s]
_BEAT_S = 0.02


class Agent:
    """``fpr-agent``: the core, its driver and the Pi's ports; :meth:`run` loops :meth:`tick`."""

    def __init__(
        self,
        cfg: AgentConfig,
        estimator: StateEstimator,
        control: ControlLaw,
        *,
        n_agents: int,
        link: MavLink | None = None,
        bus: Bus | None = None,
        camera: CameraSource | None = None,
        clock: Clock | None = None,
        fallback: ControlLaw | None = None,
    ) -> None:
        self.cfg = cfg
        self.i = cfg.agent
        self.clock: Clock = clock or MonotonicClock()
        self.core = AgentCore(cfg, n_agents, estimator, control, fallback=fallback)
        self.link = link if link is not None else MavLink(cfg.link)
        self.bus = bus if bus is not None else Bus(cfg.bus, clock=self.clock.now)
        self.bus.open()
        self.port = ZenohBusPort(self.bus, self.i, n_agents)
        self.driver = AgentDriver(self.core, self.link, self.port, camera)
        self.loop = RateLoop(cfg.rate_hz, self.clock)
        self._t_loop = -math.inf

    @property
    def state(self) -> str:
        return self.core.state

    def tick(self, now: float) -> None:
        """One step at ``now`` (monotonic or simulator seconds); never raises."""
        if now - self._t_loop >= 1.0 / self.cfg.telemetry_hz:  # loop figures at telemetry rate only
            self._t_loop = now
            st = self.loop.stats
            self.driver.loop = LoopFigures(st.rate_hz, st.period_mean_s, st.jitter_p99_s, st.overruns)
        self.driver.tick(now)

    def run(self, max_ticks: int | None = None) -> None:
        self.loop.run(self.tick, max_ticks)

    def stop(self) -> None:
        self.loop.stop()

    def close(self) -> None:
        self.loop.stop()
        self.driver.close()


@dataclass
class AgentParts:
    """An agent before it touches a device: model, estimator and control law built
    (the slow part of a start: imports, detector, model), link, bus and camera not
    opened. A warm standby holds these while it waits (:mod:`onboard.runtime.standby`)."""

    cfg: AgentConfig
    n_agents: int
    estimator: StateEstimator
    control: ControlLaw
    camera: EstimationConfig | None
    clock: Clock | None = None
    #: the law flown while ``control`` raises (:meth:`DecentralizedControl.backup`)
    fallback: ControlLaw | None = None

    def start(self) -> Agent:
        """Open the camera, the link and the bus: the agent, ready to :meth:`Agent.run`."""
        cfg, est_cfg = self.cfg, self.camera
        camera: CameraSource | None = None
        bus_camera = None
        if est_cfg is not None:
            from onboard.estimation.camera import QueueCamera, open_camera

            # "sim": frames are pushed into the queue by an in-process simulator, or
            # (device "bus") arrive from the real-time simulator process over zenoh
            if est_cfg.camera.source == "sim" and est_cfg.camera.device == "bus":
                from onboard.bus.camera import ZenohCamera

                camera = bus_camera = ZenohCamera(cfg.agent)
            else:
                camera = QueueCamera(latest_only=True) if est_cfg.camera.source == "sim" else open_camera(est_cfg.camera)
        agent = Agent(cfg, self.estimator, self.control, n_agents=self.n_agents, camera=camera, clock=self.clock,
                      fallback=self.fallback)
        if bus_camera is not None:  # subscribes on the agent's own zenoh session
            bus_camera.attach(agent.bus.session, cfg.bus.robot)
        return agent


def prepare_agent(cfg: AgentConfig, clock: Clock | None = None, placeholder_control: bool = False) -> AgentParts:
    """The parts of an agent from its config: model, estimator, control law."""
    params = load_robot(cfg.robot_config)
    estimator: StateEstimator
    est_cfg = estimation_config(cfg)
    if est_cfg is None:
        estimator = PlaceholderEstimator(cfg.agent, math.radians(cfg.theta0_deg))
        log.warning("agent %d: no camera configured: using the %s", cfg.agent, PlaceholderEstimator.label)
    else:
        from onboard.runtime.sensing import MarkerPose, ZetaEstimator

        # the real-time loop detects markers in a worker thread (a frame's detection takes
        # milliseconds, a tick must not); on a simulator clock, in the loop (deterministic)
        pose = MarkerPose(params, cfg.agent, est_cfg, threaded=not isinstance(clock, ManualClock))
        estimator = ZetaEstimator(params, cfg.agent, pose)
    control: ControlLaw
    if cfg.gains_config is not None and not placeholder_control:
        from onboard.control.config import BatteryThrust, load_gains
        from onboard.runtime.control_law import DecentralizedControl

        control = DecentralizedControl(params, load_gains(cfg.gains_config), cfg.agent,
                                       BatteryThrust(cfg.battery.a_f, cfg.battery.b_f))
        fallback: ControlLaw | None = control.backup()
    else:
        control = HoverHoldControl(FPRModel(params), cfg.agent, cfg.battery.a_f, cfg.battery.b_f)
        fallback = None
        log.warning("agent %d: using the %s", cfg.agent, HoverHoldControl.label)
    return AgentParts(cfg, params.n, estimator, control, est_cfg, clock, fallback)


def build_agent(cfg: AgentConfig, clock: Clock | None = None, placeholder_control: bool = False) -> Agent:
    """An agent from its config: model, estimator, control law, camera, link, bus."""
    return prepare_agent(cfg, clock, placeholder_control).start()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="fpr-agent",
        description="FPR onboard agent: PX4 over MAVLink, peers and ground station over zenoh, "
        "fixed-rate estimation/control loop with failsafes.",
    )
    ap.add_argument("--config", required=True, help="agent config YAML (config/agents/uavN.yaml)")
    ap.add_argument("--rate", type=float, default=None, help="override rate_hz (1..250)")
    ap.add_argument("--duration", type=float, default=None, help="stop after this many seconds (after --warmup)")
    ap.add_argument("--warmup", type=float, default=0.0,
                    help="reset the loop statistics after this many seconds (benchmarks)")
    ap.add_argument("--placeholder-control", action="store_true",
                    help="use the placeholder hover-thrust controller instead of onboard.control")
    ap.add_argument("--rt-priority", type=int, default=None,
                    help="override realtime_priority (SCHED_FIFO 1..99, 0 = off)")
    ap.add_argument("--standby", action="store_true",
                    help="if another process commands this link, wait ready and take over the moment it dies "
                         "(a warm standby: docs/failsafes.md); without it, a second process is refused")
    ap.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    args = ap.parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        cfg = load_agent_config(args.config)
        overrides = {k: v for k, v in (("rate_hz", args.rate), ("realtime_priority", args.rt_priority)) if v is not None}
        if overrides:
            from onboard.configfile import convert

            raw = msgspec.to_builtins(cfg)
            raw.update(overrides)
            cfg = convert(raw, AgentConfig, f"{args.config} (command line)")
        # process set-up for a steady loop (onboard.runtime.realtime); the
        # priority is set before the bus opens, so zenoh's threads inherit it
        limit_blas_threads(cfg.blas_threads)
        lock = AgentLock(cfg.lock_file or default_lock_path(cfg.link.url))
        try:
            lock.acquire()
        except LockHeld as held:
            if not args.standby:
                raise LockHeld(f"agent {cfg.agent}: another process commands {cfg.link.url} ({held}); "
                               "--standby waits to take over") from None
            # a standby prepares at normal priority: at the loop's SCHED_FIFO its imports
            # would take the CPU from the agent it stands by (0.5 s stalls in the demo)
            parts = prepare_agent(cfg, placeholder_control=args.placeholder_control)
            log.info("agent %d: standby, ready: waiting for %s (%s)", cfg.agent, lock.path, held)
            lock.acquire(wait=True, watchdog_s=cfg.standby_watchdog_s)
            t_over = time.monotonic()
            set_realtime(cfg.realtime_priority)
            agent = parts.start()
            log.info("agent %d: standby taking over %s (link, bus, camera open in %.3f s)",
                     cfg.agent, cfg.link.url, time.monotonic() - t_over)
        else:
            set_realtime(cfg.realtime_priority)
            agent = build_agent(cfg, placeholder_control=args.placeholder_control)
        gc.freeze()  # startup objects out of the collector's way: shorter GC pauses in the loop
        if cfg.lock_memory:
            lock_memory()
    except (ConfigError, BusError, TransportError, CameraError, LockHeld, OSError, ValueError) as exc:
        print(f"fpr-agent: {exc}", file=sys.stderr)
        return 2
    stop_at = None if args.duration is None else time.monotonic() + args.warmup + args.duration

    def _stop(*_a: object) -> None:
        agent.stop()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    t_start = time.monotonic()
    warm = {"pending": args.warmup > 0}
    beat = {"t": -math.inf}

    def tick(now: float) -> None:
        agent.tick(now)
        if now - beat["t"] >= _BEAT_S:  # alive, for a standby's watchdog (onboard.runtime.standby)
            beat["t"] = now
            lock.beat(now)
        if warm["pending"] and now - t_start >= args.warmup:
            warm["pending"] = False
            agent.loop.reset_stats()
        if stop_at is not None and now >= stop_at:
            agent.stop()

    try:
        agent.loop.run(tick)
    finally:
        log.info("agent %d: loop stats %s", cfg.agent, json.dumps(agent.loop.stats.summary()))
        agent.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
