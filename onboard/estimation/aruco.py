"""ArUco marker detection and pose (thesis 4.2.1; issue 4, item 1).

:class:`MarkerDetector` finds the configured marker (dictionary, id, size)
with ``cv2.aruco.ArucoDetector``, estimates ``ᶜT_M`` with ``solvePnP``
(IPPE_SQUARE; both planar solutions kept, chosen by the predicted pose when
there is one: :mod:`onboard.estimation.ippe`) and chains it with the fixed
transforms of Table D.1 into ``ᵖT_bᵢ`` (4.2).  Each detection carries its
capture stamp and quality figures: RMS reprojection error, marker area in the
image and the IPPE ambiguity ratio.

Recall: the full-frame pass uses OpenCV's own adaptive-threshold windows
(3, 13, 23 px), so every marker OpenCV's default detector finds is found.
Speed: with a predicted pose the marker is searched first in a crop around
its predicted image position (two windows, then three in a wider crop);
without one, a two-window full-frame pass (5, 15 px) runs first; the
OpenCV-window full-frame pass runs only when the marker was not found.
Corners are refined by :func:`refine_corners_align` (inverse-compositional
alignment of the known marker image, ECC's criterion at a fraction of
``findTransformECC``'s cost; batched over markers in
:meth:`MarkerDetector.detect_all`).

Bad input (no image, empty, wrong dtype/size/channels, non-finite stamp) and
unusable detections (no marker, other ids only, bad reprojection) return
``None`` and are counted by reason in :attr:`MarkerDetector.drops`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Collection
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from onboard.estimation.camera import Frame
from onboard.estimation.config import CameraConfig, MarkerConfig
from onboard.estimation.ippe import choose_ippe
from onboard.estimation.transforms import cam_T_marker, platform_T_body, pose_to_vec

Array = NDArray[np.float64]

__all__ = [
    "FAST_WINDOWS",
    "OPENCV_WINDOWS",
    "REFINE_METHODS",
    "MarkerDetection",
    "MarkerDetector",
    "MarkerPose",
    "detector_parameters",
    "refine_corners_align",
    "refine_corners_align_many",
    "refine_corners_ecc",
    "refine_corners_edges",
    "square_object_points",
]


#: Corner refinement methods of :class:`MarkerDetector` ("align" and "ecc" about equally accurate, then
#: "edges", then "none"); "align" is the default: about 3x faster than "ecc".
REFINE_METHODS = ("align", "ecc", "edges", "none")

#: Adaptive-threshold windows (min, max, step) [px]: OpenCV's defaults, and the two-window fast pass.
OPENCV_WINDOWS = (3, 23, 10)
FAST_WINDOWS = (5, 15, 10)


def square_object_points(size_m: float) -> NDArray[np.float32]:
    """Corners TL, TR, BR, BL of a square marker in its frame (IPPE_SQUARE order)."""
    s = size_m / 2.0
    return np.array([[-s, s, 0.0], [s, s, 0.0], [s, -s, 0.0], [-s, -s, 0.0]], np.float32)


def detector_parameters(subpixel: bool = True, fast: bool = False) -> cv2.aruco.DetectorParameters:
    """Detector parameters used on board.

    ``subpixel``: cornerSubPix refinement of the detector's corners (the
    starting point of the edge refinement; the template alignments do not
    need it).  ``fast``: two adaptive-threshold windows (5 and 15 px) instead
    of OpenCV's three (3, 13, 23): about 1.5x faster, but it misses some small
    markers OpenCV finds (a 21x16 px one on a real photo), so
    :class:`MarkerDetector` uses it only as a first pass followed by the
    OpenCV windows when the marker was not found.  (The ArUco3 downscaled
    search is faster still but lost a third of the detections on our
    blurred/noisy sequences.)
    """
    p = cv2.aruco.DetectorParameters()
    if subpixel:
        p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        p.cornerRefinementWinSize = 4
        p.relativeCornerRefinmentWinSize = 0.6
        p.cornerRefinementMinAccuracy = 0.01
        p.cornerRefinementMaxIterations = 30
    w = FAST_WINDOWS if fast else OPENCV_WINDOWS
    p.adaptiveThreshWinSizeMin, p.adaptiveThreshWinSizeMax, p.adaptiveThreshWinSizeStep = w
    return p


@dataclass(frozen=True, slots=True)
class MarkerPose:
    """One marker seen in an image: id, corners (4,2) px, ``ᶜT_M``, quality."""

    marker_id: int
    corners_px: NDArray[np.float32]
    T_cam_marker: Array
    reproj_err_px: float
    area_px: float
    ambiguity: float  #: reprojection error of the best / the other IPPE solution (0 good .. 1 ambiguous)
    T_cam_marker_alt: Array | None = None  #: the other IPPE solution (planar pose ambiguity), if any
    reproj_err_alt_px: float = math.inf  #: RMS reprojection error of ``T_cam_marker_alt``

    def swapped(self) -> MarkerPose:
        """The same marker with the IPPE alternative as the pose (``self`` if there is none)."""
        if self.T_cam_marker_alt is None:
            return self
        amb = self.reproj_err_alt_px / self.reproj_err_px if self.reproj_err_px > 0 else 0.0
        return MarkerPose(self.marker_id, self.corners_px, self.T_cam_marker_alt, self.reproj_err_alt_px,
                          self.area_px, amb, self.T_cam_marker, self.reproj_err_px)  # fmt: skip

    def choose(self, R_pred: Array | None, **kw: float) -> MarkerPose:
        """This pose or its IPPE alternative, as :func:`~onboard.estimation.ippe.choose_ippe` picks with ``R_pred``."""
        if self.T_cam_marker_alt is None:
            return self
        c = choose_ippe([self.T_cam_marker[:3, :3], self.T_cam_marker_alt[:3, :3]],
                        [self.reproj_err_px, self.reproj_err_alt_px], R_pred, **kw)  # fmt: skip
        return self.swapped() if c.index == 1 else self

    def closest_to(self, R_prior: Array) -> MarkerPose:
        """This pose or its IPPE alternative, whichever rotation is closer to ``R_prior`` (no tie-break)."""
        return self.choose(R_prior, tie_rad=0.0, trust_rad=math.pi)


@dataclass(frozen=True, slots=True)
class MarkerDetection:
    """The configured marker in one frame, chained to ``ᵖT_bᵢ`` (4.2)."""

    stamp_s: float
    seq: int
    pose: MarkerPose
    T_platform_body: Array
    z: Array  #: measurement ``[ᵖpᵢ, ᵖqᵢ]`` (7,) of the EKF (4.14), w >= 0

    @property
    def T_cam_marker(self) -> Array:
        return self.pose.T_cam_marker


def refine_corners_edges(
    gray: np.ndarray,
    corners: NDArray[np.float32],
    K: Array | None = None,
    dist: Array | None = None,
    n_pts: int = 16,
    trim: float = 0.12,
) -> NDArray[np.float32] | None:
    """Sub-pixel corners (4,2) as intersections of the four outer edges of the marker.

    Along each side, ``n_pts`` intensity profiles normal to the side are sampled
    (bilinear) and the edge is placed where the profile crosses the mid level
    between the dark border and the white margin; a total-least-squares line is
    fitted per side and adjacent lines are intersected.  About 3x more accurate
    than ``cornerSubPix`` on synthetic and real images (0.04 px RMS vs 0.13 px).
    If ``dist`` is given, edge points are undistorted first and the returned
    corners are *ideal pinhole* pixel coordinates (use with zero distortion).
    Returns ``None`` if the edges cannot be located.
    """
    c = corners.reshape(4, 2).astype(np.float64)
    a = c
    d = np.roll(c, -1, axis=0) - a
    L = np.sqrt((d * d).sum(1))
    if np.any(L < 4.0):
        return None
    t = d / L[:, None]
    nrm = np.stack([t[:, 1], -t[:, 0]], 1)
    out_dir = (a + 0.5 * d) - c.mean(0)
    nrm *= np.sign((out_dir * nrm).sum(1))[:, None]  # outward normals
    half = float(np.clip(0.45 * L.min() / 8.0, 0.75, 2.5))  # stay within the black border module
    step = half / 5.0
    u = np.arange(-5, 6) * step
    s = np.linspace(trim, 1.0 - trim, n_pts)
    base = a[:, None, :] + s[None, :, None] * d[:, None, :]
    pts = (base[:, :, None, :] + u[None, None, :, None] * nrm[:, None, None, :]).astype(np.float32).reshape(1, -1, 2)
    prof = cv2.remap(gray, pts[..., 0], pts[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    prof = prof.reshape(4, n_pts, u.size).astype(np.float32)
    lo = 0.5 * (prof[..., 0] + prof[..., 1])
    hi = 0.5 * (prof[..., -1] + prof[..., -2])
    lev = 0.5 * (lo + hi)
    k = np.clip(np.argmax(prof >= lev[..., None], axis=2), 1, u.size - 1)
    p1 = np.take_along_axis(prof, k[..., None], 2)[..., 0]
    p0 = np.take_along_axis(prof, (k - 1)[..., None], 2)[..., 0]
    dp = p1 - p0
    frac = np.clip((lev - p0) / np.where(dp > 1e-6, dp, 1.0), 0.0, 1.0)
    upos = u[0] + (k - 1 + frac) * step
    contrast = hi - lo
    ok = contrast > np.maximum(0.3 * contrast.max(axis=1, keepdims=True), 8.0)
    ep = base + upos[..., None] * nrm[:, None, :]
    if dist is not None and dist.size and K is not None:
        ep = cv2.undistortPoints(ep.reshape(-1, 1, 2), K, dist, P=K).reshape(4, n_pts, 2)
    lines = np.empty((4, 3))
    for i in range(4):
        P = ep[i][ok[i]]
        if P.shape[0] < 4:
            return None
        m = P.mean(0)
        Q = P - m
        th = 0.5 * np.arctan2(2.0 * (Q[:, 0] @ Q[:, 1]), Q[:, 0] @ Q[:, 0] - Q[:, 1] @ Q[:, 1])
        nx, ny = -np.sin(th), np.cos(th)
        lines[i] = (nx, ny, -(nx * m[0] + ny * m[1]))
    x = np.cross(np.roll(lines, 1, axis=0), lines)  # corner i = side (i-1) ∩ side i
    if np.any(np.abs(x[:, 2]) < 1e-12):
        return None
    res = x[:, :2] / x[:, 2:3]
    if dist is not None and dist.size and K is not None:
        c = cv2.undistortPoints(c.reshape(-1, 1, 2), K, dist, P=K).reshape(4, 2)
    if np.max(np.abs(res - c)) > 3.0:  # refinement jumped: keep the detector's corners
        return None
    return res.astype(np.float32)


@lru_cache(maxsize=32)
def _ecc_template(dictionary: str, marker_id: int, ppb: int, margin_bits: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Area-sampled float template of a marker (+ white margin) and its corner coordinates."""
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    bits = d.markerSize + 2
    hi = 32
    m = cv2.aruco.generateImageMarker(d, int(marker_id), bits * hi, borderBits=1)
    m = cv2.copyMakeBorder(m, margin_bits * hi, margin_bits * hi, margin_bits * hi, margin_bits * hi,
                           cv2.BORDER_CONSTANT, value=255)  # fmt: skip
    n = (bits + 2 * margin_bits) * ppb
    tpl = cv2.resize(m.astype(np.float32), (n, n), interpolation=cv2.INTER_AREA)
    a, b = margin_bits * ppb - 0.5, (margin_bits + bits) * ppb - 0.5  # pixel-centre convention
    return tpl, np.array([[a, a], [b, a], [b, b], [a, b]], np.float32)


