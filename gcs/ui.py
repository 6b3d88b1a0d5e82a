"""Operator terminal UI (textual): the agents, setpoints and margin, alerts, the log.

A thin view over :class:`gcs.station.GroundStation.snapshot`:

- the agents table (:data:`gcs.agent_view.AGENT_COLUMNS`): link and staleness,
  PX4 mode, the agent's own state, estimator/camera status, C/NC and the
  controller law, battery, f_max, loop health, the station's problems; a
  banner when an agent runs the placeholder estimator; per agent what it says
  of itself (its alerts) and what the station judges;
- teleop setpoints, ζ at the commanded and at the measured configuration, the
  recorder, the last fleet command; the operator alerts; the program's log
  (:mod:`gcs.uilog` routes logging here and to a file while the UI runs).

The operator events (arm, offboard, land, disarm, kill, controller, reset) are
bindings shown in the footer and commands of the palette (ctrl+p), on the keys
of the keyboard mapping (``keyboard.events`` in config/gcs.yaml). With the
keyboard as input they go through the teleop loop exactly as a key press
(the same path as before); with a gamepad or a script, the fleet commands are
sent directly. They are priority bindings: they act over the palette's input
too. Kill has no confirmation (as before: one key, at once). Other
key presses go to the keyboard input source when that is the active source.
Testable headless with ``App.run_test()``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from functools import partial

from rich.text import Text
from textual.app import App, ComposeResult
from textual.command import DiscoveryHit, Hit, Hits, Provider
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, Footer, Header, RichLog, Static

from .agent_view import (AGENT_COLUMNS, agent_detail, agent_row, keyboard_help, measured_margin,
                         placeholder_banner, styled_row)
from .alerts import Severity
from .fleet import ACTIONS
from .station import GroundStation, Snapshot
from .teleop import KeyboardSource
from .teleop.config import KeyboardMapping
from .uilog import PaneHandler

__all__ = ["OperatorApp", "OperatorCommands", "HEALTH_COLUMNS", "health_row", "setpoint_text", "EVENT_LABELS"]

HEALTH_COLUMNS = AGENT_COLUMNS
health_row = agent_row

#: footer / palette label of each operator event, in footer order
EVENT_LABELS = {"arm": "arm", "offboard": "offboard", "land": "land", "disarm": "disarm", "kill": "KILL",
                "toggle_controller": "controller", "toggle_comm": "C/NC", "reset_values": "reset"}
_HELP = {
    "arm": "arm every agent (fleet command, acknowledged)",
    "offboard": "take off: every agent to OFFBOARD",
    "land": "land the robot (every agent)",
    "disarm": "disarm every agent",
    "kill": "KILL: motors off at once on every agent, no confirmation",
    "toggle_controller": "switch the controller law (motion / impedance)",
    "toggle_comm": "switch the communication mode (auto / C / NC)",
    "reset_values": "reset the value setpoints (roll, pitch, θ, force)",
}


def _f(x: float, fmt: str = ".2f") -> str:
    return format(x, fmt) if math.isfinite(x) else "n/a"


def setpoint_text(s: Snapshot, measured: float = math.nan) -> str:
    m = s.teleop
    lines = [f"input: {s.source}   input drops: {s.input_dropped}"]
    if m is None:
        lines.append("no teleop yet")
    else:
        d = math.degrees
        lines += [
            f"v_p  [m/s]  {m.v_p_mps[0]:+.2f} {m.v_p_mps[1]:+.2f} {m.v_p_mps[2]:+.2f}   yaw rate {m.yaw_rate_rps:+.2f} rad/s",
            f"roll {d(m.roll_rad):+.1f}°  pitch {d(m.pitch_rad):+.1f}°  θ {d(m.theta_rad[0]) if m.theta_rad else float('nan'):.1f}°"
            f"  force {m.wrench_d[2]:.1f} N",
            f"controller {m.controller}  comm {m.comm_mode}  seq {m.seq}",
        ]
    lines.append(GroundStation.margin_text(s.margin, s.limited) + f"   measured ζ: {_f(measured)}")
    r = s.recorder
    if r is None:
        lines.append("recorder: off")
    else:
        f = r.files[-1].name if r.files else "-"
        lines.append(f"recorder: {r.state}  {r.written} msgs  {r.dropped} dropped  {f}" + (f"  ({r.error})" if r.error else ""))
    live = getattr(s, "live_url", "")
    lines.append(f"live 3D view: {live}" if live else "live 3D view: off")
    drops = sum(s.bus_drops.values())
    if drops:
        lines.append(f"bus: {drops} bad payloads dropped ({', '.join(f'{k} {v}' for k, v in sorted(s.bus_drops.items()))})")
    if s.last_command is not None:
        lines.append("last command: " + s.last_command.summary())
    return "\n".join(lines)


class OperatorCommands(Provider):
    """The operator events in the command palette (ctrl+p): arm, land, KILL..."""

    def _commands(self) -> list[tuple[str, str, Callable[[], None]]]:
        app = self.app
        assert isinstance(app, OperatorApp)
        return [(title, help_, partial(app.action_operator, event)) for event, title, help_ in app.operator_commands()]

    async def discover(self) -> Hits:
        for title, help_, cb in self._commands():
            yield DiscoveryHit(title, cb, help=help_)

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for title, help_, cb in self._commands():
            score = matcher.match(title)
            if score > 0:
                yield Hit(score, matcher.highlight(title), cb, text=title, help=help_)


class OperatorApp(App):
    """The operator's screen."""

    TITLE = "FPR ground station"
    CSS = """
    #banner { height: auto; color: $text; background: $warning 60%; padding: 0 1; display: none; }
    #health { height: auto; max-height: 10; }
    #agents { height: auto; max-height: 14; border: round $primary; padding: 0 1; }
    #middle { height: 3fr; min-height: 9; }
    #setpoints { width: 1fr; height: auto; border: round $accent; padding: 0 1; }
    #alerts { width: 1fr; border: round $warning; }
    #log { height: 1fr; min-height: 3; max-height: 10; border: round $secondary; }
    """
    BINDINGS = [("ctrl+q", "quit", "quit")]
    COMMANDS = App.COMMANDS | {OperatorCommands}

    def __init__(self, station: GroundStation, refresh_s: float = 0.2, quit_after_s: float | None = None,
                 log_pane: PaneHandler | None = None) -> None:
        super().__init__()
        self.station, self.refresh_s, self.quit_after_s = station, refresh_s, quit_after_s
        self.log_pane = log_pane
        self._shown_alerts = 0
        self._measured = math.nan
        self._measured_at = -math.inf
        src = station.source
        self._mapping: KeyboardMapping = src.mapping if isinstance(src, KeyboardSource) else station.config.keyboard
        #: operator event -> its key (mapped ones only), in footer order
        self.event_keys = {e: self._mapping.events[e] for e in EVENT_LABELS if e in self._mapping.events}
        for event, key in self.event_keys.items():
            # priority: checked before the focused widget, so they also act over the palette's input
            # (whose ctrl+a / ctrl+k would otherwise edit text while the operator wants to arm / kill)
            self._bindings.bind(key, f"operator('{event}')", EVENT_LABELS[event], show=True, priority=True)
        self._bound_keys = set(self.event_keys.values())

    # ------------------------------------------------------------------ layout
    def compose(self) -> ComposeResult:
        yield Header()
        with Vertical():
            yield Static(id="banner")
            yield DataTable(id="health", zebra_stripes=True)
            yield Static(id="agents")
            with Horizontal(id="middle"):
                yield Static(id="setpoints")
                yield RichLog(id="alerts", wrap=True, markup=False)
            yield RichLog(id="log", wrap=False, markup=False, max_lines=2000)
        yield Footer()

    def on_mount(self) -> None:
        table = self.query_one("#health", DataTable)
        table.add_columns(*AGENT_COLUMNS)
        self.query_one("#agents", Static).border_title = "agents: state, own alerts (says), station checks"
        self.query_one("#alerts", RichLog).border_title = "operator alerts"
        self.query_one("#log", RichLog).border_title = "log"
        self.refresh_view()
        self.set_interval(self.refresh_s, self.refresh_view)
        if self.quit_after_s is not None:
            self.set_timer(self.quit_after_s, self.exit)

    # ---------------------------------------------------------------- commands
    def operator_commands(self) -> list[tuple[str, str, str]]:
        """(event, palette title, help) of every event the operator can give from here."""
        out = []
        keyboard = isinstance(self.station.source, KeyboardSource)
        for event, label in EVENT_LABELS.items():
            if event not in ACTIONS and not (keyboard and event in self.event_keys):
                continue  # teleop-only events need the keyboard source (the loop applies them)
            key = self.event_keys.get(event)
            title = f"{label} ({self.get_key_display_for(key)})" if key else label
            out.append((event, title, _HELP[event]))
        return out

    def get_key_display_for(self, key: str) -> str:
        from textual.binding import Binding

        return self.get_key_display(Binding(key, ""))

    def action_operator(self, event: str) -> None:
        """An operator event from a binding or the palette."""
        src = self.station.source
        if isinstance(src, KeyboardSource) and event in self.event_keys:
            # the path of a key press: teleop loop -> shaper -> station (fleet commands on its worker)
            src.press(self.event_keys[event], self.station.loop.source_time())
        elif event in ACTIONS:
            self.station.submit(event)
        else:
            self.notify(f"{EVENT_LABELS.get(event, event)}: only from the {src.name if hasattr(src, 'name') else 'input'} "
                        "source (the keyboard is not the input)", severity="warning")
            return
        logging.getLogger("gcs.ui").info("operator: %s", event)

    # ------------------------------------------------------------------ update
    def refresh_view(self) -> None:
        from textual.css.query import NoMatches

        try:
            self._refresh()
        except NoMatches:  # screen being torn down
            pass

    def _refresh(self) -> None:
        s = self.station.snapshot()
        table = self.query_one("#health", DataTable)
        table.clear()
        for h in s.health:
            table.add_row(*styled_row(h), key=str(h.agent))
        banner = placeholder_banner(s.health)
        b = self.query_one("#banner", Static)
        b.update(banner)
        b.display = bool(banner)
        detail = Text()
        for k, h in enumerate(s.health):
            if k:
                detail.append("\n")
            detail.append_text(agent_detail(h))
        self.query_one("#agents", Static).update(detail)
        env = self.station.shaper.envelope
        if s.time_s - self._measured_at >= 0.5:  # ζ at the agents' configuration, 2 Hz (~0.4 ms each)
            self._measured_at = s.time_s
            self._measured = measured_margin(s.health, env.margin_fn if env is not None else None,
                                             self.station.config.health.link_timeout_s)
        text = setpoint_text(s, self._measured)
        if isinstance(self.station.source, KeyboardSource):
            text += "\n" + keyboard_help(self._mapping)
        self.query_one("#setpoints", Static).update(text)
        log = self.query_one("#alerts", RichLog)
        new, self._shown_alerts = self.station.alerts.since(self._shown_alerts)
        for a in new[-50:]:
            stamp = time.strftime("%H:%M:%S", time.localtime(a.time_s))
            prefix = {Severity.INFO: "  ", Severity.WARNING: "! ", Severity.CRITICAL: "!!"}[a.severity]
            style = {Severity.INFO: "", Severity.WARNING: "yellow", Severity.CRITICAL: "bold red"}[a.severity]
            log.write(Text(f"{prefix} {stamp} {a}", style=style))
        if self.log_pane is not None:
            pane = self.query_one("#log", RichLog)
            for level, line in self.log_pane.drain()[-200:]:
                pane.write(Text(line, style="red" if level >= logging.ERROR else ("yellow" if level >= logging.WARNING else "")))

    def on_key(self, event) -> None:
        if event.key in self._bound_keys:
            return  # an operator binding (handled by action_operator)
        src = self.station.source
        if isinstance(src, KeyboardSource) and src.press(event.key, self.station.loop.source_time()):
            event.stop()
