"""Signed ground-station messages: who may command the robot (issue 17).

Every :class:`~onboard.messages.Command` and :class:`~onboard.messages.Teleop`
the ground station publishes carries ``session`` (a random 63-bit number of
that ground-station process) and ``sig``: HMAC-SHA256, under the robot's
*command key*, of the message's canonical bytes (its type tag and every field
but ``sig``, msgpack, :func:`canonical`). The agent core
(:mod:`onboard.runtime.core`) verifies both before it uses a command or a
teleop reference, then refuses replays: per (session, kind) it keeps the
highest ``seq`` accepted (:class:`ReplayGuard`, bounded), and only a larger
one passes. The ground station's :class:`Signer` numbers its messages itself
(``seq`` 1, 2, ... per kind and session), so a re-sent command is a new
message (same ``id``, new ``seq``) and a recorded one is a replay.

Keys are 32 random bytes, one per robot, shared by the ground station and
every agent (``command_key`` in their configs; ``fpr-certs command-key``
writes one, ``fpr-deploy`` installs it 0600; docs/security.md). A key file
holds 64 hexadecimal characters and must not be readable by group or others.

Pure: no clock, no socket; :func:`load_key` reads the one file it is given.
The stdlib's ``hmac``/``hashlib`` only (the agent's base install has no
``cryptography``).
"""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
import threading
from collections import OrderedDict
from pathlib import Path
from typing import TypeVar

import msgspec

from onboard.messages import SIG_BYTES, Command, Teleop
from onboard.secretfile import read_secret

__all__ = [
    "KEY_BYTES", "SIG_BYTES", "CommandKeyError", "new_key", "format_key", "load_key", "key_problem",
    "new_session", "canonical", "mac", "verify", "ReplayGuard", "CommandAuth", "Signer",
]

KEY_BYTES = 32
#: domain separation: these MACs are never valid for anything else keyed the same
_DOMAIN = b"fpr.auth.v1\x00"
_HEX = re.compile(rb"^\s*([0-9a-fA-F]{64})\s*$")
_ENC = msgspec.msgpack.Encoder()


def _number(obj: object) -> object:
    """numpy scalars (a scripted reference's) as the plain numbers the wire carries."""
    if hasattr(obj, "item"):
        return obj.item()  # type: ignore[attr-defined]
    raise TypeError(f"cannot sign a message holding a {type(obj).__name__}")


_SIGN_ENC = msgspec.msgpack.Encoder(enc_hook=_number)

Signed = TypeVar("Signed", Command, Teleop)

#: per message type: its wire tag and where ``sig`` sits among its fields
_LAYOUT: dict[type, tuple[str, int]] = {
    t: (t.__struct_config__.tag, t.__struct_fields__.index("sig")) for t in (Command, Teleop)  # type: ignore[attr-defined]
}


_DECODERS: dict[type, msgspec.msgpack.Decoder] = {}


def _decoder(typ: type) -> msgspec.msgpack.Decoder:
    dec = _DECODERS.get(typ)
    if dec is None:
        dec = _DECODERS[typ] = msgspec.msgpack.Decoder(typ)
    return dec


class CommandKeyError(ValueError):
    """A command key file cannot be used (one line naming the file and the reason)."""


def new_key() -> bytes:
    return secrets.token_bytes(KEY_BYTES)


def format_key(key: bytes) -> str:
    """A key as the text file :func:`load_key` reads."""
    if len(key) != KEY_BYTES:
        raise CommandKeyError(f"a command key has {KEY_BYTES} bytes, not {len(key)}")
    return key.hex() + "\n"


def load_key(path: str | Path) -> bytes:
    """The 32-byte key in ``path`` (64 hex characters; mode 0600 or stricter)."""
    p, data = read_secret(path, "a command key", CommandKeyError)
    m = _HEX.match(data)
    if m is None:
        raise CommandKeyError(f"{p}: not a command key (64 hex characters; fpr-certs command-key writes one)")
    key = bytes.fromhex(m.group(1).decode())
    if key == bytes(KEY_BYTES):
        raise CommandKeyError(f"{p}: the all-zero key is no secret")
    return key


def key_problem(path: str | Path) -> str | None:
    """Why ``path`` is not a usable key file, or None."""
    try:
        load_key(path)
    except CommandKeyError as exc:
        return str(exc).split(": ", 1)[-1]
    return None


