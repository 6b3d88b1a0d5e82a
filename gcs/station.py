"""The ground station: bus link, recorder, health, fleet commands, teleop loop.

UI-agnostic: :meth:`GroundStation.snapshot` gives everything an operator
display needs; the textual UI (:mod:`gcs.ui`) is one such display.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from onboard.messages import Teleop

from .alerts import Alert, AlertLog, Severity
from .bus import GcsLink
from .config import GcsConfig
from .envelope import Envelope, MarginFn
from .fleet import ACTIONS, CommandReport, FleetCommander, UnknownAgentError
from .health import AgentHealth, HealthModel
from .recorder import Recorder, RecorderStats
from .teleop import InputSource, TeleopLoop, TeleopShaper

__all__ = ["Snapshot", "GroundStation"]

_log = logging.getLogger("gcs.station")


@dataclass
class Snapshot:
    time_s: float
    health: list[AgentHealth]
    teleop: Teleop | None
    margin: float
    limited: bool
    source: str
    recorder: RecorderStats | None
    alerts: list[Alert]
    last_command: CommandReport | None
    bus_drops: dict[str, int] = field(default_factory=dict)
    input_dropped: int = 0
    live_url: str = ""  # the Foxglove WebSocket of the live view ("" off)


class GroundStation:
    """Wire the components on one zenoh session.

    Operator events (``arm``, ``land``, ``kill``...) from the input source are
    executed on a worker thread, so the 50 Hz teleop loop never waits for acks;
    each report becomes an alert (INFO when every agent accepted).
    """

    def __init__(
        self,
        config: GcsConfig,
        session: zenoh.Session,
        source: InputSource,
        margin_fn: MarginFn | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config, self.clock = config, clock
        self.alerts = AlertLog()
        self.recorder = (Recorder(config.recorder, alerts=self.alerts, effective={"gcs": config})
                         if config.record else None)
        self.link = GcsLink(session, config.robot, recorder=self.recorder, wire=config.bus.wire, clock=clock,  # type: ignore[arg-type]
                            command_key=config.command_key)
        self.live = self._live_view(config, session)
        self.health = HealthModel(config.health, self.alerts, expected=config.agents)
        self.link.on_alive = self.health.set_alive
        self.link.on_telemetry = self.health.update_telemetry
        self.link.on_info = self.health.update_info
        self.fleet = FleetCommander(
            self.link.send_command,
            lambda: sorted(set(config.agents) | set(self.health.alive_agents())),
            timeout_s=config.fleet.timeout_s,
            resend_s=config.fleet.resend_s,
            clock=clock,
        )
        self.link.on_ack = self.fleet.on_ack
        envelope = None
        if config.envelope.enabled:
            if margin_fn is None:
                self.alerts.raise_(Alert(Severity.WARNING, "envelope", "no margin function: envelope protection off",
                                         key="envelope.off"))
            else:
                envelope = Envelope(margin_fn, config.envelope.threshold)
        self.shaper = TeleopShaper(config.teleop, envelope)
        self.source = source
        self.loop = TeleopLoop(self.shaper, source, self.link.publish_teleop, self._on_event, clock=clock)
        self._jobs: queue.Queue[tuple[str, list[int] | None] | None] = queue.Queue()
        self._worker = threading.Thread(target=self._work, name="fleet-commands", daemon=True)
        self._stop = threading.Event()
        self._health_thread = threading.Thread(target=self._health_loop, name="health", daemon=True)
        self.last_command: CommandReport | None = None

    def _live_view(self, config: GcsConfig, session: zenoh.Session):
        """The Foxglove live view (gcs.live.server), or None: off, or it cannot start
        (a WARNING alert says why; flying does not depend on it)."""
        if not config.live.enabled:
            return None
        try:
            from onboard.configpaths import resolve
            from onboard.model import load_robot

            from .live.server import LiveServer

            lv = config.live
            return LiveServer(session, config.robot, load_robot(resolve(config.robot_config)), host=lv.host,
                              port=lv.port, scene_hz=lv.scene_hz, threshold_n=config.envelope.threshold,
                              wire=config.bus.wire)
        except Exception as exc:  # port taken, SDK missing: the ground station runs without it
            self.alerts.raise_(Alert(Severity.WARNING, "live", f"live 3D view off: {exc}", key="live.off"))
            return None

    # ------------------------------------------------------------------ control
    def start(self) -> "GroundStation":
        if self.recorder is not None:
            self.recorder.start()
        self._worker.start()
        self._health_thread.start()
        self.loop.start()
        return self

    def stop(self) -> None:
        """Stop every thread, close the link, finish the recording (safe if never started)."""
        self.loop.stop()
        self._stop.set()
        self._jobs.put(None)
        for th in (self._worker, self._health_thread):
            if th.is_alive():
                th.join(5.0)
        self.link.close()
        if self.live is not None:
            self.live.close()
        if self.recorder is not None:
            self.recorder.stop()

    def command(self, action: str, targets: list[int] | None = None) -> CommandReport:
        """Send a fleet command now and wait for the acks (raises on unknown agent/action)."""
        rep = self.fleet.command(action, targets)
        self.last_command = rep
        if rep.ok:
            self.alerts.raise_(Alert(Severity.INFO, "fleet", rep.summary()))
        else:
            self.alerts.raise_(Alert(Severity.CRITICAL, "fleet", rep.summary()))
        return rep

    def submit(self, action: str, targets: list[int] | None = None) -> None:
        """Queue a fleet command for the worker (never blocks)."""
        self._jobs.put((action, targets))

    def _on_event(self, event: str) -> None:
        if event in ACTIONS:
            self.submit(event)

    def _work(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            try:
                self.command(*job)
            except (UnknownAgentError, ValueError) as exc:
                self.alerts.raise_(Alert(Severity.WARNING, "fleet", str(exc)))
            except Exception as exc:  # the worker must survive anything
                _log.exception("fleet command failed")
                self.alerts.raise_(Alert(Severity.CRITICAL, "fleet", f"{job[0]} failed: {exc}"))

    def _health_loop(self) -> None:
        k = 0
        self.link.refresh_alive()
        while not self._stop.wait(0.5):
            if k % 4 == 0:  # every 2 s, and at start: who holds a liveliness token
                self.link.refresh_alive()
            k += 1
            self.health.evaluate(self.clock())
            if getattr(self.source, "connected", True) is False:
                self.alerts.raise_(Alert(Severity.CRITICAL, "teleop",
                                         f"{self.source.name} disconnected: sticks centred, values held",
                                         key="teleop.disconnected"))

    # ---------------------------------------------------------------- snapshot
    def snapshot(self) -> Snapshot:
        st = self.shaper.status
        return Snapshot(
            time_s=self.clock(),
            health=self.health.evaluate(self.clock()),
            teleop=self.loop.last,
            margin=st.margin,
            limited=st.limited,
            source=getattr(self.source, "name", "?"),
            recorder=self.recorder.stats if self.recorder is not None else None,
            alerts=self.alerts.recent(30),
            last_command=self.last_command,
            bus_drops=dict(self.link.drops),
            input_dropped=st.dropped_nonfinite + int(getattr(self.source, "dropped_nonfinite", 0)),
            live_url=self.live.url if self.live is not None else "",
        )

    @staticmethod
    def margin_text(margin: float, limited: bool) -> str:
        if math.isnan(margin):
            return "margin: n/a"
        return f"margin ζ: {margin:.2f}" + (" LIMITED" if limited else "")
