"""Synthetic camera images of the ArUco marker (issue 4, item 6).

:func:`render_marker` draws the configured marker (``cv2.aruco.generateImageMarker``)
into a gray image of the camera's size, seen from a known pose ``ᶜT_M``
(camera-from-marker, the quantity ArUco estimates, Section 4.2.1), with the
camera's pinhole intrinsics and, optionally, its lens distortion.  The marker
plane is mapped by a homography ``H = K [r1 r2 t] A`` into the bounding box of
its projection only (fast: about 0.3 ms for a marker filling a quarter of a
640x480 image), then optional effects are applied: decoy markers (other ids),
partial occlusion, motion blur, lighting gain/offset and Gaussian sensor noise.

Marker frame (OpenCV ArUco / IPPE_SQUARE convention): origin at the marker
centre, x to the right of the printed marker, y up, z out of the printed
face; the marker is visible when its z axis points towards the camera.

Deterministic: every random choice comes from the ``rng`` argument.  Constant
data (marker textures, distortion maps, a bank of unit Gaussian samples) is
memoised.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from onboard.estimation.config import CameraConfig, MarkerConfig

__all__ = ["Effects", "Decoy", "render_marker", "marker_corners_px", "look_at"]

_NOISE_BANK = 1 << 21


@dataclass(frozen=True)
class Decoy:
    """Another marker (id ``marker_id`` of the same dictionary, same size unless ``size_m``) at ``ᶜT_M``."""

    marker_id: int
    T_cam_marker: np.ndarray
    size_m: float | None = None


@dataclass(frozen=True)
class Effects:
    """Image degradations applied by :func:`render_marker` (defaults: none).

    ``noise_std``: Gaussian sensor noise [gray levels]; ``blur_px``: motion-blur
    length [px] at angle ``blur_angle_deg`` (``None`` → random from rng);
    ``occlusion``: fraction (0..1) of the marker hidden by a dark band entering
    from one side (``occlusion_side`` 0..3 or ``None`` → random); ``gain`` and
    ``offset``: lighting, ``I' = gain·I + offset``; ``decoys``: other markers;
    ``background``/``paper``: gray level of the scene and of the white margin
    around the marker (``margin`` marker sizes on each side).
    """

    noise_std: float = 0.0
    blur_px: float = 0.0
    blur_angle_deg: float | None = None
    occlusion: float = 0.0
    occlusion_side: int | None = None
    gain: float = 1.0
    offset: float = 0.0
    decoys: tuple[Decoy, ...] = ()
    background: int = 90
    paper: int = 235
    ink: int = 20
    margin: float = 0.25


NO_EFFECTS = Effects()


#: Texture resolutions [texels per marker bit] of the mip pyramid.
_MIP_PPB = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32)


@lru_cache(maxsize=64)
def _texture(dictionary: str, marker_id: int, margin: float, paper: int, ink: int, ppb: int = 32) -> tuple[np.ndarray, float]:
    """Marker image with a white margin at ``ppb`` texels per bit; returns (texture, texture_side / marker_side).

    Levels below the master resolution are area-averaged from it, so that
    bilinear sampling at about one texel per pixel approximates the area
    integration of a real sensor (no aliasing of the marker edges).
    """
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    bits = d.markerSize + 2
    master = 32
    side = bits * master
    m = cv2.aruco.generateImageMarker(d, int(marker_id), side, borderBits=1)
    pad_bits = round(margin * bits * 4) / 4.0  # margin in quarter bits
    pad = int(round(pad_bits * master))
    tex = cv2.copyMakeBorder(m, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    tex = np.where(tex > 127, np.float32(paper), np.float32(ink)).astype(np.float32)
    ratio = tex.shape[0] / side
    if ppb != master:
        n = int(round(tex.shape[0] * ppb / master))
        tex = cv2.resize(tex, (n, n), interpolation=cv2.INTER_AREA)
    return np.clip(np.round(tex), 0, 255).astype(np.uint8), ratio


def _mip_level(texels_per_px: float) -> int:
    """Coarsest mip resolution that still has at least one texel per image pixel."""
    for ppb in _MIP_PPB:
        if ppb >= texels_per_px:
            return ppb
    return _MIP_PPB[-1]


@lru_cache(maxsize=1)
def _noise_bank() -> np.ndarray:
    return np.random.default_rng(0x5EED).standard_normal(_NOISE_BANK, dtype=np.float32)


@lru_cache(maxsize=8)
def _distortion_maps(K_key: tuple[float, ...], dist_key: tuple[float, ...], w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """For every pixel of the distorted image, where it comes from in the ideal pinhole image."""
    K = np.array(K_key).reshape(3, 3)
    uv = np.stack(np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)), -1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-7)
    und = cv2.undistortPoints(uv, K, np.array(dist_key), None, K, criteria=crit)
    und = und.reshape(h, w, 2).astype(np.float32)
    return cv2.convertMaps(und[..., 0], und[..., 1], cv2.CV_16SC2)


def marker_corners_px(camera: CameraConfig, size_m: float, T_cam_marker: np.ndarray, distort: bool = True) -> np.ndarray:
    """Image positions (4,2) of the marker corners TL, TR, BR, BL (ArUco order)."""
    s = size_m / 2.0
    obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], float)
    T = np.asarray(T_cam_marker, float)
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    dist = camera.dist if (distort and camera.dist.size) else None
    pts, _ = cv2.projectPoints(obj, rvec, T[:3, 3], camera.K, dist)
    return pts.reshape(4, 2)


def _draw_marker(img: np.ndarray, marker: MarkerConfig, marker_id: int, size_m: float, eff: "Effects", K: np.ndarray, T: np.ndarray) -> np.ndarray | None:
    """Draw marker ``marker_id`` (``size_m``) at ``ᶜT_M`` = ``T``, at the mip level matching its image size."""
    bits = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, marker.dictionary)).markerSize + 2
    z = max(float(T[2, 3]), 1e-3)
    px_per_bit = max(K[0, 0], K[1, 1]) * size_m / bits / z  # approximate projected bit size
    level = _mip_level(px_per_bit * _SUPERSAMPLE)
    tex, ratio = _texture(marker.dictionary, marker_id, eff.margin, eff.paper, eff.ink, level)
    return _draw_plane(img, tex, size_m * ratio, K, T, _SUPERSAMPLE)


#: Supersampling factor of the marker warp: each image pixel integrates
#: ``_SUPERSAMPLE²`` bilinear texture samples (INTER_AREA), like a sensor
#: pixel integrating light. With plain bilinear warping at ~1 texel per pixel
#: the rendered corners were biased by ~0.2 px under perspective.
_SUPERSAMPLE = 4


def _draw_plane(
    img: np.ndarray, tex: np.ndarray, side_m: float, K: np.ndarray, T: np.ndarray, ss: int = 1
) -> np.ndarray | None:
    """Warp texture ``tex`` (square, ``side_m`` wide, centred on the marker frame) into ``img``.

    ``ss`` > 1 renders the region at ``ss`` times the resolution and
    area-averages it back (pixel centres: ``x_ss = ss (x + ½) − ½``).

    Returns the projected texture corners (4,2) or ``None`` if not drawable
    (behind the camera, seen from the back, or outside the image).
    """
    n = tex.shape[0]
    R, t = T[:3, :3], T[:3, 3]
    if R[:, 2] @ t >= 0.0:  # marker face points away from the camera
        return None
    half = side_m / 2.0
    corners = np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]])
    pc = corners @ R.T + t
    if np.any(pc[:, 2] < 1e-3):
        return None
    uv = (pc @ K.T)[:, :2] / pc[:, 2:3]
    h, w = img.shape
    x0 = max(int(np.floor(uv[:, 0].min())) - 1, 0)
    y0 = max(int(np.floor(uv[:, 1].min())) - 1, 0)
    x1 = min(int(np.ceil(uv[:, 0].max())) + 2, w)
    y1 = min(int(np.ceil(uv[:, 1].max())) + 2, h)
    if x1 <= x0 or y1 <= y0:
        return None
    # texture pixel (u, v), centres at integers, spans [-0.5, n-0.5]: X = ((u+0.5)/n - 0.5) side, Y = -(...)
    sc = side_m / n
    A = np.array([[sc, 0.0, -half + 0.5 * sc], [0.0, -sc, half - 0.5 * sc], [0.0, 0.0, 1.0]])
    M = np.column_stack((R[:, 0], R[:, 1], t))
    H = K @ M @ A
    H = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]]) @ H
    roi = img[y0:y1, x0:x1]
    if ss <= 1:
        cv2.warpPerspective(tex, H, (x1 - x0, y1 - y0), dst=roi, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
        return uv
    o = 0.5 * ss - 0.5
    H = np.array([[ss, 0.0, o], [0.0, ss, o], [0.0, 0.0, 1.0]]) @ H
    big = cv2.resize(roi, ((x1 - x0) * ss, (y1 - y0) * ss), interpolation=cv2.INTER_NEAREST)
    cv2.warpPerspective(tex, H, big.shape[::-1], dst=big, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
    roi[...] = cv2.resize(big, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    return uv


def _occlude(img: np.ndarray, quad: np.ndarray, frac: float, side: int, level: int) -> None:
    """Fill the fraction ``frac`` of quad (TL,TR,BR,BL) adjacent to edge ``side`` (0 top,1 right,2 bottom,3 left)."""
    a = np.roll(quad, -side, axis=0)  # a[0]->a[1] is the occluded edge, a[3], a[2] the far edge
    p3 = a[0] + frac * (a[3] - a[0])
    p2 = a[1] + frac * (a[2] - a[1])
    poly = np.array([a[0], a[1], p2, p3])
    cv2.fillConvexPoly(img, np.round(poly * 16).astype(np.int32), int(level), lineType=cv2.LINE_AA, shift=4)


def _motion_kernel(length: float, angle_deg: float) -> np.ndarray:
    k = int(np.ceil(length)) | 1
    ker = np.zeros((k, k), np.float32)
    c = k // 2
    dx, dy = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    n = max(2 * k, 8)
    for s in np.linspace(-length / 2, length / 2, n):
        ker[int(round(c + s * dy)), int(round(c + s * dx))] += 1.0
    return ker / ker.sum()


def render_marker(
    camera: CameraConfig,
    marker: MarkerConfig,
    T_cam_marker: np.ndarray | None,
    rng: np.random.Generator | None = None,
    effects: Effects = NO_EFFECTS,
) -> np.ndarray:
    """Gray uint8 image (camera.height_px, camera.width_px) of the marker at ``ᶜT_M`` (4x4, metres).

    ``T_cam_marker=None`` renders a scene without the target marker (decoys
    and effects only).  ``rng`` is needed only for random effects.
    """
    h, w = camera.height_px, camera.width_px
    img = np.full((h, w), effects.background, np.uint8)
    K = camera.K
    for dec in effects.decoys:
        size = dec.size_m if dec.size_m is not None else marker.size_m
        _draw_marker(img, marker, dec.marker_id, size, effects, K, np.asarray(dec.T_cam_marker, float))
    quad = None
    if T_cam_marker is not None:
        T = np.asarray(T_cam_marker, float)
        if _draw_marker(img, marker, marker.id, marker.size_m, effects, K, T) is not None:
            quad = marker_corners_px(camera, marker.size_m, T, distort=False)
    need_rng = (effects.occlusion > 0 and effects.occlusion_side is None) or effects.noise_std > 0 or (
        effects.blur_px > 0 and effects.blur_angle_deg is None
    )
    if need_rng and rng is None:
        raise ValueError("render_marker: these effects are random, pass rng")
    if quad is not None and effects.occlusion > 0:
        side = effects.occlusion_side if effects.occlusion_side is not None else int(rng.integers(0, 4))  # type: ignore[union-attr]
        _occlude(img, quad, min(effects.occlusion, 1.0), side, effects.ink)
    if camera.dist.size and np.any(camera.dist != 0):
        m1, m2 = _distortion_maps(tuple(K.ravel()), tuple(camera.dist), w, h)
        img = cv2.remap(img, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=effects.background)
    if effects.blur_px >= 1.0:
        ang = effects.blur_angle_deg if effects.blur_angle_deg is not None else float(rng.uniform(0, 180))  # type: ignore[union-attr]
        img = cv2.filter2D(img, -1, _motion_kernel(effects.blur_px, ang), borderType=cv2.BORDER_REPLICATE)
    if effects.gain != 1.0 or effects.offset != 0.0:
        img = cv2.convertScaleAbs(img, alpha=effects.gain, beta=effects.offset)
    if effects.noise_std > 0:
        bank = _noise_bank()
        o = int(rng.integers(0, bank.size - h * w))  # type: ignore[union-attr]
        img = cv2.addWeighted(img, 1.0, bank[o : o + h * w].reshape(h, w), float(effects.noise_std), 0.0, dtype=cv2.CV_8U)
    return img


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, -1.0, 0.0])) -> np.ndarray:
    """``ᶜT_M`` for a marker at ``target`` (camera coords) facing a camera at ``eye`` — test helper.

    Returns the pose of a marker centred at ``target`` whose face normal points to
    ``eye`` (both in camera coordinates, so usually ``eye = 0``) and whose
    y axis is as close as possible to ``up``.
    """
    z = np.asarray(eye, float) - np.asarray(target, float)
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack((x, y, z))
    T[:3, 3] = target
    return T

