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

from onboard.link.url import SerialUrl, UdpUrl, parse_url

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
    """UDP: bound (answer the last sender) or outgoing (fixed remote)."""

    #: each read() chunk is one datagram holding whole MAVLink frames
    datagrams = True

    def __init__(self, url: UdpUrl) -> None:
        self.url = url
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if url.outgoing:
                self.sock.bind(("0.0.0.0" if url.host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0))
                self.remote: tuple[str, int] | None = (url.host, url.port)
            else:
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self.sock.bind((url.host, url.port))
                self.remote = None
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

    def read(self, max_chunks: int = 64) -> list[bytes]:
        out: list[bytes] = []
        for _ in range(max_chunks):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ICMP port unreachable surfaced on Linux
                break
            if not self.url.outgoing:
                self.remote = addr  # answer whoever speaks (PX4 SITL behaviour)
            out.append(data)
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


def open_transport(url: str) -> UdpTransport | SerialTransport:
    """Open the transport a MAVLink URL names."""
    parsed = parse_url(url)
    if isinstance(parsed, UdpUrl):
        return UdpTransport(parsed)
    return SerialTransport(parsed)
