"""Bus settings of one process (section ``bus`` of the agent, GCS and simulator configs).

Data only (no zenoh import): :func:`onboard.bus.session.zenoh_config` turns it
into a zenoh Config.

**Secure by default on a real network, easy on loopback.** A process whose
bus stays on loopback (the embedded default, the demo, the tests) needs
nothing. A bus that listens on, connects to or scouts beyond loopback must
run zenoh over TLS with mutual authentication and with access control (the
role table of ``config/zenoh/field-tls.json5``); otherwise the process
refuses to start, naming the field, unless the config says ``insecure:
true``. :func:`security_problems` is the one rule, applied to these fields
when the file is loaded and to the final zenoh configuration (a
``zenoh_config`` file included) when the session opens.
"""

from __future__ import annotations

import ipaddress
import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal

import msgspec

from onboard.bus.codec import WireFormat
from onboard.configfile import FieldError
from onboard.configpaths import resolve

__all__ = ["BusConfig", "BusTls", "endpoint_is_local", "security_problems", "SECURE_PROTOCOLS"]

#: zenoh link protocols that carry TLS (quic is TLS 1.3 inside)
SECURE_PROTOCOLS = ("tls", "quic")
#: link protocols that never leave the machine
_LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe")
_EP_RE = re.compile(r"^(?P<proto>[a-z0-9-]+)/(?P<addr>[^?#]*)")


def endpoint_is_local(endpoint: str) -> bool:
    """Whether a zenoh endpoint (``tcp/127.0.0.1:7447``, ``tls/[::1]:0#iface=lo``)
    stays on this machine: a loopback address, ``localhost`` or a Unix socket."""
    m = _EP_RE.match(endpoint.strip())
    if m is None:
        return False
    if m.group("proto") in _LOCAL_PROTOCOLS:
        return True
    addr = m.group("addr")
    host = addr.rsplit(":", 1)[0] if ":" in addr else addr
    host = host.strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: may resolve anywhere


def _protocol(endpoint: str) -> str:
    m = _EP_RE.match(endpoint.strip())
    return m.group("proto") if m else ""


def _by_mode(value: Any, mode: str) -> Any:
    """zenoh's mode-dependent values (``{router: [...], peer: [...]}``) for ``mode``."""
    if isinstance(value, Mapping) and set(value) <= {"router", "peer", "client"}:
        return value.get(mode)
    return value


def security_problems(conf: Mapping[str, Any]) -> list[tuple[str, Any, str]]:
    """Why a zenoh configuration (zenoh's JSON structure) is not fit for a real
    network, as ``(field, value, reason)``; empty if it stays on loopback or is
    TLS + mutual authentication + access control. zenoh's defaults count
    (no ``listen``: a peer listens on ``tcp/[::]:0``; multicast scouting on)."""
    mode = conf.get("mode") or "peer"
    listen = _by_mode((conf.get("listen") or {}).get("endpoints"), mode)
    if listen is None:
        listen = ["tcp/[::]:7447"] if mode == "router" else (["tcp/[::]:0"] if mode == "peer" else [])
    connect = _by_mode((conf.get("connect") or {}).get("endpoints"), mode) or []
    scouting = conf.get("scouting") or {}
    multicast = (scouting.get("multicast") or {}).get("enabled")
    multicast = _by_mode(multicast, mode)
    multicast = True if multicast is None else bool(multicast)
    remote = [ep for ep in (*listen, *connect) if not endpoint_is_local(ep)]
    if not remote and not multicast:
        return []
    out: list[tuple[str, Any, str]] = []
    why = (f"endpoint {remote[0]!r} is beyond loopback" if remote
           else "multicast scouting connects to whoever answers")
    sides = [("listen/endpoints", listen), ("connect/endpoints", connect)]
    sides.sort(key=lambda side: not (remote and remote[0] in side[1]))  # the field reaching out first
    for field, eps in sides:
        plain = sorted((ep for ep in eps if _protocol(ep) not in SECURE_PROTOCOLS), key=endpoint_is_local)
        if plain:
            out.append((field, plain[0], f"{why}: every endpoint must be tls/ (or quic/)"))
    link = (conf.get("transport") or {}).get("link") or {}
    protocols = link.get("protocols")
    if protocols is None or any(p not in SECURE_PROTOCOLS for p in protocols):
        out.append(("transport/link/protocols", protocols,
                    f"{why}: must be [\"tls\"] (no plain link to a peer learned by gossip)"))
    tls = link.get("tls") or {}
    if not tls.get("root_ca_certificate"):
        out.append(("transport/link/tls/root_ca_certificate", tls.get("root_ca_certificate"),
                    f"{why}: TLS needs the robot's CA"))
    # every node both accepts and opens links (peer mode, gossip): both sides need them
    for key in ("listen_certificate", "listen_private_key", "connect_certificate", "connect_private_key"):
        if not tls.get(key):
            out.append((f"transport/link/tls/{key}", tls.get(key),
                        f"{why}: mutual TLS needs this node's certificate and key"))
    if tls.get("enable_mtls") is not True:
        out.append(("transport/link/tls/enable_mtls", tls.get("enable_mtls"),
                    f"{why}: must be true (peers must present a certificate of the robot's CA)"))
    acl = conf.get("access_control") or {}
    if acl.get("enabled") is not True:
        out.append(("access_control/enabled", acl.get("enabled"),
                    f"{why}: must be true (else any certificate of the CA may command)"))
    elif (acl.get("default_permission") or "deny") != "deny":
        out.append(("access_control/default_permission", acl.get("default_permission"), f"{why}: must be 'deny'"))
    return out


