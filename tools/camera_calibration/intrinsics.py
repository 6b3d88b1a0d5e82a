"""Pinhole + distortion intrinsics from ChArUco views (pure: views in, numbers out).

``cv2.calibrateCameraExtended`` (Zhang's method with OpenCV's distortion
model ``[k1, k2, p1, p2, k3]``), then per-view reprojection RMS; views whose
RMS exceeds ``outlier_factor`` x the median (and ``outlier_floor_px``) are
named and dropped and the calibration is repeated.  :func:`coverage` says how
much of the image and of the tilt range the kept views span — what decides
whether the distortion and the principal point are determined at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from .charuco import View

__all__ = [
    "DISTORTION_MODELS",
    "Calibration",
    "CalibrationError",
    "CalibrationOptions",
    "Coverage",
    "ViewResult",
    "calibrate",
    "coverage",
    "view_rms",
]

#: distortion models: which of OpenCV's [k1, k2, p1, p2, k3] are estimated
DISTORTION_MODELS = ("none", "k1", "k1k2", "k1k2p", "k1k2pk3")

_DIST_FLAGS = {
    "none": cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "k1": cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "k1k2": cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "k1k2p": cv2.CALIB_FIX_K3,
    "k1k2pk3": 0,
}


class CalibrationError(ValueError):
    """The views cannot give a calibration (one line)."""


@dataclass(frozen=True)
class CalibrationOptions:
    """What is estimated and how outliers are judged.

    ``distortion``: default ``k1k2p`` (k3 = 0): on rendered views with a mild
    lens (62° field of view, like the Pi Camera V2) an estimated k3
    extrapolated to 4–10 px of error in the image corners the views did not
    reach, against 0.6–2.5 px without it (docs/performance.md); use
    ``k1k2pk3`` for wide-angle lenses, with views reaching the corners.
    ``principal_point``: fix (cx, cy) there instead of estimating it (few
    views); ``fix_aspect``: fx = fy; ``min_views``: fewest views kept after
    outlier rejection (OpenCV's guide: 10 or more).
    """

    distortion: str = "k1k2p"
    principal_point: tuple[float, float] | None = None
    fix_aspect: bool = False
    min_views: int = 10
    min_corners: int = 6
    outlier_factor: float = 3.0
    outlier_floor_px: float = 0.5
    max_rounds: int = 3

    def __post_init__(self) -> None:
        if self.distortion not in DISTORTION_MODELS:
            raise CalibrationError(f"distortion model {self.distortion!r}: must be one of {', '.join(DISTORTION_MODELS)}")
        if self.min_views < 1:
            raise CalibrationError(f"min_views = {self.min_views}: must be >= 1")


@dataclass(frozen=True)
class ViewResult:
    """One view after calibration: RMS [px], board pose, tilt of the board normal [deg]."""

    name: str
    n_points: int
    rms_px: float
    rvec: tuple[float, float, float]
    tvec: tuple[float, float, float]
    tilt_x_deg: float  # board normal rotated about the camera x axis (up/down)
    tilt_y_deg: float  # ... about the camera y axis (left/right)


@dataclass(frozen=True)
class Coverage:
    """Image fraction covered (``grid`` cells holding a corner) and tilt ranges [deg]."""

    image_fraction: float
    grid: tuple[int, int]
    empty_regions: tuple[str, ...]
    tilt_x_range_deg: tuple[float, float]
    tilt_y_range_deg: tuple[float, float]

    def advice(self, min_fraction: float = 0.6, min_tilt_span_deg: float = 40.0) -> list[str]:
        """What to do to improve the views (empty list: coverage is good)."""
        out = []
        if self.image_fraction < min_fraction:
            out.append(f"image coverage {self.image_fraction:.0%} < {min_fraction:.0%}: show the board in the "
                       + ", ".join(self.empty_regions) + " of the image")
        for axis, (lo, hi), what in (("x", self.tilt_x_range_deg, "up/down"), ("y", self.tilt_y_range_deg, "left/right")):
            if hi - lo < min_tilt_span_deg:
                out.append(f"tilt about camera {axis} spans {hi - lo:.0f} deg < {min_tilt_span_deg:.0f}: "
                           f"tilt the board more {what} (aim for +-{min_tilt_span_deg / 2 + 5:.0f} deg)")
        return out

    def summary(self) -> str:
        return (f"coverage: {self.image_fraction:.0%} of the image ({self.grid[0]}x{self.grid[1]} cells), "
                f"tilt about x {self.tilt_x_range_deg[0]:+.0f}..{self.tilt_x_range_deg[1]:+.0f} deg, "
                f"about y {self.tilt_y_range_deg[0]:+.0f}..{self.tilt_y_range_deg[1]:+.0f} deg")


@dataclass(frozen=True)
class Calibration:
    """The result: ``K`` (3x3), ``dist`` (0 or 5 coefficients), RMS [px] over the kept views."""

    K: np.ndarray
    dist: np.ndarray
    image_size: tuple[int, int]  # (width, height)
    rms_px: float
    views: list[ViewResult]
    dropped: list[ViewResult]
    coverage: Coverage
    std_px: dict[str, float] = field(default_factory=dict)  # 1-sigma of fx, fy, cx, cy

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])


def _tilt(rvec: np.ndarray) -> tuple[float, float]:
    n = cv2.Rodrigues(np.asarray(rvec, float).reshape(3))[0][:, 2]
    if n[2] < 0:
        n = -n
    return math.degrees(math.atan2(n[1], n[2])), math.degrees(math.atan2(n[0], n[2]))


_REGIONS = (("top-left", "top", "top-right"), ("left", "centre", "right"), ("bottom-left", "bottom", "bottom-right"))


def coverage(image_points: list[np.ndarray], image_size: tuple[int, int], tilts: list[tuple[float, float]],
             grid: tuple[int, int] = (8, 6)) -> Coverage:
    """Fraction of ``grid`` cells of the image holding at least one corner; tilt ranges."""
    w, h = image_size
    gx, gy = grid
    hit = np.zeros((gy, gx), bool)
    region_hit = np.zeros((3, 3), bool)
    for pts in image_points:
        p = np.asarray(pts, float).reshape(-1, 2)
        ok = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
        p = p[ok]
        hit[(p[:, 1] * gy / h).astype(int), (p[:, 0] * gx / w).astype(int)] = True
        region_hit[(p[:, 1] * 3 / h).astype(int), (p[:, 0] * 3 / w).astype(int)] = True
    empty = tuple(_REGIONS[r][c] for r in range(3) for c in range(3) if not region_hit[r, c])
    tx = [t[0] for t in tilts] or [0.0]
    ty = [t[1] for t in tilts] or [0.0]
    return Coverage(float(hit.mean()), grid, empty, (min(tx), max(tx)), (min(ty), max(ty)))


def view_rms(view: View, K: np.ndarray, dist: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Reprojection RMS [px] of one view with given intrinsics (board pose by solvePnP)."""
    ok, rvec, tvec = cv2.solvePnP(view.object_points, view.image_points, K, dist)
    if not ok:
        raise CalibrationError(f"{view.name}: solvePnP failed")
    proj, _ = cv2.projectPoints(view.object_points, rvec, tvec, K, dist)
    err = proj.reshape(-1, 2) - view.image_points.reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1)))), rvec.reshape(3), tvec.reshape(3)


