"""The model terms one control step needs, from one set of frames.

The controller needs J, M, c = Cν + g (4.27, 4.33) and the observers also
``Cᵀν`` and ``g`` (3.6, 3.8). :meth:`FPRModel.evaluate` gives J, M, c, g but
not C, and its RNE bias dominates its cost; here M and C come together from
the spatial-vector algorithms of the foundation model
(:func:`onboard.model.dynamics_spatial.inertia_coriolis`, 2.64–2.85) and

* ``c = C ν + g`` (2.25–2.26),
* ``g = g_0 · M[:, 2]``: gravity enters the dynamics exactly as an upward
  platform acceleration (2.39), so the gravity wrench is the third column
  of M times g (identical to the static model 2.86–2.91).

Both identities are checked against ``FPRModel.evaluate`` in the tests.

:func:`jacobian_f` is the control step's fused ``frames`` + ``jacobian``
(2.8, 2.19–2.20) on plain floats with the robot's constants precomputed
(:class:`LegConstants`): one array built instead of ~20 numpy calls on
3-vectors; equal to :func:`frames_and_jacobian` (pinned in
``tests/control/test_fast_paths.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.model import dynamics_spatial, geometry, kinematics
from onboard.model.geometry import Frames
from onboard.model.params import RobotParams

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ControlTerms:
    """Model terms at one state (q, ν)."""

    frames: Frames
    J: Array  #: (3n, 6+n) Jacobian (2.20)
    M: Array  #: (6+n, 6+n) inertia matrix
    C: Array  #: (6+n, 6+n) Coriolis matrix, Ṁ = C + Cᵀ (2.65)
    c: Array  #: (6+n,) bias C ν + g (2.25)
    g: Array  #: (6+n,) gravity wrench
    Ct_nu: Array  #: (6+n,) Cᵀ ν (3.6)


def frames_and_jacobian(params: RobotParams, q: Array, R_p: Array | None = None) -> tuple[Frames, Array]:
    """Frames and J at ``q`` (unchecked q); ``R_p``: R(q₃:₇) if already computed."""
    fr = geometry.frames(params, q, R_p)
    return fr, kinematics.jacobian(params, fr)


def dynamics_terms(
    params: RobotParams,
    fr: Frames,
    J: Array,
    nu: Array,
    sc: dynamics_spatial.SpatialConstants | None = None,
) -> ControlTerms:
    """M, C, c, g and Cᵀν at the frames ``fr`` and velocity ``nu``.

    ``sc``: the robot's precomputed spatial inertias (pass them in a loop).
    """
    M, C = dynamics_spatial.inertia_coriolis(params, fr, nu, sc)
    return terms_from(params, fr, J, nu, M, C)


def terms_from(params: RobotParams, fr: Frames, J: Array, nu: Array, M: Array, C: Array) -> ControlTerms:
    """:class:`ControlTerms` from M and C computed elsewhere (e.g. by Pinocchio's CRBA and
    Coriolis matrix, :meth:`onboard.model.pinocchio_backend.PinocchioFPR.inertia_coriolis`)."""
    g = params.g * M[:, 2]
    c = C @ nu + g
    return ControlTerms(frames=fr, J=J, M=M, C=C, c=c, g=g, Ct_nu=C.T @ nu)


class LegConstants:
    """Configuration-independent leg data of one robot as plain floats (for :func:`jacobian_f`)."""

    def __init__(self, params: RobotParams) -> None:
        self.n = params.n
        self.l = float(params.l)
        #: per leg ``(cos α_i, sin α_i, ᵖr_PAi)`` (2.7–2.8)
        self.legs = [
            (c, s, tuple(r))
            for c, s, r in zip(np.cos(params.alpha).tolist(), np.sin(params.alpha).tolist(), params.r_pa.tolist())
        ]
        J0 = np.zeros((3 * self.n, 6 + self.n))
        J0.reshape(self.n, 3, 6 + self.n)[:, :, 0:3] = np.eye(3)
        self.J0: list[float] = J0.reshape(-1).tolist()  #: J's constant entries (2.20), flat


Vec3 = tuple[float, float, float]


def jacobian_f(
    lc: LegConstants, R: tuple[float, ...], theta: list[float], with_R_l: bool = True
) -> tuple[Array, list[Vec3], list[float]]:
    """``(J, l_dir, R_l)`` at platform rotation ``R`` (9 floats, row-major) and leg angles ``θ``.

    ``J`` (3n, 6+n) as :func:`onboard.model.kinematics.jacobian` (2.20): row block i is
    ``[1₃, −R_p [ᵖr_PBi]x, l R_p ᵖy_i at column 6+i]`` (2.19); ``l_dir[i]`` = ᵖl_i,
    ``R_l`` = ᵖR_li = Rz(α_i) Rx(−π/2) Rz(θ_i) (2.8) flattened, (n·9,) floats
    (empty unless ``with_R_l``).
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    L, w = lc.l, lc.n + 6
    J = lc.J0.copy()  # the constant 1₃ blocks and zeros, row-major
    l_dir: list[Vec3] = []
    R_l: list[float] = []
    k = 3  # flat index of row 3i, column 3
    for i, ((c, s, (a0, a1, a2)), th) in enumerate(zip(lc.legs, theta)):
        t, u = math.cos(th), math.sin(th)
        l0, l1, l2 = c * t, s * t, -u  # ᵖl_i: first column of ᵖR_li
        y0, y1, y2 = -c * u, -s * u, -t  # ᵖy_i: second column
        if with_R_l:
            R_l += (l0, y0, -s, l1, y1, c, l2, y2, 0.0)
        l_dir.append((l0, l1, l2))
        b0, b1, b2 = a0 + L * l0, a1 + L * l1, a2 + L * l2  # ᵖr_PBi = ᵖr_PAi + l ᵖl_i
        w0, w1, w2 = L * y0, L * y1, L * y2
        # rows of −R_p [ᵖr_PBi]x (columns 3–5) and l R_p ᵖy_i (column 6+i)
        J[k : k + 3] = (r02 * b1 - r01 * b2, r00 * b2 - r02 * b0, r01 * b0 - r00 * b1)
        J[k + 3 + i] = w0 * r00 + w1 * r01 + w2 * r02
        k += w
        J[k : k + 3] = (r12 * b1 - r11 * b2, r10 * b2 - r12 * b0, r11 * b0 - r10 * b1)
        J[k + 3 + i] = w0 * r10 + w1 * r11 + w2 * r12
        k += w
        J[k : k + 3] = (r22 * b1 - r21 * b2, r20 * b2 - r22 * b0, r21 * b0 - r20 * b1)
        J[k + 3 + i] = w0 * r20 + w1 * r21 + w2 * r22
        k += w
    return np.array(J).reshape(3 * lc.n, w), l_dir, R_l
