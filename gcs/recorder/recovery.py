"""Read what a crashed recording left: our own tolerant MCAP reader.

``mcap.reader.make_reader`` seeks to the footer and gives up on a file that
has none (a ``kill -9``, a power cut, a full disk). :class:`RecoveryReader`
instead streams the data section record by record from the start, opens
each chunk (zstd/lz4/none, CRC-checked when the writer stored a CRC) and
yields every message it can prove intact. It stops at the first damage —
a truncated record, a chunk whose CRC does not match, a zero opcode (an
unwritten tail) — and reports the byte offset and the reason.

:func:`repair` writes the recovered messages into a fresh, complete MCAP
file that any viewer opens.
"""

from __future__ import annotations

import io
import json
import mmap
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema
from mcap.writer import CompressionType, Writer

__all__ = ["RecoveryReport", "RecoveredMessage", "RecoveryReader", "UnreadableRecording", "open_recording",
           "recover", "repair", "MAGIC"]

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_HDR = struct.Struct("<BQ")


@dataclass
class RecoveryReport:
    """Where reading stopped and why; ``complete`` when the footer was reached."""

    path: str
    file_size: int = 0
    bytes_ok: int = 0  # offset just after the last intact record
    complete: bool = False
    reason: str = ""
    chunks: int = 0
    messages: int = 0
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)

    @property
    def bytes_lost(self) -> int:
        return self.file_size - self.bytes_ok if not self.complete else 0

    def summary(self) -> str:
        state = "complete" if self.complete else f"damaged at byte {self.bytes_ok} of {self.file_size}: {self.reason}"
        return f"{self.path}: {self.messages} messages in {self.chunks} chunks, {len(self.channels)} channels; {state}"


@dataclass(frozen=True)
class RecoveredMessage:
    schema: Schema | None
    channel: Channel
    message: Message

    @property
    def topic(self) -> str:
        return self.channel.topic

    def json(self) -> Any:
        """The message decoded as JSON (channels are JSON-encoded)."""
        return json.loads(self.message.data)


class _Damage(Exception):
    pass


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        import zstandard

        try:
            return zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        except zstandard.ZstdError as exc:
            raise _Damage(f"zstd chunk does not decompress: {exc}") from None
    if chunk.compression == "lz4":
        import lz4.frame

        try:
            return lz4.frame.decompress(chunk.data)
        except RuntimeError as exc:
            raise _Damage(f"lz4 chunk does not decompress: {exc}") from None
    if chunk.compression == "":
        return chunk.data
    raise _Damage(f"unsupported chunk compression {chunk.compression!r}")


