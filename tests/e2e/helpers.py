"""Shared helpers of the end-to-end tests: free port ranges on 127.0.0.1."""

from __future__ import annotations

import socket

import pytest

from tests.ports import free_tcp_port, port_free, random_base  # noqa: F401 - free_tcp_port re-exported


def port_base(n: int = 3) -> int:
    """A base B with B..B+n, B+90, B+91 (TCP) and B+100.., B+200.. (UDP, n each) free: a demo of n agents."""
    for _ in range(100):
        base = random_base(300, 300)
        tcp = [base + k for k in (*range(n + 1), 90, 91)]
        udp = [base + k for off in (100, 200) for k in range(off, off + n)]
        if all(port_free(p, (socket.SOCK_STREAM,)) for p in tcp) and all(port_free(p, (socket.SOCK_DGRAM,)) for p in udp):
            return base
    pytest.skip("no free port range on 127.0.0.1")
