"""Configuration Structs of the onboard estimation (camera, marker, EKF).

The agent's config file embeds these Structs (e.g. ``camera: CameraConfig``,
``marker: MarkerConfig``, ``ekf: EkfConfig``); they can also be loaded on their
own with :func:`onboard.configfile.load`.  Defaults are the thesis values:
Raspberry Pi Camera V2 at 640x480 (62.2° horizontal field of view, so
``fx = fy = 320 / tan(31.1°) ≈ 530 px``), marker ARUCO_MIP_36h12 id 0 of
0.109 m, fixed transformations of Table D.1 (translation in cm, ZXZ Euler
angles in rad, eq. A.73), staleness limit 0.5 s (Section 4.4).
"""

from __future__ import annotations

import math
from functools import cached_property

from typing import Literal

import msgspec
import numpy as np

from onboard.configfile import FieldError, check_finite
from onboard.model.rotations import euler_zxz_to_rot

__all__ = ["FixedTransform", "CameraConfig", "MarkerConfig", "EkfConfig", "EstimationConfig", "ARUCO_DICTIONARIES"]

#: Names accepted for ``MarkerConfig.dictionary`` (cv2.aruco predefined dictionaries).
ARUCO_DICTIONARIES = (
    "DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_4X4_1000",
    "DICT_5X5_50", "DICT_5X5_100", "DICT_5X5_250", "DICT_5X5_1000",
    "DICT_6X6_50", "DICT_6X6_100", "DICT_6X6_250", "DICT_6X6_1000",
    "DICT_7X7_50", "DICT_7X7_100", "DICT_7X7_250", "DICT_7X7_1000",
    "DICT_ARUCO_ORIGINAL", "DICT_ARUCO_MIP_36h12",
    "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9", "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11",
)  # fmt: skip

CAMERA_SOURCES = ("v4l2", "picamera2", "sim")