def refine_corners_ecc(
    gray: np.ndarray, corners: NDArray[np.float32], dictionary: str, marker_id: int, iterations: int = 20
) -> NDArray[np.float32] | None:
    """Corners (4,2) from a homography aligning the known marker image to ``gray`` (ECC, all pixels).

    ``cv2.findTransformECC`` (MOTION_HOMOGRAPHY) maximises the correlation of
    the marker template with the image around the detected quad; about
    0.02 px RMS corner error on synthetic images (the detector's own
    ``cornerSubPix`` is about 0.15–0.25 px).  Returns ``None`` if ECC fails,
    correlates poorly (< 0.8) or moves a corner by more than 2 px.
    """
    c = corners.reshape(4, 2).astype(np.float32)
    bits = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)).markerSize + 2
    side = float(np.sqrt(_quad_area(c)))
    ppb = int(np.clip(round(side / bits), 3, 6))
    tpl, tc = _ecc_template(dictionary, int(marker_id), ppb)
    h, w = gray.shape
    pad = 2.0 * side / bits + 4.0
    x0, y0 = (max(int(np.floor(v - pad)), 0) for v in c.min(0))
    x1, y1 = (int(np.ceil(v + pad)) for v in c.max(0))
    x1, y1 = min(x1, w), min(y1, h)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    H = cv2.getPerspectiveTransform(tc, c - np.float32([x0, y0]))
    H = (H / H[2, 2]).astype(np.float32)
    try:
        cc, W = cv2.findTransformECC(
            tpl, gray[y0:y1, x0:x1].astype(np.float32), H, cv2.MOTION_HOMOGRAPHY,
            (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, iterations, 1e-4), None, 1,
        )  # fmt: skip
    except cv2.error:
        return None
    if not np.isfinite(cc) or cc < 0.8 or not np.all(np.isfinite(W)):
        return None
    out = cv2.perspectiveTransform(tc.reshape(-1, 1, 2).astype(np.float64), W.astype(np.float64)).reshape(4, 2)
    out += (x0, y0)
    if np.max(np.abs(out - c)) > 2.0:
        return None
    return out.astype(np.float32)


