"""A CA and per-node certificates for the zenoh bus (``cryptography``).

- Keys are ECDSA P-256 (what rustls, zenoh's TLS, verifies fastest on a Pi).
- The CA certificate is a v3 CA (basic constraints ``ca``, path length 0,
  key usage ``keyCertSign``/``cRLSign``); it signs node certificates only.
- A node certificate has the node's name as subject common name (the name
  the zenoh access control matches, ``cert_common_names``), the same name as
  a DNS subject alternative name plus any addresses given, and both
  ``serverAuth`` and ``clientAuth`` extended key usages: in peer mode every
  node both accepts (TLS server) and opens (TLS client) links.
- Private keys are written ``0600`` (created so, never chmod-ed afterwards),
  certificates ``0644``, the output folder ``0700``; an existing file is never
  overwritten unless asked.

Node names (the CNs the shipped ACL expects): ``gcs``, ``uav1`` .. ``uav<n>``
(agent index i is ``uav<i+1>``, as ``config/agents/uav<i+1>.yaml``), ``sim``.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import re
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

__all__ = [
    "PkiError", "NodeFiles", "node_names", "agent_cn", "make_ca", "make_node", "write_key", "write_cert",
    "init_pki", "issue_node", "load_ca", "check_node", "cert_cn", "CA_CERT", "CA_KEY",
]

CA_CERT = "ca.pem"
CA_KEY = "ca.key"
_CN_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,62}$")


class PkiError(ValueError):
    """Bad input or a file problem (one line naming the file or the name)."""


@dataclass(frozen=True)
class NodeFiles:
    cn: str
    cert: Path
    key: Path


def agent_cn(index: int) -> str:
    """The certificate name of agent ``index`` (0-based): ``uav<index+1>``."""
    return f"uav{index + 1}"


def node_names(n_agents: int, *, gcs: bool = True, sim: bool = True) -> list[str]:
    """``gcs``, ``uav1`` .. ``uav<n>``, ``sim`` (the names the shipped ACL knows)."""
    if n_agents < 1:
        raise PkiError(f"number of agents {n_agents}: must be >= 1")
    return (["gcs"] if gcs else []) + [agent_cn(i) for i in range(n_agents)] + (["sim"] if sim else [])


def _check_cn(cn: str) -> None:
    if not _CN_RE.match(cn):
        raise PkiError(f"node name {cn!r}: letters, digits, '.', '_', '-' only (1-63 characters)")


def _now() -> dt.datetime:
    return dt.datetime.now(dt.timezone.utc)


def _key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def make_ca(cn: str = "fpr-ca", days: int = 3650) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A self-signed CA key and certificate valid ``days`` days."""
    _check_cn(cn)
    if days < 1:
        raise PkiError(f"CA validity {days} days: must be >= 1")
    key = _key()
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])
    now = _now()
    ski = x509.SubjectKeyIdentifier.from_public_key(key.public_key())
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, content_commitment=False, key_encipherment=False,
                                     data_encipherment=False, key_agreement=False, key_cert_sign=True,
                                     crl_sign=True, encipher_only=False, decipher_only=False), critical=True)
        .add_extension(ski, critical=False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def _san(cn: str, addresses: list[str]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = [x509.DNSName(cn)]
    for a in addresses:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(a)))
        except ValueError:
            if not re.match(r"^[A-Za-z0-9.-]+$", a):
                raise PkiError(f"address {a!r} of {cn}: neither an IP address nor a host name") from None
            names.append(x509.DNSName(a))
    return x509.SubjectAlternativeName(names)


