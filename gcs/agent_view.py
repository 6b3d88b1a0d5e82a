"""What the operator sees of each agent: table cells and detail lines.

Pure functions of :class:`gcs.health.AgentHealth` (what the agent published,
as the health model holds it, with the receiver-clock ages): the agent's own
state machine state, its estimator/camera status, its own alerts, C/NC mode
and controller law, battery, f_max, loop health and staleness. Nothing here
is invented: a field the agent does not publish is shown as "-".

The agent names its estimator (``AgentTelemetry.estimator``, the estimator's
label): the placeholder (no camera) and the simulator's ground-truth stand-in
are shown as such; an agent too old to name it is recognised by the alert the
agent core raises for every stand-in part ("placeholder estimator",
:mod:`onboard.runtime.core`). A real estimator is shown by what it reports
(detection rate, marker age, EKF fresh/stale).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from rich.text import Text

from .health import AgentHealth, agent_alert_severity
from .alerts import Severity

__all__ = ["AGENT_COLUMNS", "agent_row", "styled_row", "estimator_status", "runs_placeholder",
           "placeholder_banner", "agent_detail", "measured_margin", "keyboard_help"]

#: the agents table; the first five and the last keep the columns of earlier versions
AGENT_COLUMNS = ("agent", "link", "PX4 mode", "armed", "batt V", "state", "age s", "estimator", "det Hz",
                 "marker s", "C/NC", "ctrl", "f_max N", "loop Hz", "jit ms", "ovr", "alerts", "problems")

PLACEHOLDER_ALERT = "placeholder estimator"       # onboard.runtime.sensing.PlaceholderEstimator.label
PLACEHOLDER_CONTROL_ALERT = "placeholder controller"  # onboard.runtime.control_law.HoverHoldControl.label
_STYLE = {Severity.INFO: "", Severity.WARNING: "bold yellow", Severity.CRITICAL: "bold red"}


def _f(x: float, fmt: str = ".1f") -> str:
    return format(x, fmt) if math.isfinite(x) else "-"


def runs_placeholder(h: AgentHealth) -> bool:
    """The agent says it runs the placeholder estimator (no camera)."""
    return any(a.startswith(PLACEHOLDER_ALERT) for a in h.agent_alerts)


def estimator_status(h: AgentHealth) -> str:
    """``PLACEHOLDER`` (no camera), ``TRUTH+NOISE`` (the simulator's stand-in),
    ``EKF ok`` / ``EKF stale``, or ``-`` before any telemetry."""
    t = h.telemetry
    if t is None:
        return "-"
    label = t.estimator.lower()
    if runs_placeholder(h) or "placeholder" in label:
        return "PLACEHOLDER"
    if "ground truth" in label:
        return "TRUTH+NOISE"
    return "EKF stale" if t.ekf_stale else "EKF ok"


def _age(s: float) -> str:
    return "-" if not math.isfinite(s) else (f"{s:.1f}" if s < 100 else ">99")


def agent_row(h: AgentHealth) -> tuple[str, ...]:
    """One row of :data:`AGENT_COLUMNS`."""
    t = h.telemetry
    if t is None:
        return (str(h.agent), h.link) + ("-",) * (len(AGENT_COLUMNS) - 3) + ("; ".join(h.problems),)
    batt = _f(t.battery_v, ".2f") if t.battery_v > 0 else "-"
    if t.battery_remaining >= 0 and batt != "-":
        batt += f" {100 * t.battery_remaining:.0f}%"
    marker = "never" if t.marker_age_s < 0 else _f(t.marker_age_s, ".2f")
    return (
        str(h.agent), h.link, t.px4_mode or "?", "yes" if t.armed else "no", batt,
        t.state, _age(h.age_s), estimator_status(h), _f(t.detection_rate_hz), marker,
        t.comm_mode, t.controller, _f(t.f_max_n) if t.f_max_n > 0 else "-",
        _f(t.loop_rate_hz) if t.loop_rate_hz > 0 else "-", _f(1e3 * t.loop_jitter_p99_s, ".2f"), str(t.loop_overruns),
        str(len(h.agent_alerts)), "; ".join(h.problems),
    )


_CELL_STYLE = {
    "link": {"stale": "bold red", "down": "bold red", "absent": "yellow"},
    "state": {"landing": "bold yellow", "link_down": "bold red", "offboard": "bold green"},
    "estimator": {"PLACEHOLDER": "bold black on yellow", "TRUTH+NOISE": "bold yellow", "EKF stale": "bold red"},
    "armed": {"yes": "bold"},
}


def styled_row(h: AgentHealth) -> list[Text]:
    """:func:`agent_row` with the cells the operator must notice coloured (str() is the plain cell)."""
    out = []
    for col, cell in zip(AGENT_COLUMNS, agent_row(h)):
        style = _CELL_STYLE.get(col, {}).get(cell, "")
        if col == "problems" and cell:
            style = "yellow"
        elif col == "alerts" and cell not in ("0", "-"):
            style = "yellow"
        out.append(Text(cell, style=style))
    return out


def keyboard_help(mapping) -> str:
    """The keyboard's sticks and nudges (``keyboard:`` of config/gcs.yaml) on one line."""
    names = {"vx": "vx", "vy": "vy", "vz": "vz", "yaw_rate": "yaw"}
    parts = [f"{'/'.join(reversed(ks))} {names.get(a, a)}" for a, ks in mapping.axes.items()]
    nudges = mapping.nudges
    for v in ("theta", "roll", "pitch", "force"):
        if f"{v}+" in nudges and f"{v}-" in nudges:
            parts.append(f"{nudges[v + '+']}/{nudges[v + '-']} {'θ' if v == 'theta' else v}")
    return "keys: " + "  ".join(parts) + "  space centre"


def placeholder_banner(rows: Sequence[AgentHealth]) -> str:
    """One line naming the agents that run a placeholder estimator or controller ("" if none)."""
    parts = []
    for prefix, what in ((PLACEHOLDER_ALERT, "PLACEHOLDER estimator (no camera, no EKF: PX4 attitude, nominal θ)"),
                         (PLACEHOLDER_CONTROL_ALERT, "PLACEHOLDER controller (static hover thrust, no feedback)")):
        who = [str(h.agent) for h in rows if any(a.startswith(prefix) for a in h.agent_alerts)]
        if who:
            parts.append(f"agent{'s' if len(who) > 1 else ''} {', '.join(who)}: {what}")
    return ("⚠ " + "   ⚠ ".join(parts)) if parts else ""


def agent_detail(h: AgentHealth) -> Text:
    """Detail lines of one agent: state, what it says (its alerts), what the station judges."""
    out = Text()
    t = h.telemetry
    head = f"agent {h.agent}  {h.link}"
    if t is None:
        out.append(head + "  (no telemetry)", style="dim")
    else:
        head += f"  state {t.state}  {t.comm_mode}/{t.controller}"
        if t.holding:
            head += "  HOLDING"
        if h.link != "up" and math.isfinite(h.age_s):
            head += f"  (last heard {h.age_s:.1f} s ago)"
        out.append(head, style="bold")
        refused = sum(t.refused.values())
        if refused or t.bus_rx_dropped or t.link_rx_dropped:
            out.append(f"  refused {refused}  bus drops {t.bus_rx_dropped}  MAVLink drops {t.link_rx_dropped}",
                       style="dim")
    for a in h.agent_alerts:
        out.append("\n  says: ")
        out.append(a, style=_STYLE[agent_alert_severity(a)])
    for p in h.problems:
        out.append("\n  station: ")
        out.append(p, style="yellow")
    return out


def measured_margin(rows: Sequence[AgentHealth], margin_fn, max_age_s: float) -> float:
    """ζ at the configuration the agents report (their θ_i, the platform roll/pitch of
    their ζ_i, thesis eq. 4.36) with the envelope's margin function; NaN unless every
    agent's ζ_i is fresher than ``max_age_s`` and valid."""
    infos = [h.info for h in rows]
    if margin_fn is None or not rows or any(i is None for i in infos):
        return math.nan
    if any(h.info_age_s > max_age_s or not h.info.valid for h in rows):  # type: ignore[union-attr]
        return math.nan
    if sorted(h.agent for h in rows) != list(range(len(rows))):  # θ indexed by leg 0..n-1
        return math.nan
    roll = float(np.mean([i.platform_rp_rad[0] for i in infos]))  # type: ignore[union-attr]
    pitch = float(np.mean([i.platform_rp_rad[1] for i in infos]))  # type: ignore[union-attr]
    theta = np.array([i.theta_rad for i in sorted(infos, key=lambda i: i.agent)])  # type: ignore[union-attr]
    try:
        return float(margin_fn(roll, pitch, theta))
    except (ValueError, IndexError):  # a θ vector the robot model refuses
        return math.nan
