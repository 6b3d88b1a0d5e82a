"""Network namespaces for ``fpr-sitl demo --netns``: one per process, on a private switch.

Every process of the demo (the simulator, each agent, the ground station and
the demo's own monitor) gets its own network namespace with one interface,
``eth0`` (10.77.0.k/24), plugged into a bridge that lives in a namespace of
its own (the "hub"). So each process has its own address and its own
loopback, the bus between them crosses a real (virtual) network, and a fault
can cut one link the way a radio or a cable does: :meth:`Netns.cut` isolates
two ports of the bridge from each other (``bridge_slave isolated``), frames
between them are dropped silently, every other pair still talks.

Nothing of the machine's own network is touched: the namespaces are new, the
bridge has no uplink, and :meth:`Netns.close` deletes them all. Needs root and
``ip`` (iproute2); :func:`unavailable` says why not, for a clean skip.

The MAVLink link of each quadrotor (on the robot: a UART between the Pi and
its flight controller, not the network) is carried between the simulator's
namespace and the agent's by :mod:`sitl.demo_mavtap`, which opens one socket in
each (:func:`enter`).
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from dataclasses import dataclass, field

__all__ = ["Netns", "NetnsError", "cleanup_stale", "enter", "unavailable"]

CLONE_NEWNET = 0x40000000
SUBNET = "10.77.0"


class NetnsError(RuntimeError):
    """A namespace could not be set up (one line: the command and its error)."""


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    p = subprocess.run(["ip", *args], capture_output=True, text=True, check=False)
    if check and p.returncode != 0:
        raise NetnsError(f"ip {' '.join(args)}: {p.stderr.strip() or f'exit {p.returncode}'}")
    return p


def enter(name: str) -> None:
    """Move the calling thread into network namespace ``name`` (``/run/netns/<name>``).

    Threads started afterwards (zenoh's runtime among them, if it starts
    later) inherit it; sockets opened before keep their namespace."""
    fd = os.open(f"/run/netns/{name}", os.O_RDONLY)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.setns(fd, CLONE_NEWNET) != 0:
            err = ctypes.get_errno()
            raise NetnsError(f"setns({name}): {os.strerror(err)}")
    finally:
        os.close(fd)


def cleanup_stale() -> list[str]:
    """Delete the namespaces of demos that died without cleaning up (``fpr<pid>-*`` of a dead pid)."""
    import re

    p = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, check=False)
    gone = []
    for line in p.stdout.splitlines():
        name = line.split()[0] if line.split() else ""
        m = re.match(r"^fpr(?:probe)?(\d+)-", name)
        if m and not os.path.exists(f"/proc/{m.group(1)}"):
            _ip("netns", "del", name, check=False)
            gone.append(name)
    return gone


_checked: list[str | None] = []


def unavailable() -> str | None:
    """Why ``--netns`` cannot run here (None if it can): root, iproute2, veth, bridge, port isolation."""
    if _checked:
        return _checked[0]
    why = None
    if os.geteuid() != 0:
        why = "network namespaces need root"
    elif shutil.which("ip") is None:
        why = "no 'ip' command (iproute2)"
    else:
        probe = Netns(f"fprprobe{os.getpid()}", ["a", "b"])
        try:
            probe.create()
            probe.cut("a", "b")
            probe.join()
        except (NetnsError, OSError) as exc:
            why = f"network namespaces not usable here: {exc}"
        finally:
            probe.close()
    _checked.append(why)
    return why


@dataclass
class Netns:
    """Namespaces ``<prefix>-<node>`` for ``nodes`` and ``<prefix>-hub`` (the bridge)."""

    prefix: str
    nodes: list[str]
    addresses: dict[str, str] = field(default_factory=dict)
    _made: list[str] = field(default_factory=list)
    _cut: tuple[str, str] | None = None

    def __post_init__(self) -> None:
        if len(self.nodes) > 250:
            raise ValueError("at most 250 nodes")
        self.addresses = {n: f"{SUBNET}.{k + 1}" for k, n in enumerate(self.nodes)}

    @property
    def hub(self) -> str:
        return f"{self.prefix}-hub"

    def name(self, node: str) -> str:
        """The namespace of ``node``."""
        return f"{self.prefix}-{node}"

    def address(self, node: str) -> str:
        return self.addresses[node]

    def exec_prefix(self, node: str) -> list[str]:
        """argv prefix that runs a program in ``node``'s namespace (``ip`` execs it: same pid)."""
        return ["ip", "netns", "exec", self.name(node)]

    def _port(self, node: str) -> str:
        return f"p{self.nodes.index(node)}"

    def create(self) -> Netns:
        """The hub with its bridge, then each node: lo up, eth0 with its address, plugged in."""
        _ip("netns", "add", self.hub)
        self._made.append(self.hub)
        _ip("-n", self.hub, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.hub, "link", "set", "br0", "up")
        for node in self.nodes:
            ns = self.name(node)
            _ip("netns", "add", ns)
            self._made.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("link", "add", "eth0", "netns", ns, "type", "veth", "peer", "name", self._port(node), "netns", self.hub)
            _ip("-n", ns, "addr", "add", f"{self.address(node)}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", self.hub, "link", "set", self._port(node), "master", "br0")
            _ip("-n", self.hub, "link", "set", self._port(node), "up")
        return self

    def _isolate(self, node: str, on: bool) -> None:
        _ip("-n", self.hub, "link", "set", "dev", self._port(node), "type", "bridge_slave", "isolated",
            "on" if on else "off")

    def cut(self, a: str, b: str) -> None:
        """Cut the link between ``a`` and ``b`` only (frames between them dropped, silently).

        Isolated bridge ports cannot reach each other but still reach every
        other port, so exactly one pair can be cut at a time."""
        if self._cut is not None and set(self._cut) != {a, b}:
            raise NetnsError(f"{self._cut[0]}-{self._cut[1]} is cut already: one link at a time")
        for node in (a, b):
            self._isolate(node, True)
        self._cut = (a, b)

    def join(self) -> None:
        """Restore the link cut by :meth:`cut`."""
        if self._cut is not None:
            for node in self._cut:
                self._isolate(node, False)
        self._cut = None

    def close(self) -> None:
        """Delete every namespace made (their interfaces go with them)."""
        for ns in reversed(self._made):
            _ip("netns", "del", ns, check=False)
        self._made = []