class FixedTransform(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """A calibrated rigid transform ``ᴬT_B`` as stored in Table D.1.

    ``translation_cm``: ``ᴬp_B`` in centimetres; ``euler_zxz_rad``:
    ``[ψ1, φ, ψ2]``. ``euler_axes`` says how the three angles compose:

    * ``"static"`` (default): rotations about the fixed axes of F_A in the
      listed order, ``ᴬR_B = Rz(ψ2) Rx(φ) Rz(ψ1)``;
    * ``"rotating"``: (A.44) as printed, ``ᴬR_B = Rz(ψ1) Rx(φ) Rz(ψ2)``.

    Why ``static`` for Table D.1: with (A.44) the calibrated camera of a
    quadrotor hovering at θ = 45° (yaw by (3.37), β = 45°) looks 31° away
    from the marker and sees it at v ≈ 490 px, outside the 480-px image,
    although the thesis flew with 88–95 % detections (Table 4.8). Composed
    about static axes, the same angles point the optical axis 6° from the
    marker (image point ≈ (264, 254) px), with the camera mounted next to
    the spherical joint as in Fig. B.1: the calibration tool evidently wrote
    extrinsic ("zxz" lower-case in SciPy's convention) angles. Pinned by
    ``tests/estimation/test_table_d1_convention.py``.
    """

    translation_cm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler_zxz_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler_axes: Literal["static", "rotating"] = "static"

    def __post_init__(self) -> None:
        check_finite("translation_cm", list(self.translation_cm))
        check_finite("euler_zxz_rad", list(self.euler_zxz_rad))

    def rotation(self) -> np.ndarray:
        """``ᴬR_B`` from the ZXZ angles (see the class docstring)."""
        a, b, c = self.euler_zxz_rad
        return euler_zxz_to_rot(c, b, a) if self.euler_axes == "static" else euler_zxz_to_rot(a, b, c)

    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous matrix (4.1), translation in metres."""
        T = np.eye(4)
        T[:3, :3] = self.rotation()
        T[:3, 3] = np.asarray(self.translation_cm, float) / 100.0
        return T


class CameraConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True, dict=True):
    """Pinhole camera of one agent plus its mounting ``ᵇⁱT_Cᵢ`` (Table D.1).

    ``source``: ``v4l2`` (USB/V4L2 through cv2.VideoCapture), ``picamera2``
    (Raspberry Pi camera through libcamera) or ``sim`` (frames pushed by the
    simulator). ``device`` is the V4L2 index or path (``0``, ``/dev/video0``)
    or the picamera2 camera number.  ``distortion`` are OpenCV coefficients
    ``[k1, k2, p1, p2, k3, ...]`` (0, 4, 5, 8, 12 or 14 values).
    """

    source: str = "sim"
    device: str = "0"
    width_px: int = 640
    height_px: int = 480
    fps: float = 20.0
    fx_px: float = 530.0
    fy_px: float = 530.0
    cx_px: float = 320.0
    cy_px: float = 240.0
    distortion: tuple[float, ...] = ()
    body_T_camera: FixedTransform = FixedTransform((8.45, -9.35, 0.79), (1.561, 0.708, 0.829))

    def __post_init__(self) -> None:
        if self.source not in CAMERA_SOURCES:
            raise FieldError("source", self.source, f"must be one of {', '.join(CAMERA_SOURCES)}")
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if not 16 <= v <= 8192:
                raise FieldError(name, v, "must be in 16..8192")
        for name in ("fps", "fx_px", "fy_px"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise FieldError(name, v, "must be finite and > 0")
        for name, lim in (("cx_px", self.width_px), ("cy_px", self.height_px)):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 <= v <= lim):
                raise FieldError(name, v, f"must be within the image (0..{lim})")
        if len(self.distortion) not in (0, 4, 5, 8, 12, 14):
            raise FieldError("distortion", list(self.distortion), "needs 0, 4, 5, 8, 12 or 14 coefficients")
        check_finite("distortion", list(self.distortion))

    @cached_property
    def K(self) -> np.ndarray:
        """Intrinsic matrix (3x3)."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    @cached_property
    def dist(self) -> np.ndarray:
        """Distortion coefficients as a float array (possibly empty)."""
        return np.asarray(self.distortion, float)

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)``."""
        return (self.height_px, self.width_px)


class MarkerConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True, dict=True):
    """The ArUco marker under the platform and its pose ``ᵖT_M`` (Table D.1)."""

    dictionary: str = "DICT_ARUCO_MIP_36h12"
    id: int = 0
    size_m: float = 0.109
    platform_T_marker: FixedTransform = FixedTransform((-0.83, 0.26, -2.47), (-0.716, 3.136, 0.837))

    def __post_init__(self) -> None:
        if self.dictionary not in ARUCO_DICTIONARIES:
            raise FieldError("dictionary", self.dictionary, "unknown ArUco dictionary (e.g. DICT_ARUCO_MIP_36h12)")
        if self.id < 0:
            raise FieldError("id", self.id, "must be >= 0")
        if not (math.isfinite(self.size_m) and 0 < self.size_m < 10):
            raise FieldError("size_m", self.size_m, "must be in (0, 10) m")


class EkfConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Tuning of the relative-pose EKF (4.15–4.16) and its gates.

    Noise densities: position random walk ``q_pos`` [m/√s], quaternion
    ``q_quat`` [1/√s] (covers gyro noise and the unmodelled leg/platform
    motion, Section 4.2.2); measurement standard deviations ``r_pos_m`` and
    ``r_quat``.  A detection is accepted when its Mahalanobis distance²
    is below the χ²(6) quantile ``chi2_prob`` AND it is within ``gate_pos_m``
    / ``gate_rot_deg`` of the prediction (thesis 10 cm / 10°, Table 4.8).
    ``max_dt_s``: longest single prediction step (longer gaps are sub-stepped);
    ``max_gyro_rad_s``: gyro samples beyond it (IMU range, 2000°/s) are dropped;
    ``history_s``: how far back a delayed detection is still applied at its
    capture stamp; ``leg_constraint_sigma_m``: std of the leg-length/plane
    pseudo-measurement (0 disables it; only used when the EKF is given the
    leg anchor).
    """

    q_pos: float = 0.04
    q_quat: float = 0.02
    r_pos_m: float = 0.04
    r_quat: float = 0.025
    p0_pos_m: float = 0.05
    p0_quat: float = 0.03
    chi2_prob: float = 0.9999
    gate_pos_m: float = 0.10
    gate_rot_deg: float = 10.0
    stale_after_s: float = 0.5
    history_s: float = 0.5
    reset_after_rejects: int = 10
    max_dt_s: float = 0.02
    max_gyro_rad_s: float = 35.0
    leg_constraint_sigma_m: float = 0.01

    def __post_init__(self) -> None:
        for name in ("q_pos", "q_quat", "r_pos_m", "r_quat", "p0_pos_m", "p0_quat",
                     "gate_pos_m", "gate_rot_deg", "stale_after_s", "max_dt_s", "max_gyro_rad_s"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise FieldError(name, v, "must be finite and > 0")
        if not 0.5 < self.chi2_prob < 1.0:
            raise FieldError("chi2_prob", self.chi2_prob, "must be in (0.5, 1)")
        if not (math.isfinite(self.leg_constraint_sigma_m) and self.leg_constraint_sigma_m >= 0):
            raise FieldError("leg_constraint_sigma_m", self.leg_constraint_sigma_m, "must be >= 0 (0: off)")
        if not (math.isfinite(self.history_s) and self.history_s >= 0):
            raise FieldError("history_s", self.history_s, "must be >= 0")
        if self.reset_after_rejects < 0:
            raise FieldError("reset_after_rejects", self.reset_after_rejects, "must be >= 0 (0: never)")


class EstimationConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Everything the estimation pipeline of one agent needs."""

    camera: CameraConfig = CameraConfig()
    marker: MarkerConfig = MarkerConfig()
    ekf: EkfConfig = EkfConfig()
