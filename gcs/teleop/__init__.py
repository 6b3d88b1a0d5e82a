"""Operator teleoperation: sources (gamepad, keyboard, script), shaping, 50 Hz loop."""

from .config import GamepadMapping, KeyboardMapping, RateAxis, TeleopConfig, ValueAxis
from .inputs import ChordDecoder, OperatorInput
from .loop import InputSource, TeleopLoop
from .script import Script, ScriptSource, load_script
from .shaping import LowPassDerivative, RateLimiter, ShaperStatus, TeleopShaper, dead_zone, expo
from .sources import GamepadSource, KeyboardSource, NoGamepadError

__all__ = [
    "TeleopConfig", "RateAxis", "ValueAxis", "GamepadMapping", "KeyboardMapping",
    "OperatorInput", "ChordDecoder", "InputSource", "TeleopLoop",
    "Script", "ScriptSource", "load_script", "TeleopShaper", "ShaperStatus",
    "LowPassDerivative", "RateLimiter", "dead_zone", "expo",
    "GamepadSource", "KeyboardSource", "NoGamepadError",
]
