"""Camera sources behind one interface (issue 4, item 5).

Every source yields :class:`Frame` objects carrying the capture time in
seconds.  This module is the I/O edge of the estimation package: the
detector and the filters never see a device, only frames.

* :class:`V4L2Camera` — USB/V4L2 camera through ``cv2.VideoCapture``.
* :class:`PiCamera` — Raspberry Pi camera through picamera2/libcamera; the
  optional ``picamera2`` package is imported only when this source is built.
* :class:`QueueCamera` (alias :data:`PushCamera`) — frames pushed by a
  simulator (or a test); non-blocking, bounded, drops the oldest frame.

:func:`open_camera` builds the source named by a :class:`CameraConfig`.
Clocks are injected (``clock`` argument) so that a source can be driven by
simulated time; the default is :func:`time.monotonic`.
"""

from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from onboard.estimation.config import CameraConfig

__all__ = [
    "Frame",
    "CameraSource",
    "CameraError",
    "V4L2Camera",
    "PiCamera",
    "QueueCamera",
    "PushCamera",
    "open_camera",
]

Clock = Callable[[], float]


class CameraError(RuntimeError):
    """A camera cannot be opened or is unusable (one-line reason)."""


@dataclass(frozen=True, slots=True)
class Frame:
    """One image: ``image`` (H,W) uint8 gray or (H,W,3) BGR, capture ``stamp_s`` [s], ``seq``."""

    image: np.ndarray
    stamp_s: float
    seq: int
    source: str = field(default="", compare=False)


@runtime_checkable
class CameraSource(Protocol):
    """What the agent reads frames from."""

    def read(self) -> Frame | None:
        """The next frame, or ``None`` if none is available (never raises on a bad frame)."""
        ...

    def close(self) -> None:
        """Release the device (idempotent)."""
        ...


class QueueCamera:
    """Frames pushed from outside (simulator, test, replay); thread-safe.

    ``push(image, stamp_s)`` enqueues (dropping the oldest frame when more than
    ``maxlen`` are waiting, counted in ``dropped``); ``read()`` pops the oldest
    waiting frame or returns ``None``.  With ``latest_only=True`` ``read()``
    returns the newest frame and discards older ones (what a real-time
    detector wants).
    """

    def __init__(self, maxlen: int = 4, latest_only: bool = False, name: str = "sim") -> None:
        if maxlen < 1:
            raise ValueError(f"maxlen = {maxlen}: must be >= 1")
        self._q: collections.deque[Frame] = collections.deque()
        self._maxlen = maxlen
        self._latest_only = latest_only
        self._lock = threading.Lock()
        self._seq = 0
        self._closed = False
        self.name = name
        self.pushed = 0
        self.dropped = 0

    def push(self, image: np.ndarray, stamp_s: float, seq: int | None = None) -> None:
        """Offer one frame captured at ``stamp_s``; ignored after :meth:`close`."""
        with self._lock:
            if self._closed:
                return
            s = self._seq if seq is None else int(seq)
            self._seq = s + 1
            self._q.append(Frame(image, float(stamp_s), s, self.name))
            self.pushed += 1
            while len(self._q) > self._maxlen:
                self._q.popleft()
                self.dropped += 1

    def read(self) -> Frame | None:
        with self._lock:
            if not self._q:
                return None
            if self._latest_only:
                f = self._q.pop()
                self.dropped += len(self._q)
                self._q.clear()
                return f
            return self._q.popleft()

    def __len__(self) -> int:
        with self._lock:
            return len(self._q)

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._q.clear()


#: The simulator-facing name of :class:`QueueCamera`.
PushCamera = QueueCamera