def _calibrate_once(views: list[View], size: tuple[int, int], opt: CalibrationOptions):
    obj = [v.object_points.reshape(-1, 1, 3) for v in views]
    img = [v.image_points.reshape(-1, 1, 2) for v in views]
    flags = _DIST_FLAGS[opt.distortion]
    K0 = cv2.initCameraMatrix2D(obj, img, size)
    if opt.principal_point is not None:
        K0[0, 2], K0[1, 2] = opt.principal_point
        flags |= cv2.CALIB_FIX_PRINCIPAL_POINT
    if opt.fix_aspect:
        f = 0.5 * (K0[0, 0] + K0[1, 1])
        K0[0, 0] = K0[1, 1] = f
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
    flags |= cv2.CALIB_USE_INTRINSIC_GUESS
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    rms, K, dist, rvecs, tvecs, std_in, _std_ex, per_view = cv2.calibrateCameraExtended(
        obj, img, size, K0, np.zeros(5), flags=flags, criteria=crit)
    return float(rms), K, dist.reshape(-1), rvecs, tvecs, std_in.reshape(-1), per_view.reshape(-1)


def calibrate(views: list[View], image_size: tuple[int, int], opt: CalibrationOptions = CalibrationOptions()
              ) -> Calibration:
    """Calibrate, drop outlier views (named in ``dropped``), re-calibrate; see the module docstring."""
    views = [v for v in views if len(v.object_points) >= max(4, opt.min_corners)]
    if len(views) < opt.min_views:
        raise CalibrationError(f"{len(views)} view(s) with the board: need at least {opt.min_views} "
                               "(more views, or --min-views)")
    kept = list(views)
    dropped: list[ViewResult] = []
    for _round in range(opt.max_rounds + 1):
        rms, K, dist, rvecs, tvecs, std_in, per_view = _calibrate_once(kept, image_size, opt)
        results = [ViewResult(v.name, len(v.object_points), float(e), tuple(map(float, np.ravel(r))),
                              tuple(map(float, np.ravel(t))), *_tilt(r))
                   for v, e, r, t in zip(kept, per_view, rvecs, tvecs)]
        med = float(np.median(per_view))
        limit = max(opt.outlier_floor_px, opt.outlier_factor * med)
        bad = [i for i, e in enumerate(per_view) if e > limit]
        if not bad or _round == opt.max_rounds or len(kept) - len(bad) < opt.min_views:
            if bad and len(kept) - len(bad) < opt.min_views:
                names = ", ".join(results[i].name for i in bad)
                raise CalibrationError(f"outlier view(s) {names} (RMS > {limit:.2f} px) leave fewer than "
                                       f"{opt.min_views} views: take more views")
            break
        dropped += [results[i] for i in bad]
        kept = [v for i, v in enumerate(kept) if i not in bad]
    model = opt.distortion
    d = np.zeros(0) if model == "none" else dist[:5]
    cov = coverage([v.image_points for v in kept], image_size, [(r.tilt_x_deg, r.tilt_y_deg) for r in results])
    std = {k: float(s) for k, s in zip(("fx", "fy", "cx", "cy"), std_in[:4])}
    return Calibration(K, d, image_size, rms, results, dropped, cov, std)