@lru_cache(maxsize=64)
def _align_template(dictionary: str, marker_id: int, ppb: int) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], Array]:
    """Corners, zero-mean unit-norm template (inner pixels), the (8, N) Gauss-Newton step matrix and
    the (8, 8) motion of the corners per parameter (template pixels).

    Inverse compositional (Baker & Matthews): the steepest-descent images of
    the template under a homography, ``∇T · ∂W/∂p`` at ``p = 0``, and
    ``(SDᵀSD)⁻¹ SDᵀ`` are computed once per marker id and scale.
    """
    tpl, tc = _ecc_template(dictionary, marker_id, ppb)
    n = tpl.shape[0]
    gx = cv2.Sobel(tpl, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)[1:-1, 1:-1].ravel().astype(np.float64)
    gy = cv2.Sobel(tpl, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)[1:-1, 1:-1].ravel().astype(np.float64)
    ys, xs = np.mgrid[1 : n - 1, 1 : n - 1].astype(np.float64)
    x, y = xs.ravel(), ys.ravel()
    t = tpl[1:-1, 1:-1].ravel().astype(np.float64)
    t -= t.mean()
    norm = float(np.sqrt(t @ t))
    gx, gy = gx / norm, gy / norm
    r = gx * x + gy * y
    sd = np.stack([gx * x, gy * x, gx * y, gy * y, gx, gy, -r * x, -r * y], 1)
    cx, cy = tc[:, 0].astype(np.float64), tc[:, 1].astype(np.float64)
    z, o = np.zeros(4), np.ones(4)
    jc = np.concatenate([np.stack([cx, z, cy, z, o, z, -cx * cx, -cx * cy], 1),
                         np.stack([z, cx, z, cy, z, o, -cx * cy, -cy * cy], 1)])  # fmt: skip
    return tc, (t / norm).astype(np.float32), np.linalg.solve(sd.T @ sd, sd.T).astype(np.float32), jc


