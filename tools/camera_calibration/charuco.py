"""ChArUco board definition and detection (OpenCV ``cv2.aruco.CharucoDetector``).

A view is the board's detected inner chessboard corners: ``object_points``
(N,3) on the board plane [m] and ``image_points`` (N,2) [px].  The default
board is OpenCV's tutorial board (5x7 squares of 40 mm, 20 mm markers,
DICT_6X6_250), the one of the ``aruco_calibration`` sample photos.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from onboard.estimation.config import ARUCO_DICTIONARIES

__all__ = ["BoardError", "BoardSpec", "Detector", "View", "board_image", "detect_view", "make_board"]


class BoardError(ValueError):
    """A bad board description (one line)."""


@dataclass(frozen=True)
class BoardSpec:
    """``squares_x`` x ``squares_y`` squares of ``square_m``, markers of ``marker_m``."""

    squares_x: int = 5
    squares_y: int = 7
    square_m: float = 0.04
    marker_m: float = 0.02
    dictionary: str = "DICT_6X6_250"
    legacy: bool = False  # OpenCV < 4.6 layout (matters only for an even number of rows)

    def __post_init__(self) -> None:
        if self.squares_x < 2 or self.squares_y < 2:
            raise BoardError(f"board {self.squares_x}x{self.squares_y}: needs at least 2x2 squares")
        if not (0 < self.marker_m < self.square_m):
            raise BoardError(f"marker size {self.marker_m} m: must be > 0 and < the square size {self.square_m} m")
        if self.dictionary not in ARUCO_DICTIONARIES:
            raise BoardError(f"dictionary {self.dictionary!r}: unknown (e.g. DICT_6X6_250)")

    @property
    def n_corners(self) -> int:
        """Inner chessboard corners of the board."""
        return (self.squares_x - 1) * (self.squares_y - 1)


@dataclass(frozen=True)
class View:
    """One image's detected board corners."""

    name: str
    object_points: np.ndarray  # (N,3) float32, board frame [m]
    image_points: np.ndarray  # (N,2) float32 [px]
    ids: np.ndarray  # (N,) int charuco corner ids


def make_board(spec: BoardSpec) -> cv2.aruco.CharucoBoard:
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec.dictionary))
    board = cv2.aruco.CharucoBoard((spec.squares_x, spec.squares_y), spec.square_m, spec.marker_m, d)
    if spec.legacy:
        board.setLegacyPattern(True)
    return board


class Detector:
    """A reusable ``CharucoDetector`` for one board."""

    def __init__(self, spec: BoardSpec) -> None:
        self.spec = spec
        self.board = make_board(spec)
        params = cv2.aruco.CharucoParameters()
        self._det = cv2.aruco.CharucoDetector(self.board, params)

    def detect(self, image: np.ndarray, name: str = "", min_corners: int = 6) -> View | None:
        """The board's corners in ``image`` (gray or BGR), None when fewer than ``min_corners``."""
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        corners, ids, _mc, _mi = self._det.detectBoard(gray)
        if ids is None or corners is None or len(ids) < max(4, min_corners):
            return None
        obj, img = self.board.matchImagePoints(corners, ids)
        if obj is None or len(obj) < max(4, min_corners):
            return None
        return View(name, obj.reshape(-1, 3).astype(np.float32), img.reshape(-1, 2).astype(np.float32),
                    np.asarray(ids).reshape(-1).astype(int))


def detect_view(spec: BoardSpec, image: np.ndarray, name: str = "") -> View | None:
    """One-shot :meth:`Detector.detect`."""
    return Detector(spec).detect(image, name)


def board_image(spec: BoardSpec, px_per_square: int = 100, margin_px: int = 20) -> np.ndarray:
    """The board as a gray image to print (``px_per_square`` pixels per square)."""
    size = (spec.squares_x * px_per_square + 2 * margin_px, spec.squares_y * px_per_square + 2 * margin_px)
    return make_board(spec).generateImage(size, marginSize=margin_px, borderBits=1)
