"""Scripted operator: a YAML file of timed commands, for tests and demos.

::

    # times in seconds from the start of the script
    - {t: 0.0, event: arm}
    - {t: 1.0, event: offboard}
    - {t: 2.0, axes: {vx: 0.5}}          # stick deflections in [-1, 1], held
    - {t: 4.0, axes: {vx: 0.0}}
    - {t: 5.0, set: {theta: 40, roll: 5}} # value setpoints (deg, N)
    - {t: 6.0, nudge: {theta: -2}}        # button presses
    - {t: 9.0, event: land}
    - {t: 12.0, end: true}

Axes keep their last value until changed. ``poll(t)`` returns the input at
script time ``t``, with the events and nudges whose time has passed since the
previous poll (each exactly once).
"""

from __future__ import annotations

import math
from pathlib import Path

import msgspec

from onboard.configfile import ConfigError, FieldError, convert, read_config_text

from .config import EVENTS, RATE_AXES, VALUE_AXES
from .inputs import OperatorInput

__all__ = ["ScriptStep", "Script", "ScriptSource", "load_script"]


class ScriptStep(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    t: float
    axes: dict[str, float] = {}
    set: dict[str, float] = {}
    nudge: dict[str, int] = {}
    event: str = ""
    end: bool = False

    def __post_init__(self) -> None:
        if not math.isfinite(self.t) or self.t < 0:
            raise FieldError("t", self.t, "must be a finite time >= 0 s")
        for k, v in self.axes.items():
            if k not in RATE_AXES:
                raise FieldError(f"axes.{k}", v, f"unknown axis (known: {', '.join(RATE_AXES)})")
            if not (math.isfinite(v) and -1.0 <= v <= 1.0):
                raise FieldError(f"axes.{k}", v, "must be in [-1, 1]")
        for k, v in (*self.set.items(), *self.nudge.items()):
            if k not in VALUE_AXES:
                raise FieldError(k, v, f"unknown setpoint (known: {', '.join(VALUE_AXES)})")
            if not math.isfinite(v):
                raise FieldError(k, v, "must be finite")
        if "theta" in self.set and not 0.0 < self.set["theta"] < 90.0:
            raise FieldError("set.theta", self.set["theta"], "must be a leg angle in (0, 90) deg")
        if self.event and self.event not in EVENTS:
            raise FieldError("event", self.event, f"unknown event (known: {', '.join(EVENTS)})")


class Script(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    steps: list[ScriptStep]

    def __post_init__(self) -> None:
        ts = [s.t for s in self.steps]
        if ts != sorted(ts):
            raise FieldError("steps", ts, "times must be non-decreasing")

    @property
    def duration_s(self) -> float:
        return self.steps[-1].t if self.steps else 0.0


def load_script(path: str | Path) -> Script:
    """Read a script file (a YAML list of steps, or ``{steps: [...]}``); a config name
    ``config/...`` is found as :mod:`onboard.configpaths` says."""
    import yaml

    p, text = read_config_text(path)
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from None
    if isinstance(raw, list):
        raw = {"steps": raw}
    if not isinstance(raw, dict):
        raise ConfigError(f"{p}: must be a list of timed steps")
    return convert(raw, Script, str(p))


class ScriptSource:
    """An operator that plays a :class:`Script`."""

    name = "script"

    def __init__(self, script: Script) -> None:
        self.script = script
        self._i = 0
        self._axes = {a: 0.0 for a in RATE_AXES}
        self.finished = False

    def poll(self, t: float) -> OperatorInput:
        inp = OperatorInput()
        steps = self.script.steps
        while self._i < len(steps) and steps[self._i].t <= t:
            s = steps[self._i]
            self._axes.update(s.axes)
            inp.values.update(s.set)
            for k, n in s.nudge.items():
                inp.nudges[k] = inp.nudges.get(k, 0) + n
            if s.event:
                inp.events.append(s.event)
            if s.end:
                self.finished = True
            self._i += 1
        if self._i >= len(steps):
            self.finished = True
        inp.axes = dict(self._axes)
        return inp

    def close(self) -> None:
        pass
