"""MAVLink 2 message signing: the shared secret key of an agent and its PX4.

A signed MAVLink 2 frame carries a 13-byte signature block (link id, a
48-bit timestamp in 10 µs since 2015-01-01, the first 6 bytes of
SHA-256(key ‖ header ‖ payload ‖ crc ‖ link id ‖ timestamp)); a receiver
with the key refuses unsigned frames, bad signatures and timestamps that
do not increase per (link id, system, component) stream (no replay).
pymavlink implements it (``MAVLink.signing``); PX4 too (its ``mavlink``
module, key set with SETUP_SIGNING, docs/security.md).

Key files (``link.signing_key`` of the agent config), read by :func:`load_key`:

- 64 hexadecimal characters (a text file; what ``fpr-certs mavlink-key`` writes);
- 32 raw bytes;
- 40 raw bytes: PX4's own ``/mavlink/mavlink-signing-key.bin`` (key, then the
  little-endian 64-bit timestamp), so the very file on the SD card can be used.

The file must not be readable by group or others (like an ssh key).
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

from onboard.secretfile import read_secret

__all__ = ["SigningKeyError", "load_key", "key_problem", "timestamp_now", "EPOCH_2015", "format_key"]

#: MAVLink signing timestamps count 10 µs units since 2015-01-01 00:00:00 UTC
EPOCH_2015 = 1420070400
_HEX = re.compile(rb"^\s*([0-9a-fA-F]{64})\s*$")


class SigningKeyError(ValueError):
    """A key file cannot be used (one line naming the file and the reason)."""


def key_problem(path: str | Path) -> str | None:
    """Why ``path`` is not a usable key file, or None (no key material returned)."""
    try:
        load_key(path)
    except SigningKeyError as exc:
        return str(exc).split(": ", 1)[-1]
    return None


def load_key(path: str | Path) -> bytes:
    """The 32-byte secret key in ``path`` (formats in the module docstring)."""
    p, data = read_secret(path, "a signing key", SigningKeyError)
    m = _HEX.match(data)
    if m is not None:
        key = bytes.fromhex(m.group(1).decode())
    elif len(data) in (32, 40):
        key = data[:32]
    else:
        raise SigningKeyError(f"{p}: not a MAVLink signing key (64 hex characters, or 32 or 40 bytes; "
                              f"got {len(data)} bytes)")
    if key == bytes(32):
        raise SigningKeyError(f"{p}: the all-zero key disables signing on PX4")
    return key


def format_key(key: bytes) -> str:
    """A key as the text file :func:`load_key` reads."""
    if len(key) != 32:
        raise SigningKeyError(f"a MAVLink signing key has 32 bytes, not {len(key)}")
    return key.hex() + "\n"


def timestamp_now(wall: float | None = None) -> int:
    """The signing timestamp of the wall clock (10 µs since 2015-01-01)."""
    t = time.time() if wall is None else wall
    return int(max(0.0, t - EPOCH_2015) * 100_000)


def new_key() -> bytes:
    return os.urandom(32)
