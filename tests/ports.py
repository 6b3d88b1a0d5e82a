"""Port ranges for tests that need fixed ports (several processes agree on them).

Fixed ports are drawn *below* the kernel's ephemeral range: a port inside it
can be taken by any outgoing connection (zenoh dials many) between the
check that it is free and the bind, which failed a demo test in CI with
"Address already in use" on 127.0.0.1:53400.
"""

from __future__ import annotations

import random
import socket

LOWEST = 10000


def ephemeral_low() -> int:
    """First port of the kernel's ephemeral range (32768 if unknown)."""
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def random_base(span: int, step: int = 1) -> int:
    """A random base port with ``base + span`` still below the ephemeral range."""
    hi = ephemeral_low() - span - 1
    if hi <= LOWEST:
        raise RuntimeError(f"no room for {span} fixed ports below the ephemeral range ({ephemeral_low()})")
    return random.randrange(LOWEST, hi, step)


def port_free(port: int, kinds: tuple[int, ...] = (socket.SOCK_STREAM, socket.SOCK_DGRAM)) -> bool:
    """Whether ``port`` on 127.0.0.1 can be bound now, for each socket kind in ``kinds``
    (TCP with SO_REUSEADDR, as zenoh binds: TIME_WAIT leftovers do not count, listeners do)."""
    for kind in kinds:
        s = socket.socket(socket.AF_INET, kind)
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        finally:
            s.close()
    return True


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that the kernel says is free now (ephemeral range)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that the kernel says is free now (ephemeral range)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
