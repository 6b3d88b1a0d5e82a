"""MAVLink 2 signing keys: one per vehicle, shared by its agent and its PX4.

``fpr-certs mavlink-key`` writes ``<pki>/<name>.mavkey`` (64 hex characters,
mode 0600; ``fpr-deploy`` installs it as ``<dir>/mavlink.key``, the agent's
``link.signing_key``). ``fpr-certs provision-px4`` puts the same key on the
PX4: it sends SETUP_SIGNING (key and a wall-clock timestamp) and waits until
PX4's heartbeats are signed with it. PX4 accepts SETUP_SIGNING only while
disarmed — on any link while it has no key yet (PX4 >= 1.18), on USB only in
the first versions with signing (``MAV_SIGN_CFG``, then also set that
parameter to 1 or 2); PX4 keeps the key in ``/mavlink/mavlink-signing-key.bin``
on its SD card (docs/security.md).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mav  # noqa: E402

from onboard.link.signing import format_key, load_key, new_key, timestamp_now  # noqa: E402
from onboard.link.transport import open_transport  # noqa: E402

from .pki import PkiError, _write  # noqa: E402

__all__ = ["write_mavlink_key", "provision_px4", "ProvisionError"]


class ProvisionError(RuntimeError):
    """PX4 could not be given the key (one line)."""


def write_mavlink_key(path: Path, force: bool = False) -> Path:
    """A new random key in ``path`` (mode 0600)."""
    _write(Path(path), format_key(new_key()).encode(), 0o600, force)
    return Path(path)


class _Sink:
    def __init__(self, transport) -> None:
        self.t = transport

    def write(self, buf: bytes) -> None:
        self.t.write(bytes(buf))


def provision_px4(url: str, key_file: str | Path, sysid: int = 1, timeout_s: float = 10.0,
                  compid: int = 190) -> str:
    """Send the key in ``key_file`` to the PX4 at ``url`` (a MAVLink URL) and
    confirm it signs with it; returns a one-line summary."""
    try:
        key = load_key(key_file)
    except ValueError as exc:
        raise ProvisionError(str(exc)) from None
    t = open_transport(url)
    try:
        m = mav.MAVLink(_Sink(t), srcSystem=255, srcComponent=compid)
        m.robust_parsing = True
        deadline = time.monotonic() + timeout_s

        def heartbeat(signed_with_key: bool) -> bool:
            while time.monotonic() < deadline:
                chunks = t.read()
                sources = getattr(t, "sources", [None] * len(chunks))
                for chunk, src in zip(chunks, sources):
                    for msg in m.parse_buffer(chunk) or []:
                        if (msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == sysid
                                and msg.get_srcComponent() == 1):
                            if src is not None and hasattr(t, "pin"):
                                t.pin(src)
                            if not signed_with_key or m.signing.goodsig_count > 0:
                                return True
                time.sleep(0.01)
            return False

        if not heartbeat(False):
            raise ProvisionError(f"{url}: no heartbeat from autopilot sysid {sysid} within {timeout_s:g} s")
        ts = timestamp_now()
        for _ in range(3):
            m.setup_signing_send(sysid, 1, list(key), ts)
            time.sleep(0.05)
        m.signing.secret_key, m.signing.timestamp, m.signing.link_id = key, ts, 0
        m.signing.allow_unsigned_callback = lambda *_: True  # still read, to see the switch
        if not heartbeat(True):
            raise ProvisionError(
                f"{url}: PX4 does not sign with this key after SETUP_SIGNING (disarmed? on USB for PX4 < 1.18? "
                "a PX4 built without signing support?)")
        return f"{url}: PX4 sysid {sysid} now signs with {key_file}"
    except PkiError as exc:  # pragma: no cover - defensive
        raise ProvisionError(str(exc)) from None
    finally:
        t.close()
