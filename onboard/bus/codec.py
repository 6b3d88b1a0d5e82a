"""Wire codec for bus messages: msgpack (default) or JSON, validated on decode.

A payload that is larger than its type can be (:data:`MAX_PAYLOAD_BYTES`,
refused before any decoding: a 200k-element array took 296 ms to decode),
not valid msgpack/JSON, of the wrong message type (tag ``msg``), the wrong
schema version, with a missing/unknown field or a bad value is *never*
raised into a loop: :meth:`Codec.try_decode` returns None and counts it in a
:class:`DropCounter` by reason.
"""

from __future__ import annotations

from collections import Counter
from typing import Generic, Literal, TypeVar

import msgspec

from onboard.messages import AgentInfo, AgentTelemetry, BusMessage, Command, CommandAck, SimTruth, Teleop

M = TypeVar("M", bound=BusMessage)
WireFormat = Literal["msgpack", "json"]

__all__ = ["Codec", "DecodeError", "DropCounter", "WireFormat", "classify", "MAX_PAYLOAD_BYTES"]

#: Drop reasons, in the order they are checked.
REASONS = ("oversize", "malformed", "type", "version", "invalid", "stale", "duplicate")

#: Largest payload of each message type [bytes], about 4x the largest real one
#: (n = 8 legs, every optional list full, JSON): ζ 258, teleop 545, telemetry
#: with ten alerts 1471, an ack with a 200-character reason 320.
MAX_PAYLOAD_BYTES: dict[type[BusMessage], int] = {
    AgentInfo: 1024,
    Teleop: 4096,
    Command: 1024,
    CommandAck: 2048,
    AgentTelemetry: 16384,
    SimTruth: 16384,
}
DEFAULT_MAX_BYTES = 16384


class DecodeError(ValueError):
    """A payload could not be decoded; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        super().__init__(f"{reason}: {detail}")


class DropCounter(Counter[str]):
    """Counts dropped payloads by reason (``malformed``, ``type``, ``version``...)."""

    @property
    def total(self) -> int:  # type: ignore[override]
        return sum(self.values())


def classify(exc: Exception) -> str:
    """Map a msgspec error to a drop reason."""
    text = str(exc)
    if isinstance(exc, msgspec.ValidationError):
        if "schema version" in text:
            return "version"
        if "`$.msg`" in text:
            return "type"
        return "invalid"
    return "malformed"


class Codec(Generic[M]):
    """Encoder/decoder of one message type (reuse it: it caches buffers)."""

    __slots__ = ("typ", "fmt", "max_bytes", "_enc", "_dec")

    def __init__(self, typ: type[M], fmt: WireFormat = "msgpack", max_bytes: int | None = None) -> None:
        self.typ = typ
        self.fmt = fmt
        self.max_bytes = max_bytes if max_bytes is not None else MAX_PAYLOAD_BYTES.get(typ, DEFAULT_MAX_BYTES)
        if fmt == "msgpack":
            self._enc = msgspec.msgpack.Encoder()
            self._dec = msgspec.msgpack.Decoder(typ)
        elif fmt == "json":
            self._enc = msgspec.json.Encoder()
            self._dec = msgspec.json.Decoder(typ)
        else:
            raise ValueError(f"wire format {fmt!r} must be 'msgpack' or 'json'")

    def encode(self, msg: M) -> bytes:
        if not isinstance(msg, self.typ):
            raise TypeError(f"{type(msg).__name__} given to the {self.typ.__name__} codec")
        return self._enc.encode(msg)

    def decode(self, data: bytes | bytearray | memoryview) -> M:
        """Decode and validate; raise :class:`DecodeError` naming the reason."""
        if len(data) > self.max_bytes:
            raise DecodeError("oversize", f"{self.typ.__name__}: {len(data)} bytes > {self.max_bytes}")
        try:
            return self._dec.decode(data)
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            raise DecodeError(classify(exc), f"{self.typ.__name__}: {exc}") from None
        except (ValueError, TypeError, RecursionError) as exc:  # pragma: no cover - defensive
            raise DecodeError("malformed", f"{self.typ.__name__}: {exc}") from None

    def try_decode(self, data: bytes | bytearray | memoryview, drops: DropCounter) -> M | None:
        """Decode, or count the reason in ``drops`` and return None."""
        try:
            return self.decode(data)
        except DecodeError as exc:
            drops[exc.reason] += 1
            return None
