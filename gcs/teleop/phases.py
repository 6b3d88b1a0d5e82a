"""The phases of a scripted flight, read from a :class:`~gcs.teleop.script.Script`.

What a flight assessment checks against (``fpr-log --assess``,
:mod:`tools.logs.assess`) and what the demo waits for; times in seconds of
script time:

- ``arm``, ``offboard``, ``land``: the first step with that event;
- take-off (``climb``): the first ``vz > 0`` after offboard until ``vz`` is 0;
- ``hold``: from 2 s after the climb to the first set, stick or land step;
- each ``set`` until the next step; each ``vx`` / ``vy`` stick phase until
  that axis is changed again (or land).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from onboard.configfile import ConfigError

from .script import Script, load_script

__all__ = ["Phases", "script_phases", "load_phases", "HOLD_SETTLE_S"]

#: the hold phase starts this long after the climb ends
HOLD_SETTLE_S = 2.0


@dataclass(frozen=True)
class Phases:
    """Times [s of script time] of a scripted flight."""

    arm: float
    offboard: float
    land: float
    end: float
    climb: tuple[float, float]                   # first vz > 0 after offboard .. vz back to 0
    hold: tuple[float, float]                    # HOLD_SETTLE_S after the climb .. first set / move
    sets: list[tuple[float, float, dict[str, float]]] = field(default_factory=list)   # (t, next step, values)
    moves: list[tuple[float, float, dict[str, float]]] = field(default_factory=list)  # (t, stop, vx/vy axes)


def script_phases(script: Script, source: str = "script") -> Phases:
    """The phases of ``script``; :class:`ConfigError` naming ``source`` if one is missing."""
    steps = script.steps
    if not steps:
        raise ConfigError(f"{source}: field 'steps' = []: a flight needs timed steps")
    ev: dict[str, float] = {}
    for s in steps:
        if s.event:
            ev.setdefault(s.event, s.t)
    for need in ("arm", "offboard", "land"):
        if need not in ev:
            raise ConfigError(f"{source}: no step with event '{need}' (a flight needs arm, offboard, land)")
    end = script.duration_s
    climb0 = next((s.t for s in steps if s.axes.get("vz", 0.0) > 0 and s.t >= ev["offboard"]), None)
    if climb0 is None:
        raise ConfigError(f"{source}: no step with axes vz > 0 after offboard (the take-off)")
    climb1 = next((s.t for s in steps if s.t > climb0 and s.axes.get("vz", 1.0) == 0.0), ev["land"])
    nxt = [s.t for s in steps if s.t > climb1 and (s.set or any(s.axes.values()) or s.event == "land")]
    hold_end = min(nxt) if nxt else ev["land"]
    sets, moves = [], []
    for k, s in enumerate(steps):
        if s.t >= ev["land"]:
            break
        if s.set:
            t_next = next((x.t for x in steps[k + 1:] if x.t > s.t), end)
            sets.append((s.t, t_next, dict(s.set)))
        axes = {a: v for a, v in s.axes.items() if a in ("vx", "vy") and v}
        if axes:
            stop = next((x.t for x in steps[k + 1:] if x.t > s.t and any(a in x.axes for a in axes)), ev["land"])
            moves.append((s.t, stop, axes))
    return Phases(ev["arm"], ev["offboard"], ev["land"], end, (climb0, climb1),
                  (climb1 + HOLD_SETTLE_S, hold_end), sets, moves)


def load_phases(path: str | Path) -> Phases:
    """The phases of the script file ``path`` (:func:`~gcs.teleop.script.load_script`)."""
    return script_phases(load_script(path), str(path))
