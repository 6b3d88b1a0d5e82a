"""Shared helpers of the end-to-end tests: free port ranges on 127.0.0.1."""

from __future__ import annotations

import socket

import pytest

from tests.ports import free_tcp_port, port_free, random_base  # noqa: F401 - free_tcp_port re-exported


def port_base() -> int:
    """A base B with B..B+3, B+90, B+91 (TCP) and B+100..102, B+200..202 (UDP) free."""
    for _ in range(100):
        base = random_base(300, 300)
        tcp = [base + k for k in (0, 1, 2, 3, 90, 91)]
        udp = [base + k for k in (100, 101, 102, 200, 201, 202)]
        if all(port_free(p, (socket.SOCK_STREAM,)) for p in tcp) and all(port_free(p, (socket.SOCK_DGRAM,)) for p in udp):
            return base
    pytest.skip("no free port range on 127.0.0.1")


