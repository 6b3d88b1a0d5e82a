"""A throwaway OpenSSH server on 127.0.0.1 for the deployment tests.

Needs Debian's openssh-server (``apt-get update && apt-get install -y
openssh-server``); tests skip with that hint when /usr/sbin/sshd is missing.
Host key, client key and authorized_keys live in a temporary directory.
"""

from __future__ import annotations

import getpass
import os
import shutil
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from tests.ports import free_tcp_port

SSHD = shutil.which("sshd") or "/usr/sbin/sshd"
INSTALL_HINT = "apt-get update && apt-get install -y openssh-server"


@dataclass
class SSHServer:
    port: int
    user: str
    client_key: Path
    known_hosts: Path
    dir: Path
    proc: subprocess.Popen


free_port = free_tcp_port


def keygen(path: Path) -> None:
    subprocess.run(["ssh-keygen", "-q", "-t", "ed25519", "-N", "", "-C", "fpr-test", "-f", str(path)],
                   check=True, capture_output=True, timeout=60)


def sshd_available() -> str | None:
    """None if usable, else the reason to skip."""
    if not Path(SSHD).is_file():
        return f"OpenSSH server not installed ({SSHD} missing): {INSTALL_HINT}"
    if not shutil.which("ssh-keygen"):
        return f"ssh-keygen not installed: {INSTALL_HINT}"
    return None


def start_sshd(d: Path) -> SSHServer:
    d.mkdir(parents=True, exist_ok=True)
    keygen(d / "host_key")
    keygen(d / "client_key")
    auth = d / "authorized_keys"
    auth.write_text((d / "client_key.pub").read_text())
    auth.chmod(0o600)
    if os.geteuid() == 0:
        Path("/run/sshd").mkdir(mode=0o755, exist_ok=True)   # privilege-separation dir
    port = free_port()
    cfg = d / "sshd_config"
    cfg.write_text(
        f"Port {port}\nListenAddress 127.0.0.1\nHostKey {d / 'host_key'}\n"
        f"AuthorizedKeysFile {auth}\nPidFile {d / 'sshd.pid'}\n"
        "PasswordAuthentication no\nKbdInteractiveAuthentication no\nUsePAM no\n"
        "StrictModes no\nPermitRootLogin prohibit-password\nSubsystem sftp internal-sftp\n"
        "LogLevel ERROR\nMaxStartups 50\nMaxSessions 50\n")
    subprocess.run([SSHD, "-t", "-f", str(cfg)], check=True, capture_output=True, timeout=30)
    log = (d / "sshd.log").open("wb")
    proc = subprocess.Popen([SSHD, "-D", "-e", "-f", str(cfg)], stdout=log, stderr=log)
    deadline = time.monotonic() + 15
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                raise RuntimeError(f"sshd did not start: {(d / 'sshd.log').read_text()[-500:]}")
            time.sleep(0.1)
    host_pub = (d / "host_key.pub").read_text().split()
    kh = d / "known_hosts"
    kh.write_text(f"[127.0.0.1]:{port} {host_pub[0]} {host_pub[1]}\n")
    return SSHServer(port, getpass.getuser(), d / "client_key", kh, d, proc)
