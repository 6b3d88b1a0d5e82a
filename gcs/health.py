"""Per-agent health: link, PX4 mode, armed, battery, f_max, detection, EKF, C/NC, jitter,
and what the agent says of itself (its state machine state and its own alerts).

Fed by the bus (telemetry, info, liveliness) with the *receiver's* clock
(agents' stamps are informative only). :meth:`HealthModel.evaluate` computes
each agent's row and raises an alert when a value leaves its bounds (and
clears it when it comes back), so the operator sees each problem once. The
agent's own alerts (``AgentTelemetry.alerts``, e.g. "placeholder estimator")
become operator alerts the same way (raised when the agent starts saying one,
cleared when it stops), and every change of ``AgentTelemetry.state`` is logged.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable
from dataclasses import dataclass, field

import msgspec

from onboard.messages import AgentInfo, AgentTelemetry
from onboard.configfile import FieldError, check_finite

from .alerts import Alert, AlertLog, Severity

__all__ = ["HealthBounds", "AgentHealth", "HealthModel", "agent_alert_severity"]

#: agent-reported alerts (onboard.runtime.core) the operator must act on at once
_CRITICAL_PREFIXES = ("PX4 link down", "marker stale", "controller error", "tick errors", "landing:", "refusing",
                      "no command_key")


def agent_alert_severity(text: str) -> Severity:
    """Severity of an alert the agent reports about itself (its ``telemetry.alerts``)."""
    return Severity.CRITICAL if text.startswith(_CRITICAL_PREFIXES) else Severity.WARNING


class HealthBounds(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Alert thresholds (``health:`` section of config/gcs.yaml)."""

    link_timeout_s: float = 1.0          # telemetry older than this: link "stale"
    battery_min_v: float = 10.5          # 3-cell LiPo (thesis App. B) at 3.5 V per cell
    f_max_min_n: float = 12.0            # estimated max thrust per quadrotor (~1 kg quad + its share)
    detection_rate_min_hz: float = 10.0  # thesis: 20 Hz nominal ArUco rate
    marker_age_max_s: float = 0.5        # thesis 4.4: detection lost > 0.5 s is unsafe
    loop_jitter_max_s: float = 0.005     # p99 jitter of the 50 Hz loop
    loop_rate_min_hz: float = 45.0

    def __post_init__(self) -> None:
        for f in self.__struct_fields__:
            check_finite(f, getattr(self, f))
            if getattr(self, f) < 0:
                raise FieldError(f, getattr(self, f), "must be >= 0")


@dataclass
class AgentHealth:
    agent: int
    alive: bool = False                  # zenoh liveliness token present
    link: str = "absent"                 # up | stale | down | absent
    last_telemetry_s: float = -math.inf  # receiver clock
    last_info_s: float = -math.inf
    telemetry: AgentTelemetry | None = None
    info: AgentInfo | None = None
    problems: list[str] = field(default_factory=list)  # judged by the ground station (bounds, link)
    age_s: float = math.inf              # telemetry age at the last evaluation (receiver clock)
    info_age_s: float = math.inf         # ζ_i (AgentInfo) age at the last evaluation

    @property
    def ok(self) -> bool:
        return self.link == "up" and not self.problems

    @property
    def state(self) -> str:
        """The agent's own state machine state (last telemetry), "" if never heard."""
        return self.telemetry.state if self.telemetry is not None else ""

    @property
    def agent_alerts(self) -> list[str]:
        """What the agent reports about itself (last telemetry's ``alerts``, then ``land_reason``)."""
        t = self.telemetry
        if t is None:
            return []
        out = list(t.alerts)
        if t.land_reason and not any(a.startswith("landing: ") for a in out):
            out.append(f"landing: {t.land_reason}")
        return out