def new_session() -> int:
    """A ground-station session id: random, 63 bits, never 0 (0 means unsigned)."""
    return secrets.randbits(63) | 1


def canonical(msg: Command | Teleop) -> bytes:
    """The bytes the signature covers: the type tag and every field but ``sig``."""
    tag, k = _LAYOUT[type(msg)]
    values = msgspec.structs.astuple(msg)
    return _ENC.encode((tag, values[:k], values[k + 1 :]))


def mac(key: bytes, msg: Command | Teleop) -> bytes:
    """HMAC-SHA256 of ``msg``'s canonical bytes under ``key``."""
    return _Mac(key)(msg)


def verify(key: bytes, msg: Command | Teleop) -> bool:
    """``msg.sig`` is the MAC of ``msg`` under ``key``."""
    return len(msg.sig) == SIG_BYTES and hmac.compare_digest(msg.sig, mac(key, msg))


class _Mac:
    """The MAC under one key, its HMAC state keyed once (a copy per message)."""

    __slots__ = ("_h",)

    def __init__(self, key: bytes) -> None:
        if len(key) != KEY_BYTES:
            raise CommandKeyError(f"a command key has {KEY_BYTES} bytes, not {len(key)}")
        self._h = hmac.new(key, _DOMAIN, hashlib.sha256)

    def __call__(self, msg: Command | Teleop) -> bytes:
        h = self._h.copy()
        h.update(canonical(msg))
        return h.digest()


class ReplayGuard:
    """Highest ``seq`` accepted per (session, kind); at most ``sessions`` sessions
    (the least recently accepted forgotten). Fed only with authentic messages, so
    nobody without the key can fill it."""

    def __init__(self, sessions: int = 16) -> None:
        self.sessions = sessions
        self._high: OrderedDict[tuple[int, str], int] = OrderedDict()

    def admit(self, session: int, kind: str, seq: int) -> bool:
        key = (session, kind)
        last = self._high.get(key)
        if last is not None and seq <= last:
            return False
        self._high[key] = seq
        self._high.move_to_end(key)
        while len(self._high) > 2 * self.sessions:
            self._high.popitem(last=False)
        return True


class CommandAuth:
    """The agent's check of a command or teleop: ``check(msg, kind)`` is None when it
    may be used, else the reason it is refused (``unsigned``, ``bad_signature``,
    ``replayed``). Without a key (``key`` None) everything is ``no_key``."""

    def __init__(self, key: bytes | None, sessions: int = 16) -> None:
        self._mac = None if key is None else _Mac(key)
        self.guard = ReplayGuard(sessions)

    @property
    def has_key(self) -> bool:
        return self._mac is not None

    @classmethod
    def from_file(cls, path: str | Path | None) -> CommandAuth:
        return cls(None if path is None else load_key(path))

    def check(self, msg: Command | Teleop, kind: str) -> str | None:
        if self._mac is None:
            return "no_key"
        if not msg.session or len(msg.sig) != SIG_BYTES:
            return "unsigned"
        if not hmac.compare_digest(msg.sig, self._mac(msg)):
            return "bad_signature"
        if not self.guard.admit(msg.session, kind, msg.seq):
            return "replayed"
        return None


class Signer:
    """The ground station's side: :meth:`sign` returns the message with this
    session, the next ``seq`` of its kind and its signature (thread-safe)."""

    def __init__(self, key: bytes, session: int | None = None) -> None:
        self._mac = _Mac(key)
        self.session = new_session() if session is None else session
        self._seq: dict[type, int] = {}
        self._lock = threading.Lock()

    @classmethod
    def from_file(cls, path: str | Path) -> Signer:
        return cls(load_key(path))

    def sign(self, msg: Signed) -> Signed:
        with self._lock:
            seq = self._seq.get(type(msg), 0) + 1
            self._seq[type(msg)] = seq
        # through the wire codec: the values the agents decode (0 -> 0.0 in a float
        # field) are the values signed; this also validates the message
        out = _decoder(type(msg)).decode(_SIGN_ENC.encode(
            msgspec.structs.replace(msg, session=self.session, seq=seq, sig=b"")))
        out.sig = self._mac(out)  # a Struct field is assignable
        return out
