"""The robot as a 3D scene: state arrays in, frames and primitives out (pure).

:func:`robot_scene` places every part of the FPR from its configuration
``q = [p_p, q_p, θ]`` (thesis eqs 2.1) with the robot model's own geometry:

* the platform pose ``(p_p, R_p)`` (A.60) and its joints ``A_i`` at
  ``p_p + R_p ᵖr_PAi`` (2.7, 2.12);
* the leg frames ``ᵖR_li = Rz(α_i) Rx(-π/2) Rz(θ_i)`` (2.8), each leg from
  ``A_i`` to its tip ``B_i = p_p + R_p(ᵖr_PAi + l ᵖl_i)`` — the IGM's
  quadrotor position (2.5, 2.9);
* the quadrotors (at the IGM's ``p_i`` unless the caller measured them, e.g.
  the simulator's truth), their thrust vectors along body +z (z-up body
  frame, thesis 3.2), the camera frames ``ᵇT_C`` and the marker ``ᵖT_M``
  (Table D.1, composed as :class:`onboard.estimation.config.FixedTransform`
  says);
* the wrench margin ζ (wrench-capability paper, eq. 46) as a colour.

No I/O, no clock: :mod:`gcs.live.foxglove_msgs` turns a :class:`RobotScene`
into Foxglove messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.model.geometry import frames, igm
from onboard.model.params import RobotParams
from onboard.model.rotations import quat_to_rot, rot_to_quat

Array = NDArray[np.float64]

__all__ = ["Transform", "RobotScene", "robot_scene", "zeta_color", "quat_aligning", "table_d1_transforms",
           "WORLD", "RGBA"]

#: the root frame: the thesis' z-up world (ENU), which is also Foxglove's convention
WORLD = "world"
RGBA = tuple[float, float, float, float]

_GREEN: RGBA = (0.15, 0.75, 0.3, 1.0)
_AMBER: RGBA = (1.0, 0.7, 0.1, 1.0)
_RED: RGBA = (0.9, 0.15, 0.1, 1.0)
_GREY: RGBA = (0.55, 0.55, 0.55, 1.0)


@dataclass(frozen=True)
class Transform:
    """``parent`` → ``child``: the child's origin and orientation (w first) in the parent."""

    parent: str
    child: str
    translation: Array  #: (3,)
    quat: Array  #: (4,) w, x, y, z
    fixed: bool = False  #: a calibrated mounting (Table D.1) that never moves in its parent


@dataclass(frozen=True)
class RobotScene:
    """One robot (the truth or an estimate), every vector in the world frame.

    ``name`` prefixes its frames (``truth/platform``, ``estimate/quad0``, ...).
    """

    name: str
    transforms: list[Transform]
    platform_pos: Array  #: (3,) p_p
    platform_quat: Array  #: (4,) q_p, w first
    platform_radius: float  #: r
    joints: Array  #: (n, 3) A_i
    tips: Array  #: (n, 3) B_i, the IGM's p_i (2.9)
    quad_pos: Array  #: (n, 3) quadrotor centres drawn
    quad_quat: Array  #: (n, 4) quadrotor attitudes, w first
    thrust_n: Array  #: (n,) thrust magnitudes [N] (NaN: unknown, no arrow)
    thrust_dir: Array  #: (n, 3) unit body +z of each quadrotor
    zeta_n: float  #: wrench margin ζ [N] (NaN: unknown)
    color: RGBA  #: the platform's colour: ζ against the threshold
    arm_length: float

    @property
    def n(self) -> int:
        return int(self.tips.shape[0])


def zeta_color(zeta_n: float, threshold_n: float) -> RGBA:
    """Red below the envelope threshold (or infeasible), amber below twice it,
    green above; grey when ζ is unknown (paper sec. 5.1: control is lost at ζ = 0)."""
    if not math.isfinite(zeta_n):
        return _GREY
    if zeta_n < threshold_n:
        return _RED
    if zeta_n < 2.0 * threshold_n:
        return _AMBER
    return _GREEN


def quat_aligning(axis: ArrayLike, v: ArrayLike) -> Array:
    """Shortest-arc unit quaternion (w first) turning unit ``axis`` onto direction ``v``."""
    a = np.asarray(axis, float)
    b = np.asarray(v, float)
    nb = float(np.linalg.norm(b))
    if nb < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    b = b / nb
    c = np.cross(a, b)
    d = float(a @ b)
    if d < -1.0 + 1e-12:  # opposite: half turn about any axis normal to a
        ortho = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(ortho) < 1e-6:
            ortho = np.cross(a, [0.0, 1.0, 0.0])
        ortho /= np.linalg.norm(ortho)
        return np.array([0.0, *ortho])
    q = np.array([1.0 + d, *c])
    return q / np.linalg.norm(q)


