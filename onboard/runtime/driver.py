"""One tick of an agent: the ports' data into :class:`~onboard.runtime.core.AgentCore`, its outputs back out.

The same for every agent: ``fpr-agent`` on the Pi (:mod:`onboard.agent`: the
MAVLink link, the zenoh bus, a camera, a rate loop) and the lockstep
simulator (``sitl.loopback``: in-process ports on the simulator clock). It
holds no logic of the agent: it polls, calls the core, and sends what the core
asks for.
"""

from __future__ import annotations

import logging
import math

from onboard.estimation.camera import CameraSource, Frame
from onboard.runtime.core import AgentCore
from onboard.runtime.ports import AutopilotPort, BusPort, Pending
from onboard.runtime.types import CoreInputs, CoreOutputs, LoopFigures, RequestResult

__all__ = ["AgentDriver"]

log = logging.getLogger("fpr.agent")


class AgentDriver:
    """Moves one tick of data between the ports and the core.

    ``max_frames``: camera frames handed to the estimator per tick at most
    (the rest wait: a burst after a stall does not stretch one tick).
    """

    def __init__(
        self,
        core: AgentCore,
        autopilot: AutopilotPort,
        bus: BusPort,
        camera: CameraSource | None = None,
        max_frames: int = 4,
    ) -> None:
        self.core = core
        self.autopilot = autopilot
        self.bus = bus
        self.camera = camera
        self.max_frames = max_frames
        self.loop = LoopFigures()
        self.tick_errors = 0
        self.last: CoreOutputs | None = None
        self._pending: dict[int, Pending] = {}

    def tick(self, now: float) -> None:
        """One step at ``now``. Never raises: an unexpected error is logged, counted
        in ``tick_errors`` and the next tick runs normally (the autopilot's
        offboard timeout covers a missed setpoint)."""
        try:
            self._tick(now)
        except Exception:  # noqa: BLE001 - a traceback must never end the loop
            self.tick_errors += 1
            if self.tick_errors == 1 or self.tick_errors % 100 == 0:
                log.exception("agent %d: tick failed (%d so far)", self.core.i, self.tick_errors)
            self.core.alerts.add("tick errors")

    def _tick(self, now: float) -> None:
        ap, bus = self.autopilot, self.bus
        vs = ap.poll(now)
        done = [(tok, p) for tok, p in self._pending.items() if p.done]
        for tok, _ in done:
            del self._pending[tok]
        out = self.core.step(now, CoreInputs(
            vehicle=vs,
            peers=bus.peers(now),
            teleop=bus.teleop(now),
            commands=bus.commands(now),
            results=[RequestResult(tok, p.accepted, p.describe()) for tok, p in done],
            frames=self._frames(),
            stream_running=ap.setpoint_stream_running(now),
            link_events=ap.take_events(),
            link_rx_dropped=sum(ap.drops.values()),
            bus_rx_dropped=bus.rx_dropped(),
            loop=self.loop,
        ))
        self.last = out
        sp = out.setpoint
        if sp is not None and math.isfinite(sp.thrust_norm):
            ap.send_attitude_target(now, sp.q_local, sp.thrust_norm)
        for req in out.requests:
            self._pending[req.token] = self._send(now, req.action)
        if out.info is not None:
            bus.publish_info(out.info)
        for ack in out.acks:
            bus.publish_ack(ack)
        if out.telemetry is not None:
            bus.publish_telemetry(out.telemetry)

    def _send(self, now: float, action: str) -> Pending:
        ap = self.autopilot
        if action == "arm":
            return ap.arm(now)
        if action == "disarm":
            return ap.disarm(now)
        if action == "force_disarm":
            return ap.disarm(now, force=True)
        if action == "offboard":
            return ap.set_offboard(now)
        if action == "land":
            return ap.land(now)
        raise ValueError(f"unknown autopilot request {action!r}")

    def _frames(self) -> list[Frame]:
        frames: list[Frame] = []
        cam = self.camera
        while cam is not None and len(frames) < self.max_frames:
            f = cam.read()
            if f is None:
                break
            frames.append(f)
        return frames

    def close(self) -> None:
        for part in (self.bus, self.autopilot, self.camera):
            if part is not None:
                part.close()
        close = getattr(self.core.estimator, "close", None)  # e.g. a detection thread (MarkerPose threaded)
        if close is not None:
            close()
