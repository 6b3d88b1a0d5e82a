"""fpr-certs: the CA, node certificates, the ACL block, MAVLink signing keys."""

from __future__ import annotations

import json
import os
import stat

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID

from onboard.link.signing import load_key
from tests.link.px4_peer import Px4Peer, free_udp_port
from tools.certs.acl import access_control
from tools.certs.cli import main
from tools.certs.pki import PkiError, cert_cn, check_node, init_pki, issue_node


def mode(p) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


def test_init_makes_a_ca_and_the_nodes_the_acl_expects(tmp_path, capsys):
    out = tmp_path / "pki"
    assert main(["init", "--out", str(out)]) == 0            # n from config/robot.yaml (3 legs)
    names = sorted(p.stem for p in out.glob("*.pem") if p.name != "ca.pem")
    assert names == ["gcs", "sim", "uav1", "uav2", "uav3"]
    assert mode(out) == 0o700 and mode(out / "ca.key") == 0o600 and mode(out / "ca.pem") == 0o644
    for n in names:
        assert mode(out / f"{n}.key") == 0o600 and mode(out / f"{n}.pem") == 0o644
        cert = check_node(out / "ca.pem", out / f"{n}.pem", out / f"{n}.key", cn=n, min_days_left=365)
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert ExtendedKeyUsageOID.SERVER_AUTH in eku and ExtendedKeyUsageOID.CLIENT_AUTH in eku
        assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    ca = x509.load_pem_x509_certificate((out / "ca.pem").read_bytes())
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    # every CN the shipped ACL names is made, and only those
    acl = access_control(3)
    assert sorted(c for s in acl["subjects"] for c in s["cert_common_names"]) == names
    assert main(["check", "--pki", str(out)]) == 0
    # never overwritten by accident
    assert main(["init", "--out", str(out)]) == 2
    assert "exists (give --force" in capsys.readouterr().err


def test_agents_option_issue_and_check_failures(tmp_path, capsys):
    out = tmp_path / "pki"
    assert main(["init", "--out", str(out), "--agents", "4", "--no-sim", "--san", "gcs=192.168.1.10,gcs.local"]) == 0
    assert (out / "uav4.pem").exists() and not (out / "sim.pem").exists()
    gcs = x509.load_pem_x509_certificate((out / "gcs.pem").read_bytes())
    san = gcs.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert [str(a) for a in san.get_values_for_type(x509.IPAddress)] == ["192.168.1.10"]
    assert main(["issue", "--pki", str(out), "--name", "uav5"]) == 0
    assert cert_cn(check_node(out / "ca.pem", out / "uav5.pem", out / "uav5.key")) == "uav5"
    # another CA's certificate, a key readable by others, a wrong name: each fails, one line
    other = tmp_path / "other"
    init_pki(other, ["uav1"])
    (out / "uav1.pem").write_bytes((other / "uav1.pem").read_bytes())
    with pytest.raises(PkiError, match="not signed by the CA"):
        check_node(out / "ca.pem", out / "uav1.pem")
    os.chmod(out / "uav2.key", 0o644)
    with pytest.raises(PkiError, match="chmod 600"):
        check_node(out / "ca.pem", out / "uav2.pem", out / "uav2.key")
    with pytest.raises(PkiError, match="common name 'uav3', expected 'gcs'"):
        check_node(out / "ca.pem", out / "uav3.pem", cn="gcs")
    capsys.readouterr()
    assert main(["check", "--pki", str(out)]) == 1
    text = capsys.readouterr().out
    assert "uav1     FAILED" in text and "uav2     FAILED" in text and "uav3     OK" in text
    with pytest.raises(PkiError, match="node name"):
        issue_node(out, "bad name")
    with pytest.raises(SystemExit):   # argparse: --agents must be >= 1
        main(["init", "--out", str(tmp_path / "x"), "--agents", "0"])


def test_shipped_field_config_holds_the_generated_role_table():
    z = zenoh.Config.from_file("config/zenoh/field-tls.json5")
    got = json.loads(z.get_json("access_control"))

    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if v is not None}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    assert strip(got) == access_control(3)


def test_acl_command_prints_the_table_for_n_agents(capsys):
    assert main(["acl", "--agents", "5"]) == 0
    acl = json.loads(capsys.readouterr().out)
    assert acl == access_control(5)
    rule = next(r for r in acl["rules"] if r["id"] == "write-uav5")
    assert rule["key_exprs"] == ["fpr/*/agent/4/**"] and rule["flows"] == ["ingress"]


def test_mavlink_keys_and_provisioning_a_px4(tmp_path, capsys):
    out = tmp_path / "pki"
    init_pki(out, ["gcs", "uav1", "uav2"])
    assert main(["mavlink-key", "--pki", str(out)]) == 0
    for n in ("uav1", "uav2"):
        assert mode(out / f"{n}.mavkey") == 0o600 and len(load_key(out / f"{n}.mavkey")) == 32
    assert load_key(out / "uav1.mavkey") != load_key(out / "uav2.mavkey")
    # provisioning: the PX4-like peer adopts the key from SETUP_SIGNING (as PX4 >= 1.18 does)
    port = free_udp_port()
    peer = Px4Peer(remote_port=port, sysid=1).start()
    try:
        assert main(["provision-px4", "--key", str(out / "uav1.mavkey"), "--url", f"udp://127.0.0.1:{port}",
                     "--timeout", "10"]) == 0
        assert peer.signing_key == load_key(out / "uav1.mavkey")
        assert "now signs with" in capsys.readouterr().out
    finally:
        peer.stop()
    # a PX4 that ignores SETUP_SIGNING (no signing support, or armed): reported, exit 1
    port = free_udp_port()
    peer = Px4Peer(remote_port=port, sysid=1).start()
    peer.armed = True
    try:
        assert main(["provision-px4", "--key", str(out / "uav2.mavkey"), "--url", f"udp://127.0.0.1:{port}",
                     "--timeout", "3"]) == 1
        assert "does not sign with this key" in capsys.readouterr().err
        assert peer.signing_key is None
    finally:
        peer.stop()
