"""Secure by default on a real network, easy on loopback: a bus that listens,
connects or scouts beyond loopback must be TLS + mutual authentication +
access control, or the process refuses to start with one line naming the
file and the field (unless ``insecure: true``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from onboard.bus.config import BusConfig, BusTls, endpoint_is_local, security_problems
from onboard.bus.session import Bus, BusError, zenoh_config
from onboard.configfile import ConfigError, convert
from tools.certs.pki import init_pki


@pytest.mark.parametrize("ep, local", [
    ("tcp/127.0.0.1:7447", True), ("tcp/127.9.9.9:0", True), ("tls/[::1]:7447", True),
    ("tcp/localhost:7447", True), ("tcp/127.0.0.1:7447#iface=lo", True), ("unixsock-stream//tmp/z.sock", True),
    ("tcp/0.0.0.0:7447", False), ("tcp/[::]:0", False), ("tls/192.168.1.10:7447", False),
    ("tcp/pi1.local:7447", False), ("udp/10.0.0.1:7447", False), ("garbage", False),
])
def test_what_counts_as_loopback(ep, local):
    assert endpoint_is_local(ep) is local


def test_the_embedded_default_and_loopback_configs_need_nothing():
    assert security_problems(BusConfig().as_zenoh()) == []
    zenoh_config(BusConfig(listen=["tcp/127.0.0.1:0"], connect=["tcp/127.0.0.1:7447"]))
    zenoh_config(convert({"zenoh_config": "config/zenoh/loopback.json5"}, BusConfig, "bus.yaml"))


@pytest.mark.parametrize("fields, needle", [
    ({"listen": ["tcp/0.0.0.0:7451"]},
     "field 'listen' = 'tcp/0.0.0.0:7451': endpoint 'tcp/0.0.0.0:7451' is beyond loopback: every endpoint must be tls/"),
    ({"connect": ["tcp/192.168.1.10:7447"]}, "field 'connect' = 'tcp/192.168.1.10:7447'"),
    ({"multicast_scouting": True}, "multicast scouting connects to whoever answers"),
    ({"listen": ["tls/0.0.0.0:7451"]}, "field 'tls' = None: endpoint 'tls/0.0.0.0:7451' is beyond loopback: must be [\"tls\"]"),
    ({"listen": ["tls/0.0.0.0:7451"], "tls": {}}, "field 'access_control' = None"),
])
def test_a_bus_beyond_loopback_without_tls_and_acl_is_refused_on_load(fields, needle):
    with pytest.raises(ConfigError) as e:
        convert({"bus": fields}, _Wrap, "config/agents/uav1.yaml")
    msg = str(e.value)
    assert msg.startswith("config/agents/uav1.yaml: field 'bus.") and needle.replace("field '", "field 'bus.") in msg
    assert "insecure: true" in msg and "\n" not in msg
    # explicit insecure: accepted (a lab bench)
    convert({"bus": {**fields, "insecure": True}}, _Wrap, "config/agents/uav1.yaml")


class _Wrap(__import__("msgspec").Struct, forbid_unknown_fields=True):
    bus: BusConfig


def test_a_zenoh_file_beyond_loopback_is_refused_when_the_session_opens(tmp_path):
    plain = tmp_path / "plain.json5"
    plain.write_text('{ mode: "peer", listen: { endpoints: ["tcp/0.0.0.0:7451"] }, scouting: { multicast: { enabled: false } } }')
    cfg = convert({"zenoh_config": str(plain)}, BusConfig, "bus.yaml")  # a zenoh file is checked as zenoh reads it
    with pytest.raises(BusError, match=r"plain.json5: field 'listen/endpoints' = 'tcp/0.0.0.0:7451': .*beyond loopback"):
        Bus(cfg).open()
    # zenoh's own defaults count: no listen section means tcp/[::]:0, multicast on
    bare = tmp_path / "bare.json5"
    bare.write_text('{ mode: "peer" }')
    with pytest.raises(BusError, match=r"bare.json5: field 'listen/endpoints' = 'tcp/\[::\]:0'"):
        zenoh_config(convert({"zenoh_config": str(bare)}, BusConfig, "bus.yaml"))
    zenoh_config(convert({"zenoh_config": str(plain), "insecure": True}, BusConfig, "bus.yaml"))


def test_tls_files_are_checked_when_the_session_opens(tmp_path):
    pki = tmp_path / "pki"
    init_pki(pki, ["uav1"])
    good = BusTls(root_ca=str(pki / "ca.pem"), cert=str(pki / "uav1.pem"), key=str(pki / "uav1.key"))
    base = {"listen": ["tls/0.0.0.0:0"], "access_control": "config/zenoh/field-tls.json5"}
    zenoh_config(BusConfig(**base, tls=good))
    with pytest.raises(BusError, match=r"field 'bus.tls' = '/nowhere/ca.pem': cannot read"):
        zenoh_config(BusConfig(**base, tls=BusTls(root_ca="/nowhere/ca.pem", cert=good.cert, key=good.key)))
    os.chmod(pki / "uav1.key", 0o640)
    with pytest.raises(BusError, match=r"uav1.key': mode 0640: a private key must not be readable.*chmod 600"):
        zenoh_config(BusConfig(**base, tls=good))
    os.chmod(pki / "uav1.key", 0o600)
    (tmp_path / "x.pem").write_text("not pem")
    with pytest.raises(BusError, match="not a PEM file"):
        zenoh_config(BusConfig(**base, tls=BusTls(root_ca=str(tmp_path / "x.pem"), cert=good.cert, key=good.key)))


def test_the_fields_path_with_tls_builds_what_zenoh_needs(tmp_path):
    pki = tmp_path / "pki"
    init_pki(pki, ["gcs"])
    tls = BusTls(root_ca=str(pki / "ca.pem"), cert=str(pki / "gcs.pem"), key=str(pki / "gcs.key"))
    z = zenoh_config(BusConfig(listen=["tls/0.0.0.0:0"], tls=tls, access_control="config/zenoh/field-tls.json5"))
    t = json.loads(z.get_json("transport/link/tls"))
    assert t["enable_mtls"] is True and t["listen_private_key"] == tls.key and t["connect_certificate"] == tls.cert
    assert json.loads(z.get_json("transport/link/protocols")) == ["tls", "quic"]
    acl = json.loads(z.get_json("access_control"))
    assert acl["enabled"] and acl["default_permission"] == "deny" and any(s["id"] == "gcs" for s in acl["subjects"])


AGENT = textwrap.dedent("""\
    agent: 0
    link: {{url: "udp://127.0.0.1:0"}}
    bus: {bus}
    """)


@pytest.mark.parametrize("bus, needle", [
    ('{listen: ["tcp/0.0.0.0:0"]}', "field 'bus.listen' = 'tcp/0.0.0.0:0'"),
    ('{zenoh_config: "ZFILE"}', "field 'listen/endpoints' = 'tcp/0.0.0.0:0'"),
])
def test_the_agent_process_refuses_to_start_with_one_line(tmp_path, bus, needle):
    z = tmp_path / "z.json5"
    z.write_text('{ mode: "peer", listen: { endpoints: ["tcp/0.0.0.0:0"] }, scouting: { multicast: { enabled: false } } }')
    cfg = tmp_path / "uav1.yaml"
    cfg.write_text(AGENT.format(bus=bus.replace("ZFILE", str(z))))
    r = subprocess.run([sys.executable, "-m", "onboard.agent", "--config", str(cfg)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("fpr-agent: ") and needle in line and "beyond loopback" in line and "insecure" in line
