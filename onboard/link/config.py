"""The agent's MAVLink link settings (section ``link`` of config/agents/uavN.yaml).

Data only (no pymavlink import): :class:`onboard.link.mavlink_link.MavLink` runs it.
"""

from __future__ import annotations

import math

import msgspec

from onboard.configfile import FieldError
from onboard.link.url import UdpUrl, UrlError, parse_host_port, parse_url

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
    timeout_s: float = 0.5               # nothing valid from PX4 this long -> link lost (its PX4 lands it at COM_OF_LOSS_T: the robot follows, docs/failsafes.md)
    command_timeout_s: float = 0.3       # resend a command without ack after this
    command_retries: int = 5
    offboard_prestream_s: float = 0.5    # setpoints streamed before OFFBOARD is requested
    streams_hz: dict[str, float] = msgspec.field(default_factory=_default_streams)
    #: parameters read from the autopilot: battery scaling (App. C), and what the
    #: robot-level failsafes follow (its land speed, its offboard-loss timeout, its
    #: horizontal position gains for a failsafe AUTO.LAND)
    params: list[str] = msgspec.field(default_factory=lambda: [
        "MC_BAT_SCALE_EN", "MPC_LAND_SPEED", "COM_OF_LOSS_T", "MPC_XY_P", "MPC_XY_VEL_P_ACC"])
    #: MAVLink 2 signing (docs/security.md): a file holding the key shared with this
    #: vehicle's PX4 (onboard.link.signing.load_key); every frame we send is signed and
    #: every frame we read must be (unsigned, badly signed or replayed: dropped, counted).
    #: None: no signing (PX4's default)
    signing_key: str | None = None
    #: the signing link id of this link (the stream key is link id, sysid, compid)
    signing_link_id: int = 1
    #: bound UDP (``udp://[host]:port``): the autopilot's ``host:port``, the only source
    #: read from and sent to; None: the source of the first valid autopilot HEARTBEAT
    #: (then only that one). Datagrams from any other source are dropped and counted.
    autopilot_address: str | None = None
    #: without autopilot_address: the first source of a valid autopilot HEARTBEAT is
    #: provisional this long [s] (the link is not alive yet; PX4 beats at 1 Hz);
    #: another source claiming the autopilot meanwhile and the link talks to neither
    #: (alert) until one alone claims it this long
    autopilot_pin_s: float = 1.2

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
        if not (math.isfinite(self.autopilot_pin_s) and self.autopilot_pin_s >= 0):
            raise FieldError("autopilot_pin_s", self.autopilot_pin_s, "must be >= 0 s")
        if not 0 <= self.signing_link_id <= 255:
            raise FieldError("signing_link_id", self.signing_link_id, "must be in 0..255")
        if self.signing_key is not None and not self.signing_key.strip():
            raise FieldError("signing_key", self.signing_key, "must name a key file")
        if self.autopilot_address is not None:
            parsed = parse_url(self.url) if self.url.startswith("udp") else None
            if not isinstance(parsed, UdpUrl) or parsed.outgoing:
                raise FieldError("autopilot_address", self.autopilot_address,
                                 "only for a bound UDP url (udp://[host]:port); udpout pins its remote already")
            try:
                parse_host_port(self.autopilot_address)
            except UrlError as exc:
                raise FieldError("autopilot_address", self.autopilot_address, str(exc)) from None
        for k, hz in self.streams_hz.items():
            if k not in STREAM_NAMES:
                raise FieldError(f"streams_hz.{k}", hz, f"unknown stream, one of {sorted(STREAM_NAMES)}")
            if not (math.isfinite(hz) and 0 < hz <= 1000):
                raise FieldError(f"streams_hz.{k}", hz, "must be in (0, 1000] Hz")
