"""Operator terminal UI (textual): health table, setpoints and margin, alerts.

A thin view over :class:`gcs.station.GroundStation.snapshot`; key presses go
to the keyboard input source when that is the active source (so the keyboard
fallback flies from the UI). Testable headless with ``App.run_test()``.
"""

from __future__ import annotations

import math
import time

from textual.app import App, ComposeResult
from textual.containers import Vertical
from textual.widgets import DataTable, Footer, Header, RichLog, Static

from .alerts import Severity
from .station import GroundStation, Snapshot
from .teleop import KeyboardSource

__all__ = ["OperatorApp", "HEALTH_COLUMNS", "health_row", "setpoint_text"]

HEALTH_COLUMNS = ("agent", "link", "PX4 mode", "armed", "batt V", "f_max N", "det Hz", "EKF", "C/NC", "ctrl",
                  "jitter ms", "problems")


def _f(x: float, fmt: str = ".1f") -> str:
    return format(x, fmt) if math.isfinite(x) else "-"


def health_row(h) -> tuple[str, ...]:
    t = h.telemetry
    if t is None:
        return (str(h.agent), h.link, "-", "-", "-", "-", "-", "-", "-", "-", "-", "; ".join(h.problems))
    return (
        str(h.agent), h.link, t.px4_mode or "?", "yes" if t.armed else "no", _f(t.battery_v, ".2f"),
        _f(t.f_max_n), _f(t.detection_rate_hz), "stale" if t.ekf_stale else "ok", t.comm_mode, t.controller,
        _f(1e3 * t.loop_jitter_p99_s, ".2f"), "; ".join(h.problems),
    )


def setpoint_text(s: Snapshot) -> str:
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
    lines.append(GroundStation.margin_text(s.margin, s.limited))
    r = s.recorder
    if r is None:
        lines.append("recorder: off")
    else:
        f = r.files[-1].name if r.files else "-"
        lines.append(f"recorder: {r.state}  {r.written} msgs  {r.dropped} dropped  {f}" + (f"  ({r.error})" if r.error else ""))
    if s.last_command is not None:
        lines.append("last command: " + s.last_command.summary())
    return "\n".join(lines)


class OperatorApp(App):
    """The operator's screen."""

    TITLE = "FPR ground station"
    CSS = """
    #health { height: auto; max-height: 12; }
    #setpoints { height: auto; border: round $accent; padding: 0 1; }
    #alerts { height: 1fr; border: round $warning; }
    """
    BINDINGS = [("ctrl+q", "quit", "Quit")]

    def __init__(self, station: GroundStation, refresh_s: float = 0.2, quit_after_s: float | None = None) -> None:
        super().__init__()
        self.station, self.refresh_s, self.quit_after_s = station, refresh_s, quit_after_s
        self._shown_alerts = 0

    def compose(self) -> ComposeResult:
        yield Header()
        with Vertical():
            yield DataTable(id="health", zebra_stripes=True)
            yield Static(id="setpoints")
            yield RichLog(id="alerts", wrap=True, markup=False)
        yield Footer()

    def on_mount(self) -> None:
        table = self.query_one("#health", DataTable)
        table.add_columns(*HEALTH_COLUMNS)
        self.refresh_view()
        self.set_interval(self.refresh_s, self.refresh_view)
        if self.quit_after_s is not None:
            self.set_timer(self.quit_after_s, self.exit)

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
            table.add_row(*health_row(h), key=str(h.agent))
        self.query_one("#setpoints", Static).update(setpoint_text(s))
        log = self.query_one("#alerts", RichLog)
        new, self._shown_alerts = self.station.alerts.since(self._shown_alerts)
        for a in new[-50:]:
            stamp = time.strftime("%H:%M:%S", time.localtime(a.time_s))
            prefix = {Severity.INFO: "  ", Severity.WARNING: "! ", Severity.CRITICAL: "!!"}[a.severity]
            log.write(f"{prefix} {stamp} {a}")

    def on_key(self, event) -> None:
        src = self.station.source
        if isinstance(src, KeyboardSource) and src.press(event.key, self.station.loop.source_time()):
            event.stop()
