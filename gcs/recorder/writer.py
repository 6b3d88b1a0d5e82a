"""MCAP recorder: every bus message into a chunked, compressed MCAP file.

The producer side (:meth:`Recorder.record`) never blocks and never raises: it
puts the message on a bounded queue and returns False (counting a drop) when
the queue is full or recording has stopped. One writer thread owns the file:

* messages are JSON (``message_encoding="json"``) with a self-contained JSON
  Schema per channel (``schema encoding="jsonschema"``), so Foxglove and
  PlotJuggler open the file;
* beside them, the robot as Foxglove's well-known 3D schemas (``foxglove.SceneUpdate``
  on ``/fpr/scene``, ``foxglove.FrameTransforms`` on ``/tf``, protobuf) and the
  plot topics ``/fpr/agent/<i>/plot`` and ``/fpr/margin`` (JSON), derived from the
  bus messages by :class:`gcs.live.view.RobotView` at ``scene_hz`` of log time
  (the JSON channels stay at their full rate);
* every file starts with metadata records (software version, git revision,
  robot config, gains) and the configs as attachments
  (:mod:`gcs.recorder.metadata`);
* chunks are compressed (zstd by default, lz4 or none);
* crash safety: the chunk in progress is closed and handed to the OS at
  least every ``flush_interval_s`` (default 0.5 s), so a ``kill -9`` loses at
  most that much, and every chunk already written is complete and readable
  by :mod:`gcs.recorder.recovery` even though the file has no footer
  (``fsync: true`` also survives power loss, at a cost);
* rotation by size and by time: each file is finished (summary + footer) and
  the next one opened with schemas and channels registered again;
* a write error (disk full, EFBIG, I/O error) stops recording with a CRITICAL
  alert; nothing else in the ground station is affected.
"""

from __future__ import annotations

import errno
import logging
import os
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import msgspec
from mcap.writer import CompressionType, Writer

from onboard.configfile import FieldError, check_finite

from ..alerts import Alert, AlertLog, Severity
from .metadata import RecordingInfo, recording_info
from .schema import json_schema_for, schema_name

__all__ = ["RecorderConfig", "RecorderStats", "Recorder"]

_log = logging.getLogger("gcs.recorder")

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
_STOP = object()
_ROTATE = object()


class RecorderConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Recorder settings (``recorder:`` section of ``config/gcs.yaml``)."""

    directory: str = "logs"
    prefix: str = "fpr"
    compression: str = "zstd"
    chunk_size_bytes: int = 1 << 20
    flush_interval_s: float = 0.5
    rotate_size_bytes: int = 512 << 20  # 0 disables
    rotate_interval_s: float = 3600.0  # 0 disables
    queue_size: int = 200_000
    fsync: bool = False
    #: rate of the 3D channels (/fpr/scene, /tf) and plot topics [Hz of log time]; 0: none
    scene_hz: float = 10.0
    #: the robot the 3D channels draw; "" (the default of a bare Recorder): no 3D
    #: channels. fpr-gcs fills it with its own ``robot_config`` (gcs.config.follow_robot)
    robot_config: str = ""
    #: the controller gains written as metadata and attached ("": none)
    gains_config: str = "config/gains.yaml"
    #: more config files attached to every recording (fpr-gcs adds its own config file)
    attach: list[str] = []
    #: ζ below this is drawn red, below twice it amber [N] (fpr-gcs: envelope.threshold)
    zeta_threshold_n: float = 6.0

    def __post_init__(self) -> None:
        check_finite("scene_hz", self.scene_hz)
        if not 0.0 <= self.scene_hz <= 100.0:
            raise FieldError("scene_hz", self.scene_hz, "must be in [0, 100] Hz (0: no 3D channels)")
        check_finite("zeta_threshold_n", self.zeta_threshold_n)
        if self.compression not in _COMPRESSION:
            raise FieldError("compression", self.compression, f"must be one of {sorted(_COMPRESSION)}")
        check_finite("flush_interval_s", self.flush_interval_s)
        check_finite("rotate_interval_s", self.rotate_interval_s)
        if not 0.0 < self.flush_interval_s <= 1.0:
            raise FieldError("flush_interval_s", self.flush_interval_s, "must be in (0, 1] s (crash loses at most 1 s)")
        if self.chunk_size_bytes < 1024:
            raise FieldError("chunk_size_bytes", self.chunk_size_bytes, "must be >= 1024")
        if self.rotate_size_bytes < 0:
            raise FieldError("rotate_size_bytes", self.rotate_size_bytes, "must be >= 0 (0 disables)")
        if self.rotate_interval_s < 0:
            raise FieldError("rotate_interval_s", self.rotate_interval_s, "must be >= 0 (0 disables)")
        if self.queue_size < 1:
            raise FieldError("queue_size", self.queue_size, "must be >= 1")
        if not self.prefix or "/" in self.prefix:
            raise FieldError("prefix", self.prefix, "must be a non-empty file-name prefix")


@dataclass
class RecorderStats:
    """Counters; ``dropped`` = queue full + after a failure (never silent)."""

    state: str = "idle"  # idle | recording | failed | stopped
    enqueued: int = 0
    written: int = 0
    dropped_queue_full: int = 0
    dropped_after_failure: int = 0
    bytes_written: int = 0
    files: list[Path] = field(default_factory=list)
    error: str = ""

    @property
    def dropped(self) -> int:
        return self.dropped_queue_full + self.dropped_after_failure


Opener = Callable[[Path], IO[bytes]]


def _default_opener(path: Path) -> IO[bytes]:
    return open(path, "xb")  # never overwrite an earlier recording


class Recorder:
    """Record bus messages to MCAP on a background thread.

    Parameters
    ----------
    config:
        :class:`RecorderConfig`.
    alerts:
        where the "recording stopped" alert goes.
    clock_ns:
        wall clock for log times and rotation (``time.time_ns``).
    opener:
        opens a new file for binary writing (tests inject a failing one).
    effective:
        ``{name: config Struct}`` attached as ``effective/<name>.yaml`` to every file.
    """

    def __init__(
        self,
        config: RecorderConfig,
        alerts: AlertLog | None = None,
        clock_ns: Callable[[], int] = time.time_ns,
        opener: Opener = _default_opener,
        effective: dict[str, msgspec.Struct] | None = None,
    ) -> None:
        self.config = config
        self.alerts = alerts if alerts is not None else AlertLog()
        self._clock_ns = clock_ns
        self._opener = opener
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=config.queue_size)
        self._thread: threading.Thread | None = None
        self._stats = RecorderStats()
        self._lock = threading.Lock()
        self._failed = threading.Event()
        # writer-thread state
        self._file: IO[bytes] | None = None
        self._writer: Writer | None = None
        self._channels: dict[str, int] = {}
        self._schemas: dict[object, int] = {}
        self._file_index = 0
        self._file_started_ns = 0
        self._dirty = False
        self._last_flush = 0.0
        self._seq: dict[str, int] = {}
        self._effective = dict(effective or {})
        self._info: RecordingInfo | None = None
        self._view: Any = None  # gcs.live.view.RobotView, built on the writer thread
        self.scene_errors = 0

    # ------------------------------------------------------------ producer side
    def record(
        self,
        topic: str,
        data: bytes,
        schema: type | None = None,
        log_time_ns: int | None = None,
        publish_time_ns: int | None = None,
        sequence: int | None = None,
        struct: msgspec.Struct | None = None,
    ) -> bool:
        """Queue one JSON-encoded message on ``topic``; False if it was dropped.

        Messages queued before :meth:`start` are written once it starts; after
        :meth:`stop` or a write failure every message is refused (and counted).
        """
        if self._failed.is_set():
            with self._lock:
                self._stats.dropped_after_failure += 1
            return False
        t = self._clock_ns() if log_time_ns is None else log_time_ns
        item = (topic, data, schema, t, t if publish_time_ns is None else publish_time_ns, sequence, struct)
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            with self._lock:
                self._stats.dropped_queue_full += 1
            return False
        with self._lock:
            self._stats.enqueued += 1
        return True

    def record_struct(self, topic: str, msg: msgspec.Struct, **kw: Any) -> bool:
        """Queue a typed bus message (encoded to JSON here, schema from its type)."""
        return self.record(topic, msgspec.json.encode(msg), schema=type(msg), struct=msg, **kw)

    def rotate(self) -> None:
        """Finish the current file and start the next one (from any thread)."""
        if self._thread is not None and not self._failed.is_set():
            self._queue.put(_ROTATE)

    @property
    def stats(self) -> RecorderStats:
        with self._lock:
            s = self._stats
            return RecorderStats(
                s.state, s.enqueued, s.written, s.dropped_queue_full, s.dropped_after_failure,
                s.bytes_written, list(s.files), s.error,
            )

    @property
    def recording(self) -> bool:
        return self._thread is not None and not self._failed.is_set()

    # ---------------------------------------------------------------- lifecycle
    def start(self) -> "Recorder":
        if self._thread is not None:
            return self
        Path(self.config.directory).mkdir(parents=True, exist_ok=True)
        with self._lock:
            self._stats.state = "recording"
        self._thread = threading.Thread(target=self._run, name="mcap-recorder", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float | None = 30.0) -> RecorderStats:
        """Write everything queued, finish the file (footer) and stop the thread."""
        th = self._thread
        if th is not None:
            if th.is_alive():
                self._queue.put(_STOP)
                th.join(timeout)
            self._thread = None
        with self._lock:
            if self._stats.state == "recording":
                self._stats.state = "stopped"
        self._failed.set()  # later record() calls count as dropped
        return self.stats

    def __enter__(self) -> "Recorder":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -------------------------------------------------------------- writer side
    def _run(self) -> None:
        interval = self.config.flush_interval_s
        try:
            c = self.config
            self._info = recording_info(c.robot_config, c.gains_config, list(c.attach), self._effective, c)
            self._make_view()
            self._open_next()
            while True:
                timeout = max(0.0, self._last_flush + interval - time.monotonic())
                try:
                    item = self._queue.get(timeout=timeout)
                except queue.Empty:
                    item = None
                if isinstance(item, tuple):
                    self._maybe_rotate()
                n = 0
                while item is not None:
                    if item is _STOP:
                        self._add_written(n)
                        self._close_file()
                        return
                    if item is _ROTATE:
                        self._close_file()
                        self._open_next()
                    else:
                        self._write(item)
                        n += 1
                    if n >= 2000:
                        break
                    try:
                        item = self._queue.get_nowait()
                    except queue.Empty:
                        item = None
                self._add_written(n)
                now = time.monotonic()
                if now - self._last_flush >= interval:
                    self._flush()
                self._maybe_rotate()
        except OSError as exc:
            self._fail(exc)
        except Exception as exc:  # never let the thread die silently
            _log.exception("recorder thread crashed")
            self._fail(exc)

    def _add_written(self, n: int) -> None:
        if n:
            with self._lock:
                self._stats.written += n

    def _write(self, item: tuple[Any, ...]) -> None:
        topic, data, schema, log_ns, pub_ns, seq, struct = item
        w = self._writer
        assert w is not None
        ch = self._channels.get(topic)
        if ch is None:
            ch = self._register(topic, schema)
        if seq is None:
            seq = self._seq.get(topic, 0)
            self._seq[topic] = seq + 1
        w.add_message(channel_id=ch, log_time=log_ns, publish_time=pub_ns, data=data, sequence=seq & 0xFFFFFFFF)
        self._dirty = True
        if struct is not None and self._view is not None:
            self._write_scene(struct, log_ns)

    # ------------------------------------------------------- 3D and plot channels
    def _make_view(self) -> None:
        c = self.config
        if not c.robot_config or c.scene_hz <= 0:
            return
        try:
            from onboard.configpaths import resolve
            from onboard.model import load_robot

            from ..live.view import RobotView, capacity_margins_fn

            params = load_robot(resolve(c.robot_config))
            self._view = RobotView(params, scene_hz=c.scene_hz, threshold_n=c.zeta_threshold_n,
                                   margin_fn=capacity_margins_fn(params))
        except Exception as exc:  # the 3D channels are an extra: never stop the recording for them
            _log.warning("recording without 3D channels: %s", exc)

    def _write_scene(self, struct: msgspec.Struct, log_ns: int) -> None:
        from ..live.foxglove_msgs import encode_frame

        try:
            frame = self._view.ingest(struct, log_ns)
            if frame is None:
                return
            out = encode_frame(frame)
        except Exception:
            self.scene_errors += 1
            if self.scene_errors == 1:
                _log.exception("3D channel frame failed (counted, recording goes on)")
            return
        w = self._writer
        assert w is not None
        for topic, kind, data in out:
            ch = self._channels.get(topic)
            if ch is None:
                ch = self._register_kind(topic, kind)
            seq = self._seq.get(topic, 0)
            self._seq[topic] = seq + 1
            w.add_message(channel_id=ch, log_time=log_ns, publish_time=log_ns, data=data, sequence=seq & 0xFFFFFFFF)

    def _register_kind(self, topic: str, kind: str) -> int:
        from ..live.foxglove_msgs import json_schema_of

        w = self._writer
        assert w is not None
        sid = self._schemas.get(kind)
        if sid is None:
            if kind in ("scene", "tf"):
                from foxglove.messages import FrameTransforms, SceneUpdate

                s = (SceneUpdate if kind == "scene" else FrameTransforms).get_schema()
                sid = w.register_schema(name=s.name, encoding=s.encoding, data=bytes(s.data))
            else:
                name, data = json_schema_of(kind)
                sid = w.register_schema(name=name, encoding="jsonschema", data=data)
            self._schemas[kind] = sid
        enc = "protobuf" if kind in ("scene", "tf") else "json"
        ch = w.register_channel(topic=topic, message_encoding=enc, schema_id=sid)
        self._channels[topic] = ch
        return ch

    def _write_info(self) -> None:
        w, info = self._writer, self._info
        assert w is not None
        if info is None:
            return
        now = self._clock_ns()
        for name, data in info.metadata.items():
            w.add_metadata(name, data)
        for a in info.attachments:
            w.add_attachment(create_time=now, log_time=now, name=a.name, media_type=a.media_type, data=a.data)

    def _register(self, topic: str, schema: type | None) -> int:
        w = self._writer
        assert w is not None
        sid = self._schemas.get(schema)
        if sid is None:
            if schema is None:
                sid = 0  # schemaless JSON channel
            else:
                sid = w.register_schema(name=schema_name(schema), encoding="jsonschema", data=json_schema_for(schema))
            self._schemas[schema] = sid
        ch = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        self._channels[topic] = ch
        return ch

    def _next_path(self) -> Path:
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime(self._clock_ns() / 1e9))
        while True:
            self._file_index += 1
            p = Path(self.config.directory) / f"{self.config.prefix}_{stamp}_{self._file_index:03d}.mcap"
            if not p.exists():
                return p

    def _open_next(self) -> None:
        path = self._next_path()
        self._file = self._opener(path)
        with self._lock:
            self._stats.files.append(path)
        self._writer = Writer(
            self._file,
            chunk_size=self.config.chunk_size_bytes,
            compression=_COMPRESSION[self.config.compression],
        )
        self._writer.start(profile="", library="fpr-gcs")
        self._channels.clear()
        self._schemas.clear()
        self._write_info()
        self._file_started_ns = self._clock_ns()
        self._dirty = True
        self._flush()
        _log.info("recording to %s", path)

    def _flush(self) -> None:
        self._last_flush = time.monotonic()
        if not self._dirty or self._writer is None or self._file is None:
            return
        self._writer.flush()  # closes the chunk in progress, hands bytes to the OS
        if self.config.fsync:
            os.fsync(self._file.fileno())
        self._dirty = False
        with self._lock:
            self._stats.bytes_written = self._bytes_total()

    def _bytes_total(self) -> int:
        total = 0
        for p in self._stats.files:
            try:
                total += p.stat().st_size
            except OSError:
                pass
        return total

    def _maybe_rotate(self) -> None:
        c, f = self.config, self._file
        if f is None:
            return
        try:
            size = f.tell() if c.rotate_size_bytes > 0 else 0
        except (OSError, ValueError):  # an unseekable sink: no size rotation
            size = 0
        too_big = c.rotate_size_bytes > 0 and size >= c.rotate_size_bytes
        too_old = c.rotate_interval_s > 0 and (self._clock_ns() - self._file_started_ns) >= c.rotate_interval_s * 1e9
        if too_big or too_old:
            self._close_file()
            self._open_next()

    def _close_file(self) -> None:
        w, f = self._writer, self._file
        self._writer, self._file = None, None
        if w is not None:
            w.finish()
        if f is not None:
            f.flush()
            if self.config.fsync:
                os.fsync(f.fileno())
            f.close()
        with self._lock:
            self._stats.bytes_written = self._bytes_total()

    def _fail(self, exc: BaseException) -> None:
        self._failed.set()
        f = self._file
        self._writer, self._file = None, None
        if f is not None:
            try:
                f.close()
            except Exception:
                pass
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            why = f"disk full ({exc.strerror or exc})"
        else:
            why = f"{type(exc).__name__}: {exc}"
        with self._lock:
            last = self._stats.files[-1] if self._stats.files else None
        # the alert first: whoever sees state "failed" also sees why
        self.alerts.raise_(
            Alert(
                Severity.CRITICAL,
                "recorder",
                f"recording stopped: {why} writing {last}; flight commands unaffected",
                key="recorder.failed",
            )
        )
        with self._lock:
            self._stats.state = "failed"
            self._stats.error = why
        # whatever was still queued is lost: count it
        lost = 0
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if isinstance(item, tuple):
                lost += 1
        with self._lock:
            self._stats.dropped_after_failure += lost
