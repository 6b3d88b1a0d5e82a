"""Operator input sources: SDL gamepad (pygame), keyboard fallback.

Both produce :class:`~gcs.teleop.inputs.OperatorInput` on ``poll(t)``. The
gamepad source uses pygame's bundled SDL2 with the dummy video driver (no
window needed); when no joystick is present it raises :class:`NoGamepadError`
with a message saying what to use instead.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable

from .config import GamepadMapping, KeyboardMapping, RATE_AXES
from .inputs import ChordDecoder, OperatorInput

__all__ = ["NoGamepadError", "GamepadSource", "KeyboardSource", "init_sdl"]


class NoGamepadError(RuntimeError):
    """No joystick/gamepad is connected (or the configured index is absent)."""


def init_sdl() -> "object":
    """Import pygame and initialise the SDL joystick subsystem headless."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    import pygame

    if not pygame.display.get_init():
        pygame.display.init()
    if not pygame.joystick.get_init():
        pygame.joystick.init()
    return pygame


class GamepadSource:
    """Read a gamepad through SDL2 (pygame); axes/buttons mapped by config.

    A non-finite axis value (broken driver, bad virtual device) makes the
    whole poll non-fresh and is counted in :attr:`dropped_nonfinite`.
    """

    name = "gamepad"

    def __init__(self, mapping: GamepadMapping | None = None) -> None:
        self.mapping = m = mapping or GamepadMapping()
        self.pg = pg = init_sdl()
        pg.event.pump()
        count = pg.joystick.get_count()
        if count == 0:
            raise NoGamepadError(
                "no gamepad found (SDL sees 0 joysticks); use the keyboard (--input keyboard) "
                "or a script (--script FILE)"
            )
        if m.joystick_index >= count:
            raise NoGamepadError(
                f"gamepad index {m.joystick_index} not present (SDL sees {count}); fix gamepad.joystick_index"
            )
        self.js = pg.joystick.Joystick(m.joystick_index)
        self.js.init()
        self.device_name = self.js.get_name()
        self._instance_id = self.js.get_instance_id()
        naxes, nbut = self.js.get_numaxes(), self.js.get_numbuttons()
        for k, b in m.axes.items():
            if b.index >= naxes:
                raise NoGamepadError(f"gamepad {self.device_name!r} has {naxes} axes; axes.{k}.index = {b.index}")
        used = {i for bb in (*m.nudges.values(), *m.events.values()) for i in bb.buttons}
        if used and max(used) >= nbut:
            raise NoGamepadError(f"gamepad {self.device_name!r} has {nbut} buttons; mapping uses button {max(used)}")
        self._events = ChordDecoder({k: v.buttons for k, v in m.events.items()})
        self._nudge_next: dict[str, float] = {}
        self.dropped_nonfinite = 0
        self.connected = True

    def read_raw(self) -> tuple[list[float], set[int]]:
        pg = self.pg
        pg.event.pump()
        for e in pg.event.get():  # drain the queue (state is read below), watch for removal
            if e.type == pg.JOYDEVICEREMOVED and getattr(e, "instance_id", None) == self._instance_id:
                self.connected = False
        if not self.connected:
            raise RuntimeError(f"gamepad {self.device_name!r} disconnected")
        axes = [self.js.get_axis(i) for i in range(self.js.get_numaxes())]
        held = {i for i in range(self.js.get_numbuttons()) if self.js.get_button(i)}
        return axes, held

    def poll(self, t: float) -> OperatorInput:
        try:
            raw, held = self.read_raw()
        except Exception:  # device unplugged: pygame raises pygame.error
            self.connected = False
            return OperatorInput(fresh=False)
        return self.decode(raw, held, t)

    def decode(self, raw: list[float], held: Iterable[int], t: float) -> OperatorInput:
        """Map raw SDL axes/buttons to logical input (separate for tests)."""
        held = set(held)
        m = self.mapping
        inp = OperatorInput()
        for k, b in m.axes.items():
            v = float(raw[b.index])
            if not math.isfinite(v):
                self.dropped_nonfinite += 1
                return OperatorInput(fresh=False)
            if b.trigger:
                v = 0.5 * (v + 1.0)
            inp.axes[k] = -v if b.invert else v
        for k, b in m.nudges.items():
            if set(b.buttons) <= held:
                due = self._nudge_next.get(k)
                if due is None or t >= due:
                    axis, sign = k[:-1], (1 if k[-1] == "+" else -1)
                    inp.nudges[axis] = inp.nudges.get(axis, 0) + sign
                    self._nudge_next[k] = t + m.repeat_s
            else:
                self._nudge_next.pop(k, None)
        inp.events = self._events.update(held)
        return inp

    def close(self) -> None:
        try:
            self.js.quit()
        except Exception:
            pass


class KeyboardSource:
    """Keyboard fallback fed by key-press events (e.g. from the textual UI).

    Terminals send no key-up: a press holds its axis at full deflection for
    ``hold_s`` (key auto-repeat keeps it held while the key is down).
    """

    name = "keyboard"

    def __init__(self, mapping: KeyboardMapping | None = None) -> None:
        self.mapping = m = mapping or KeyboardMapping()
        self._axis_keys = {key: (axis, -1.0 if i == 0 else 1.0) for axis, ks in m.axes.items() for i, key in enumerate(ks)}
        self._nudge_keys = {key: name for name, key in m.nudges.items()}
        self._event_keys = {key: name for name, key in m.events.items()}
        self._held_until: dict[str, tuple[float, float]] = {}
        self._pending = OperatorInput()

    def press(self, key: str, t: float) -> bool:
        """Feed one key press at time ``t``; True if the key is mapped."""
        if key in self._axis_keys:
            axis, sign = self._axis_keys[key]
            self._held_until[axis] = (sign, t + self.mapping.hold_s)
        elif key in self._nudge_keys:
            name = self._nudge_keys[key]
            axis, sign = name[:-1], (1 if name[-1] == "+" else -1)
            self._pending.nudges[axis] = self._pending.nudges.get(axis, 0) + sign
        elif key in self._event_keys:
            self._pending.events.append(self._event_keys[key])
        elif key in ("space", "0"):
            self._held_until.clear()  # centre all sticks
        else:
            return False
        return True

    def poll(self, t: float) -> OperatorInput:
        inp, self._pending = self._pending, OperatorInput()
        inp.axes = {a: 0.0 for a in RATE_AXES}
        for axis, (sign, until) in list(self._held_until.items()):
            if t <= until:
                inp.axes[axis] = sign
            else:
                del self._held_until[axis]
        return inp

    def close(self) -> None:
        pass