def refine_corners_align(
    gray: np.ndarray, corners: NDArray[np.float32], dictionary: str, marker_id: int, iterations: int = 8
) -> NDArray[np.float32] | None:
    """Corners (4,2) from a homography aligning the known marker image to ``gray``.

    The same criterion as :func:`refine_corners_ecc` (zero-mean normalised
    correlation of the marker template with the image, all pixels), solved by
    inverse-compositional Gauss-Newton with the template's Jacobian computed
    once per id and scale: about 0.15 ms per marker instead of 0.45 ms for
    ``findTransformECC``, with the same accuracy on the real photos (board
    fit 1.5–1.9 mm RMS for both).  Stops when an update moves the corners by
    less than 0.02 px.  Returns ``None`` if the patch is flat, correlates
    poorly (< 0.8) or a corner moves by more than 2 px.
    """
    c = corners.reshape(4, 2).astype(np.float32)
    bits = _marker_bits(dictionary)
    side = math.sqrt(_quad_area(c))
    ppb = min(max(round(side / bits), 3), 6)
    tc, t, step, jc = _align_template(dictionary, int(marker_id), ppb)
    px_per_tpl = side / (bits * ppb)
    m = (bits + 2) * ppb - 2  # inner template pixels (the Sobel border dropped)
    h, w_img = gray.shape[:2]
    pad = 2.0 * side / bits + 4.0
    (cx0, cy0), (cx1, cy1) = c.min(0).tolist(), c.max(0).tolist()
    x0, y0 = max(int(cx0 - pad), 0), max(int(cy0 - pad), 0)
    x1, y1 = min(int(cx1 + pad) + 1, w_img), min(int(cy1 + pad) + 1, h)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    crop = gray[y0:y1, x0:x1].astype(np.float32)  # float: no rounding of the interpolated patch
    off = np.array([x0, y0], np.float32)
    H = cv2.getPerspectiveTransform(tc, c - off).astype(np.float64)  # template -> crop
    w = t
    for _ in range(iterations):
        w = cv2.warpPerspective(crop, H @ _SHIFT1, (m, m), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                borderMode=cv2.BORDER_REPLICATE).ravel()  # fmt: skip
        w -= w.sum() / w.size
        nw = math.sqrt(float(w @ w))
        if nw < 1e-6:
            return None
        w /= nw
        dp = step @ (w - t)
        D = np.array([[dp[0], dp[2], dp[4]], [dp[1], dp[3], dp[5]], [dp[6], dp[7], 0.0]])
        H = H @ (_EYE3 - D + D @ D)  # W(p) ∘ W(Δp)⁻¹, inverse to second order
        if float(np.abs(jc @ dp).max()) * px_per_tpl < 0.02:  # corners moved < 0.02 px
            break
    prev = _apply_h(H, tc) + off
    if not np.all(np.isfinite(prev)) or float(w @ t) < 0.8 or np.abs(prev - c).max() > 2.0:
        return None
    return prev.astype(np.float32)


