"""Teleop configuration (``teleop:``, ``gamepad:``, ``keyboard:`` of config/gcs.yaml)."""

from __future__ import annotations

from typing import Literal

import msgspec

from onboard.configfile import FieldError, check_finite, check_positive

__all__ = [
    "RATE_AXES", "VALUE_AXES", "EVENTS",
    "RateAxis", "ValueAxis", "TeleopConfig",
    "AxisBinding", "ButtonBinding", "GamepadMapping", "KeyboardMapping",
]

#: stick axes commanded by rate (thesis 4.3.1: v_p and ψ̇_p)
RATE_AXES = ("vx", "vy", "vz", "yaw_rate")
#: value setpoints (roll, pitch, leg angle: "regulated by values"; contact force)
VALUE_AXES = ("roll", "pitch", "theta", "force")
#: discrete operator events
EVENTS = ("arm", "offboard", "land", "disarm", "kill", "toggle_controller", "toggle_comm", "reset_values")


class _S(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    pass


class RateAxis(_S):
    """A stick commanding a rate: dead zone → expo → ×max → rate limit → filter."""

    max: float                   # command at full stick (m/s or rad/s)
    dead_zone: float = 0.05      # fraction of travel
    expo: float = 0.3
    rate_limit: float = 2.0      # max change of the command per second (m/s² or rad/s²)
    cutoff_hz: float = 2.0       # low-pass (sec. 4.3.1)
    damping: float = 1.0

    def __post_init__(self) -> None:
        for f in self.__struct_fields__:
            check_finite(f, getattr(self, f))
        if self.max <= 0:
            raise FieldError("max", self.max, "must be > 0")
        if not 0.0 <= self.dead_zone < 1.0:
            raise FieldError("dead_zone", self.dead_zone, "must be in [0, 1)")
        if not 0.0 <= self.expo <= 1.0:
            raise FieldError("expo", self.expo, "must be in [0, 1]")
        for f in ("rate_limit", "cutoff_hz", "damping"):
            if getattr(self, f) <= 0:
                raise FieldError(f, getattr(self, f), "must be > 0")


class ValueAxis(_S):
    """A value setpoint (degrees for angles, newtons for force)."""

    initial: float
    min: float
    max: float
    step: float = 1.0            # per button press
    rate_limit: float = 10.0     # per second
    cutoff_hz: float = 1.0
    damping: float = 1.0

    def __post_init__(self) -> None:
        for f in self.__struct_fields__:
            check_finite(f, getattr(self, f))
        if not self.min <= self.initial <= self.max:
            raise FieldError("initial", self.initial, f"must be within [min, max] = [{self.min}, {self.max}]")
        for f in ("step", "rate_limit", "cutoff_hz", "damping"):
            if getattr(self, f) <= 0:
                raise FieldError(f, getattr(self, f), "must be > 0")


def _rate(m: float, **kw: float) -> RateAxis:
    return RateAxis(max=m, **kw)


class TeleopConfig(_S):
    rate_hz: float = 50.0
    n_legs: int = 3
    vx: RateAxis = _rate(0.5)
    vy: RateAxis = _rate(0.5)
    vz: RateAxis = _rate(0.3)
    yaw_rate: RateAxis = _rate(0.5)
    roll: ValueAxis = ValueAxis(initial=0.0, min=-20.0, max=20.0, step=2.0)
    pitch: ValueAxis = ValueAxis(initial=0.0, min=-20.0, max=20.0, step=2.0)
    theta: ValueAxis = ValueAxis(initial=50.0, min=20.0, max=80.0, step=2.0)
    force: ValueAxis = ValueAxis(initial=0.0, min=0.0, max=10.0, step=0.5, rate_limit=2.0)
    controller: Literal["motion", "impedance"] = "motion"
    comm_mode: Literal["auto", "C", "NC"] = "auto"
    #: no fresh operator input for this long -> rate axes go to zero
    input_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        check_finite("rate_hz", self.rate_hz)
        if not 1.0 <= self.rate_hz <= 500.0:
            raise FieldError("rate_hz", self.rate_hz, "must be in [1, 500] Hz")
        if self.n_legs < 3:
            raise FieldError("n_legs", self.n_legs, "must be >= 3")
        check_positive("input_timeout_s", self.input_timeout_s)
        # what the agents accept (onboard.messages.Teleop): roll/pitch within ±90°,
        # leg angles inside (0°, 90°) where J is regular, a contact force >= 0
        for name, lo, hi in (("roll", -90.0, 90.0), ("pitch", -90.0, 90.0), ("theta", 0.0, 90.0)):
            ax = getattr(self, name)
            if not lo < ax.min:
                raise FieldError(f"{name}.min", ax.min, f"must be > {lo:g} deg")
            if not ax.max < hi:
                raise FieldError(f"{name}.max", ax.max, f"must be < {hi:g} deg")
        if self.force.min < 0:
            raise FieldError("force.min", self.force.min, "must be >= 0 N (a contact force pushes)")


class AxisBinding(_S):
    index: int
    invert: bool = False
    #: triggers rest at -1: map [-1, 1] to [0, 1]
    trigger: bool = False

    def __post_init__(self) -> None:
        if self.index < 0:
            raise FieldError("index", self.index, "must be an axis index >= 0")


class ButtonBinding(_S):
    """A logical input bound to one button, or to a chord (all held)."""

    buttons: list[int]

    def __post_init__(self) -> None:
        if not self.buttons or any(b < 0 for b in self.buttons):
            raise FieldError("buttons", self.buttons, "must be a non-empty list of button indices >= 0")


def _b(*idx: int) -> ButtonBinding:
    return ButtonBinding(buttons=list(idx))


class GamepadMapping(_S):
    """SDL joystick axes/buttons → logical inputs (defaults: an Xbox-style pad, mode 2).

    ``axes`` keys are RATE_AXES; ``nudges`` keys are ``<value>+`` / ``<value>-``
    (one step per press, repeated while held); ``events`` keys are EVENTS.
    """

    joystick_index: int = 0
    axes: dict[str, AxisBinding] = msgspec.field(default_factory=lambda: {
        "vx": AxisBinding(index=4, invert=True),     # right stick up = forward
        "vy": AxisBinding(index=3, invert=True),     # right stick left = +y (left)
        "vz": AxisBinding(index=1, invert=True),     # left stick up = climb
        "yaw_rate": AxisBinding(index=0, invert=True),
    })
    nudges: dict[str, ButtonBinding] = msgspec.field(default_factory=lambda: {
        "theta+": _b(3), "theta-": _b(0),            # Y / A
        "roll+": _b(1), "roll-": _b(2),              # B / X
        "pitch+": _b(5), "pitch-": _b(4),            # RB / LB
        "force+": _b(9), "force-": _b(8),
    })
    events: dict[str, ButtonBinding] = msgspec.field(default_factory=lambda: {
        "arm": _b(7),                                # start
        "offboard": _b(7, 5),
        "land": _b(6),                               # back
        "disarm": _b(6, 4),
        "kill": _b(6, 7),                            # back + start together
        "toggle_controller": _b(10),
        "reset_values": _b(11),
    })
    repeat_s: float = 0.25                           # nudge auto-repeat while held

    def __post_init__(self) -> None:
        if self.joystick_index < 0:
            raise FieldError("joystick_index", self.joystick_index, "must be >= 0")
        check_positive("repeat_s", self.repeat_s)
        for k in self.axes:
            if k not in RATE_AXES:
                raise FieldError(f"axes.{k}", k, f"unknown axis (known: {', '.join(RATE_AXES)})")
        for k in self.nudges:
            if k[:-1] not in VALUE_AXES or k[-1] not in "+-":
                raise FieldError(f"nudges.{k}", k, "must be <roll|pitch|theta|force><+|->")
        for k in self.events:
            if k not in EVENTS:
                raise FieldError(f"events.{k}", k, f"unknown event (known: {', '.join(EVENTS)})")


class KeyboardMapping(_S):
    """Keys (textual key names) → logical inputs, for the keyboard fallback."""

    axes: dict[str, list[str]] = msgspec.field(default_factory=lambda: {  # [negative key, positive key]
        "vx": ["s", "w"], "vy": ["d", "a"], "vz": ["f", "r"], "yaw_rate": ["e", "q"],
    })
    nudges: dict[str, str] = msgspec.field(default_factory=lambda: {
        "theta+": "t", "theta-": "g", "roll+": "l", "roll-": "j",
        "pitch+": "i", "pitch-": "k", "force+": "y", "force-": "h",
    })
    events: dict[str, str] = msgspec.field(default_factory=lambda: {
        "arm": "ctrl+a", "offboard": "ctrl+o", "land": "ctrl+l", "disarm": "ctrl+d", "kill": "ctrl+k",
        "toggle_controller": "ctrl+t", "reset_values": "ctrl+r",
    })
    #: a key press holds its axis at full deflection this long (terminals send no key-up)
    hold_s: float = 0.3

    def __post_init__(self) -> None:
        check_positive("hold_s", self.hold_s)
        for k, v in self.axes.items():
            if k not in RATE_AXES:
                raise FieldError(f"axes.{k}", k, f"unknown axis (known: {', '.join(RATE_AXES)})")
            if len(v) != 2:
                raise FieldError(f"axes.{k}", v, "must be [negative_key, positive_key]")
        for k in self.events:
            if k not in EVENTS:
                raise FieldError(f"events.{k}", k, f"unknown event (known: {', '.join(EVENTS)})")