class V4L2Camera:
    """USB / V4L2 camera via ``cv2.VideoCapture``.

    The capture stamp is the driver's buffer timestamp when the backend
    reports one (``CAP_PROP_POS_MSEC`` of the V4L2 backend, CLOCK_MONOTONIC),
    otherwise ``clock()`` right after the grab.  Failed grabs return ``None``
    and are counted in ``failures``.
    """

    def __init__(
        self,
        device: int | str = 0,
        width: int = 640,
        height: int = 480,
        fps: float = 20.0,
        gray: bool = True,
        clock: Clock = time.monotonic,
        use_driver_stamp: bool = True,
    ) -> None:
        import cv2

        dev: int | str = int(device) if isinstance(device, str) and device.isdigit() else device
        backend = cv2.CAP_V4L2 if hasattr(cv2, "CAP_V4L2") else cv2.CAP_ANY
        cap = cv2.VideoCapture(dev, backend)
        if not cap.isOpened():
            cap = cv2.VideoCapture(dev)
        if not cap.isOpened():
            raise CameraError(f"camera device {device!r}: cannot open with cv2.VideoCapture")
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        cap.set(cv2.CAP_PROP_FPS, fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        self._cv2 = cv2
        self._cap: Any = cap
        self._gray = gray
        self._clock = clock
        self._driver_stamp = use_driver_stamp
        self._seq = 0
        self.failures = 0
        self.name = f"v4l2:{device}"

    def read(self) -> Frame | None:
        if self._cap is None:
            return None
        if not self._cap.grab():
            self.failures += 1
            return None
        t_host = self._clock()
        ok, img = self._cap.retrieve()
        if not ok or img is None or img.size == 0:
            self.failures += 1
            return None
        stamp = t_host
        if self._driver_stamp:
            ms = float(self._cap.get(self._cv2.CAP_PROP_POS_MSEC))
            # only trust a driver stamp that lives on our clock (within 1 s of it)
            if ms > 0 and abs(ms / 1000.0 - t_host) < 1.0:
                stamp = ms / 1000.0
        if self._gray and img.ndim == 3:
            img = self._cv2.cvtColor(img, self._cv2.COLOR_BGR2GRAY)
        f = Frame(img, stamp, self._seq, self.name)
        self._seq += 1
        return f

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class PiCamera:
    """Raspberry Pi camera through picamera2 (libcamera stack).

    The stamp is the sensor timestamp of the request metadata
    (``SensorTimestamp``, ns, CLOCK_BOOTTIME ≈ monotonic on a Pi) unless
    ``use_sensor_stamp=False``; then ``clock()`` at capture.
    """

    def __init__(
        self,
        camera_num: int = 0,
        width: int = 640,
        height: int = 480,
        fps: float = 20.0,
        gray: bool = True,
        clock: Clock = time.monotonic,
        use_sensor_stamp: bool = True,
    ) -> None:
        try:
            from picamera2 import Picamera2  # type: ignore[import-not-found]
        except ImportError as exc:
            raise CameraError(
                "camera source 'picamera2' needs the picamera2 package "
                "(Raspberry Pi OS: sudo apt install python3-picamera2): " + str(exc)
            ) from None
        try:
            cam = Picamera2(camera_num)
            cfg = cam.create_video_configuration(
                main={"size": (width, height), "format": "YUV420" if gray else "RGB888"},
                controls={"FrameRate": float(fps)},
                buffer_count=2,
            )
            cam.configure(cfg)
            cam.start()
        except Exception as exc:  # libcamera raises many types
            raise CameraError(f"picamera2 camera {camera_num}: cannot start: {exc}") from None
        self._cam: Any = cam
        self._gray = gray
        self._h = height
        self._clock = clock
        self._sensor_stamp = use_sensor_stamp
        self._seq = 0
        self.failures = 0
        self.name = f"picamera2:{camera_num}"

    def read(self) -> Frame | None:
        if self._cam is None:
            return None
        try:
            req = self._cam.capture_request()
        except Exception:
            self.failures += 1
            return None
        try:
            t_host = self._clock()
            img = np.array(req.make_array("main"))  # copy before the buffer is released
            meta = req.get_metadata()
        except Exception:
            self.failures += 1
            return None
        finally:
            req.release()
        if self._gray:
            img = img[: self._h]  # Y plane of YUV420
        stamp = t_host
        ns = meta.get("SensorTimestamp") if isinstance(meta, dict) else None
        if self._sensor_stamp and ns:
            stamp = float(ns) * 1e-9
        f = Frame(img, stamp, self._seq, self.name)
        self._seq += 1
        return f

    def close(self) -> None:
        if self._cam is not None:
            try:
                self._cam.stop()
                self._cam.close()
            finally:
                self._cam = None


def open_camera(cfg: CameraConfig, clock: Clock = time.monotonic, gray: bool = True) -> CameraSource:
    """Build the source named by ``cfg.source`` (``sim`` gives a :class:`QueueCamera`)."""
    if cfg.source == "v4l2":
        return V4L2Camera(cfg.device, cfg.width_px, cfg.height_px, cfg.fps, gray=gray, clock=clock)
    if cfg.source == "picamera2":
        num = int(cfg.device) if cfg.device.isdigit() else 0
        return PiCamera(num, cfg.width_px, cfg.height_px, cfg.fps, gray=gray, clock=clock)
    if cfg.source == "sim":
        return QueueCamera(latest_only=True)
    raise CameraError(f"camera source {cfg.source!r}: unknown (v4l2, picamera2, sim)")