class RecoveryReader:
    """Stream the intact messages of a possibly truncated MCAP file.

    Iterate :meth:`messages`; afterwards :attr:`report` says where and why it
    stopped. Messages come in file order (the recorder writes them in
    arrival order).
    """

    def __init__(self, path: str | Path, encodings: tuple[str, ...] | None = None) -> None:
        self.path = Path(path)
        self.report = RecoveryReport(path=str(self.path))
        #: yield only messages of channels with these message encodings (None: all)
        self.encodings = encodings

    def messages(self) -> Iterator[RecoveredMessage]:
        rep = self.report
        with open(self.path, "rb") as f:
            size = rep.file_size = f.seek(0, io.SEEK_END)
            if size < len(MAGIC):
                rep.reason = "file shorter than the MCAP magic"
                return
            buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
            try:
                if buf[: len(MAGIC)] != MAGIC:
                    rep.reason = "not an MCAP file (bad magic)"
                    return
                rep.bytes_ok = pos = len(MAGIC)
                while True:
                    if pos == size:
                        rep.reason = "file ends without footer (recording interrupted)"
                        return
                    if size - pos < _HDR.size:
                        rep.reason = f"truncated record header ({size - pos} bytes)"
                        return
                    opcode, length = _HDR.unpack_from(buf, pos)
                    if opcode == 0:
                        rep.reason = "invalid opcode 0x00 (unwritten or zeroed tail)"
                        return
                    end = pos + _HDR.size + length
                    if end > size:
                        name = Opcode(opcode).name if opcode in Opcode._value2member_map_ else hex(opcode)
                        rep.reason = f"truncated {name} record: needs {length} bytes, {size - pos - _HDR.size} present"
                        return
                    body = bytes(buf[pos + _HDR.size : end])
                    try:
                        if opcode == Opcode.FOOTER:
                            rep.bytes_ok = end
                            rep.complete, rep.reason = True, "footer reached"
                            return
                        out = list(self._record(opcode, body, in_chunk=False))
                    except _Damage as exc:
                        rep.reason = f"at byte {pos}: {exc}"
                        return
                    except Exception as exc:  # malformed record fields
                        rep.reason = f"at byte {pos}: malformed record: {type(exc).__name__}: {exc}"
                        return
                    rep.bytes_ok = pos = end
                    for m in out:
                        rep.messages += 1
                        yield m
            finally:
                buf.close()

    def _record(self, opcode: int, body: bytes, in_chunk: bool) -> Iterator[RecoveredMessage]:
        rep = self.report
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.SCHEMA:
            s = Schema.read(stream)
            rep.schemas.setdefault(s.id, s)
        elif opcode == Opcode.CHANNEL:
            c = Channel.read(stream)
            rep.channels.setdefault(c.id, c)
        elif opcode == Opcode.MESSAGE:
            m = Message.read(stream, len(body))
            ch = rep.channels.get(m.channel_id)
            if ch is None:
                raise _Damage(f"message on unknown channel {m.channel_id}")
            if self.encodings is None or ch.message_encoding in self.encodings:
                yield RecoveredMessage(rep.schemas.get(ch.schema_id), ch, m)
        elif opcode == Opcode.CHUNK and not in_chunk:
            chunk = Chunk.read(stream)
            data = _decompress(chunk)
            if len(data) != chunk.uncompressed_size:
                raise _Damage(f"chunk size {len(data)} != declared {chunk.uncompressed_size}")
            if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
                raise _Damage("chunk CRC mismatch")
            inner: list[RecoveredMessage] = []
            pos = 0
            while pos < len(data):
                if len(data) - pos < _HDR.size:
                    raise _Damage("chunk ends inside a record header")
                op, ln = _HDR.unpack_from(data, pos)
                end = pos + _HDR.size + ln
                if end > len(data):
                    raise _Damage("chunk ends inside a record")
                inner.extend(self._record(op, data[pos + _HDR.size : end], in_chunk=True))
                pos = end
            rep.chunks += 1
            yield from inner
        # headers, indexes, statistics, metadata, attachments, data end: skipped


class UnreadableRecording(ValueError):
    """The file cannot be read as an MCAP recording at all (one line naming it)."""


def open_recording(path: str | Path, encodings: tuple[str, ...] | None = ("json",)) -> RecoveryReader:
    """A crash-tolerant reader of the MCAP file at ``path``; :class:`UnreadableRecording`
    if it is missing, not a file, unreadable or not MCAP. Every reader of our recordings
    (``fpr-log``, the thrust calibration) opens them here.

    ``encodings``: the message encodings yielded; by default the JSON channels only
    (the bus messages), not the protobuf 3D channels (``/fpr/scene``, ``/tf``) that
    are there for Foxglove; None: every message."""
    p = Path(path)
    if not p.exists():
        raise UnreadableRecording(f"{p}: no such file")
    if not p.is_file():
        raise UnreadableRecording(f"{p}: not a regular file")
    try:
        with p.open("rb") as fh:
            head = fh.read(len(MAGIC))
    except OSError as exc:
        raise UnreadableRecording(f"{p}: cannot read: {exc.strerror or exc}") from None
    if head != MAGIC:
        what = "file is empty" if not head else "not an MCAP file (bad magic)"
        raise UnreadableRecording(f"{p}: {what}")
    return RecoveryReader(p, encodings)


def recover(path: str | Path) -> tuple[list[RecoveredMessage], RecoveryReport]:
    """All intact messages of ``path`` and the report."""
    r = RecoveryReader(path)
    msgs = list(r.messages())
    return msgs, r.report


def repair(src: str | Path, dst: str | Path, compression: str = "zstd") -> RecoveryReport:
    """Copy the intact part of ``src`` into a complete MCAP file ``dst``."""
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    reader = RecoveryReader(src)
    with open(dst, "xb") as f:
        w = Writer(f, compression=comp)
        w.start(library="fpr-gcs repair")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for rm in reader.messages():
            ch = rm.channel
            if ch.id not in channel_ids:
                sid = 0
                if rm.schema is not None:
                    if rm.schema.id not in schema_ids:
                        schema_ids[rm.schema.id] = w.register_schema(rm.schema.name, rm.schema.encoding, rm.schema.data)
                    sid = schema_ids[rm.schema.id]
                channel_ids[ch.id] = w.register_channel(ch.topic, ch.message_encoding, sid, dict(ch.metadata))
            m = rm.message
            w.add_message(channel_ids[ch.id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    return reader.report
