"""One boundary for every autopilot: ``--autopilot`` is configuration, not code.

``builtin``
    the built-in PX4-like autopilot (:class:`~sitl.autopilot.autopilot.Autopilot`),
    in process — CI and lockstep scenarios.
``px4-sitl``
    one PX4 SITL instance per quadrotor, each connecting to TCP
    ``tcp_port_base + i`` (4560 + i, ``px4 -i i``).
``px4-hil:/dev/ttyACM0,/dev/ttyACM1,...``
    one Pixhawk with ``SYS_HITL=1`` per quadrotor on these serial ports
    (``PORT@BAUD`` overrides the baud rate, default 921600).

Every kind is a :class:`~sitl.simapi.SimulatorClient`; the plant and
:class:`~sitl.lockstep.Simulation` cannot tell them apart.
"""

from __future__ import annotations

from dataclasses import dataclass

from onboard.model.params import RobotParams
from sitl.config import SitlConfig
from sitl.hil.client import Px4Client
from sitl.hil.config import HilConfig
from sitl.hil.link import HilError, Link, SerialLink, TcpServerLink, UdpGateway
from sitl.simapi import SimulatorClient

__all__ = ["AutopilotSpec", "parse_autopilot", "make_clients", "close_clients"]


@dataclass(frozen=True)
class AutopilotSpec:
    kind: str  #: "builtin" | "px4-sitl" | "px4-hil"
    ports: tuple[str, ...] = ()

    @property
    def builtin(self) -> bool:
        return self.kind == "builtin"


def parse_autopilot(text: str) -> AutopilotSpec:
    """Parse ``builtin`` / ``px4-sitl`` / ``px4-hil:PORT[,PORT...]`` (one-line error otherwise)."""
    t = text.strip()
    if t in ("builtin", "px4-sitl"):
        return AutopilotSpec(t)
    if t.startswith("px4-hil:"):
        ports = tuple(p.strip() for p in t[len("px4-hil:"):].split(",") if p.strip())
        if not ports:
            raise HilError("--autopilot px4-hil:PORT,...: no serial port given (e.g. px4-hil:/dev/ttyACM0)")
        return AutopilotSpec("px4-hil", ports)
    raise HilError(f"--autopilot {text!r}: expected builtin, px4-sitl or px4-hil:/dev/ttyACM0,...")


def _serial(port: str, default_baud: int) -> SerialLink:
    dev, _, baud = port.partition("@")
    try:
        b = int(baud) if baud else default_baud
    except ValueError:
        raise HilError(f"serial port {port!r}: baud rate {baud!r} is not a number") from None
    return SerialLink(dev, b)


def make_clients(
    spec: AutopilotSpec | str, params: RobotParams, cfg: SitlConfig, hil: HilConfig | None = None
) -> list[SimulatorClient]:
    """One simulator client per quadrotor for ``spec``."""
    from sitl.autopilot.autopilot import Autopilot

    s = parse_autopilot(spec) if isinstance(spec, str) else spec
    hil = hil or HilConfig()
    n = params.n
    if s.builtin:
        return [Autopilot(i, params, cfg) for i in range(n)]
    period = 1.0 / cfg.autopilot.rate_hz
    links: list[Link] = []
    gateways: list[UdpGateway | None] = [None] * n
    try:
        if s.kind == "px4-sitl":
            links = [TcpServerLink(hil.tcp_host, hil.tcp_port_base + i) for i in range(n)]
        else:
            if len(s.ports) != n:
                raise HilError(f"px4-hil: {len(s.ports)} serial port(s) given for {n} quadrotors (one per quadrotor)")
            for p in s.ports:
                links.append(_serial(p, hil.serial_baud))
            if hil.hitl_gateway:  # agents reach each Pixhawk on UDP 14540 + i, as in SITL
                ml = cfg.mavlink
                for i in range(n):
                    gateways[i] = UdpGateway(ml.local_port_base + i, ml.remote_host, ml.remote_port_base + i)
    except HilError:
        for link in links:
            link.close()
        for g in gateways:
            if g is not None:
                g.close()
        raise
    ml = cfg.mavlink
    sitl = s.kind == "px4-sitl"  # PX4 SITL: the plant's battery to its payload link 14280 + i
    return [Px4Client(i, link, hil, period_s=period, gateway=gateways[i], sysid=ml.sysid_base + i,
                      battery_port=hil.battery_port_base + i if sitl else None) for i, link in enumerate(links)]


def close_clients(clients: list[SimulatorClient]) -> None:
    for c in clients:
        close = getattr(c, "close", None)
        if close is not None:
            close()
