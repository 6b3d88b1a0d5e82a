"""The paper's pipeline as printed, for n = 3 (W⁻¹): augmented ATS → GAWS → AWS.

* ``generalized_wrench_matrix`` — ``W ∈ R^{(6+n)×3n}`` (paper eqs 30–36; with
  the default model this is ``Jᵀ``, thesis 5.1–5.2);
* ``augmented_thrust_set`` — block-diagonal ``A_t, b_t`` (eq. 14, thesis 5.19–5.20);
* ``gaws_hrep`` — ``A_w = A_t W⁻¹, b_w = b_t`` (eq. 39, thesis 5.21–5.22), square W only;
* ``aws_from_gaws`` — limb equilibrium ``C_w w' = d_w`` (eqs 40–42, sign of 40)
  and projection on the platform wrench (43–44): with the leg coordinates
  fixed, the projection is the slice ``A_w[:, :6] w_p <= b_w − A_w[:, 6:] d_w``.

This is an independent construction of the same set as :func:`margins.wrench_set`
(the tests check equal margins); it needs an invertible W, so n = 3.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from onboard.wrench.errors import WrenchInputError
from onboard.wrench.models import WrenchProblem
from onboard.wrench.polytope import HRep
from onboard.wrench.thrust_set import ThrustSet

Array = NDArray[np.float64]


def generalized_wrench_matrix(problem: WrenchProblem) -> Array:
    """``W`` with ``w = W f_t`` (platform wrench rows, then one limb row per leg)."""
    n = problem.A.shape[0]
    W = np.zeros((6 + n, 3 * n))
    for i in range(n):
        W[0:6, 3 * i : 3 * i + 3] = problem.A[i]
        W[6 + i, 3 * i : 3 * i + 3] = problem.u[i]
    return W


def augmented_thrust_set(ats: ThrustSet, n: int) -> tuple[Array, Array]:
    """``A_t`` (n·n_h × 3n) and ``b_t`` (n·n_h) of eq. (14)."""
    nh = ats.A.shape[0]
    A_t = np.zeros((n * nh, 3 * n))
    for i in range(n):
        A_t[i * nh : (i + 1) * nh, 3 * i : 3 * i + 3] = ats.A
    return A_t, np.tile(ats.b, n)


def gaws_hrep(problem: WrenchProblem, ats: ThrustSet) -> tuple[Array, Array]:
    """GAWS ``{w' : A_w w' <= b_w}`` by ``W⁻¹`` (eq. 39); raises for n != 3."""
    n = problem.A.shape[0]
    W = generalized_wrench_matrix(problem)
    if W.shape[0] != W.shape[1]:
        raise WrenchInputError(f"W is {W.shape[0]}x{W.shape[1]} for n = {n}: W^-1 needs n = 3 (use wrench_set)")
    A_t, b_t = augmented_thrust_set(ats, n)
    return np.linalg.solve(W.T, A_t.T).T, b_t  # A_t W⁻¹


def aws_from_gaws(problem: WrenchProblem, ats: ThrustSet) -> HRep:
    """AWS of the platform (eqs 41–44) from the GAWS, rows normalised."""
    A_w, b_w = gaws_hrep(problem, ats)
    A = A_w[:, 0:6]
    b = b_w - A_w[:, 6:] @ problem.c  # d_w = required limb moments (eq. 40 sign)
    nrm = np.linalg.norm(A, axis=1)
    keep = nrm > 1e-12 * nrm.max()
    return HRep(A[keep] / nrm[keep, None], b[keep] / nrm[keep], True)
