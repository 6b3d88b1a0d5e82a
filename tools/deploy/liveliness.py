"""Confirming that a restarted agent is alive (pluggable).

A checker is any object with ``async check(host, ctx) -> (ok, detail)``;
``ctx`` gives ``run`` (a remote command runner) for checkers that need the
Pi itself.  Built in: :class:`ZenohLiveliness` (the agent's liveliness token
``fpr/<robot>/agent/<i>/alive``, queried through a zenoh client session to
the Pi's endpoint), :class:`CommandLiveliness`, :class:`NoLiveliness`.
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass
from typing import Awaitable, Callable, Protocol

from .config import CredentialOptions, HostSpec, LivelinessOptions

__all__ = ["LivelinessChecker", "ZenohLiveliness", "CommandLiveliness", "NoLiveliness",
           "make_checker", "alive_key"]

RunFn = Callable[[str], Awaitable[tuple[int, str, str]]]


class LivelinessChecker(Protocol):
    def describe(self, host: HostSpec) -> str: ...

    async def check(self, host: HostSpec, run: RunFn) -> tuple[bool, str]: ...


def alive_key(robot: str, index: int, template: str | None = None) -> str:
    if template:
        return template.format(robot=robot, index=index, i=index)
    from onboard.bus.keys import agent_alive
    return agent_alive(robot, index)


@dataclass
class ZenohLiveliness:
    robot: str
    endpoint: str = "tcp/{host}:7447"
    key: str | None = None
    timeout_s: float = 20.0
    poll_s: float = 0.5
    #: (CA, certificate, key) local files for a tls/ endpoint (the field bus: mutual TLS + ACL)
    tls: tuple[str, str, str] | None = None

    def _endpoint(self, host: HostSpec) -> str:
        return self.endpoint.format(host=host.host, name=host.name, index=host.index)

    def describe(self, host: HostSpec) -> str:
        return (f"zenoh liveliness '{alive_key(self.robot, host.index, self.key)}' via "
                f"{self._endpoint(host)} within {self.timeout_s:g} s")

    def _poll(self, host: HostSpec) -> tuple[bool, str]:
        import zenoh

        key = alive_key(self.robot, host.index, self.key)
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([self._endpoint(host)]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        if self._endpoint(host).startswith(("tls/", "quic/")):
            if self.tls is None:
                return False, f"{self._endpoint(host)}: a TLS endpoint needs credentials.pki (the check's certificate)"
            ca, cert, private_key = self.tls
            conf.insert_json5("transport/link/tls", json.dumps({
                "root_ca_certificate": ca, "connect_certificate": cert, "connect_private_key": private_key,
                "enable_mtls": True, "verify_name_on_connect": False}))
        deadline = time.monotonic() + self.timeout_s
        session = None
        last = "no zenoh session"
        try:
            while True:
                try:
                    if session is None:
                        session = zenoh.open(conf)
                    for reply in session.liveliness().get(key, timeout=min(2.0, self.timeout_s)):
                        if reply.ok is not None:
                            return True, f"liveliness token {reply.ok.key_expr} present"
                    last = f"no liveliness token '{key}'"
                except Exception as exc:  # zenoh raises ZError for unreachable endpoints
                    last = f"zenoh: {exc}"
                if time.monotonic() >= deadline:
                    return False, f"{last} after {self.timeout_s:g} s at {self._endpoint(host)}"
                time.sleep(self.poll_s)
        finally:
            if session is not None:
                session.close()

    async def check(self, host: HostSpec, run: RunFn) -> tuple[bool, str]:
        return await asyncio.to_thread(self._poll, host)


@dataclass
class CommandLiveliness:
    command: str
    timeout_s: float = 20.0
    poll_s: float = 0.5

    def describe(self, host: HostSpec) -> str:
        return f"remote command `{self.command}` exits 0 within {self.timeout_s:g} s"

    async def check(self, host: HostSpec, run: RunFn) -> tuple[bool, str]:
        deadline = time.monotonic() + self.timeout_s
        while True:
            code, out, err = await run(self.command)
            if code == 0:
                return True, f"`{self.command}` ok"
            if time.monotonic() >= deadline:
                tail = (err or out).strip().splitlines()[-1:] or [""]
                return False, f"`{self.command}` exit {code} {tail[0]}".strip()
            await asyncio.sleep(self.poll_s)


class NoLiveliness:
    def describe(self, host: HostSpec) -> str:
        return "liveliness not checked (kind: none)"

    async def check(self, host: HostSpec, run: RunFn) -> tuple[bool, str]:
        return True, "not checked"


def make_checker(robot: str, opts: LivelinessOptions, creds: CredentialOptions | None = None) -> LivelinessChecker:
    if opts.kind == "zenoh":
        tls = None
        if creds is not None:
            tls = (f"{creds.pki}/ca.pem", f"{creds.pki}/{opts.cert_name}.pem", f"{creds.pki}/{opts.cert_name}.key")
        return ZenohLiveliness(robot, opts.endpoint, opts.key, opts.timeout_s, opts.poll_s, tls)
    if opts.kind == "command":
        return CommandLiveliness(opts.command, opts.timeout_s, opts.poll_s)
    return NoLiveliness()
