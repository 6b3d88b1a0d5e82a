"""Collect calibration views live from the agent's camera source.

Frames come through :class:`onboard.estimation.camera.CameraSource` (picamera2,
V4L2, or a :class:`~onboard.estimation.camera.QueueCamera` fed by a simulator
or a test).  A frame becomes a view when the board is found with enough
corners and the view differs from every kept one (board centre moved by
``min_shift`` of the image width, or its tilt by ``min_tilt_deg``); the
coverage guide is reported after each kept view.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from onboard.estimation.camera import CameraSource

from .charuco import Detector, View
from .intrinsics import Coverage, coverage

__all__ = ["LiveOptions", "collect_views"]


@dataclass(frozen=True)
class LiveOptions:
    views: int = 20
    timeout_s: float = 300.0
    min_corners: int = 12
    min_shift: float = 0.08
    min_tilt_deg: float = 8.0
    save_dir: Path | None = None


def _pose_tilt(view: View, K: np.ndarray) -> tuple[float, float] | None:
    ok, rvec, _t = cv2.solvePnP(view.object_points, view.image_points, K, None)
    if not ok:
        return None
    n = cv2.Rodrigues(rvec)[0][:, 2]
    n = -n if n[2] < 0 else n
    return math.degrees(math.atan2(n[1], n[2])), math.degrees(math.atan2(n[0], n[2]))


def collect_views(source: CameraSource, detector: Detector, K_guess: np.ndarray, opt: LiveOptions,
                  report: Callable[[str], None] = print, clock: Callable[[], float] = time.monotonic,
                  idle: Callable[[], None] = lambda: time.sleep(0.01)) -> tuple[list[View], tuple[int, int] | None]:
    """Kept views and the image size (width, height); stops at ``opt.views`` or ``opt.timeout_s``."""
    views: list[View] = []
    kept: list[tuple[np.ndarray, tuple[float, float]]] = []
    size: tuple[int, int] | None = None
    t_end = clock() + opt.timeout_s
    while len(views) < opt.views and clock() < t_end:
        frame = source.read()
        if frame is None:
            idle()
            continue
        img = frame.image
        h, w = img.shape[:2]
        size = (w, h)
        v = detector.detect(img, f"frame_{frame.seq:05d}", opt.min_corners)
        if v is None:
            continue
        tilt = _pose_tilt(v, K_guess)
        if tilt is None:
            continue
        c = v.image_points.mean(axis=0)
        novel = all(np.linalg.norm(c - c0) > opt.min_shift * w or math.hypot(tilt[0] - t0[0], tilt[1] - t0[1])
                    > opt.min_tilt_deg for c0, t0 in kept)
        if not novel:
            continue
        kept.append((c, tilt))
        views.append(v)
        if opt.save_dir is not None:
            opt.save_dir.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(opt.save_dir / f"{v.name}.png"), img)
        cov: Coverage = coverage([x.image_points for x in views], size, [t for _c, t in kept])
        hint = cov.advice()
        report(f"view {len(views)}/{opt.views}: {len(v.ids)} corners; {cov.summary()}"
               + (f"; next: {hint[0]}" if hint else ""))
    return views, size
