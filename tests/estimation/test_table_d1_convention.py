"""Table D.1's ZXZ angles compose about static axes: the camera then sees the marker.

Geometry only (no image): a quadrotor of the thesis robot hovering at θ = 45°
with the platform flat, yawed by the thesis' rule (3.37) with β = 45°, its
camera mounted by ᵇT_C of Table D.1. With the angles composed about static
axes the marker lies within 10° of the optical axis and well inside the
640x480 image; composed as (A.44) prints, it is 31° off and outside.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.estimation.config import EstimationConfig, FixedTransform
from onboard.model import FPRModel, load_robot, make_q
from onboard.model.rotations import rot_z


def _marker_in_camera(body_T_cam: FixedTransform) -> np.ndarray:
    params = load_robot("config/robot.yaml")
    model = FPRModel(params)
    q = make_q([0, 0, 0], [1, 0, 0, 0], [math.radians(45)] * 3)
    tip = model.igm(q)[0]
    leg = tip - params.r_pa[0]
    leg /= np.linalg.norm(leg)
    z = np.array([0.0, 0.0, 1.0])  # hover: thrust axis ≈ vertical
    x1 = np.cross(leg, z)
    x1 /= np.linalg.norm(x1)
    x_d = rot_z(params.beta - math.pi / 2) @ x1  # (3.37) with z_d vertical
    R_b = np.column_stack([x_d, np.cross(z, x_d), z])  # (3.38)
    cfg = EstimationConfig()
    T_pm = cfg.marker.platform_T_marker.matrix()
    T_bc = body_T_cam.matrix()
    marker_world = T_pm[:3, 3]  # platform at the origin, flat
    cam_world = tip + R_b @ T_bc[:3, 3]
    return (R_b @ T_bc[:3, :3]).T @ (marker_world - cam_world)


def _pixel(d: np.ndarray) -> tuple[float, float, float]:
    cam = EstimationConfig().camera
    off_axis = math.degrees(math.acos(d[2] / np.linalg.norm(d)))
    return cam.cx_px + cam.fx_px * d[0] / d[2], cam.cy_px + cam.fy_px * d[1] / d[2], off_axis


def test_static_axes_put_the_marker_in_view() -> None:
    default = EstimationConfig().camera.body_T_camera
    assert default.euler_axes == "static"
    u, v, off = _pixel(_marker_in_camera(default))
    assert off < 10.0
    assert 100 < u < 540 and 80 < v < 400


def test_rotating_axes_as_printed_would_lose_the_marker() -> None:
    default = EstimationConfig().camera.body_T_camera
    printed = FixedTransform(default.translation_cm, default.euler_zxz_rad, euler_axes="rotating")
    u, v, off = _pixel(_marker_in_camera(printed))
    assert off > 25.0
    assert not (0 <= u < 640 and 0 <= v < 480)


def test_unknown_axes_convention_is_refused() -> None:
    from onboard.configfile import ConfigError, convert

    with pytest.raises(ConfigError, match="euler_axes"):
        convert({"euler_axes": "sideways"}, FixedTransform, "config/agents/uav1.yaml")
