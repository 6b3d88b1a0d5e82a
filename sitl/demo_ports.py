"""Every port of one ``fpr-sitl demo`` run (all on 127.0.0.1), sized for n agents."""

from __future__ import annotations

import socket
from dataclasses import dataclass

__all__ = ["Ports", "busy_ports", "endpoint"]


@dataclass(frozen=True)
class Ports:
    """The zenoh and MAVLink ports of the simulator, n agents, the ground station and the demo's monitor."""

    gcs: int                          # GCS zenoh listen
    agent_bus: tuple[int, ...]        # agent i's zenoh listen
    sim_bus: int
    monitor_bus: int
    agent_mavlink: int                # agent i listens on this + i (PX4's offboard port)
    autopilot_mavlink: int            # autopilot i binds this + i
    px4_tcp: int = 4560               # PX4 SITL i connects to the simulator on this + i (px4-sitl)

    @property
    def n(self) -> int:
        return len(self.agent_bus)

    @classmethod
    def standard(cls, n: int) -> Ports:
        """PX4's and the configs' usual ports: zenoh 7447 (GCS), 7451.. (agents), MAVLink 14540.. / 14580.."""
        return cls(7447, tuple(7451 + i for i in range(n)), 7449, 7448, 14540, 14580)

    @classmethod
    def from_base(cls, base: int, n: int) -> Ports:
        """zenoh ``base`` (GCS), ``base+1..`` (agents), ``base+90`` (sim), ``base+91`` (monitor);
        MAVLink ``base+100..`` (agents), ``base+200..`` (autopilots); PX4's simulator TCP ``base+300..``."""
        return cls(base, tuple(base + 1 + i for i in range(n)), base + 90, base + 91, base + 100, base + 200,
                   base + 300)

    def all(self) -> list[tuple[str, int]]:
        """Every (protocol, port) the run binds."""
        out = [("tcp", self.gcs), ("tcp", self.sim_bus), ("tcp", self.monitor_bus)]
        out += [("tcp", p) for p in self.agent_bus]
        out += [("udp", self.agent_mavlink + i) for i in range(self.n)]
        out += [("tcp", self.px4_tcp + i) for i in range(self.n)]
        return out + [("udp", self.autopilot_mavlink + i) for i in range(self.n)]


def port_free(kind: str, port: int) -> bool:
    """Whether ``kind`` (``"tcp"``/``"udp"``) ``port`` on 127.0.0.1 can be bound now.

    TCP is checked with SO_REUSEADDR, as zenoh's listener binds: a port whose
    only sockets are closed connections in TIME_WAIT (a demo that just ended)
    is free to it; a listener still conflicts.
    """
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM if kind == "tcp" else socket.SOCK_DGRAM)
    if kind == "tcp":
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def busy_ports(ports: Ports) -> list[str]:
    """``["tcp/7447", ...]``: the ports of ``ports`` something else holds."""
    return [f"{k}/{p}" for k, p in ports.all() if not port_free(k, p)]


def endpoint(port: int) -> str:
    """The zenoh endpoint of a local TCP port."""
    return f"tcp/127.0.0.1:{port}"
