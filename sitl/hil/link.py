"""Byte links to a PX4 autopilot: TCP server for PX4 SITL, serial port for a Pixhawk.

PX4 SITL is the TCP *client*: ``px4-rc.simulator`` runs
``simulator_mavlink start -c $((4560+px4_instance))`` and
``SimulatorMavlink::run`` connects to that port (retrying every 0.5 ms until
the simulator accepts, TCP_NODELAY). So the simulator listens on
``tcp_port_base + i`` and accepts one connection per quadrotor.

A Pixhawk with ``SYS_HITL=1`` talks MAVLink on its USB port (PX4 HITL docs:
the simulator connects to ``/dev/ttyACM0`` at 921600 baud). The port is
opened raw with termios (no pyserial needed).
"""

from __future__ import annotations

import errno
import os
import select
import socket
import termios
import time

__all__ = ["HilError", "LinkClosed", "Link", "TcpServerLink", "SerialLink"]


class HilError(OSError):
    """A HIL link or autopilot problem, with a one-line message."""


class LinkClosed(HilError):
    """The autopilot closed the link (PX4 exited, USB unplugged)."""


class Link:
    name = "link"

    def open(self, timeout_s: float) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def send(self, data: bytes) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def recv(self, timeout_s: float) -> bytes:  # pragma: no cover - interface
        """Bytes available within ``timeout_s`` (b"" if none); :class:`LinkClosed` at EOF."""
        raise NotImplementedError

    def close(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError


class TcpServerLink(Link):
    """Listens on ``host:port`` (bound at construction: a busy port fails at once)."""

    def __init__(self, host: str, port: int) -> None:
        self.name = f"tcp {host}:{port}"
        self.host, self.port = host, port
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._srv.bind((host, port))
        except OSError as exc:
            self._srv.close()
            raise HilError(f"cannot listen for PX4 on {self.name}: {exc.strerror or exc}") from None
        self._srv.listen(1)
        self.port = int(self._srv.getsockname()[1])  # port 0: the OS picked one
        self.name = f"tcp {host}:{self.port}"
        self.peer_host: str | None = None  #: PX4's address once connected
        self._sock: socket.socket | None = None

    def open(self, timeout_s: float) -> None:
        if self._sock is not None:
            return
        r, _, _ = select.select([self._srv], [], [], timeout_s)
        if not r:
            raise HilError(f"no PX4 connected on {self.name} within {timeout_s:g} s")
        self._sock, peer = self._srv.accept()
        self.peer_host = str(peer[0])
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.name = f"{self.name} <- {peer[0]}:{peer[1]}"

    def send(self, data: bytes) -> None:
        if self._sock is None:
            raise HilError(f"{self.name}: not connected")
        try:
            self._sock.sendall(data)
        except OSError as exc:
            raise LinkClosed(f"{self.name}: connection lost ({exc.strerror or exc})") from None

    def recv(self, timeout_s: float) -> bytes:
        if self._sock is None:
            raise HilError(f"{self.name}: not connected")
        r, _, _ = select.select([self._sock], [], [], max(0.0, timeout_s))
        if not r:
            return b""
        try:
            data = self._sock.recv(65536)
        except OSError as exc:
            raise LinkClosed(f"{self.name}: connection lost ({exc.strerror or exc})") from None
        if not data:
            raise LinkClosed(f"{self.name}: PX4 closed the connection")
        return data

    def close(self) -> None:
        for s in (self._sock, self._srv):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
        self._sock = None


_BAUD = {b: getattr(termios, f"B{b}") for b in (9600, 57600, 115200, 230400, 460800, 500000, 921600, 1000000,
                                                  1500000, 2000000, 3000000) if hasattr(termios, f"B{b}")}


class SerialLink(Link):
    """Raw serial port (USB CDC of a Pixhawk) at ``baud``; opened at construction."""

    def __init__(self, device: str, baud: int = 921600) -> None:
        self.name = f"serial {device}"
        if baud not in _BAUD:
            raise HilError(f"{self.name}: unsupported baud rate {baud} (use one of {sorted(_BAUD)})")
        try:
            self._fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except FileNotFoundError:
            raise HilError(f"serial port {device} does not exist (is the Pixhawk plugged in?)") from None
        except OSError as exc:
            raise HilError(f"cannot open serial port {device}: {exc.strerror or exc}") from None
        try:
            if os.isatty(self._fd):
                attrs = termios.tcgetattr(self._fd)
                attrs[0] = 0  # iflag: raw
                attrs[1] = 0  # oflag
                attrs[2] = termios.CS8 | termios.CREAD | termios.CLOCAL
                attrs[3] = 0  # lflag: no echo, non-canonical
                attrs[4] = attrs[5] = _BAUD[baud]
                attrs[6][termios.VMIN] = 0
                attrs[6][termios.VTIME] = 0
                termios.tcsetattr(self._fd, termios.TCSANOW, attrs)
        except termios.error as exc:
            os.close(self._fd)
            raise HilError(f"cannot configure serial port {device}: {exc}") from None

    def open(self, timeout_s: float) -> None:
        return None

    def send(self, data: bytes) -> None:
        view = memoryview(data)
        deadline = time.monotonic() + 1.0
        while view:
            try:
                n = os.write(self._fd, view)
                view = view[n:]
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise HilError(f"{self.name}: write blocked for 1 s") from None
                select.select([], [self._fd], [], 0.05)
            except OSError as exc:
                raise LinkClosed(f"{self.name}: {exc.strerror or exc}") from None

    def recv(self, timeout_s: float) -> bytes:
        r, _, _ = select.select([self._fd], [], [], max(0.0, timeout_s))
        if not r:
            return b""
        try:
            data = os.read(self._fd, 65536)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno in (errno.EIO, errno.ENXIO, errno.ENODEV):
                raise LinkClosed(f"{self.name}: device gone ({exc.strerror})") from None
            raise LinkClosed(f"{self.name}: {exc.strerror or exc}") from None
        if not data:
            raise LinkClosed(f"{self.name}: device closed")
        return data

    def close(self) -> None:
        try:
            os.close(self._fd)
        except OSError:
            pass


class UdpGateway:
    """The simulator as MAVLink gateway of a Pixhawk in HITL (PX4 HITL docs: "the
    simulator acts as gateway to share MAVLink data between PX4 and QGroundControl").

    The Pixhawk's USB port carries the HIL traffic, so its other messages are
    forwarded to UDP ``remote_host:remote_port`` (the agent's port 14540 + i)
    and datagrams arriving on ``bind_host:local_port`` (14580 + i, like PX4
    SITL's onboard link) go to the Pixhawk: an agent connects to a HITL
    Pixhawk exactly as to PX4 SITL. Peers that send to it are answered too.
    """

    def __init__(self, local_port: int, remote_host: str, remote_port: int, bind_host: str = "127.0.0.1") -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((bind_host, local_port))
        except OSError as exc:
            self.sock.close()
            raise HilError(f"cannot bind the HITL gateway on udp {bind_host}:{local_port}: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.local_port = int(self.sock.getsockname()[1])
        self.peers: list[tuple[str, int]] = [(remote_host, remote_port)]
        self.forwarded_out = 0
        self.forwarded_in = 0

    def send(self, frame: bytes) -> None:
        for p in self.peers:
            try:
                self.sock.sendto(frame, p)
                self.forwarded_out += 1
            except OSError:
                pass  # nobody listening yet (ICMP refused): fine for UDP

    def poll(self) -> list[bytes]:
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, ConnectionRefusedError):
                break
            except OSError:
                break
            if addr not in self.peers:
                self.peers.append(addr)
            out.append(data)
            self.forwarded_in += 1
        return out

    def close(self) -> None:
        self.sock.close()
