"""What every operator input source produces, and the button/chord decoder."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

__all__ = ["OperatorInput", "ChordDecoder"]


@dataclass
class OperatorInput:
    """One poll of an input source (logical names, see ``gcs.teleop.config``).

    axes:    rate sticks in [-1, 1] (``vx``, ``vy``, ``vz``, ``yaw_rate``)
    nudges:  value steps this poll, e.g. {"theta": -1} (one button press down)
    values:  absolute value setpoints (degrees / newtons), e.g. from a script
    events:  discrete commands this poll (``arm``, ``land``, ``kill`` ...)
    fresh:   False when the source has nothing new (device gone, script idle)
    """

    axes: dict[str, float] = field(default_factory=dict)
    nudges: dict[str, int] = field(default_factory=dict)
    values: dict[str, float] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    fresh: bool = True


class ChordDecoder:
    """Turn held-button sets into edge events, with chords taking priority.

    A binding that is a strict subset of another (``arm`` = [start] vs
    ``kill`` = [back, start]) fires on *release*, and only if no larger
    chord fired while it was held; every other binding fires on the press
    that completes it. So pressing back+start sends ``kill`` alone, never
    ``arm`` or ``land`` first.
    """

    def __init__(self, bindings: Mapping[str, Iterable[int]]) -> None:
        self.bindings = {k: frozenset(v) for k, v in bindings.items()}
        self._deferred = {
            k for k, b in self.bindings.items() if any(b < other for other in self.bindings.values())
        }
        self._held: frozenset[int] = frozenset()
        self._armed: set[str] = set()  # deferred bindings currently satisfied and not spoiled
        self._spoiled: set[str] = set()

    def update(self, held: Iterable[int]) -> list[str]:
        now = frozenset(held)
        out: list[str] = []
        fired_chords: list[frozenset[int]] = []
        for name, b in self.bindings.items():
            was, isnow = b <= self._held, b <= now
            if name in self._deferred:
                continue
            if isnow and not was:
                out.append(name)
                fired_chords.append(b)
        for name in self._deferred:
            b = self.bindings[name]
            was, isnow = b <= self._held, b <= now
            if isnow and not was:
                self._armed.add(name)
                self._spoiled.discard(name)
            if isnow and (any(b < c for c in fired_chords) or len(now) > len(b)):
                self._spoiled.add(name)
            if was and not isnow:
                if name in self._armed and name not in self._spoiled:
                    out.append(name)
                self._armed.discard(name)
                self._spoiled.discard(name)
        self._held = now
        return out
