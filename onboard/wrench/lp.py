"""Independent check of the margins by linear programming over the ATS vertices.

Not used by the fast path; it is the reference the tests pin the facet
enumeration to. Each thrust is a convex combination ``f_i = Vᵀλ_i`` of the
ATS vertices (eq. 5.11); limb equilibrium ``u_iᵀ f_i = c_i`` (eq. 40) and the
platform wrench ``Σ A_i f_i`` are linear in λ, so the distance from ``p`` to
the boundary of the available set along a direction ``d`` is one LP
("ray shooting", scipy HiGHS).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

from onboard.wrench.models import WrenchProblem
from onboard.wrench.thrust_set import ThrustSet

Array = NDArray[np.float64]


def ray_length(problem: WrenchProblem, ats: ThrustSet, direction: Array, fixed: str = "none") -> float:
    """Largest ``t`` with ``p + t·d`` available; ``fixed`` = "none" (d ∈ R⁶),
    "moment" (d ∈ R³ acts on force, moment held at p's: ζ_f) or "force" (ζ_τ).

    Returns ``-inf`` if even ``t`` free cannot reach the line (infeasible LP).
    """
    n = problem.A.shape[0]
    V = ats.vertices  # (nv, 3)
    nv = V.shape[0]
    d6 = np.zeros(6)
    if fixed == "none":
        d6[:] = direction
    elif fixed == "moment":
        d6[0:3] = direction
    elif fixed == "force":
        d6[3:6] = direction
    else:
        raise ValueError(f"fixed = {fixed!r}")
    nx = n * nv + 1  # λ's and t
    A_eq, b_eq = [], []
    for i in range(n):  # Σλ_i = 1
        row = np.zeros(nx)
        row[i * nv : (i + 1) * nv] = 1.0
        A_eq.append(row)
        b_eq.append(1.0)
    for i in range(n):  # limb equilibrium
        row = np.zeros(nx)
        row[i * nv : (i + 1) * nv] = V @ problem.u[i]
        A_eq.append(row)
        b_eq.append(problem.c[i])
    W = np.zeros((6, nx))
    for i in range(n):
        W[:, i * nv : (i + 1) * nv] = problem.A[i] @ V.T
    W[:, -1] = -d6
    A_eq.extend(W)
    b_eq.extend(problem.p)
    cost = np.zeros(nx)
    cost[-1] = -1.0
    bounds = [(0, None)] * (n * nv) + [(None, None)]
    res = linprog(cost, A_eq=np.asarray(A_eq), b_eq=np.asarray(b_eq), bounds=bounds, method="highs")
    if res.status == 2:
        return -np.inf
    if res.status != 0:
        raise RuntimeError(f"LP failed: {res.message}")
    return float(res.x[-1])


def support_lp(problem: WrenchProblem, ats: ThrustSet, a: Array) -> float:
    """``max aᵀw`` over the available set (the support function) by LP."""
    n = problem.A.shape[0]
    V = ats.vertices
    nv = V.shape[0]
    cost = np.concatenate([-(V @ problem.A[i].T) @ a for i in range(n)])
    A_eq = np.zeros((2 * n, n * nv))
    b_eq = np.zeros(2 * n)
    for i in range(n):
        A_eq[i, i * nv : (i + 1) * nv] = 1.0
        b_eq[i] = 1.0
        A_eq[n + i, i * nv : (i + 1) * nv] = V @ problem.u[i]
        b_eq[n + i] = problem.c[i]
    res = linprog(cost, A_eq=A_eq, b_eq=b_eq, bounds=[(0, None)] * (n * nv), method="highs")
    if res.status != 0:
        raise RuntimeError(f"LP failed: {res.message}")
    return float(-res.fun)
