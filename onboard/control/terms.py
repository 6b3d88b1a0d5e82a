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
