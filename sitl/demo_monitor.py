"""The demo's own zenoh session: every agent's telemetry (readiness, progress)."""

from __future__ import annotations

import logging
import time

from onboard.bus import keys
from onboard.bus.session import Bus, BusConfig
from onboard.messages import AgentTelemetry

from sitl.demo_ports import endpoint

__all__ = ["Monitor"]

log = logging.getLogger("fpr-sitl.demo")

#: telemetry older than this counts as none [s]
FRESH_S = 2.0
#: an agent tracks its marker at at least this many detections per second
MIN_DETECTION_HZ = 5.0


class Monitor:
    """Listens on ``listen``, connects to the agents; reports states and readiness."""

    def __init__(self, robot: str, listen: int, connect: list[str], n: int, *, insecure: bool = False) -> None:
        self.n = n
        # gossip off: the demo's bus is a full mesh (docs/failsafes.md, Bus); insecure: --netns
        self.bus = Bus(BusConfig(robot=robot, listen=[endpoint(listen)], connect=connect, gossip=False,
                                 connect_retry_s=0.2, insecure=insecure)).open()
        self.inbox = self.bus.inbox(keys.all_agents(robot, "telemetry"), AgentTelemetry)
        self.keys = [keys.agent_telemetry(robot, i) for i in range(n)]
        self._last_state: dict[int, str] = {}

    def telemetry(self) -> list[AgentTelemetry | None]:
        """Each agent's latest telemetry, None if none fresh."""
        out = []
        for k in self.keys:
            r = self.inbox.latest(k)
            out.append(None if r is None or time.monotonic() - r.t_rx > FRESH_S else r.msg)
        return out

    def progress(self) -> None:
        """Log each agent's state changes."""
        for i, t in enumerate(self.telemetry()):
            if t is not None and self._last_state.get(i) != t.state:
                log.info("agent %d: %s (PX4 %s, marker %.0f Hz, %s)", i, t.state, t.px4_mode, t.detection_rate_hz,
                         t.comm_mode)
                self._last_state[i] = t.state

    def not_ready(self, need_marker: bool) -> list[str]:
        """Why each agent is not ready yet (PX4 link up, ready/disarmed, marker tracked); [] when all are."""
        why = []
        for i, t in enumerate(self.telemetry()):
            if t is None:
                why.append(f"agent {i}: no telemetry")
            elif not t.link_ok or t.state not in ("ready", "disarmed"):
                why.append(f"agent {i}: state {t.state}, PX4 link {'up' if t.link_ok else 'down'}")
            elif need_marker and (t.ekf_stale or t.detection_rate_hz < MIN_DETECTION_HZ):
                why.append(f"agent {i}: marker not tracked ({t.detection_rate_hz:.0f} detections/s, "
                           f"EKF {'stale' if t.ekf_stale else 'ok'})")
        return why

    def close(self) -> None:
        self.bus.close()
