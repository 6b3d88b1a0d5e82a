"""MAVLink connection URLs (the link is chosen from a string, like MAVSDK/cflib).

- ``udp://[host]:port``      bind ``host:port`` (default 0.0.0.0) and answer
  whoever talks to us: PX4's onboard link sends to the companion's 14540.
- ``udpout://host:port``     send to ``host:port`` from an ephemeral port.
- ``serial:///dev/ttyAMA0:921600``  a UART (TELEM2 on the Raspberry Pi),
  baud after the last colon (default 921600).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["UrlError", "UdpUrl", "SerialUrl", "parse_url", "parse_host_port", "BAUDS"]

BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1000000, 1500000, 2000000, 3000000)


class UrlError(ValueError):
    """A MAVLink URL does not parse (one line naming the URL)."""


@dataclass(frozen=True)
class UdpUrl:
    host: str
    port: int
    outgoing: bool  # True: udpout (we send first), False: bind and answer


@dataclass(frozen=True)
class SerialUrl:
    device: str
    baud: int


_UDP = re.compile(r"^(?P<scheme>udp|udpin|udpout)://(?P<host>[^:/]*):(?P<port>\d+)$")
_SERIAL = re.compile(r"^serial://(?P<dev>/[^:]+)(?::(?P<baud>\d+))?$")


def parse_url(url: str) -> UdpUrl | SerialUrl:
    """Parse a MAVLink URL; raise :class:`UrlError` naming what is wrong."""
    m = _UDP.match(url)
    if m:
        port = int(m.group("port"))
        outgoing = m.group("scheme") == "udpout"
        if not (1 if outgoing else 0) <= port <= 65535:  # bind to :0 = any free port
            raise UrlError(f"MAVLink URL {url!r}: port {port} out of {1 if outgoing else 0}..65535")
        host = m.group("host")
        if outgoing and not host:
            raise UrlError(f"MAVLink URL {url!r}: udpout needs a host")
        return UdpUrl(host or "0.0.0.0", port, outgoing)
    m = _SERIAL.match(url)
    if m:
        baud = int(m.group("baud") or 921600)
        if baud not in BAUDS:
            raise UrlError(f"MAVLink URL {url!r}: baud {baud} not one of {BAUDS}")
        return SerialUrl(m.group("dev"), baud)
    raise UrlError(
        f"MAVLink URL {url!r}: expected udp://[host]:port, udpout://host:port or serial:///dev/X[:baud]"
    )


_HOST_PORT = re.compile(r"^(?P<host>[A-Za-z0-9.-]+):(?P<port>\d+)$")


def parse_host_port(text: str) -> tuple[str, int]:
    """``"192.168.1.5:14580"`` -> ``("192.168.1.5", 14580)``; raise :class:`UrlError`."""
    m = _HOST_PORT.match(text.strip())
    if m is None or not 1 <= int(m.group("port")) <= 65535:
        raise UrlError(f"address {text!r}: expected host:port (port 1..65535)")
    return m.group("host"), int(m.group("port"))
