"""The live view's I/O edge: bus in, Foxglove WebSocket out (docs/foxglove.md).

:class:`LiveServer` subscribes to ``fpr/<robot>/**`` on the ground station's
zenoh session (its own subscriber: the view never slows the recorder or the
health model down), decodes each sample with the type its key carries
(:class:`onboard.bus.codec.Codec`: a bad payload is dropped and counted by
reason), and logs to a Foxglove SDK WebSocket server of its own
:class:`foxglove.Context`:

* every bus message on its own key as topic (``fpr/<robot>/agent/0/info``,
  ``fpr/<robot>/sim/truth``, ...), JSON with the JSON Schema of its typed
  message — the same channels as the MCAP recording;
* at ``scene_hz``, :class:`~gcs.live.view.RobotView`'s frame:
  ``/fpr/scene`` (``foxglove.SceneUpdate``), ``/tf`` (``foxglove.FrameTransforms``),
  ``/fpr/agent/<i>/plot`` and ``/fpr/margin`` (:mod:`gcs.live.foxglove_msgs`).

Ground truth comes from the simulator on the same bus (``fpr/<robot>/sim/truth``,
``sitl.recording.publish_truth``): one server, one port and one layout show
estimate and truth side by side.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import foxglove
import msgspec
import zenoh
from foxglove.messages import FrameTransforms, SceneUpdate

from onboard.bus import keys
from onboard.bus.codec import Codec, DropCounter, WireFormat
from onboard.messages import MESSAGE_TYPES, BusMessage
from onboard.model.params import RobotParams

from ..recorder.schema import json_schema_for, schema_name
from .foxglove_msgs import encode_frame, json_schema_of
from .view import RobotView, capacity_margins_fn

__all__ = ["LiveServer", "LiveStats", "LiveServerError"]

_log = logging.getLogger("gcs.live")


class LiveServerError(RuntimeError):
    """The WebSocket server cannot start (port taken, address not local): one line."""


@dataclass
class LiveStats:
    received: int = 0
    logged: int = 0
    frames: int = 0
    dropped: int = 0
    errors: int = 0


class LiveServer:
    """Serve the robot live to Foxglove on ``ws://host:port``.

    Parameters
    ----------
    session:
        an open zenoh session on the robot's bus (None: feed :meth:`feed` yourself).
    robot:
        the bus robot name (``fpr/<robot>/**``).
    params:
        the robot model the scene is drawn from (``config/robot.yaml``).
    host, port:
        where to listen (port 0: any free port, see :attr:`port`).
    scene_hz:
        rate of the 3D and plot topics; ``threshold_n`` colours ζ (envelope threshold).
    """

    def __init__(
        self,
        session: zenoh.Session | None,
        robot: str,
        params: RobotParams,
        *,
        host: str = "127.0.0.1",
        port: int = 8765,
        scene_hz: float = 20.0,
        threshold_n: float = 6.0,
        wire: WireFormat = "msgpack",
        clock_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        self.robot = keys.check_robot(robot)
        self.clock_ns = clock_ns
        self.view = RobotView(params, scene_hz=scene_hz, threshold_n=threshold_n,
                              margin_fn=capacity_margins_fn(params))
        self.codecs = {t: Codec(t, wire) for t in MESSAGE_TYPES}
        self.drops = DropCounter()
        self.stats = LiveStats()
        self._lock = threading.Lock()
        self._create = threading.Lock()
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name=f"fpr-gcs {robot}", host=host, port=port,
                                                context=self.context)
        except Exception as exc:  # the SDK raises its own error type for a taken port / bad address
            raise LiveServerError(f"live view: cannot listen on {host}:{port}: {exc}") from None
        self.port = int(self.server.port)
        self.host = host
        self._json: dict[str, foxglove.Channel] = {}
        self._sub: Any = None
        if session is not None:
            self._sub = session.declare_subscriber(keys.robot_all(robot), self._on_sample)
        _log.info("live view: Foxglove WebSocket on ws://%s:%d (open it in the Foxglove app, docs/foxglove.md)",
                  host, self.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    # ---------------------------------------------------------------- incoming
    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            self.feed(str(sample.key_expr), sample.payload.to_bytes())
        except Exception:  # a bad sample never kills the subscription
            with self._lock:
                self.stats.errors += 1
            _log.exception("live view: sample handling failed")

    def feed(self, key: str, data: bytes) -> BusMessage | None:
        """One bus payload on ``key``: decoded, logged, maybe a scene frame."""
        now = self.clock_ns()
        typ = keys.message_type(key)
        with self._lock:
            self.stats.received += 1
            if typ is None:
                return None  # liveliness and untyped keys: not drawn
            msg = self.codecs[typ].try_decode(data, self.drops)
            if msg is None:
                self.stats.dropped += 1
                return None
        self.log_message(key, msg, now)
        return msg

    def log_message(self, key: str, msg: BusMessage, t_ns: int) -> None:
        """Log a decoded bus message on its key and the view's frame when one is due."""
        ch = self._channel(key, type(msg))
        ch.log(msgspec.json.encode(msg), log_time=t_ns)
        frame = self.view.ingest(msg, t_ns)
        with self._lock:
            self.stats.logged += 1
        if frame is None:
            return
        for topic, kind, data in encode_frame(frame):
            self._log_raw(topic, kind, data, t_ns)
        with self._lock:
            self.stats.frames += 1

    def _log_raw(self, topic: str, kind: str, data: bytes, t_ns: int) -> None:
        ch = self._json.get(topic)
        if ch is None:
            if kind in ("scene", "tf"):  # the well-known schemas, protobuf (the SDK's own descriptors)
                typ = SceneUpdate if kind == "scene" else FrameTransforms
                ch = self._get_or_create(topic, typ.get_schema(), "protobuf")
            else:
                name, schema = json_schema_of(kind)
                ch = self._get_or_create(topic, foxglove.Schema(name=name, encoding="jsonschema", data=schema), "json")
        ch.log(data, log_time=t_ns)

    def _channel(self, key: str, typ: type) -> foxglove.Channel:
        ch = self._json.get(key)
        if ch is None:
            schema = foxglove.Schema(name=schema_name(typ), encoding="jsonschema", data=json_schema_for(typ))
            ch = self._get_or_create(key, schema, "json")
        return ch

    def _get_or_create(self, topic: str, schema: foxglove.Schema, encoding: str) -> foxglove.Channel:
        with self._create:  # zenoh calls back on several threads: one channel per topic
            ch = self._json.get(topic)
            if ch is None:
                ch = self._json[topic] = foxglove.Channel(topic, schema=schema, message_encoding=encoding,
                                                          context=self.context)
            return ch

    def close(self) -> None:
        """Stop listening and serving (safe twice)."""
        if self._sub is not None:
            try:
                self._sub.undeclare()
            except Exception:
                pass
            self._sub = None
        srv, self.server = getattr(self, "server", None), None
        if srv is not None:
            srv.stop()
