"""The onboard agent: one process per Raspberry Pi (``fpr-agent``).

Wires PX4 (MAVLink, :mod:`onboard.link`), peers and the ground station
(zenoh, :mod:`onboard.bus`), a state estimator and a controller
(:mod:`onboard.runtime.interfaces`) in a fixed-rate loop
(:mod:`onboard.runtime.loop`), with a state machine driven by ground-station
commands and the failsafes of :mod:`onboard.runtime.failsafe`::

    link_down -> ready -> armed -> offboard -> landing -> disarmed
        (arm)     (offboard)  (land)    (touchdown: disarm)

Each tick (:meth:`Agent.tick`, also callable directly by a lockstep simulator):
poll PX4, handle commands, estimate, choose C/NC and the reference, control,
stream SET_ATTITUDE_TARGET (only while PX4 is alive), publish ζ_i (4.36) and,
at ``telemetry_hz``, the telemetry with the loop statistics.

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

from onboard.bus import keys
from onboard.messages import AgentInfo, AgentTelemetry, Command, CommandAck, Teleop
from onboard.bus.session import Bus, BusError
from onboard.configfile import ConfigError
from onboard.estimation.camera import CameraError
from onboard.link.mavlink_link import MavLink, PendingCommand, VehicleState
from onboard.link.transport import TransportError
from onboard.model import FPRModel, load_robot
from onboard.model.rotations import quat_to_euler_zyx
from onboard.runtime.config import AgentConfig, estimation_config, load_agent_config
from onboard.runtime.failsafe import Supervisor
from onboard.runtime.interfaces import (
    Controller,
    HoverHoldController,
    OwnEstimate,
    PlaceholderEstimator,
    Reference,
    StateEstimator,
)
from onboard.runtime.loop import Clock, MonotonicClock, RateLoop
from onboard.runtime.realtime import limit_blas_threads, lock_memory, set_realtime

__all__ = ["Agent", "main", "STATES"]

log = logging.getLogger("fpr.agent")

STATES = ("link_down", "ready", "armed", "offboard", "landing", "disarmed")
_ON_GROUND = 1  # MAV_LANDED_STATE_ON_GROUND
_IN_AIR = 2


@dataclass
class _Action:
    """A ground-station command being carried out (ack when PX4 answers)."""

    cmd: Command
    pending: PendingCommand | None
    t_start: float
    target_state: str


class Agent:
    """One agent. ``tick(now)`` is the whole step; :meth:`run` loops it."""

    def __init__(
        self,
        cfg: AgentConfig,
        estimator: StateEstimator,
        controller: Controller,
        *,
        n_agents: int,
        link: MavLink | None = None,
        bus: Bus | None = None,
        clock: Clock | None = None,
    ) -> None:
        self.cfg = cfg
        self.i = cfg.agent
        self.n = n_agents
        if not 0 <= self.i < n_agents:
            raise ValueError(f"agent index {self.i} out of range for a robot with {n_agents} legs")
        self.clock: Clock = clock or MonotonicClock()
        self.estimator = estimator
        self.controller = controller
        self.link = link if link is not None else MavLink(cfg.link)
        self.bus = bus if bus is not None else Bus(cfg.bus, clock=self.clock.now)
        self.bus.open()
        self.loop = RateLoop(cfg.rate_hz, self.clock)
        self.sup = Supervisor(cfg.failsafe, n_agents, self.i, math.radians(cfg.theta0_deg))
        self.state = "link_down"
        self.robot = cfg.bus.robot
        r = self.robot
        self._info_keys = [keys.agent_info(r, j) for j in range(n_agents)]
        self._teleop_key = keys.teleop(r)
        # polled: decoded on this thread each tick, no zenoh thread takes the GIL
        self.peers_in = self.bus.inbox(keys.all_agents(r, "info"), AgentInfo, polled=True)
        self.teleop_in = self.bus.inbox(keys.teleop(r), Teleop, polled=True)
        self.cmd_in = self.bus.inbox(keys.command(r), Command, polled=True, queue=64, restart_after_s=0.0)
        self.info_out = self.bus.publisher(keys.agent_info(r, self.i), AgentInfo)
        self.telem_out = self.bus.publisher(keys.agent_telemetry(r, self.i), AgentTelemetry)
        self.ack_out = self.bus.publisher(keys.agent_ack(r, self.i), CommandAck)
        self.token = self.bus.token(keys.agent_alive(r, self.i))
        self._seq_info = self._seq_telem = self._seq_ack = 0
        self._actions: list[_Action] = []
        self._acked: dict[int, CommandAck] = {}
        self._t_telem = -math.inf
        self._t_state = 0.0
        self._land_reason = ""
        self._t_touchdown = -math.inf
        self._f_max = 0.0
        self._last_thrust = 0.0
        self._last_u = 0.0
        self._last_own: OwnEstimate | None = None
        self._comm = "NC"
        self._holding = False
        self._teleop_fresh = False
        self.alerts: set[str] = set()
        for part in (estimator, controller):  # make stand-ins visible to the operator
            label = str(getattr(part, "label", ""))
            if "placeholder" in label.lower():
                self.alerts.add(label.split(" (")[0])
        self.controller_errors = 0
        self.tick_errors = 0
        self.estimator_errors = 0
        self.mismatched_info = 0
        self.setpoints_sent = 0

    # -- lifecycle -----------------------------------------------------------
    def close(self) -> None:
        self.loop.stop()
        self.bus.close()
        self.link.close()

    def run(self, max_ticks: int | None = None) -> None:
        self.loop.run(self.tick, max_ticks)

    def stop(self) -> None:
        self.loop.stop()

    # -- state ---------------------------------------------------------------
    def _set_state(self, now: float, new: str, why: str) -> None:
        if new != self.state:
            log.info("agent %d: %s -> %s (%s)", self.i, self.state, new, why)
            if new == "offboard":
                reset = getattr(self.controller, "reset", None)
                if callable(reset):  # no integrator wound up on the ground
                    reset()
            self.state = new
            self._t_state = now

    def _event(self, text: str, level: int = logging.WARNING) -> None:
        log.log(level, "agent %d: %s", self.i, text)

    # -- the tick ------------------------------------------------------------
    def tick(self, now: float) -> None:
        """One step at ``now`` (monotonic or simulator seconds). Never raises:
        an unexpected error is logged, counted in ``tick_errors`` and the next
        tick runs normally (PX4's offboard timeout covers a missed setpoint)."""
        try:
            self._tick(now)
        except Exception:  # noqa: BLE001 - a traceback must never end the loop
            self.tick_errors += 1
            if self.tick_errors == 1 or self.tick_errors % 100 == 0:
                log.exception("agent %d: tick failed (%d so far)", self.i, self.tick_errors)
            self.alerts.add("tick errors")

    def _tick(self, now: float) -> None:
        vs = self.link.poll(now)
        for ev in self.link.take_events():
            self._event(ev)
        self._track_link(now, vs)
        for rec in self.cmd_in.drain():
            self._on_command(now, rec.msg, vs)
        self._service_actions(now, vs)
        self._track_px4(now, vs)

        own = self._estimate(now, vs)
        peers = self._peers(now)
        tele = self.teleop_in.latest(self._teleop_key)
        ref, self._teleop_fresh = self.sup.reference(
            now, tele.msg if tele else None, tele.t_rx if tele else None, own, peers
        )
        ref = self._failsafe_reference(now, own, ref)
        self._comm = self.sup.comm_mode(now, peers, ref.comm_mode)
        ref.comm_mode = self._comm
        for ev in self.sup.take_events():
            self._event(ev)
        self._control(now, own, peers, ref, vs)
        self._publish(now, own, vs)

    def _track_link(self, now: float, vs: VehicleState) -> None:
        if not vs.alive:
            if self.state != "link_down":
                self._set_state(now, "link_down", "PX4 link lost: stopped commanding")
            self.alerts.add("PX4 link down")
            return
        self.alerts.discard("PX4 link down")
        if self.state == "link_down":
            self._set_state(now, "armed" if vs.armed else "ready", "PX4 link up")
        if vs.params.get("MC_BAT_SCALE_EN") == 1:
            self.alerts.add("MC_BAT_SCALE_EN=1: double battery compensation")

    def _track_px4(self, now: float, vs: VehicleState) -> None:
        """Follow what PX4 does on its own (failsafes, auto-disarm)."""
        # only a heartbeat received after our last transition tells PX4's new state
        if not vs.alive or vs.t_heartbeat <= self._t_state or self._actions:
            return
        if self.state in ("armed", "offboard", "landing") and not vs.armed:
            self._set_state(now, "disarmed", "PX4 disarmed")
        elif self.state == "offboard" and not vs.offboard:
            self._event(f"PX4 left OFFBOARD (now {vs.mode})")
            self._set_state(now, "armed", f"PX4 mode {vs.mode}")
        elif self.state in ("ready", "disarmed") and vs.armed:
            self._set_state(now, "armed", "PX4 armed")
        if self.state == "landing" and vs.landed_state == _ON_GROUND and now - self._t_touchdown >= 1.0:
            self._t_touchdown = now
            p = self.link.disarm(now)
            self._actions.append(_Action(Command(id=-1, action="disarm"), p, now, "disarmed"))
            self._event("touchdown: disarming", logging.INFO)

    def _estimate(self, now: float, vs: VehicleState) -> OwnEstimate | None:
        try:
            own = self.estimator.update(now, vs)
        except Exception as exc:  # noqa: BLE001 - estimation errors must not kill the loop
            self.estimator_errors += 1
            if self.estimator_errors == 1 or self.estimator_errors % 100 == 0:
                log.exception("agent %d: estimator failed (%d): %s", self.i, self.estimator_errors, exc)
            own = None
        if own is not None:
            self._last_own = own
        return own

    def _peers(self, now: float) -> list[AgentInfo | None]:
        out: list[AgentInfo | None] = []
        timeout = self.cfg.failsafe.peer_timeout_s
        for j, key in enumerate(self._info_keys):
            if j == self.i:
                out.append(None)
                continue
            z = self.peers_in.fresh(key, now, timeout)
            if z is not None and z.agent != j:
                self.mismatched_info += 1
                z = None
            out.append(z if z is not None and z.valid else None)
        return out

    def _failsafe_reference(self, now: float, own: OwnEstimate | None, ref: Reference) -> Reference:
        action = self.sup.marker(now, own)
        self._holding = action != "ok"
        if action == "ok":
            self.alerts.discard("marker stale")
        else:
            self.alerts.add("marker stale")
        if action == "descend" and self.state == "offboard":
            self._land_reason = "marker lost"
            self._set_state(now, "landing", f"marker stale > {self.cfg.failsafe.descent_after_s:g} s: controlled descent")
        if self.state == "landing":
            if action == "ok":
                self.sup.hold_reference(ref)
            return self.sup.descent_reference(ref)
        if action == "hold" or action == "descend":
            return self.sup.hold_reference(ref)
        return ref

    def _control(self, now: float, own: OwnEstimate | None, peers, ref: Reference, vs: VehicleState) -> None:
        if not vs.alive or own is None or self.state in ("link_down",):
            return
        try:
            sp = self.controller.step(now, own, peers, ref, vs)
        except Exception as exc:  # noqa: BLE001 - count, alert, send nothing this tick
            self.controller_errors += 1
            self.alerts.add("controller error")
            if self.controller_errors == 1 or self.controller_errors % 100 == 0:
                log.exception("agent %d: controller failed (%d): %s", self.i, self.controller_errors, exc)
            return
        self.alerts.discard("controller error")
        if self.link.send_attitude_target(now, sp.q_local, sp.thrust_norm):
            self.setpoints_sent += 1
            self._last_thrust = sp.thrust_n
            self._last_u = sp.thrust_norm
            self._f_max = sp.f_max_n

    # -- commands ------------------------------------------------------------
    def _ack(self, now: float, cmd: Command, result: str, reason: str = "") -> None:
        self._seq_ack += 1
        ack = CommandAck(
            id=cmd.id, agent=self.i, action=cmd.action, result=result,  # type: ignore[arg-type]
            state=self.state, reason=reason, stamp_s=now, seq=self._seq_ack,  # type: ignore[arg-type]
        )
        if cmd.id >= 0:
            self._acked[cmd.id] = ack
            if len(self._acked) > 256:
                self._acked.pop(next(iter(self._acked)))
            self.ack_out.put(ack)
        level = logging.INFO if result == "accepted" else logging.WARNING
        log.log(level, "agent %d: command %d %s %s%s", self.i, cmd.id, cmd.action, result, f" ({reason})" if reason else "")

    def _on_command(self, now: float, cmd: Command, vs: VehicleState) -> None:
        if not cmd.addresses(self.i):
            return
        if cmd.id in self._acked:  # GCS resent it: answer again (new seq), do not redo
            self._seq_ack += 1
            self.ack_out.put(msgspec.structs.replace(self._acked[cmd.id], seq=self._seq_ack, stamp_s=now))
            return
        if any(a.cmd.id == cmd.id for a in self._actions):
            return
        st, a = self.state, cmd.action
        if st == "link_down":
            return self._ack(now, cmd, "rejected", "PX4 link down")
        if a == "kill":
            for x in self._actions:
                if x.cmd.id >= 0:
                    self._ack(now, x.cmd, "failed", "superseded by kill")
            self._actions = [_Action(cmd, self.link.disarm(now, force=True), now, "disarmed")]
            return None
        if any(x.cmd.id >= 0 for x in self._actions):
            return self._ack(now, cmd, "rejected", f"busy with {self._actions[0].cmd.action}")
        if a == "arm":
            if st not in ("ready", "disarmed"):
                return self._ack(now, cmd, "rejected", f"cannot arm in state {st}")
            self._actions.append(_Action(cmd, self.link.arm(now), now, "armed"))
        elif a == "offboard":
            if st != "armed":
                return self._ack(now, cmd, "rejected", f"offboard needs state armed, not {st}")
            self._actions.append(_Action(cmd, None, now, "offboard"))  # sent once the stream runs
        elif a == "land":
            if st == "offboard":
                self._land_reason = "commanded"
                self._set_state(now, "landing", "land command")
                return self._ack(now, cmd, "accepted")
            if st == "landing":
                return self._ack(now, cmd, "accepted", "already landing")
            if st == "armed" and vs.landed_state != _IN_AIR:  # on the ground: just disarm
                self._actions.append(_Action(cmd, self.link.disarm(now), now, "disarmed"))
                return None
            if st == "armed":  # flying but not in OFFBOARD (PX4 took over): PX4 lands itself
                self._actions.append(_Action(cmd, self.link.land(now), now, "landing"))
                return None
            return self._ack(now, cmd, "rejected", f"cannot land in state {st}")
        elif a == "disarm":
            if st in ("ready", "disarmed"):
                return self._ack(now, cmd, "accepted", "already disarmed")
            if vs.landed_state == _IN_AIR:
                return self._ack(now, cmd, "rejected", "in the air: use land (or kill)")
            self._actions.append(_Action(cmd, self.link.disarm(now), now, "disarmed"))
        return None

    def _service_actions(self, now: float, vs: VehicleState) -> None:
        keep: list[_Action] = []
        for act in self._actions:
            if act.pending is None:  # offboard waiting for the setpoint stream
                if self.link.setpoint_stream_running(now):
                    act.pending = self.link.set_offboard(now)
                elif now - act.t_start > self.cfg.failsafe.offboard_wait_s:
                    self._ack(now, act.cmd, "failed", "setpoint stream did not start")
                    continue
                keep.append(act)
                continue
            p = act.pending
            if not p.done:
                keep.append(act)
                continue
            if p.accepted:
                self._set_state(now, act.target_state, f"{act.cmd.action} acknowledged by PX4")
                self._ack(now, act.cmd, "accepted")
            else:
                self._ack(now, act.cmd, "failed", f"PX4: {p.describe()}")
        self._actions = keep

    # -- output --------------------------------------------------------------
    def _publish(self, now: float, own: OwnEstimate | None, vs: VehicleState) -> None:
        if own is not None:
            self._seq_info += 1
            try:
                r, p, _ = quat_to_euler_zyx(own.q_p_fp)
                info = AgentInfo(
                    agent=self.i, theta_rad=own.theta, v_fp_mps=own.v_fp, q_fp=own.q_fp,
                    thrust_n=max(0.0, self._last_thrust), platform_rp_rad=(float(r), float(p)),
                    valid=not self._holding, stamp_s=now, seq=self._seq_info,
                )
            except (ValueError, TypeError) as exc:  # an estimate that is not a valid ζ
                self.estimator_errors += 1
                log.debug("agent %d: invalid zeta not published: %s", self.i, exc)
            else:
                self.info_out.put(info)
        if now - self._t_telem >= 1.0 / self.cfg.telemetry_hz:
            self._t_telem = now
            self.telem_out.put(self.telemetry(now, vs, own))

    def telemetry(self, now: float, vs: VehicleState, own: OwnEstimate | None = None) -> AgentTelemetry:
        own = own or self._last_own
        st = self.loop.stats
        self._seq_telem += 1
        alerts = sorted(self.alerts)
        peers = self._peers(now)
        if any(p is None for j, p in enumerate(peers) if j != self.i):
            alerts.append("peers stale: NC")
        if not self._teleop_fresh:
            alerts.append("teleop silent: holding chi")
        drops = self.peers_in.drops.total + self.teleop_in.drops.total + self.cmd_in.drops.total
        return AgentTelemetry(
            agent=self.i, state=self.state, link_ok=vs.alive, px4_mode=vs.mode, armed=vs.armed,  # type: ignore[arg-type]
            battery_v=_finite(vs.battery_v), battery_remaining=_finite(vs.battery_remaining, -1.0),
            mc_bat_scale_en=int(vs.params.get("MC_BAT_SCALE_EN", -1)),
            link_rx_dropped=sum(self.link.drops.values()),
            f_max_n=_finite(self._f_max),
            detection_rate_hz=_finite(own.detection_rate_hz if own else 0.0),
            marker_age_s=_finite(own.marker_age_s if own else -1.0, -1.0),
            ekf_stale=bool(own.ekf_stale) if own else True,
            comm_mode=self._comm,  # type: ignore[arg-type]
            peers_fresh=[j for j, p in enumerate(peers) if p is not None],
            holding=self._holding, teleop_fresh=self._teleop_fresh, thrust_norm=_finite(self._last_u),
            quat_enu_flu=_unit_quat(vs.q_enu_flu), acc_z_mps2=_finite(vs.accel_flu[2]),
            v_enu_mps=_vec3(vs.v_enu), p_enu_m=_vec3(vs.p_enu),
            loop_rate_hz=st.rate_hz, loop_period_mean_s=st.period_mean_s, loop_jitter_p99_s=st.jitter_p99_s,
            loop_overruns=st.overruns, bus_rx_dropped=drops, alerts=alerts, stamp_s=now, seq=self._seq_telem,
        )


def _finite(x: float, default: float = 0.0) -> float:
    return float(x) if isinstance(x, (int, float)) and math.isfinite(x) else default


def _vec3(v: tuple[float, ...]) -> tuple[float, float, float]:
    return (_finite(v[0]), _finite(v[1]), _finite(v[2]))


def _unit_quat(q: tuple[float, ...]) -> tuple[float, float, float, float]:
    """The link's attitude (w first), normalised; identity if unusable."""
    c = [_finite(x) for x in q]
    n = math.sqrt(sum(x * x for x in c))
    if len(c) != 4 or n < 0.5:
        return (1.0, 0.0, 0.0, 0.0)
    return (c[0] / n, c[1] / n, c[2] / n, c[3] / n)


def build_agent(cfg: AgentConfig, clock: Clock | None = None, placeholder_control: bool = False) -> Agent:
    """An agent from its config: model, estimator, controller, link, bus."""
    params = load_robot(cfg.robot_config)
    model = FPRModel(params)
    estimator: StateEstimator
    bus_camera = None
    est_cfg = estimation_config(cfg)
    if est_cfg is None:
        estimator = PlaceholderEstimator(math.radians(cfg.theta0_deg))
        log.warning("agent %d: no camera configured: using the %s", cfg.agent, PlaceholderEstimator.label)
    else:
        from onboard.estimation.camera import QueueCamera, open_camera
        from onboard.runtime.adapters import EstimationAdapter

        # "sim": frames are pushed into the queue by an in-process simulator, or
        # (device "bus") arrive from the real-time simulator process over zenoh
        if est_cfg.camera.source == "sim" and est_cfg.camera.device == "bus":
            from onboard.bus.camera import ZenohCamera

            camera = bus_camera = ZenohCamera(cfg.agent)
        else:
            camera = QueueCamera(latest_only=True) if est_cfg.camera.source == "sim" else open_camera(est_cfg.camera)
        estimator = EstimationAdapter(params, cfg.agent, est_cfg, camera)
    controller: Controller
    if cfg.gains_config is not None and not placeholder_control:
        from onboard.control.config import BatteryThrust, load_gains
        from onboard.runtime.adapters import ControlAdapter

        controller = ControlAdapter(params, load_gains(cfg.gains_config), cfg.agent,
                                    BatteryThrust(cfg.battery.a_f, cfg.battery.b_f))
    else:
        controller = HoverHoldController(model, cfg.agent, cfg.battery.a_f, cfg.battery.b_f)
        log.warning("agent %d: using the %s", cfg.agent, HoverHoldController.label)
    agent = Agent(cfg, estimator, controller, n_agents=params.n, clock=clock)
    if bus_camera is not None:  # subscribes on the agent's own zenoh session
        bus_camera.attach(agent.bus.session, cfg.bus.robot)
    return agent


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
        set_realtime(cfg.realtime_priority)
        agent = build_agent(cfg, placeholder_control=args.placeholder_control)
        gc.freeze()  # startup objects out of the collector's way: shorter GC pauses in the loop
        if cfg.lock_memory:
            lock_memory()
    except (ConfigError, BusError, TransportError, CameraError, OSError, ValueError) as exc:
        print(f"fpr-agent: {exc}", file=sys.stderr)
        return 2
    stop_at = None if args.duration is None else time.monotonic() + args.warmup + args.duration

    def _stop(*_a: object) -> None:
        agent.stop()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    t_start = time.monotonic()
    warm = {"pending": args.warmup > 0}

    def tick(now: float) -> None:
        agent.tick(now)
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