def refine_corners_align_many(
    gray: np.ndarray, corners: list[NDArray[np.float32]], dictionary: str, marker_ids: list[int], iterations: int = 5
) -> list[NDArray[np.float32] | None]:
    """:func:`refine_corners_align` of many markers at once (vectorised over markers of the same scale).

    One ``cv2.remap`` per iteration samples every marker's patch; the
    Gauss-Newton steps are batched.  Iterates until every marker's update
    moves its corners by less than 0.02 px (a marker that converged earlier
    keeps refining, by less than that), at most ``iterations`` times (the
    one-marker function needs 3.7 on average on the board photos).  Same
    corners as the one-marker function to about 0.01 px.
    """
    out: list[NDArray[np.float32] | None] = [None] * len(corners)
    bits = _marker_bits(dictionary)
    groups: dict[int, list[int]] = {}
    cs = [c.reshape(4, 2).astype(np.float32) for c in corners]
    sides = [math.sqrt(_quad_area(c)) for c in cs]
    for k, side in enumerate(sides):
        groups.setdefault(min(max(round(side / bits), 3), 6), []).append(k)
    for ppb, idx in groups.items():
        tpl = [_align_template(dictionary, int(marker_ids[k]), ppb) for k in idx]
        tc, jc = tpl[0][0], tpl[0][3]
        t = np.stack([x[1] for x in tpl])  # (K, N)
        step = np.stack([x[2] for x in tpl])  # (K, 8, N)
        grid = _template_grid(bits, ppb)  # (3, N) homogeneous template pixels
        H = np.stack([cv2.getPerspectiveTransform(tc, cs[k]) for k in idx]).astype(np.float64)  # (K, 3, 3)
        px_per_tpl = np.array([sides[k] for k in idx]) / (bits * ppb)
        w = t
        K = len(idx)
        for _ in range(iterations):
            P = (H.reshape(3 * K, 3).astype(np.float32) @ grid).reshape(K, 3, -1)  # one GEMM for all markers
            iz = 1.0 / P[:, 2]
            w = cv2.remap(gray, P[:, 0] * iz, P[:, 1] * iz, cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE).astype(np.float32)  # fmt: skip
            w -= w.mean(1, keepdims=True)
            nw = np.sqrt(np.einsum("kn,kn->k", w, w))
            w /= np.maximum(nw, 1e-6)[:, None]
            dp = np.matmul(step, (w - t)[:, :, None])[:, :, 0].astype(np.float64)  # (K, 8)
            D = np.zeros((K, 3, 3))
            D[:, 0, 0], D[:, 1, 0], D[:, 0, 1], D[:, 1, 1], D[:, 0, 2], D[:, 1, 2], D[:, 2, 0], D[:, 2, 1] = dp.T
            H = H @ (_EYE3 - D + D @ D)  # W(p) ∘ W(Δp)⁻¹, inverse to second order
            if float((np.abs(dp @ jc.T).max(1) * px_per_tpl).max()) < 0.02:
                break
        q = np.concatenate([tc.astype(np.float64), np.ones((4, 1))], 1) @ H.transpose(0, 2, 1)  # (K, 4, 3)
        res = q[..., :2] / q[..., 2:3]
        rho = np.einsum("kn,kn->k", w, t)
        for j, k in enumerate(idx):
            r = res[j]
            if nw[j] > 1e-6 and rho[j] >= 0.8 and np.all(np.isfinite(r)) and np.abs(r - cs[k]).max() <= 2.0:
                out[k] = r.astype(np.float32)
    return out


@lru_cache(maxsize=16)
def _template_grid(bits: int, ppb: int) -> NDArray[np.float32]:
    """Homogeneous coordinates (3, N) of the inner template pixels (the Sobel border dropped)."""
    n = (bits + 2) * ppb
    ys, xs = np.mgrid[1 : n - 1, 1 : n - 1].astype(np.float64)
    return np.stack([xs.ravel(), ys.ravel(), np.ones(xs.size)]).astype(np.float32)


_EYE3 = np.eye(3)
_SHIFT1 = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])  # warped pixel (u, v) -> template pixel (u+1, v+1)


def _apply_h(H: Array, pts: NDArray[np.float32]) -> Array:
    """``pts`` (4,2) mapped by the homography ``H``."""
    q = pts.astype(np.float64) @ H[:, :2].T + H[:, 2]
    return q[:, :2] / q[:, 2:3]


@lru_cache(maxsize=16)
def _marker_bits(dictionary: str) -> int:
    """Marker side in bits, black border included."""
    return int(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)).markerSize) + 2


def _pose_matrix(rvec: np.ndarray, tvec: np.ndarray) -> Array | None:
    """4x4 ``ᶜT_M`` of a PnP solution, or ``None`` if not finite or not in front of the camera."""
    T = np.empty((4, 4))
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    T[3] = (0.0, 0.0, 0.0, 1.0)
    if not (T[2, 3] > 0 and math.isfinite(float(T.sum()))):
        return None
    return T


def _quad_area(c: NDArray[np.float32]) -> float:
    """Area [px²] of a quadrilateral (4,2) (shoelace)."""
    x0, y0, x1, y1, x2, y2, x3, y3 = c.reshape(8).tolist()
    return 0.5 * abs((x0 * y1 - x1 * y0) + (x1 * y2 - x2 * y1) + (x2 * y3 - x3 * y2) + (x3 * y0 - x0 * y3))


