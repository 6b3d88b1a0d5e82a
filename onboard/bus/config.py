"""Bus settings of one process (section ``bus`` of the agent, GCS and simulator configs).

Data only (no zenoh import): :func:`onboard.bus.session.zenoh_config` turns it
into a zenoh Config.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import msgspec

from onboard.bus.codec import WireFormat
from onboard.configfile import FieldError

__all__ = ["BusConfig"]


class BusConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """Bus settings of one process (agent, GCS, simulator)."""

    robot: str = "fpr"
    mode: Literal["peer", "client", "router"] = "peer"
    #: endpoints this process listens on (``tcp/127.0.0.1:0`` = any free port)
    listen: list[str] = msgspec.field(default_factory=lambda: ["tcp/127.0.0.1:0"])
    #: endpoints to connect to (peers, or a router); retried until they appear
    connect: list[str] = []
    #: multicast scouting finds peers without endpoints; off by default so that
    #: parallel runs (tests, several SITLs) never cross-talk
    multicast_scouting: bool = False
    #: transport lease [ms]: a peer silent this long is declared gone and its
    #: liveliness tokens vanish. zenoh's default (10000) is far too slow.
    lease_ms: int = 1000
    #: keep-alive messages per lease period
    keep_alive: int = 4
    #: zenoh JSON5 file used *instead of* the fields above (except ``robot``)
    zenoh_config: str | None = None
    wire: WireFormat = "msgpack"

    def __post_init__(self) -> None:
        from onboard.bus.keys import KeyError_, check_robot

        try:
            check_robot(self.robot)
        except KeyError_ as exc:
            raise FieldError("robot", self.robot, str(exc)) from None
        if not 100 <= self.lease_ms <= 60000:
            raise FieldError("lease_ms", self.lease_ms, "must be in 100..60000 ms")
        if not 1 <= self.keep_alive <= 20:
            raise FieldError("keep_alive", self.keep_alive, "must be in 1..20")
        for name in ("listen", "connect"):
            for ep in getattr(self, name):
                if "/" not in ep:
                    raise FieldError(name, ep, "endpoint must look like 'tcp/host:port'")
        if self.zenoh_config is not None and not Path(self.zenoh_config).is_file():
            raise FieldError("zenoh_config", self.zenoh_config, "file not found")
