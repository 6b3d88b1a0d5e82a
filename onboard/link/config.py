"""The agent's MAVLink link settings (section ``link`` of config/agents/uavN.yaml).

Data only (no pymavlink import): :class:`onboard.link.mavlink_link.MavLink` runs it.
"""

from __future__ import annotations

import math

import msgspec

from onboard.configfile import FieldError
from onboard.link.url import UrlError, parse_url

__all__ = ["LinkConfig", "STREAM_NAMES"]

#: the telemetry streams whose rate the link may request
STREAM_NAMES = ("ATTITUDE_QUATERNION", "HIGHRES_IMU", "ODOMETRY", "LOCAL_POSITION_NED", "BATTERY_STATUS",
                "SYS_STATUS", "EXTENDED_SYS_STATE")


def _default_streams() -> dict[str, float]:
    return {
        "ATTITUDE_QUATERNION": 100.0,
        "HIGHRES_IMU": 100.0,
        "ODOMETRY": 50.0,
        "LOCAL_POSITION_NED": 10.0,
        "BATTERY_STATUS": 5.0,
        "SYS_STATUS": 2.0,
        "EXTENDED_SYS_STATE": 2.0,
    }


class LinkConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """MAVLink link of one agent (section ``link`` of config/agents/uavN.yaml)."""

    url: str = "udp://127.0.0.1:14540"
    sysid: int = 1                       # the vehicle's MAV_SYS_ID; ours is the same
    compid: int = 191                    # MAV_COMP_ID_ONBOARD_COMPUTER
    autopilot_compid: int = 1            # MAV_COMP_ID_AUTOPILOT1
    heartbeat_hz: float = 1.0
    timeout_s: float = 1.0               # nothing valid from PX4 this long -> link lost
    command_timeout_s: float = 0.3       # resend a command without ack after this
    command_retries: int = 5
    offboard_prestream_s: float = 0.5    # setpoints streamed before OFFBOARD is requested
    streams_hz: dict[str, float] = msgspec.field(default_factory=_default_streams)
    params: list[str] = msgspec.field(default_factory=lambda: ["MC_BAT_SCALE_EN"])

    def __post_init__(self) -> None:
        try:
            parse_url(self.url)
        except UrlError as exc:
            raise FieldError("url", self.url, str(exc).split(": ", 1)[-1]) from None
        for name in ("sysid", "compid", "autopilot_compid"):
            v = getattr(self, name)
            if not 1 <= v <= 255:
                raise FieldError(name, v, "must be in 1..255")
        for name in ("heartbeat_hz", "timeout_s", "command_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise FieldError(name, v, "must be > 0")
        if not (math.isfinite(self.offboard_prestream_s) and self.offboard_prestream_s >= 0):
            raise FieldError("offboard_prestream_s", self.offboard_prestream_s, "must be >= 0")
        for k, hz in self.streams_hz.items():
            if k not in STREAM_NAMES:
                raise FieldError(f"streams_hz.{k}", hz, f"unknown stream, one of {sorted(STREAM_NAMES)}")
            if not (math.isfinite(hz) and 0 < hz <= 1000):
                raise FieldError(f"streams_hz.{k}", hz, "must be in (0, 1000] Hz")
