"""Byte transports under the MAVLink parser: UDP sockets and serial ports.

Both are non-blocking: :meth:`read` returns what is there now (bounded), so
the agent's loop never waits on the link. Serial uses ``termios`` from the
standard library (Linux, Raspberry Pi UART) — no pyserial needed.
"""

from __future__ import annotations

import errno
import os
import socket
from typing import Protocol

from onboard.link.url import SerialUrl, UdpUrl, parse_host_port, parse_url

__all__ = ["Transport", "UdpTransport", "SerialTransport", "open_transport", "TransportError"]


class TransportError(OSError):
    """A transport could not be opened (one line naming URL and reason)."""


class Transport(Protocol):
    def read(self, max_chunks: int = 64) -> list[bytes]: ...
    def write(self, data: bytes) -> bool: ...
    def close(self) -> None: ...
    @property
    def can_send(self) -> bool: ...


class UdpTransport:
    """UDP, talking to one autopilot endpoint only.

    - ``udpout://host:port``: the remote is fixed; datagrams from anywhere else
      are dropped.
    - ``udp://[host]:port`` (bound): the remote is ``peer`` if given (the
      configured autopilot address), else unknown until the link :meth:`pin`-s
      the autopilot's source and then :meth:`lock`-s it (onboard.link.mavlink_link).
      Once locked, datagrams from any other source are dropped unread and
      counted (``foreign``), and replies go to the locked endpoint only.
      (Before issue 17 a bound link answered whoever spoke last: a stranger's
      datagram flood diverted 30-43 % of the setpoints.)
    """

    #: each read() chunk is one datagram holding whole MAVLink frames
    datagrams = True

    def __init__(self, url: UdpUrl, peer: tuple[str, int] | None = None) -> None:
        self.url = url
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.remote: tuple[str, int] | None = None
        #: only the remote's datagrams are read (udpout, configured, or locked)
        self.locked = False
        #: datagrams dropped unread because they came from another endpoint than the autopilot's
        self.foreign = 0
        #: the source address of each chunk of the last read()
        self.sources: list[tuple[str, int]] = []
        try:
            if url.outgoing:
                self.sock.bind(("0.0.0.0" if url.host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0))
                self.remote, self.locked = _resolve(url.host, url.port), True
            else:
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self.sock.bind((url.host, url.port))
                if peer is not None:
                    self.remote, self.locked = _resolve(*peer), True
        except OSError as exc:
            self.sock.close()
            raise TransportError(f"udp {url.host}:{url.port}: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.send_errors = 0

    @property
    def local_port(self) -> int:
        return self.sock.getsockname()[1]

    @property
    def can_send(self) -> bool:
        return self.remote is not None

    def pin(self, addr: tuple[str, int] | None) -> None:
        """Send to ``addr`` (None: to nobody) while still reading every source."""
        if not self.locked:
            self.remote = None if addr is None else (addr[0], int(addr[1]))

    def lock(self) -> None:
        """From now on, read only the pinned endpoint."""
        if self.remote is not None:
            self.locked = True

    def read(self, max_chunks: int = 64) -> list[bytes]:
        out: list[bytes] = []
        src: list[tuple[str, int]] = []
        remote = self.remote if self.locked else None
        for _ in range(max_chunks):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ICMP port unreachable surfaced on Linux
                break
            if remote is not None and addr != remote:
                self.foreign += 1
                continue
            out.append(data)
            src.append(addr)
        self.sources = src
        return out

    def write(self, data: bytes) -> bool:
        if self.remote is None:
            return False
        try:
            self.sock.sendto(data, self.remote)
            return True
        except OSError:
            self.send_errors += 1
            return False

    def close(self) -> None:
        self.sock.close()


def _resolve(host: str, port: int) -> tuple[str, int]:
    """An IPv4 address the socket layer reports sources as (``localhost`` -> 127.0.0.1)."""
    try:
        return socket.gethostbyname(host), int(port)
    except OSError as exc:
        raise OSError(f"cannot resolve {host!r}: {exc.strerror or exc}") from None


class SerialTransport:
    """A UART in raw mode, non-blocking (termios)."""

    datagrams = False  # a byte stream: frames may span reads

    def __init__(self, url: SerialUrl) -> None:
        import termios
        import tty

        self.url = url
        try:
            self.fd = os.open(url.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise TransportError(f"serial {url.device}: {exc.strerror or exc}") from None
        try:
            tty.setraw(self.fd)
            attrs = termios.tcgetattr(self.fd)
            speed = getattr(termios, f"B{url.baud}", None)
            if speed is not None:
                attrs[4] = attrs[5] = speed
            attrs[2] |= termios.CLOCAL | termios.CREAD
            termios.tcsetattr(self.fd, termios.TCSANOW, attrs)
        except termios.error as exc:
            os.close(self.fd)
            raise TransportError(f"serial {url.device}: cannot configure: {exc}") from None
        self.send_errors = 0

    @property
    def can_send(self) -> bool:
        return True

    def read(self, max_chunks: int = 64) -> list[bytes]:
        out: list[bytes] = []
        for _ in range(max_chunks):
            try:
                data = os.read(self.fd, 4096)
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EIO):
                    break
                raise
            if not data:
                break
            out.append(data)
        return out

    def write(self, data: bytes) -> bool:
        try:
            os.write(self.fd, data)
            return True
        except OSError:
            self.send_errors += 1
            return False

    def close(self) -> None:
        try:
            os.close(self.fd)
        except OSError:
            pass


def open_transport(url: str, peer: str | None = None) -> UdpTransport | SerialTransport:
    """Open the transport a MAVLink URL names (``peer``: a bound UDP link's autopilot ``host:port``)."""
    parsed = parse_url(url)
    if isinstance(parsed, UdpUrl):
        return UdpTransport(parsed, parse_host_port(peer) if peer else None)
    return SerialTransport(parsed)