class MarkerDetector:
    """Detect the configured marker and compute ``ᵖT_bᵢ``; stateless apart from counters.

    ``params`` replaces the full-frame detector's parameters (default: OpenCV's
    windows, :func:`detector_parameters`); ``fast_first`` runs the two-window
    pass first when there is no predicted pose (``False``: OpenCV's windows
    only).  ``roi_margin`` sizes the crop around the predicted marker: the
    predicted corners' bounding box grown by this fraction of the marker's
    side (at least ``roi_min_margin_px``).
    """

    def __init__(
        self,
        camera: CameraConfig,
        marker: MarkerConfig,
        params: cv2.aruco.DetectorParameters | None = None,
        max_reproj_px: float = 3.0,
        min_area_px: float = 64.0,
        refine: str = "align",
        ambiguity_limit: float = 0.0,
        fast_first: bool = True,
        roi_margin: float = 0.75,
        roi_min_margin_px: float = 24.0,
    ) -> None:
        if refine not in REFINE_METHODS:
            raise ValueError(f"refine = {refine!r}: must be one of {', '.join(REFINE_METHODS)}")
        self.camera = camera
        self.marker = marker
        self._dict = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, marker.dictionary))
        subpixel = refine in ("edges", "none")  # the template alignments start from the raw corners
        self._det = cv2.aruco.ArucoDetector(self._dict, params or detector_parameters(subpixel))
        self._det_fast = cv2.aruco.ArucoDetector(self._dict, detector_parameters(subpixel, fast=True)) if fast_first else None
        self._obj = square_object_points(marker.size_m)
        self._K = camera.K
        self._dist = camera.dist if camera.dist.size else np.zeros(0)
        self._no_dist = np.zeros(0)
        self.refine = refine
        self._body_T_cam = camera.body_T_camera.matrix()
        self._platform_T_marker = marker.platform_T_marker.matrix()
        self.max_reproj_px = max_reproj_px
        self.min_area_px = min_area_px
        self.roi_margin = roi_margin
        self.roi_min_margin_px = roi_min_margin_px
        self.drops: Counter[str] = Counter()
        self.passes: Counter[str] = Counter()  #: detector passes run: "roi_fast", "roi", "fast", "full"
        self.refine_fallbacks = 0
        self.prior_choices = 0
        self.ambiguity_limit = ambiguity_limit
        self.frames = 0
        self.detections = 0

    # -- input checks -----------------------------------------------------------------
    def _gray(self, image: object) -> np.ndarray | None:
        if not isinstance(image, np.ndarray):
            self.drops["not_an_image"] += 1
            return None
        if image.size == 0:
            self.drops["empty_frame"] += 1
            return None
        if image.dtype != np.uint8:
            self.drops["bad_dtype"] += 1
            return None
        if image.shape[:2] != self.camera.shape:
            self.drops["wrong_size"] += 1
            return None
        if image.ndim == 2:
            return image
        if image.ndim == 3 and image.shape[2] == 3:
            return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if image.ndim == 3 and image.shape[2] == 4:
            return cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY)
        if image.ndim == 3 and image.shape[2] == 1:
            return image[:, :, 0]
        self.drops["bad_channels"] += 1
        return None

    # -- pose ------------------------------------------------------------------------
    def pose_of(
        self,
        corners: NDArray[np.float32],
        marker_id: int,
        size_m: float | None = None,
        gray: np.ndarray | None = None,
        aligned: NDArray[np.float32] | None = None,
        aligned_ideal: bool = False,
    ) -> MarkerPose | None:
        """``ᶜT_M`` of one marker from its 4 corners (IPPE_SQUARE, both solutions, the better first).

        With ``gray``, the corners are first refined (``refine``: ``align`` →
        :func:`refine_corners_align` or ``ecc`` → :func:`refine_corners_ecc`,
        falling back to ``edges`` → :func:`refine_corners_edges`, falling back
        to the detector's corners) and undistorted, so PnP runs on ideal
        pinhole points; ``none`` uses the detector's corners with the
        camera's distortion.  ``aligned``: corners already refined by the
        template alignment, e.g. by :func:`refine_corners_align_many`
        (distorted pixels; ``aligned_ideal``: already undistorted).
        """
        obj = self._obj if size_m is None else square_object_points(size_m)
        c = corners.reshape(4, 2)
        dist = self._dist
        if gray is not None and self.refine != "none":
            rc = None
            if self.refine in ("align", "ecc"):
                fn = refine_corners_align if self.refine == "align" else refine_corners_ecc
                rc = aligned if aligned is not None else fn(gray, c, self.marker.dictionary, marker_id)
                if rc is not None and self._dist.size and not aligned_ideal:
                    rc = cv2.undistortPoints(rc.reshape(-1, 1, 2).astype(np.float64), self._K, self._dist, P=self._K)
                    rc = rc.reshape(4, 2).astype(np.float32)
                if rc is None:
                    self.refine_fallbacks += 1
            if rc is None:
                rc = refine_corners_edges(gray, c, self._K, self._dist)
            if rc is not None:
                c, dist = rc, self._no_dist
            else:
                self.refine_fallbacks += 1
        img = np.ascontiguousarray(c.reshape(4, 1, 2), np.float32)
        try:
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, img, self._K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        except cv2.error:
            return None
        if n < 1:
            return None
        e = np.asarray(errs, float).ravel()
        k = int(np.argmin(e))
        amb = float(e[k] / e[1 - k]) if n > 1 and e[1 - k] > 0 else 0.0
        T = _pose_matrix(rvecs[k], tvecs[k])
        if T is None:
            return None
        T_alt, e_alt = None, math.inf
        if n > 1:
            T_alt = _pose_matrix(rvecs[1 - k], tvecs[1 - k])
            e_alt = float(e[1 - k]) if T_alt is not None else math.inf
        c4 = corners.reshape(4, 2)
        return MarkerPose(int(marker_id), c4, T, float(e[k]), _quad_area(c4), amb, T_alt, e_alt)

    # -- detection passes ------------------------------------------------------------
    def _find(self, det: cv2.aruco.ArucoDetector, gray: np.ndarray, x0: int = 0, y0: int = 0) -> tuple[list, list[int]]:
        """Corners (list of (1,4,2), full-image pixels) and ids found by ``det`` in ``gray``."""
        corners, ids, _ = det.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return [], []
        if x0 or y0:
            off = np.float32([x0, y0])
            corners = [c + off for c in corners]
        return list(corners), [int(i) for i in ids.ravel()]

    def predicted_roi(self, prior_T_platform_body: Array, grow: float = 1.0) -> tuple[int, int, int, int] | None:
        """Crop ``(x0, y0, x1, y1)`` around the marker as seen from the predicted ``ᵖT_bᵢ``, or ``None``.

        The margin around the predicted corners is ``grow`` times
        ``roi_margin`` marker sides (at least ``grow · roi_min_margin_px``).
        ``None`` when the marker is predicted behind the camera, out of the
        image, or so large that a crop would not save time.
        """
        T_cm = cam_T_marker(np.asarray(prior_T_platform_body, float), self._body_T_cam, self._platform_T_marker)
        if not np.all(np.isfinite(T_cm)) or T_cm[2, 3] <= 1e-3:
            return None
        rvec, _ = cv2.Rodrigues(T_cm[:3, :3])
        try:
            pts, _ = cv2.projectPoints(self._obj, rvec, T_cm[:3, 3], self._K, self._dist if self._dist.size else None)
        except cv2.error:
            return None
        pts = pts.reshape(4, 2)
        if not np.all(np.isfinite(pts)) or np.abs(pts).max() > 1e5:
            return None
        side = math.sqrt(max(_quad_area(pts.astype(np.float32)), 1.0))
        m = grow * max(self.roi_margin * side, self.roi_min_margin_px)
        h, w = self.camera.shape
        x0, y0 = (int(max(math.floor(v - m), 0)) for v in pts.min(0))
        x1, y1 = int(min(math.ceil(pts[:, 0].max() + m), w)), int(min(math.ceil(pts[:, 1].max() + m), h))
        if x1 - x0 < 24 or y1 - y0 < 24 or (x1 - x0) * (y1 - y0) > 0.5 * w * h:
            return None
        return x0, y0, x1, y1

    def detect_all(
        self, image: np.ndarray, size_m: float | None = None, expected: Collection[int] | None = None
    ) -> list[MarkerPose]:
        """Poses of every marker of the dictionary in ``image`` (all of the same size).

        Every marker OpenCV's default detector finds is found.  With
        ``expected`` (the ids that should be visible, e.g. a board's), the
        two-window pass runs first and the OpenCV-window pass only if it
        missed one of them; the union is returned.
        """
        if expected is not None and not isinstance(expected, Collection):
            raise TypeError(f"expected = {expected!r}: must be the ids that should be visible (e.g. range(17))")
        gray = self._gray(image)
        if gray is None:
            return []
        found: dict[int, list] = {}
        if expected is not None and self._det_fast is not None:
            self.passes["fast"] += 1
            for c, i in zip(*self._find(self._det_fast, gray)):
                found.setdefault(i, []).append(c)
        if expected is None or self._det_fast is None or not set(expected) <= found.keys():
            self.passes["full"] += 1
            full: dict[int, list] = {}
            for c, i in zip(*self._find(self._det, gray)):
                full.setdefault(i, []).append(c)
            found = {**found, **full}
        items = [(c, i) for i, cs in found.items() for c in cs]
        aligned: list[NDArray[np.float32] | None] = [None] * len(items)
        if self.refine == "align" and items:
            aligned = refine_corners_align_many(gray, [c for c, _ in items], self.marker.dictionary, [i for _, i in items])
            ok = [k for k, a in enumerate(aligned) if a is not None]
            if ok and self._dist.size:  # one undistortPoints call for all markers
                pts = np.concatenate([aligned[k] for k in ok]).reshape(-1, 1, 2).astype(np.float64)
                und = cv2.undistortPoints(pts, self._K, self._dist, P=self._K).reshape(-1, 4, 2).astype(np.float32)
                for j, k in enumerate(ok):
                    aligned[k] = und[j]
        out = []
        for (c, i), a in zip(items, aligned):
            p = self.pose_of(c, i, size_m, gray, a, aligned_ideal=True)
            if p is not None:
                out.append(p)
        return out

    def _locate(self, gray: np.ndarray, prior_T_platform_body: Array | None) -> tuple[list, list[int]]:
        """Corners of the configured marker and all ids seen, from the cheapest pass that finds it.

        Passes, until the marker is found: with a prediction, the two-window
        pass in the crop around the predicted marker, then OpenCV's windows in
        a crop twice as wide (a different crop also changes which contours
        OpenCV sees closed: the white paper around the marker, cut by the
        crop, can hide the marker's own border from it); without a
        prediction, the two-window pass on the full frame; last, OpenCV's
        windows on the full frame (so the marker is found whenever OpenCV's
        default detector finds it).  Each pass run is counted in
        :attr:`passes`.
        """
        passes: list[tuple[str, cv2.aruco.ArucoDetector, int, int, int, int]] = []
        h, w = gray.shape
        roi = self.predicted_roi(prior_T_platform_body) if prior_T_platform_body is not None else None
        if roi is not None:
            if self._det_fast is not None:
                passes.append(("roi_fast", self._det_fast, *roi))
            roi2 = self.predicted_roi(prior_T_platform_body, grow=2.0) if prior_T_platform_body is not None else None
            if roi2 is not None:
                passes.append(("roi", self._det, *roi2))
        elif self._det_fast is not None:
            passes.append(("fast", self._det_fast, 0, 0, w, h))
        passes.append(("full", self._det, 0, 0, w, h))
        seen: list[int] = []
        for name, det, x0, y0, x1, y1 in passes:
            self.passes[name] += 1
            cs, ids = self._find(det, gray[y0:y1, x0:x1] if (x0, y0, x1, y1) != (0, 0, w, h) else gray, x0, y0)
            mine = [c for c, i in zip(cs, ids) if i == self.marker.id]
            seen += ids
            if mine:
                return mine, seen
        return [], seen

    def detect(self, frame: Frame, prior_T_platform_body: Array | None = None) -> MarkerDetection | None:
        """The configured marker in ``frame`` as ``ᵖT_bᵢ``, or ``None`` (reason counted).

        ``prior_T_platform_body`` (the EKF's prediction, or the previous pose)
        is used twice: the marker is first searched in a crop around its
        predicted image position (:meth:`predicted_roi`; the full frame if it
        is not there), and it resolves the planar IPPE ambiguity
        (:func:`~onboard.estimation.ippe.choose_ippe`: the solution whose
        rotation is closer to the prediction, reprojection error as the
        tie-break), when the two solutions' reprojection-error ratio is at
        least ``ambiguity_limit`` (default 0: always).  Choices that overrule
        the reprojection error are counted in ``prior_choices``.
        """
        self.frames += 1
        if not isinstance(frame, Frame):
            self.drops["not_a_frame"] += 1
            return None
        if not math.isfinite(frame.stamp_s):
            self.drops["bad_stamp"] += 1
            return None
        gray = self._gray(frame.image)
        if gray is None:
            return None
        if prior_T_platform_body is not None:
            try:
                prior_T_platform_body = np.asarray(prior_T_platform_body, float)
            except (TypeError, ValueError):
                prior_T_platform_body = np.full(1, np.nan)
            if prior_T_platform_body.shape != (4, 4) or not np.all(np.isfinite(prior_T_platform_body)):
                self.drops["bad_prior"] += 1  # counted; detected without it
                prior_T_platform_body = None
        mine, ids = self._locate(gray, prior_T_platform_body)
        if not mine:
            self.drops["wrong_id" if ids else "no_marker"] += 1
            return None
        if len(mine) > 1:
            self.drops["duplicate_id"] += 1  # counted; the largest one is used
            mine.sort(key=lambda c: -_quad_area(c.reshape(4, 2)))
        c = mine[0]
        if _quad_area(c.reshape(4, 2)) < self.min_area_px:
            self.drops["too_small"] += 1
            return None
        pose = self.pose_of(c, self.marker.id, gray=gray)
        if pose is None:
            self.drops["pose_failed"] += 1
            return None
        if pose.reproj_err_px > self.max_reproj_px:
            self.drops["bad_reprojection"] += 1
            return None
        if prior_T_platform_body is not None and pose.ambiguity >= self.ambiguity_limit:
            if pose.reproj_err_alt_px > self.max_reproj_px:
                pose = MarkerPose(pose.marker_id, pose.corners_px, pose.T_cam_marker, pose.reproj_err_px, pose.area_px,
                                  pose.ambiguity)  # fmt: skip
            R_pred = cam_T_marker(prior_T_platform_body, self._body_T_cam, self._platform_T_marker)[:3, :3]
            chosen = pose.choose(R_pred)
            if chosen is not pose:
                self.prior_choices += 1
                pose = chosen
        T_pb = platform_T_body(pose.T_cam_marker, self._body_T_cam, self._platform_T_marker)  # (4.2)
        self.detections += 1
        return MarkerDetection(frame.stamp_s, frame.seq, pose, T_pb, pose_to_vec(T_pb))
