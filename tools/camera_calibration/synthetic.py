"""Rendered ChArUco views with known intrinsics (tests, benchmarks).

The printed board (``board.generateImage``) is mapped into the image by the
homography ``H = K [r1 r2 t] S`` (S: board-image pixel -> board metres), 3x
supersampled then area-averaged, and optionally distorted with OpenCV's model
(each output pixel looks up its undistorted position, ``cv2.undistortPoints``).
"""

from __future__ import annotations

import cv2
import numpy as np

from .charuco import BoardSpec, board_image

__all__ = ["board_pose", "render_board"]


def board_pose(roll_deg: float, pitch_deg: float, yaw_deg: float, centre_cam_m: np.ndarray,
               spec: BoardSpec) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)`` camera-from-board for a board facing the camera, tilted by the angles,
    whose centre sits at ``centre_cam_m`` in the camera frame."""
    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    def ry(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    # board z points away from the camera when facing it (OpenCV board frame: x right, y down the print)
    R = rx(np.radians(roll_deg)) @ ry(np.radians(pitch_deg)) @ rz(np.radians(yaw_deg))
    centre_board = np.array([spec.squares_x * spec.square_m / 2, spec.squares_y * spec.square_m / 2, 0.0])
    t = np.asarray(centre_cam_m, float) - R @ centre_board
    return R, t


def render_board(spec: BoardSpec, K: np.ndarray, dist: np.ndarray | None, R: np.ndarray, t: np.ndarray,
                 size: tuple[int, int] = (640, 480), px_per_square: int = 120, supersample: int = 3,
                 noise_std: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """Gray image (H,W) uint8 of the board seen from camera-from-board ``(R, t)``."""
    margin = 0
    tex = board_image(spec, px_per_square, margin)
    s = spec.square_m / px_per_square  # metres per board-image pixel
    S = np.array([[s, 0, -0.5 * s], [0, s, -0.5 * s], [0, 0, 1.0]])  # pixel centres
    w, h = size
    ss = supersample
    Ks = np.array([[K[0, 0] * ss, 0, K[0, 2] * ss + (ss - 1) / 2], [0, K[1, 1] * ss, K[1, 2] * ss + (ss - 1) / 2],
                   [0, 0, 1]])
    H = Ks @ np.column_stack((R[:, 0], R[:, 1], t)) @ S
    big = cv2.warpPerspective(tex, H, (w * ss, h * ss), flags=cv2.INTER_LINEAR, borderValue=90)
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
    if dist is not None and np.any(dist):
        u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        pts = np.stack((u.ravel(), v.ravel()), 1).reshape(-1, 1, 2)
        und = cv2.undistortPoints(pts, K, np.asarray(dist, float), P=K).reshape(h, w, 2)
        img = cv2.remap(img, und[..., 0], und[..., 1], cv2.INTER_LINEAR, borderValue=90)
    if noise_std > 0:
        rng = rng or np.random.default_rng(0)
        img = img + rng.normal(0, noise_std, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)
