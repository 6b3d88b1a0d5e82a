"""PX4 specifics on MAVLink: custom modes, parameter encoding."""

from __future__ import annotations

import struct

__all__ = ["MAIN_MODES", "AUTO_SUB_MODES", "MAIN_MODE_OFFBOARD", "decode_custom_mode", "param_int_from_float"]

#: PX4_CUSTOM_MAIN_MODE_* (px4_custom_mode.h)
MAIN_MODES = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
    9: "SIMPLE",
    10: "TERMINATION",
}
AUTO_SUB_MODES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW_TARGET", 9: "PRECLAND"}
MAIN_MODE_OFFBOARD = 6


def decode_custom_mode(custom_mode: int) -> tuple[int, int, str]:
    """HEARTBEAT.custom_mode -> (main, sub, name): main in bits 16-23, sub in 24-31."""
    main = (int(custom_mode) >> 16) & 0xFF
    sub = (int(custom_mode) >> 24) & 0xFF
    name = MAIN_MODES.get(main, f"MODE{main}")
    if main == 4:
        name = f"AUTO.{AUTO_SUB_MODES.get(sub, sub)}"
    return main, sub, name


def param_int_from_float(value: float) -> int:
    """PX4 sends INT32 parameters byte-wise inside PARAM_VALUE's float field."""
    return struct.unpack("<i", struct.pack("<f", float(value)))[0]


def param_float_from_int(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]
