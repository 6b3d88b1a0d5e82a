"""The robot's command key: who may command the robot (issue 17, docs/security.md).

One 32-byte random key per robot, shared by the ground station and every agent:
the ground station signs its commands and teleop with it (HMAC-SHA256,
:mod:`onboard.auth`), every agent obeys only what verifies. ``fpr-certs init``
writes ``<pki>/command.key`` with the certificates; ``fpr-certs command-key``
writes (or, with ``--force``, replaces) it alone. ``fpr-deploy`` installs it on
each Pi as ``<credentials.dir>/command.key`` (0600); the ground station's
``command_key`` names the file on its host. A new key must reach the ground
station and every agent (a deployment): until then they do not understand
each other, and the agents refuse everything.
"""

from __future__ import annotations

from pathlib import Path

from onboard.auth import format_key, new_key

from .pki import _write

__all__ = ["COMMAND_KEY", "write_command_key"]

#: its name in the PKI folder and on the Pi
COMMAND_KEY = "command.key"


def write_command_key(path: Path, force: bool = False) -> Path:
    """A new random key in ``path`` (64 hex characters, mode 0600)."""
    _write(Path(path), format_key(new_key()).encode(), 0o600, force)
    return Path(path)