def make_node(
    ca_key: ec.EllipticCurvePrivateKey, ca_cert: x509.Certificate, cn: str, days: int = 825,
    addresses: list[str] | None = None,
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A node key and its certificate (subject CN ``cn``) signed by the CA."""
    _check_cn(cn)
    if days < 1:
        raise PkiError(f"validity of {cn} {days} days: must be >= 1")
    key = _key()
    now = _now()
    not_after = min(now + dt.timedelta(days=days), ca_cert.not_valid_after_utc)
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, content_commitment=False, key_encipherment=False,
                                     data_encipherment=False, key_agreement=False, key_cert_sign=False,
                                     crl_sign=False, encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                       critical=False)
        .add_extension(_san(cn, addresses or []), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


def _write(path: Path, data: bytes, mode: int, force: bool) -> None:
    """Create ``path`` with ``mode`` from the start (no window with wider permissions)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | (0 if force else os.O_EXCL)
    if force and path.exists():
        path.unlink()  # re-create, so the new file gets ``mode`` whatever the old one had
    try:
        fd = os.open(path, flags, mode)
    except FileExistsError:
        raise PkiError(f"{path}: exists (give --force to overwrite)") from None
    except OSError as exc:
        raise PkiError(f"{path}: cannot write: {exc.strerror or exc}") from None
    try:
        os.fchmod(fd, mode)  # the umask may have narrowed it further; make it exact
        os.write(fd, data)
    finally:
        os.close(fd)


def write_key(path: Path, key: ec.EllipticCurvePrivateKey, force: bool = False) -> None:
    """PEM (PKCS#8, unencrypted: the agent starts unattended), mode 0600."""
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    _write(path, pem, 0o600, force)


def write_cert(path: Path, cert: x509.Certificate, force: bool = False) -> None:
    """PEM, mode 0644 (public)."""
    _write(path, cert.public_bytes(serialization.Encoding.PEM), 0o644, force)


def _mkdir_private(d: Path) -> None:
    try:
        d.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as exc:
        raise PkiError(f"{d}: cannot create: {exc.strerror or exc}") from None
    if d.stat().st_mode & 0o077:
        os.chmod(d, 0o700)


def init_pki(out: Path, names: list[str], *, days: int = 825, ca_days: int = 3650,
             addresses: dict[str, list[str]] | None = None, force: bool = False) -> list[NodeFiles]:
    """Create ``out/ca.pem``, ``out/ca.key`` and ``out/<name>.pem|.key`` for each name."""
    for cn in names:
        _check_cn(cn)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise PkiError(f"node name {dup[0]!r} given twice")
    unknown = sorted(set(addresses or {}) - set(names))
    if unknown:
        raise PkiError(f"--san {unknown[0]}=...: no such node (nodes: {', '.join(names)})")
    out = Path(out)
    _mkdir_private(out)
    if not force:
        for f in [CA_CERT, CA_KEY] + [f"{n}{s}" for n in names for s in (".pem", ".key")]:
            if (out / f).exists():
                raise PkiError(f"{out / f}: exists (give --force to overwrite, or 'issue' to add a node)")
    ca_key, ca_cert = make_ca(days=ca_days)
    write_key(out / CA_KEY, ca_key, force)
    write_cert(out / CA_CERT, ca_cert, force)
    return [issue_node(out, cn, days=days, addresses=(addresses or {}).get(cn), force=force,
                       ca=(ca_key, ca_cert)) for cn in names]


def load_ca(pki: Path) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """The CA key and certificate of a folder made by :func:`init_pki`."""
    pki = Path(pki)
    try:
        cert = x509.load_pem_x509_certificate((pki / CA_CERT).read_bytes())
        key = serialization.load_pem_private_key((pki / CA_KEY).read_bytes(), password=None)
    except FileNotFoundError as exc:
        raise PkiError(f"{exc.filename}: not found (run 'fpr-certs init' first)") from None
    except (OSError, ValueError, TypeError) as exc:
        raise PkiError(f"{pki}: cannot read the CA: {exc}") from None
    if not isinstance(key, ec.EllipticCurvePrivateKey) or key.public_key() != cert.public_key():
        raise PkiError(f"{pki / CA_KEY}: does not match {pki / CA_CERT}")
    return key, cert


def issue_node(pki: Path, cn: str, *, days: int = 825, addresses: list[str] | None = None,
               force: bool = False, ca: tuple[ec.EllipticCurvePrivateKey, x509.Certificate] | None = None) -> NodeFiles:
    """One more node certificate signed by the CA in ``pki``."""
    pki = Path(pki)
    ca_key, ca_cert = ca or load_ca(pki)
    key, cert = make_node(ca_key, ca_cert, cn, days, addresses)
    files = NodeFiles(cn, pki / f"{cn}.pem", pki / f"{cn}.key")
    if not force:
        for f in (files.cert, files.key):
            if f.exists():
                raise PkiError(f"{f}: exists (give --force to overwrite)")
    write_key(files.key, key, force)
    write_cert(files.cert, cert, force)
    return files


def cert_cn(cert: x509.Certificate) -> str:
    attrs = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(attrs[0].value) if attrs else ""


def check_node(ca_pem: Path, cert_pem: Path, key_pem: Path | None = None, *, cn: str | None = None,
               min_days_left: float = 0.0) -> x509.Certificate:
    """Verify a node's files: signed by the CA, key matches, valid now (and
    ``min_days_left`` more days), CN as expected. Raise :class:`PkiError`."""
    try:
        ca = x509.load_pem_x509_certificate(Path(ca_pem).read_bytes())
    except (OSError, ValueError) as exc:
        raise PkiError(f"{ca_pem}: not a PEM certificate ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        cert = x509.load_pem_x509_certificate(Path(cert_pem).read_bytes())
    except (OSError, ValueError) as exc:
        raise PkiError(f"{cert_pem}: not a PEM certificate ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, InvalidSignature):
        raise PkiError(f"{cert_pem}: not signed by the CA {ca_pem}") from None
    now = _now()
    if not cert.not_valid_before_utc <= now <= cert.not_valid_after_utc:
        raise PkiError(f"{cert_pem}: not valid now (valid {cert.not_valid_before_utc:%Y-%m-%d} .. "
                       f"{cert.not_valid_after_utc:%Y-%m-%d})")
    if cert.not_valid_after_utc < now + dt.timedelta(days=min_days_left):
        raise PkiError(f"{cert_pem}: expires {cert.not_valid_after_utc:%Y-%m-%d}, "
                       f"less than {min_days_left:g} days from now")
    got = cert_cn(cert)
    if cn is not None and got != cn:
        raise PkiError(f"{cert_pem}: common name {got!r}, expected {cn!r}")
    if key_pem is not None:
        try:
            key = serialization.load_pem_private_key(Path(key_pem).read_bytes(), password=None)
        except (OSError, ValueError, TypeError) as exc:
            raise PkiError(f"{key_pem}: not an unencrypted PEM private key "
                           f"({getattr(exc, 'strerror', None) or exc})") from None
        if key.public_key() != cert.public_key():
            raise PkiError(f"{key_pem}: does not match {cert_pem}")
        mode = Path(key_pem).stat().st_mode & 0o777
        if mode & 0o077:
            raise PkiError(f"{key_pem}: mode {mode:04o}, must not be readable by group/others (chmod 600)")
    return cert
