"""Shared pieces of the security tests: a real PKI (the robot's, made by
``fpr-certs``' library, and a rogue one), TLS bus configs, waiting helpers."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from onboard.bus.config import BusConfig, BusTls
from tests.ports import free_tcp_port
from tools.certs.pki import init_pki

FIELD = "config/zenoh/field-tls.json5"


@dataclass(frozen=True)
class Pki:
    dir: Path

    @property
    def ca(self) -> str:
        return str(self.dir / "ca.pem")

    def cert(self, cn: str) -> str:
        return str(self.dir / f"{cn}.pem")

    def key(self, cn: str) -> str:
        return str(self.dir / f"{cn}.key")

    def tls(self, cn: str) -> BusTls:
        return BusTls(root_ca=self.ca, cert=self.cert(cn), key=self.key(cn))


@pytest.fixture(scope="session")
def pki(tmp_path_factory) -> Pki:
    """The robot's CA: gcs, uav1..3, sim, and 'mallory' (signed by our CA, a CN the ACL does not know)."""
    d = tmp_path_factory.mktemp("pki") / "robot"
    init_pki(d, ["gcs", "uav1", "uav2", "uav3", "sim", "mallory"])
    return Pki(d)


@pytest.fixture(scope="session")
def rogue(tmp_path_factory) -> Pki:
    """Another CA issuing certificates with the very names the ACL trusts."""
    d = tmp_path_factory.mktemp("pki") / "rogue"
    init_pki(d, ["gcs", "uav2"])
    return Pki(d)


def robot_name() -> str:
    return f"s{os.getpid()}"


def node_cfg(pki: Pki, cn: str, listen: int | None, connect: list[int], robot: str) -> BusConfig:
    """A node of the robot as the field deployment runs it, on 127.0.0.1."""
    return BusConfig(
        robot=robot,
        listen=[f"tls/127.0.0.1:{listen}"] if listen else [],
        connect=[f"tls/127.0.0.1:{p}" for p in connect],
        tls=pki.tls(cn),
        access_control=FIELD,
    )


def raw_session(connect: str, *, ca: str | None = None, cert: str | None = None, key: str | None = None,
                mtls: bool = True) -> zenoh.Session:
    """An attacker's own zenoh session: whatever it likes, no checks of ours."""
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("listen/endpoints", json.dumps([]))
    c.insert_json5("connect/endpoints", json.dumps([connect]))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("transport/link/tx/lease", "1000")
    tls: dict = {"verify_name_on_connect": False, "enable_mtls": mtls}
    if ca:
        tls["root_ca_certificate"] = ca
    if cert and key:
        tls.update(connect_certificate=cert, connect_private_key=key, listen_certificate=cert,
                   listen_private_key=key)
    c.insert_json5("transport/link/tls", json.dumps(tls))
    return zenoh.open(c)


def wait_for(pred, timeout: float = 10.0, step: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


__all__ = ["Pki", "FIELD", "node_cfg", "raw_session", "wait_for", "free_tcp_port", "robot_name"]
