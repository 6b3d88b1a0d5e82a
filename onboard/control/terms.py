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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.model import dynamics_spatial, geometry, kinematics
from onboard.model.geometry import Frames
from onboard.model.params import RobotParams
from onboard.model.vec import skew_map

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


class FramesJacobian:
    """:func:`frames_and_jacobian` for one robot with its constant parts computed once:
    cos/sin of the leg azimuths α_i (2.8), J's identity blocks and leg-column indices
    (2.20), the negated skew map. The same float operations as
    :func:`onboard.model.geometry.frames` and :func:`onboard.model.kinematics.jacobian`
    on the rest: identical results (pinned in ``tests/bench/test_bench_control.py``)."""

    def __init__(self, params: RobotParams) -> None:
        n = params.n
        self.params = params
        self._ca, self._sa = np.cos(params.alpha).tolist(), np.sin(params.alpha).tolist()
        J0 = np.zeros((3 * n, 6 + n))
        J0.reshape(n, 3, 6 + n)[:, :, 0:3] = np.eye(3)
        self._J0 = J0
        self._idx = np.arange(n)
        self._idx6 = 6 + self._idx
        self._neg_skew = -skew_map((3, 3), 3, [(0, 0, 0, 1.0)])  # r ↦ −[r]x (A.50)

    def __call__(self, q: Array, R_p: Array) -> tuple[Frames, Array]:
        p = self.params
        n = p.n
        th = q[7:]
        ct, st = np.cos(th).tolist(), np.sin(th).tolist()
        R_l = np.array(  # ᵖR_li = Rz(α_i) Rx(-π/2) Rz(θ_i) (2.8), as geometry.leg_rotations
            [((c * t, -c * u, -s), (s * t, -s * u, c), (-u, -t, 0.0)) for c, s, t, u in zip(self._ca, self._sa, ct, st)]
        ).reshape(-1, 3, 3)
        l_dir = R_l[:, :, 0]
        r_pa = p.r_pa
        fr = Frames(R_p=R_p, R_l=R_l, r_pa=r_pa, l_dir=l_dir, y_dir=R_l[:, :, 1], r_pb=r_pa + p.l * l_dir)
        J = self._J0.copy()
        rows = J.reshape(n, 3, 6 + n)
        # J_ωi = -R_p [ᵖr_PBi]x (2.19): R_p (−[r]x), the same products as (−R_p) [r]x
        rows[:, :, 3:6] = R_p @ (fr.r_pb @ self._neg_skew).reshape(n, 3, 3)
        rows[self._idx, :, self._idx6] = p.l * fr.y_dir @ R_p.T  # (n,3) l·y_li in F_0
        return fr, J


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
