"""Capacity margins (paper 3.5, eq. 46) and static feasibility margins (thesis 5.29).

For the available wrench set ``S = {A w <= b}`` (R⁶) and the holding wrench
``p`` (gravity):

* ``ζ``   — distance from ``p`` to the nearest facet of ``S`` with moments
  divided by ``r_p`` (eq. 46 and the paragraph after it) [N];
* ``ζ_f`` — the same in the force slice ``{f : (f, m_p,g) ∈ S}`` (paper ζ_f,
  thesis margin of F_p^s, eqs 5.30, 5.33, Table 5.4) [N];
* ``ζ_τ`` — in the moment slice ``{m : (f_p,g, m) ∈ S}`` (ζ_τ, M_p^s, 5.31, 5.34) [N m].

Each is ``min_j (b_j − a_jᵀp)/‖a_j‖`` over the rows (restricted to the
force or moment part of ``a_j`` for the slices), exact because every facet is
among the rows and every row supports ``S``. A margin <= 0 means gravity
cannot be held: ``Margins.feasible`` is then False, ``reason`` says why and
the margins are non-positive (``−inf`` when a limb cannot be balanced at all).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.wrench.facets import facet_margins
from onboard.wrench.four import margins_four
from onboard.wrench.models import WrenchProblem
from onboard.wrench.polytope import HRep, Polygon, plane_basis, slice_thrust_set, wrench_hrep
from onboard.wrench.thrust_set import ThrustSet

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Margins:
    """Capacity margins of one configuration.

    ``zeta`` [N] (moments scaled by 1/r_p), ``zeta_f`` [N], ``zeta_tau`` [N m].
    ``feasible`` is True only if all three are > 0 (gravity held with room to
    spare); otherwise ``reason`` is a one-line explanation.
    """

    zeta: float
    zeta_f: float
    zeta_tau: float
    feasible: bool
    reason: str = ""

    def as_dict(self) -> dict[str, float | bool | str | None]:
        """JSON-friendly dict (non-finite margins become ``None``)."""

        def fin(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "zeta_n": fin(self.zeta),
            "zeta_f_n": fin(self.zeta_f),
            "zeta_tau_nm": fin(self.zeta_tau),
            "feasible": self.feasible,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class WrenchSet:
    """The available platform wrench set at one configuration (for plots and checks)."""

    problem: WrenchProblem
    polygons: tuple[Polygon, ...]  #: limb-balanced thrust slices P_i (F_0)
    hrep: HRep | None  #: None if some limb cannot be balanced (empty set)
    empty_leg: int | None = None  #: first leg whose slice is empty


def wrench_set(problem: WrenchProblem, ats: ThrustSet) -> WrenchSet:
    """Slices P_i and the exact H-rep of ``S = ⊕ A_i P_i`` (eqs 40–44)."""
    polys = []
    for i in range(problem.A.shape[0]):
        P = slice_thrust_set(ats, problem.u[i], float(problem.c[i]))
        polys.append(P)
        if P.dim < 0:
            return WrenchSet(problem, tuple(polys), None, i)
    hrep = wrench_hrep(polys, problem.A)
    return WrenchSet(problem, tuple(polys), hrep)


def margins_from_hrep(hrep: HRep, p: Array, r_p: float) -> tuple[float, float, float]:
    """Signed (ζ, ζ_f, ζ_τ) of point ``p`` for ``{A w <= b}`` (eq. 46)."""
    if not hrep.full_dim:
        return 0.0, 0.0, 0.0
    A, b = hrep.A, hrep.b
    slack = b - A @ p
    nf = np.linalg.norm(A[:, 0:3], axis=1)
    nm = np.linalg.norm(A[:, 3:6], axis=1)
    zeta = float(np.min(slack / np.sqrt(nf**2 + (r_p * nm) ** 2)))
    eps = 1e-9
    mf, mm = nf > eps, nm > eps
    zf = float(np.min(slack[mf] / nf[mf])) if mf.any() else math.inf
    zt = float(np.min(slack[mm] / nm[mm])) if mm.any() else math.inf
    return zeta, zf, zt


def margins_of(ws: WrenchSet) -> Margins:
    """Margins with the explicit feasibility flag (see module docstring)."""
    pb = ws.problem
    if ws.hrep is None:
        i = ws.empty_leg
        return Margins(
            -math.inf, -math.inf, -math.inf, False,
            f"leg {i + 1} cannot be balanced: joint moment {pb.c[i]:.3f} N m is beyond what its thrust set gives",
        )
    if not ws.hrep.full_dim:
        return Margins(0.0, 0.0, 0.0, False, "a limb is at its thrust limit (flat wrench set): zero margin")
    return _judge(*margins_from_hrep(ws.hrep, pb.p, pb.r_p))


#: legs from which the margins take the compiled kernel (at n = 5 the reference's single
#: choice of five legs is as fast: tests/bench/test_bench_wrench.py)
JIT_MIN_LEGS = 6


def warm_up_margins(n: int) -> float:
    """Compile (or load from numba's cache) what the margins of an ``n``-leg robot run, so
    that no first evaluation pays it (14–50 s cold, 0.3 s cached); seconds taken, 0 if none."""
    if n < JIT_MIN_LEGS:
        return 0.0
    from onboard.wrench.facets_jit import warm_up

    return warm_up()


def _margins_any_n(problem: WrenchProblem, ats: ThrustSet) -> Margins:
    """``margins_of(wrench_set(problem, ats))`` without building the H-rep: the
    minima are taken over the facets as they are enumerated (:func:`facet_margins`; for
    n >= 6 the compiled branch and bound of :mod:`onboard.wrench.facets_jit`, same minima)."""
    if problem.A.shape[0] == 4:
        m4 = margins_four(problem, ats)
        if m4 is not None:
            return _judge(*m4)
    polys = []
    for i in range(problem.A.shape[0]):
        P = slice_thrust_set(ats, problem.u[i], float(problem.c[i]))
        if P.dim < 0:
            return margins_of(WrenchSet(problem, tuple(polys) + (P,), None, i))
        polys.append(P)
    A = problem.A
    parts = ([P.points @ A[i].T for i, P in enumerate(polys)], [A[i] @ P.basis for i, P in enumerate(polys)],
             [P.dim for P in polys], [P.z for P in polys])
    if len(polys) >= JIT_MIN_LEGS:  # the compiled branch and bound (numpy reference without numba)
        from onboard.wrench.facets_jit import facet_margins_jit

        m = facet_margins_jit(*parts, problem.p, problem.r_p)
    else:
        m = facet_margins(*parts, problem.p, problem.r_p)
    if m is None:
        return Margins(0.0, 0.0, 0.0, False, "a limb is at its thrust limit (flat wrench set): zero margin")
    return _judge(*m)


def _judge(z: float, zf: float, zt: float) -> Margins:
    if z > 0 and zf > 0 and zt > 0:
        return Margins(z, zf, zt, True, "")
    return Margins(
        min(z, 0.0), min(zf, 0.0), min(zt, 0.0), False,
        "gravity wrench is outside the available wrench set (margins are violations)",
    )


def fast_margins(problem: WrenchProblem, ats: ThrustSet) -> Margins:
    """Same result as ``margins_of(wrench_set(problem, ats))`` with less overhead.

    ``n = 3`` and generic slices (no ATS vertex on a limb-equilibrium plane,
    three proper polygons, invertible ``G``): the facets are the polygon edges
    mapped by ``G⁻ᵀ`` (eq. 39). Anything else falls back to the general path.
    """
    n = problem.A.shape[0]
    if n != 3:
        return _margins_any_n(problem, ats)
    V = ats.vertices
    e0, e1 = ats.edges[:, 0], ats.edges[:, 1]
    U = problem.u
    uu = np.einsum("ij,ij->i", U, U)
    S = (V @ U.T - problem.c) * (1.0 / np.sqrt(uu))  # (nv, 3) signed distances [N]
    if np.any(np.abs(S) <= 1e-9 * ats.f_max):
        return margins_of(wrench_set(problem, ats))
    sa, sb = S[e0], S[e1]  # (ne, 3)
    cr = (sa > 0) != (sb > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cr, sa / (sa - sb), 0.0)
    B = np.stack([plane_basis(U[0]), plane_basis(U[1]), plane_basis(U[2])])  # (3, 3, 2)
    Va = V[e0]
    zA = Va @ B  # (3, ne, 2): edge start points in each leg's plane coordinates
    zD = (V[e1] - Va) @ B
    zall = zA + t.T[:, :, None] * zD  # (3, ne, 2)
    offs, nus, ms = [], [], []
    for i in range(3):
        z = zall[i][cr[:, i]]
        m = z.shape[0]
        if m < 3:
            return margins_of(wrench_set(problem, ats))
        zc = z - z.sum(axis=0) / m
        z = z[np.argsort(np.arctan2(zc[:, 1], zc[:, 0]))]
        zn = np.concatenate([z[1:], z[:1]])
        if float(np.sum(z[:, 0] * zn[:, 1] - zn[:, 0] * z[:, 1])) <= 1e-10 * ats.f_max**2:
            return margins_of(wrench_set(problem, ats))
        nu = (zn - z)[:, ::-1] * np.array([1.0, -1.0])  # outward normals (t_y, −t_x)
        offs.append(np.einsum("ij,ij->i", nu, z))
        nus.append(nu)
        ms.append(m)
    A = problem.A
    G = np.einsum("lwx,lxj->wlj", A, B).reshape(6, 6)
    cn = np.sqrt(np.einsum("ij,ij->j", G, G))
    if abs(np.linalg.det(G)) <= 1e-12 * float(np.prod(cn)):
        return margins_of(wrench_set(problem, ats))
    c0 = np.einsum("lwx,lx->w", A, U * (problem.c / uu)[:, None])
    Z = np.zeros((6, ms[0] + ms[1] + ms[2]))
    Z[0:2, 0 : ms[0]] = nus[0].T
    Z[2:4, ms[0] : ms[0] + ms[1]] = nus[1].T
    Z[4:6, ms[0] + ms[1] :] = nus[2].T
    a = np.linalg.solve(G.T, Z).T
    slack = np.concatenate(offs) + a @ (c0 - problem.p)
    nf = np.sqrt(np.einsum("ij,ij->i", a[:, 0:3], a[:, 0:3]))
    nm = np.sqrt(np.einsum("ij,ij->i", a[:, 3:6], a[:, 3:6]))
    r = problem.r_p
    z_ = float(np.min(slack / np.sqrt(nf * nf + r * r * nm * nm)))
    eps = 1e-9 * np.sqrt(nf * nf + nm * nm)
    mf, mm = nf > eps, nm > eps
    zf = float(np.min(slack[mf] / nf[mf])) if mf.any() else math.inf
    zt = float(np.min(slack[mm] / nm[mm])) if mm.any() else math.inf
    return _judge(z_, zf, zt)