class HealthModel:
    """Thread-safe health of every agent (``expected`` = configured agents)."""

    def __init__(self, bounds: HealthBounds | None = None, alerts: AlertLog | None = None,
                 expected: Iterable[int] = ()) -> None:
        self.bounds = bounds or HealthBounds()
        self.alerts = alerts if alerts is not None else AlertLog()
        self._agents: dict[int, AgentHealth] = {i: AgentHealth(i) for i in expected}
        self._lock = threading.Lock()
        self._active: dict[tuple[int, str], str] = {}
        self._states: dict[int, str] = {}  # last state each agent reported (transitions are logged)

    def _get(self, i: int) -> AgentHealth:
        a = self._agents.get(i)
        if a is None:
            a = self._agents[i] = AgentHealth(i)
        return a

    def set_alive(self, agent: int, alive: bool, now: float) -> None:
        with self._lock:
            self._get(agent).alive = alive

    def update_telemetry(self, msg: AgentTelemetry, now: float) -> None:
        with self._lock:
            a = self._get(msg.agent)
            a.telemetry, a.last_telemetry_s = msg, now

    def update_info(self, msg: AgentInfo, now: float) -> None:
        with self._lock:
            a = self._get(msg.agent)
            a.info, a.last_info_s = msg, now

    def known(self) -> list[int]:
        with self._lock:
            return sorted(self._agents)

    def alive_agents(self) -> list[int]:
        with self._lock:
            return sorted(i for i, a in self._agents.items() if a.alive)

    def _problems(self, a: AgentHealth, now: float) -> list[tuple[str, str, Severity]]:
        b, t = self.bounds, a.telemetry
        out: list[tuple[str, str, Severity]] = []
        age = now - a.last_telemetry_s
        if not a.alive and t is None:
            a.link = "absent"
        elif not a.alive:
            a.link = "down"
        elif age > b.link_timeout_s:
            a.link = "stale"
        else:
            a.link = "up"
        if a.link in ("down", "stale"):
            if a.link == "down":
                why = "left the bus (liveliness lost)"
            elif t is None:
                why = "present but no telemetry yet"
            else:
                why = f"no telemetry for {age:.1f} s"
            out.append(("link", why, Severity.CRITICAL))
        if a.link == "absent":
            out.append(("link", "not present on the bus", Severity.WARNING))
        if t is None:
            return out
        if not t.link_ok:
            out.append(("px4", "MAVLink link to PX4 down", Severity.CRITICAL))
        if 0.0 < t.battery_v < b.battery_min_v:
            out.append(("battery", f"battery {t.battery_v:.2f} V < {b.battery_min_v:g} V", Severity.CRITICAL))
        if 0.0 < t.f_max_n < b.f_max_min_n:
            out.append(("f_max", f"f_max estimate {t.f_max_n:.2f} N < {b.f_max_min_n:g} N", Severity.WARNING))
        if t.detection_rate_hz < b.detection_rate_min_hz:
            out.append(("detection", f"marker detection {t.detection_rate_hz:.1f} Hz < {b.detection_rate_min_hz:g} Hz", Severity.WARNING))
        if t.ekf_stale or t.marker_age_s > b.marker_age_max_s:
            out.append(("ekf", f"EKF stale (marker age {t.marker_age_s:.2f} s)", Severity.CRITICAL))
        if t.loop_jitter_p99_s > b.loop_jitter_max_s:
            out.append(("jitter", f"loop jitter p99 {1e3 * t.loop_jitter_p99_s:.1f} ms > {1e3 * b.loop_jitter_max_s:g} ms", Severity.WARNING))
        if 0.0 < t.loop_rate_hz < b.loop_rate_min_hz:
            out.append(("loop_rate", f"loop rate {t.loop_rate_hz:.1f} Hz < {b.loop_rate_min_hz:g} Hz", Severity.WARNING))
        if t.mc_bat_scale_en == 1:
            out.append(("bat_scale", "PX4 MC_BAT_SCALE_EN=1: battery compensated twice", Severity.WARNING))
        return out

    def _state_change(self, a: AgentHealth) -> None:
        t = a.telemetry
        if t is None:
            return
        old = self._states.get(a.agent)
        if old == t.state:
            return
        self._states[a.agent] = t.state
        text = f"state {old} → {t.state}" if old is not None else f"state {t.state}"
        sev = Severity.INFO
        if t.state == "landing":
            sev = Severity.WARNING
            if t.land_reason:
                text += f" ({t.land_reason})"
        elif t.state == "link_down":
            sev = Severity.CRITICAL
        self.alerts.raise_(Alert(sev, f"agent {a.agent}", text))

    def evaluate(self, now: float) -> list[AgentHealth]:
        """Rows for every agent; raises/clears alerts as values leave/enter bounds."""
        with self._lock:
            rows = []
            seen: set[tuple[int, str]] = set()
            for i in sorted(self._agents):
                a = self._agents[i]
                probs = self._problems(a, now)
                a.problems = [text for _, text, _ in probs]
                a.age_s, a.info_age_s = now - a.last_telemetry_s, now - a.last_info_s
                self._state_change(a)
                # the agent's own alerts stay active while its last telemetry says them
                probs += [(f"said:{text}", text, agent_alert_severity(text)) for text in a.agent_alerts]
                for kind, text, sev in probs:
                    k = (i, kind)
                    seen.add(k)
                    if k not in self._active:
                        self._active[k] = text
                        self.alerts.raise_(Alert(sev, f"agent {i}", text, key=f"health.{i}.{kind}"))
                rows.append(AgentHealth(**{f: getattr(a, f) for f in a.__dataclass_fields__}))
            for k in list(self._active):
                if k not in seen:
                    text = self._active.pop(k)
                    self.alerts.clear(f"health.{k[0]}.{k[1]}")
                    if k[1].startswith("said:"):
                        self.alerts.raise_(Alert(Severity.INFO, f"agent {k[0]}", f"no longer reports: {text}"))
                    else:
                        self.alerts.raise_(Alert(Severity.INFO, f"agent {k[0]}", f"{k[1]} back in bounds"))
            return rows