def tls_files(conf: Mapping[str, Any]) -> Iterable[tuple[str, str]]:
    """``(field, path)`` of every TLS file a zenoh configuration names."""
    tls = ((conf.get("transport") or {}).get("link") or {}).get("tls") or {}
    for key in ("root_ca_certificate", "listen_certificate", "listen_private_key", "connect_certificate",
                "connect_private_key"):
        if tls.get(key):
            yield f"transport/link/tls/{key}", str(tls[key])


class BusTls(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """This node's TLS files (made by ``fpr-certs``, installed by ``fpr-deploy``).

    The same certificate serves the links this node accepts and those it
    opens (peer mode); mutual authentication is always on.
    """

    root_ca: str = "/etc/fpr/tls/ca.pem"     # the robot's CA certificate
    cert: str = "/etc/fpr/tls/node.pem"      # this node's certificate (CN gcs, uav<k>, sim)
    key: str = "/etc/fpr/tls/node.key"       # its private key (mode 0600)
    #: check the peer's certificate names the address dialled (needs --san on fpr-certs)
    verify_name_on_connect: bool = False

    def zenoh(self) -> dict[str, Any]:
        """The ``transport/link/tls`` section."""
        return {
            "root_ca_certificate": self.root_ca,
            "listen_certificate": self.cert,
            "listen_private_key": self.key,
            "connect_certificate": self.cert,
            "connect_private_key": self.key,
            "enable_mtls": True,
            "verify_name_on_connect": self.verify_name_on_connect,
            "close_link_on_expiration": True,
        }


class BusConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """Bus settings of one process (agent, GCS, simulator)."""

    robot: str = "fpr"
    mode: Literal["peer", "client", "router"] = "peer"
    #: endpoints this process listens on (``tcp/127.0.0.1:0`` = any free port)
    listen: list[str] = msgspec.field(default_factory=lambda: ["tcp/127.0.0.1:0"])
    #: endpoints to connect to (peers, or a router); retried until they appear
    connect: list[str] = []
    #: multicast scouting finds peers without endpoints; off by default so that
    #: parallel runs (tests, several SITLs) never cross-talk
    multicast_scouting: bool = False
    #: gossip scouting (zenoh's default: on): a node tells its peers about the
    #: others it knows, so they connect to each other from one entry point. A
    #: robot with complete connect lists (every pair dialled, the demo, the
    #: uavN configs) sets it off: with gossip on, zenoh 1.10 stops delivering
    #: *everything* to a node (from every peer) while one of its links is
    #: silently dead, until that link is back (docs/failsafes.md, "Bus")
    gossip: bool = True
    #: retry a connect endpoint that is not (or no longer) reachable every this
    #: many seconds (zenoh's default: 1 s, backing off to 4 s); a restarted peer
    #: is then linked again within this of its start (docs/failsafes.md, "Bus")
    connect_retry_s: float | None = None
    #: transport lease [ms]: a peer silent this long is declared gone and its
    #: liveliness tokens vanish. zenoh's default (10000) is far too slow.
    lease_ms: int = 1000
    #: keep-alive messages per lease period
    keep_alive: int = 4
    #: zenoh JSON5 file used *instead of* the fields above (except ``robot``,
    #: ``wire``, ``insecure``)
    zenoh_config: str | None = None
    wire: WireFormat = "msgpack"
    #: TLS with mutual authentication (required beyond loopback)
    tls: BusTls | None = None
    #: a zenoh JSON5 file whose ``access_control`` section (the role table) this
    #: bus uses, e.g. ``config/zenoh/field-tls.json5`` (required beyond loopback)
    access_control: str | None = None
    #: allow a bus beyond loopback without TLS / access control (a lab bench only:
    #: anyone on the network can then command the robot)
    insecure: bool = False

    def __post_init__(self) -> None:
        from onboard.bus.keys import KeyError_, check_robot

        try:
            check_robot(self.robot)
        except KeyError_ as exc:
            raise FieldError("robot", self.robot, str(exc)) from None
        if not 100 <= self.lease_ms <= 60000:
            raise FieldError("lease_ms", self.lease_ms, "must be in 100..60000 ms")
        if not 1 <= self.keep_alive <= 20:
            raise FieldError("keep_alive", self.keep_alive, "must be in 1..20")
        if self.connect_retry_s is not None and not (math.isfinite(self.connect_retry_s)
                                                     and 0.01 <= self.connect_retry_s <= 60.0):
            raise FieldError("connect_retry_s", self.connect_retry_s, "must be in 0.01..60 s")
        for name in ("listen", "connect"):
            for ep in getattr(self, name):
                if "/" not in ep:
                    raise FieldError(name, ep, "endpoint must look like 'tcp/host:port'")
        for name in ("zenoh_config", "access_control"):
            path = getattr(self, name)
            if path is not None and not resolve(path).is_file():
                raise FieldError(name, path, "file not found")
        if self.zenoh_config is None and not self.insecure:
            for field, value, reason in security_problems(self.as_zenoh(acl_enabled=self.access_control is not None)):
                raise FieldError(_FIELD_NAMES.get(field, field), value, f"{reason} (or set insecure: true)")

    def as_zenoh(self, acl_enabled: bool = False) -> dict[str, Any]:
        """These fields as zenoh's configuration structure (without the ACL body)."""
        link: dict[str, Any] = {"tx": {"lease": self.lease_ms, "keep_alive": self.keep_alive}}
        if self.tls is not None:
            link["tls"] = self.tls.zenoh()
            link["protocols"] = list(SECURE_PROTOCOLS)
        out: dict[str, Any] = {
            "mode": self.mode,
            "listen": {"endpoints": list(self.listen)},
            "connect": {"endpoints": list(self.connect)},
            "scouting": {"multicast": {"enabled": self.multicast_scouting}, "gossip": {"enabled": self.gossip}},
            "transport": {"link": link},
        }
        if self.connect_retry_s is not None:
            ms = int(round(self.connect_retry_s * 1000))
            out["connect"]["retry"] = {"period_init_ms": ms, "period_max_ms": ms, "period_increase_factor": 1.0}
        if acl_enabled:
            out["access_control"] = {"enabled": True, "default_permission": "deny"}
        return out


#: zenoh config paths -> the BusConfig field that sets them (for error messages)
_FIELD_NAMES = {
    "listen/endpoints": "listen",
    "connect/endpoints": "connect",
    "transport/link/protocols": "tls",
    "transport/link/tls/root_ca_certificate": "tls",
    "transport/link/tls/listen_certificate": "tls",
    "transport/link/tls/listen_private_key": "tls",
    "transport/link/tls/connect_certificate": "tls",
    "transport/link/tls/connect_private_key": "tls",
    "transport/link/tls/enable_mtls": "tls",
    "access_control/enabled": "access_control",
    "access_control/default_permission": "access_control",
}


def tls_path_problem(path: str, private: bool) -> str | None:
    """Why a TLS file cannot be used (missing, unreadable, a key readable by others)."""
    p = Path(path)
    try:
        st = p.stat()
        with p.open("rb") as fh:
            head = fh.read(64)
    except OSError as exc:
        return f"cannot read: {exc.strerror or exc}"
    if b"-----BEGIN" not in head:
        return "not a PEM file"
    if private and st.st_mode & 0o077:
        return f"mode {st.st_mode & 0o777:04o}: a private key must not be readable by group/others (chmod 600)"
    return None