def table_d1_transforms() -> tuple[Array, Array]:
    """``(ᵇT_C, ᵖT_M)``: the default camera mounting and marker pose (Table D.1)."""
    from onboard.estimation.config import CameraConfig, MarkerConfig

    return CameraConfig().body_T_camera.matrix(), MarkerConfig().platform_T_marker.matrix()


def _tf(parent: str, child: str, p: ArrayLike, quat: ArrayLike, fixed: bool = False) -> Transform:
    return Transform(parent, child, np.asarray(p, float).copy(), np.asarray(quat, float).copy(), fixed)


def robot_scene(
    params: RobotParams,
    q: ArrayLike,
    *,
    name: str = "truth",
    quad_pos: ArrayLike | None = None,
    quad_quat: ArrayLike | None = None,
    thrust_n: ArrayLike | None = None,
    zeta_n: float = math.nan,
    threshold_n: float = 6.0,
    body_T_camera: Array | None = None,
    platform_T_marker: Array | None = None,
) -> RobotScene:
    """The scene of configuration ``q`` (7 + n) of the robot ``params``.

    ``quad_pos`` (n, 3): measured quadrotor centres (default: the IGM's tips);
    ``quad_quat`` (n, 4): their attitudes, w first (default: level, the leg's
    azimuth ignored); ``thrust_n`` (n,): thrust magnitudes along body +z (NaN or
    None: no arrows); ``zeta_n``: the wrench margin to colour the platform with.
    The 4x4 ``body_T_camera`` / ``platform_T_marker`` default to Table D.1.
    """
    qa = np.asarray(q, float)
    n = params.n
    if qa.shape != (7 + n,):
        raise ValueError(f"q must have 7 + n = {7 + n} elements, got shape {qa.shape}")
    quat_p = qa[3:7] / np.linalg.norm(qa[3:7])
    qn = qa.copy()
    qn[3:7] = quat_p
    fr = frames(params, qn)
    p_p = qn[0:3]
    tips = igm(params, qn, fr)  # (2.9)
    joints = p_p[None, :] + fr.r_pa @ fr.R_p.T
    qpos = tips.copy() if quad_pos is None else np.asarray(quad_pos, float).reshape(n, 3)
    if quad_quat is None:
        qquat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    else:
        qquat = np.asarray(quad_quat, float).reshape(n, 4)
        qquat = qquat / np.linalg.norm(qquat, axis=1, keepdims=True)
    dirs = np.array([quat_to_rot(qq)[:, 2] for qq in qquat])
    thrust = np.full(n, math.nan) if thrust_n is None else np.asarray(thrust_n, float).reshape(n)
    if body_T_camera is None or platform_T_marker is None:
        d_bc, d_pm = table_d1_transforms()
        body_T_camera = d_bc if body_T_camera is None else body_T_camera
        platform_T_marker = d_pm if platform_T_marker is None else platform_T_marker
    plat = f"{name}/platform"
    tfs = [_tf(WORLD, plat, p_p, quat_p),
           _tf(plat, f"{name}/marker", platform_T_marker[:3, 3], rot_to_quat(platform_T_marker[:3, :3]), True)]
    cam_q = rot_to_quat(body_T_camera[:3, :3])
    for i in range(n):
        tfs.append(_tf(plat, f"{name}/leg{i}", fr.r_pa[i], rot_to_quat(fr.R_l[i])))  # F_li at A_i (2.8)
        tfs.append(_tf(WORLD, f"{name}/quad{i}", qpos[i], qquat[i]))
        tfs.append(_tf(f"{name}/quad{i}", f"{name}/camera{i}", body_T_camera[:3, 3], cam_q, True))
    return RobotScene(
        name=name, transforms=tfs, platform_pos=p_p.copy(), platform_quat=quat_p, platform_radius=params.r,
        joints=joints, tips=tips, quad_pos=qpos, quad_quat=qquat, thrust_n=thrust, thrust_dir=dirs,
        zeta_n=float(zeta_n), color=zeta_color(float(zeta_n), threshold_n), arm_length=params.arm_length,
    )
