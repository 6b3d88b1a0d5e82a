"""Camera frames between processes over zenoh (simulator → agent).

On the robot each agent reads its own camera (``onboard.estimation.camera``:
V4L2 / picamera2). In the real-time SITL the frames are rendered by the
simulator process (``sitl/camera.py``) and travel to the ``fpr-agent``
processes over zenoh; :class:`ZenohCamera` is the agent-side
:class:`~onboard.estimation.camera.CameraSource`, so the agent runs the
*real* pipeline (ArUco detection on the image → EKF → reconstruction).

Key (one per agent)::

    fpr-camera/<robot>/agent/<i>/image

The key is deliberately *outside* ``fpr/<robot>/**``: the ground station
records everything under that prefix, and raw images (3 × 20 Hz × 300 kB ≈
18 MB/s) do not belong in the flight log. (A recorder that wants images
would subscribe here and write Foxglove ``CompressedImage`` itself.)

Wire format (:class:`CameraImage`, msgpack array): version, agent, seq,
capture stamp [s, the receiver's CLOCK_MONOTONIC — the same clock on one
machine, as a real camera's driver stamp on the Pi], width, height,
encoding (``mono8`` raw 8-bit gray by default; ``png``/``jpeg`` optional),
pixel bytes. A frame that does not decode, has the wrong agent, the wrong
size or an unknown encoding is dropped and counted by reason, never raised.
Agent-side selection: ``camera: {source: sim, device: bus}`` in the agent
config (``onboard.agent.build_agent``).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from typing import Any, Callable, Literal

import msgspec
import numpy as np

from onboard.bus.keys import check_robot
from onboard.estimation.camera import Frame, QueueCamera

__all__ = [
    "CAMERA_ROOT",
    "BUS_DEVICE",
    "CameraImage",
    "camera_key",
    "encode_image",
    "decode_image",
    "CameraPublisher",
    "ZenohCamera",
]

log = logging.getLogger(__name__)

CAMERA_ROOT = "fpr-camera"
#: ``camera.device`` value that selects :class:`ZenohCamera` for ``source: sim``
BUS_DEVICE = "bus"
WIRE_VERSION = 1
Encoding = Literal["mono8", "png", "jpeg"]


def camera_key(robot: str, agent: int) -> str:
    """``fpr-camera/<robot>/agent/<i>/image``."""
    if not isinstance(agent, int) or isinstance(agent, bool) or agent < 0:
        raise ValueError(f"agent index {agent!r} must be an int >= 0")
    return f"{CAMERA_ROOT}/{check_robot(robot)}/agent/{agent}/image"


class CameraImage(msgspec.Struct, array_like=True, forbid_unknown_fields=True, frozen=True):
    """One camera frame on the wire."""

    v: int
    agent: int
    seq: int
    stamp_s: float
    width: int
    height: int
    encoding: Encoding
    data: bytes


_ENC = msgspec.msgpack.Encoder()
_DEC = msgspec.msgpack.Decoder(CameraImage)


def encode_image(image: np.ndarray, stamp_s: float, seq: int, agent: int, encoding: Encoding = "mono8",
                 jpeg_quality: int = 90) -> bytes:
    """Serialise an (H, W) uint8 gray image captured at ``stamp_s``."""
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise ValueError(f"camera image must be (H, W) uint8 gray, got {img.shape} {img.dtype}")
    h, w = img.shape
    if encoding == "mono8":
        data = np.ascontiguousarray(img).tobytes()
    else:
        import cv2

        ext, params = (".png", [cv2.IMWRITE_PNG_COMPRESSION, 1]) if encoding == "png" else (
            ".jpg", [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        ok, buf = cv2.imencode(ext, img, params)
        if not ok:
            raise ValueError(f"cv2.imencode({ext}) failed")
        data = buf.tobytes()
    return _ENC.encode(CameraImage(WIRE_VERSION, int(agent), int(seq), float(stamp_s), w, h, encoding, data))


def decode_image(payload: bytes) -> tuple[CameraImage, np.ndarray]:
    """The header and the (H, W) uint8 image; ``ValueError`` (with the reason first) on any problem."""
    try:
        msg = _DEC.decode(payload)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        raise ValueError(f"malformed: {exc}") from None
    if msg.v != WIRE_VERSION:
        raise ValueError(f"version: {msg.v} != {WIRE_VERSION}")
    if not (16 <= msg.width <= 8192 and 16 <= msg.height <= 8192) or not np.isfinite(msg.stamp_s):
        raise ValueError(f"invalid: size {msg.width}x{msg.height}, stamp {msg.stamp_s}")
    if msg.encoding == "mono8":
        if len(msg.data) != msg.width * msg.height:
            raise ValueError(f"size: {len(msg.data)} bytes for {msg.width}x{msg.height} mono8")
        img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width)
    else:
        import cv2

        img = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_GRAYSCALE)
        if img is None or img.shape != (msg.height, msg.width):
            raise ValueError(f"size: {msg.encoding} image does not decode to {msg.width}x{msg.height}")
    return msg, img


class CameraPublisher:
    """Publish one agent's frames; ``push(image, stamp_s, seq=None)`` like a
    :class:`~onboard.estimation.camera.QueueCamera`, so the simulator's
    cameras can use it as their sink."""

    def __init__(self, session: Any, robot: str, agent: int, encoding: Encoding = "mono8") -> None:
        import zenoh

        self.key = camera_key(robot, agent)
        self.agent = agent
        self.encoding: Encoding = encoding
        # express: no batching (a frame is already large); DROP: a slow agent never stalls the simulator
        self._pub = session.declare_publisher(self.key, express=True, congestion_control=zenoh.CongestionControl.DROP)
        self._seq = 0
        self.published = 0
        self.bytes = 0
        self.errors = 0

    def push(self, image: np.ndarray, stamp_s: float, seq: int | None = None) -> None:
        s = self._seq if seq is None else int(seq)
        self._seq = s + 1
        try:
            data = encode_image(image, stamp_s, s, self.agent, self.encoding)
            self._pub.put(data)
        except Exception as exc:  # noqa: BLE001 - one bad frame never stops the simulator
            self.errors += 1
            if self.errors == 1 or self.errors % 100 == 0:
                log.warning("camera %d: frame not published (%d so far): %s", self.agent, self.errors, exc)
            return
        self.published += 1
        self.bytes += len(data)

    def close(self) -> None:
        try:
            self._pub.undeclare()
        except Exception:  # noqa: BLE001
            pass


class ZenohCamera:
    """Agent-side camera source fed by :class:`CameraPublisher` frames.

    Thread-safe: zenoh's callback decodes and enqueues (newest frame wins,
    ``latest_only``), the agent loop's :meth:`read` never blocks. Drops are
    counted by reason in ``drops``; ``latency_s`` is the last frame's
    arrival time minus its capture stamp (delivery latency + transport).
    """

    def __init__(self, agent: int, maxlen: int = 2, clock: Callable[[], float] = time.monotonic,
                 name: str | None = None) -> None:
        self.agent = agent
        self.name = name or f"zenoh-camera-{agent}"
        self._q = QueueCamera(maxlen=maxlen, latest_only=True, name=self.name)
        self._clock = clock
        self._sub: Any = None
        self._lock = threading.Lock()
        self.key: str | None = None
        self.received = 0
        self.drops: Counter[str] = Counter()
        self.latency_s = float("nan")

    @classmethod
    def open(cls, session: Any, robot: str, agent: int, **kw: Any) -> "ZenohCamera":
        cam = cls(agent, **kw)
        cam.attach(session, robot)
        return cam

    def attach(self, session: Any, robot: str) -> "ZenohCamera":
        """Subscribe to this agent's frames on ``session`` (an open zenoh session)."""
        if self._sub is not None:
            raise RuntimeError(f"{self.name}: already attached to {self.key}")
        self.key = camera_key(robot, self.agent)
        self._sub = session.declare_subscriber(self.key, self._on_sample)
        log.info("%s: frames from %s", self.name, self.key)
        return self

    def _on_sample(self, sample: Any) -> None:
        try:
            self.feed(sample.payload.to_bytes())
        except Exception:  # noqa: BLE001 - never raise into zenoh
            with self._lock:
                self.drops["error"] += 1

    def feed(self, payload: bytes) -> bool:
        """Decode and enqueue one payload; False (counted) if dropped."""
        t_rx = self._clock()
        try:
            msg, img = decode_image(payload)
        except ValueError as exc:
            with self._lock:
                self.drops[str(exc).split(":", 1)[0]] += 1
            return False
        if msg.agent != self.agent:
            with self._lock:
                self.drops["agent"] += 1
            return False
        self._q.push(img, msg.stamp_s, msg.seq)
        with self._lock:
            self.received += 1
            self.latency_s = t_rx - msg.stamp_s
        return True

    def read(self) -> Frame | None:
        return self._q.read()

    @property
    def dropped(self) -> int:
        """Frames lost: undecodable/misaddressed + overwritten before being read."""
        with self._lock:
            return sum(self.drops.values()) + self._q.dropped

    def close(self) -> None:
        sub, self._sub = self._sub, None
        if sub is not None:
            try:
                sub.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self._q.close()
