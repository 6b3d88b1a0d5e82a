"""Facets of a Minkowski sum of polygons in R⁶, output-sensitive where it matters.

Same facets as the generalised hyperplane shifting of :mod:`onboard.wrench.polytope`
(paper eqs 38–44, thesis 5.30–5.32; Bouchard 2010): a facet normal ``a`` of
``S = ⊕_i Q_i`` is orthogonal to 5 independent generator directions, each
summand giving its whole plane (type 2), one edge (type 1) or nothing
(type 0, a vertex); an edge ``e`` of polygon ``i`` is its face in direction
``a`` iff ``a ⊥ T_ie`` and ``a·W_ie > 0`` (``W_ie`` its outward normal). The
support value is the sum of the faces' values, ``b = Σ_i max_k a·Q_ik``.

What changes is how the all-edge pattern (1,1,1,1,1) is enumerated. The old
code builds every one of the ``E⁵`` normals of 5 legs and then keeps the ~1/16
whose five signs agree. Here, with three edges fixed (a 3-D complement ``N``)
and a fourth edge ``c₄`` (so ``a ∝ c₄ × c₅`` lies on one great circle), the sign
conditions of the first four edges on the fifth edge's tangent ``t`` (in its
polygon's plane) are half-planes ``g_j·t > 0``, and the fifth edge's own
condition does not depend on which edge it is (it fixes the orientation).
Since the tangents of a convex polygon turn monotonically, the admissible fifth
edges are one contiguous run, found by a search in the sorted tangent angles:
the work is ``O(E⁴ + facets)`` per choice of legs instead of ``O(E⁵)``.
Every candidate is then checked with the exact sign tests of the old code
(same tolerances), so the rows are the same facets.

The determinants behind the half-planes, the rows' normals and the one-plane
pattern's sign tests are exterior products (:mod:`onboard.wrench.wedge`):
matrix products over the edge grid instead of an SVD complement per prefix.

For the margins alone (:func:`facet_margins`) whole groups are skipped when a
lower bound of their slacks exceeds the minima found so far (the (2,2,1) and
(2,1,1,1) patterns run first and nearly always give ζ already): a facet's
slack is ``h(a) − a·p >= a·v`` with ``v`` the exact faces of the legs the group
fixes plus any point of every other leg (``h_j(a) >= a·x_j``), and ``a·v/‖a‖``
is quasi-concave on a cone of normals, so its minimum over the group is at the
cone's rays — three rays per prefix, the two ends of a row's arc, the normal
itself for a facet before its vertex legs' support values. Exact: a group is
skipped only if all three margins' bounds beat the minima by more than the sign
tests' tolerances.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import NDArray

from onboard.wrench.wedge import bivectors, cofactor4, dual3, grid_prefix, minors3, pair42, ray, triple_signs

Array = NDArray[np.float64]

_J = np.array([[0.0, -1.0], [1.0, 0.0]])  #: rotation by +90°
_ANGLE_SLACK = 1e-7  #: widening of the angular runs [rad]; the exact sign test decides


class Leg:
    """One summand: vertices (CCW), plane image, edge tangents and outward normals."""

    __slots__ = ("Q", "P", "dim", "T", "W", "Wn", "t", "theta", "order")

    def __init__(self, Q: Array, P: Array, dim: int, z: Array | None) -> None:
        self.Q, self.P, self.dim = Q, P, dim
        if dim == 2:
            assert z is not None
            t = np.roll(z, -1, axis=0) - z  # in-plane tangents (CCW)
            self.t = t
            self.T = t @ P.T  # = roll(Q) − Q
            self.W = np.stack([t[:, 1], -t[:, 0]], axis=1) @ P.T  # outward (t_y, −t_x)
            th = np.arctan2(t[:, 1], t[:, 0])
            self.order = np.argsort(th)
            self.theta = th[self.order]
        elif dim == 1:
            self.T = (Q[1] - Q[0])[None, :]
            self.W = None
            self.t = None
        else:
            self.T = np.zeros((0, 6))
            self.W = None
            self.t = None
        nrm = np.linalg.norm(self.T, axis=1)
        self.T = self.T / np.where(nrm > 0, nrm, 1.0)[:, None]
        self.Wn = np.linalg.norm(self.W, axis=1) if self.W is not None else None


class RowSink:
    """Collects the facet rows (normals ``a``, offsets ``b``)."""

    p = np.zeros(6)  #: slacks are taken against the origin: slack = b

    def __init__(self) -> None:
        self.parts: list[tuple[Array, Array]] = []

    def add(self, a: Array, b: Array) -> None:
        self.parts.append((a, b))

    def add_slack(self, a: Array, slack: Array) -> None:
        self.parts.append((a, slack))


class MarginSink:
    """Running minima of the three margins over the rows (eq. 46; as ``margins_from_hrep``
    on the unit rows, without building them): ζ with moments scaled by ``r_p``, ζ_f, ζ_τ."""

    def __init__(self, p: Array, r_p: float) -> None:
        self.p, self.r = p, float(r_p)
        self.zeta = self.zeta_f = self.zeta_tau = math.inf
        self.rows = 0

    def add(self, a: Array, b: Array) -> None:
        self.add_slack(a, b - a @ self.p)

    def add_slack(self, a: Array, slack: Array) -> None:
        """Rows given by their slack ``b − a·p`` at this sink's ``p``."""
        an = np.sqrt(np.einsum("kj,kj->k", a, a))
        ok = an > 1e-12  # degenerate normals (unit edge vectors give |a| <= 1)
        if not ok.all():
            a, slack, an = a[ok], slack[ok], an[ok]
        if not a.shape[0]:
            return
        self.rows += a.shape[0]
        nf = np.sqrt(np.einsum("kj,kj->k", a[:, 0:3], a[:, 0:3]))
        nm = np.sqrt(np.einsum("kj,kj->k", a[:, 3:6], a[:, 3:6]))
        self.zeta = min(self.zeta, float(np.min(slack / np.sqrt(nf * nf + (self.r * nm) ** 2))))
        mf, mm = nf > 1e-9 * an, nm > 1e-9 * an  # the unit rows' 1e-9
        if mf.any():
            self.zeta_f = min(self.zeta_f, float(np.min(slack[mf] / nf[mf])))
        if mm.any():
            self.zeta_tau = min(self.zeta_tau, float(np.min(slack[mm] / nm[mm])))


def _complement(M: Array) -> Array | None:
    """Orthonormal basis (6, 6−r) of the complement of the rows of ``M`` (None if dependent)."""
    _, s, vt = np.linalg.svd(M)
    if s.size and s[-1] <= 1e-10 * s[0]:
        return None
    return vt[M.shape[0]:].T


def _sign_masks(s: Array, scale: Array) -> tuple[Array, Array]:
    """Old-code tolerance: keep ``+a`` where ``s > −tol``, ``−a`` where ``s < tol``."""
    return s > -scale, s < scale


def _support_rows(a: Array, legs: list[Leg], faces: dict[int, Array], planes: tuple[int, ...]) -> Array:
    """``b`` from the faces: the chosen edges' start vertex, a plane's first vertex, a vertex leg's maximum."""
    b = np.zeros(a.shape[0])
    for i, L in enumerate(legs):
        if i in faces:
            b += np.einsum("kj,kj->k", a, L.Q[faces[i]])
        elif i in planes:
            b += a @ L.Q[0]
        elif L.Q.shape[0]:
            b += (a @ L.Q.T).max(axis=1)
    return b


def _two_planes(legs: list[Leg], out: RowSink | MarginSink) -> None:
    """Pattern (2, 2, 1): the normal is in the 2-D complement of two planes."""
    n = len(legs)
    for j, k in itertools.combinations(range(n), 2):
        if legs[j].dim != 2 or legs[k].dim != 2:
            continue
        C = _complement(np.vstack([legs[j].P.T, legs[k].P.T]))
        if C is None:
            continue
        for l in range(n):
            L = legs[l]
            if l in (j, k) or L.dim < 1:
                continue
            tau = L.T @ C  # (E, 2)
            y = tau @ _J.T  # rot90
            a = y @ C.T
            e = np.arange(L.T.shape[0])
            if L.W is not None:
                s = np.einsum("kj,kj->k", a, L.W)
                pos, neg = _sign_masks(s, 1e-9 * np.linalg.norm(L.W, axis=1))
            else:
                pos = neg = np.ones(e.shape[0], dtype=bool)
            a = np.vstack([a[pos], -a[neg]])
            e = np.concatenate([e[pos], e[neg]])
            if a.shape[0]:
                out.add(a, _support_rows(a, legs, {l: e}, (j, k)))


def _one_plane(legs: list[Leg], out: RowSink | MarginSink) -> None:
    """Pattern (2, 1, 1, 1): the normal is in the 4-D complement of one plane.

    The sign tests of all edge triples are bivector pairings (:func:`triple_signs`,
    the same quantities ``c·W`` as the cofactor form, as matrix products); the
    normals are built only for the triples that pass."""
    n = len(legs)
    for j in range(n):
        if legs[j].dim != 2:
            continue
        C = _complement(legs[j].P.T)
        if C is None:
            continue
        others = [i for i in range(n) if i != j and legs[i].dim >= 1]
        U = {i: legs[i].T @ C for i in others}  # (E, 4) tangents in the complement
        WC = {i: (legs[i].W @ C if legs[i].W is not None else None) for i in others}
        for trio in itertools.combinations(others, 3):
            L1, L2, L3 = (legs[i] for i in trio)
            x, v, z = (U[i] for i in trio)
            shape = (x.shape[0], v.shape[0], z.shape[0])
            signs = triple_signs(x, v, z, *(WC[i] for i in trio))
            pos = np.ones(shape, dtype=bool)
            neg = np.ones(shape, dtype=bool)
            for ax, (L, s) in enumerate(zip((L1, L2, L3), signs)):
                if s is None:
                    continue
                bs = [1, 1, 1]
                bs[ax] = shape[ax]
                p_, n_ = _sign_masks(s, 1e-9 * np.linalg.norm(L.W, axis=1).reshape(bs))
                pos &= p_
                neg &= n_
            idx_p = np.nonzero(pos)
            idx_n = np.nonzero(neg)
            if not (idx_p[0].size or idx_n[0].size):
                continue
            a = np.vstack([cofactor4(x[idx_p[0]], v[idx_p[1]], z[idx_p[2]]) @ C.T,
                           -(cofactor4(x[idx_n[0]], v[idx_n[1]], z[idx_n[2]]) @ C.T)])
            faces = {trio[m]: np.concatenate([idx_p[m], idx_n[m]]) for m in range(3)}
            out.add(a, _support_rows(a, legs, faces, (j,)))


def _runs(theta: Array, lo: Array, hi: Array) -> tuple[Array, Array, Array, Array, Array]:
    """Start index (into the tripled sorted angles ``th2``) and count of the angles in
    [lo, hi] (mod 2π), with the interval ends ``base``, ``top`` in ``th2``'s frame."""
    E = theta.shape[0]
    t0 = theta[0]
    base = t0 + np.mod(lo - t0, 2.0 * math.pi)
    top = base + (hi - lo)
    th2 = np.concatenate([theta, theta + 2.0 * math.pi, theta + 4.0 * math.pi])
    start = np.searchsorted(th2, base, side="left")
    stop = np.searchsorted(th2, top, side="right")
    cnt = np.clip(stop - start, 0, E)
    return start, cnt, base, top, th2


def _five_edges(legs: list[Leg], out: RowSink | MarginSink) -> None:  # noqa: C901
    """Pattern (1, 1, 1, 1, 1) with the fifth edge found by angular runs (module docstring)."""
    n = len(legs)
    usable = [i for i in range(n) if legs[i].dim >= 1]
    for five in itertools.combinations(usable, 5):
        # the fifth leg: a polygon with the most edges (its runs save the most)
        poly = [i for i in five if legs[i].dim == 2]
        if poly:
            last = max(poly, key=lambda i: legs[i].T.shape[0])
            rest = sorted((i for i in five if i != last), key=lambda i: legs[i].T.shape[0])
            _five_runs(legs, rest, last, out)
        else:
            _five_direct(legs, list(five), out)


def _bounds_exceed(A: Array, f: Array, out: MarginSink) -> Array:
    """For normals ``A`` (..., m, 6) spanning a cone and lower bounds ``f = A·v`` (..., m) of their
    slacks: True where every margin's bound (the minimum over the m rays of ``f/‖A‖``,
    quasi-concavity) is above ``out``'s current minimum by more than the sign tests' tolerances."""
    res = np.zeros(f.shape[:-1], dtype=bool)
    if not (math.isfinite(out.zeta) and math.isfinite(out.zeta_f) and math.isfinite(out.zeta_tau)):
        return res
    lead = f.shape[:-1]
    A, f = A.reshape(-1, *A.shape[-2:]), f.reshape(-1, f.shape[-1])
    idx = np.nonzero(np.all(f >= 0.0, axis=-1))[0]
    for which, best in ((0, out.zeta), (1, out.zeta_f), (2, out.zeta_tau)):  # ζ first: it decides most
        if not idx.size:
            break
        a_, f_ = A[idx], f[idx]
        nf2 = np.einsum("kmd,kmd->km", a_[..., 0:3], a_[..., 0:3])
        nm2 = np.einsum("kmd,kmd->km", a_[..., 3:6], a_[..., 3:6])
        norm = np.sqrt(nf2 + (out.r * out.r) * nm2) if which == 0 else np.sqrt(nf2 if which == 1 else nm2)
        # min over rays of f/‖·‖ > t  ⟺  f > t‖·‖ at every ray (f >= 0; a zero norm is an infinite ratio)
        t = best + 1e-6 * abs(best) + 1e-9
        idx = idx[np.all((f_ > t * norm) | ((norm == 0.0) & (f_ > 0.0)), axis=-1)]
    res = res.reshape(-1)
    res[idx] = True
    return res.reshape(lead)


def _prefix_may_lower(legs: list[Leg], three: list[int], gi: list[Array], gammas: list[Array],
                      out: MarginSink) -> tuple[Array, dict[int, Array] | None]:
    """Prefixes (three edges) whose extensions may have a margin below ``out``'s current minima.

    A facet extending the prefix has its normal in the cone where the three edges are
    faces (orthogonal to ``T₁, T₂, T₃``, ``a·W_k >= 0``: a simplicial cone, its rays
    ``ρ_i ⊥ T₁, T₂, T₃, W_j, W_k`` from ``γ_j = α∧W_j``), so its slack is ``h(a) − a·p >= a·v``
    with ``v = Σ_k q_k + Σ_j x_j − p`` (``q_k`` the edges' start vertices, exact; ``x_j``
    any point of every other leg, here its support point at the cone's centre:
    ``h_j(a) >= a·x_j``). ``a·v / ‖a‖`` is quasi-concave on the cone where ``a·v >= 0``
    (linear over a (semi)norm), so its minimum is at a ray: a prefix is skipped only if
    all three margins' bounds at the rays exceed the current minima (:func:`_bounds_exceed`).
    Also returns the points ``x_j`` (the rows' and facets' bounds swap them for the faces
    they know)."""
    K3 = gi[0].shape[0]
    keep = np.ones(K3, dtype=bool)
    if K3 == 0 or any(legs[i].W is None for i in three) or not math.isfinite(out.zeta):
        return keep, None
    W = [legs[i].W[gi[m]] for m, i in enumerate(three)]
    rho = np.stack([ray(gammas[(i + 1) % 3], W[(i + 2) % 3]) for i in range(3)], axis=1)
    det = np.einsum("kd,kd->k", rho[:, 0], W[0])  # = ρ_i·W_i for every i (cyclic)
    # |proj_N W_k| = |α∧W_k| (α unit): the old scale |o₁||o₂||o₃|
    scale = np.prod([np.sqrt(np.einsum("kj,kj->k", gm, gm)) for gm in gammas], axis=0)
    pointed = np.abs(det) > 1e-6 * scale
    A = rho * np.sign(det)[:, None, None]
    A = A / np.maximum(np.linalg.norm(A, axis=2), 1e-300)[:, :, None]
    a0 = A.sum(axis=1)
    v = legs[three[0]].Q[gi[0]] + legs[three[1]].Q[gi[1]] + legs[three[2]].Q[gi[2]] - out.p
    xs = {j: L.Q[np.argmax(a0 @ L.Q.T, axis=1)] for j, L in enumerate(legs) if j not in three and L.Q.shape[0]}
    for x in xs.values():
        v = v + x
    f = np.einsum("kid,kd->ki", A, v)  # (K3, 3)
    return ~(pointed & _bounds_exceed(A, f, out)), xs


def _five_runs(legs: list[Leg], rest: list[int], last: int, out: RowSink | MarginSink) -> None:
    three, l4 = rest[:3], rest[3]
    L4, L5 = legs[l4], legs[last]
    g = np.meshgrid(*[np.arange(legs[i].T.shape[0]) for i in three], indexing="ij")
    gi = [ix.ravel() for ix in g]
    # α = T₁∧T₂∧T₃ and γ_m = α∧W_m of each prefix (onboard/wrench/wedge.py), α unit: every
    # determinant below is then the old code's value in an orthonormal basis of the prefix's
    # complement N (up to its orientation, which only swaps σ)
    alpha, gam = grid_prefix(*(legs[i].T for i in three), [legs[i].W for i in three])
    va = np.sqrt(np.einsum("kj,kj->k", alpha, alpha))
    ok = np.nonzero(va > 1e-9)[0]  # independent prefix tangents
    gi = [ix[ok] for ix in gi]
    alpha = alpha[ok] / va[ok][:, None]
    gammas = [gm[ok] / va[ok][:, None] for gm in gam if gm is not None]
    xs = None
    if isinstance(out, MarginSink) and len(gammas) == 3:  # only the minima are wanted: skip prefixes that cannot lower them
        may, xs = _prefix_may_lower(legs, three, gi, gammas, out)
        if xs is not None and not may.all():
            gi = [ix[may] for ix in gi]
            alpha = alpha[may]
            xs = {j: x[may] for j, x in xs.items()}
            gammas = [gm[may] for gm in gammas]
    K3 = alpha.shape[0]
    if K3 == 0:
        return
    E4 = L4.T.shape[0]
    P5 = L5.P  # (6, 2)
    T4 = L4.T  # (E4, 6)
    # rows = (prefix, e4); half-plane normals g (K3, E4, 2) on the fifth tangent t:
    # prefix legs: det[T₁;T₂;T₃;W_m;T₄;P₅c] = ⟨γ_m, T₄∧P₅c⟩; fourth leg: α·⋆(T₄∧P₅c∧W₄)
    TP = bivectors(T4[:, None, :], P5.T[None, :, :]).reshape(E4 * 2, 15)  # T₄∧P₅c
    hs = [pair42(gm, TP).reshape(K3, E4, 2) for gm in gammas]
    if L4.W is not None:
        B = minors3(np.stack([np.broadcast_to(T4[:, None], (E4, 2, 6)), np.broadcast_to(P5.T[None], (E4, 2, 6)),
                              np.broadcast_to(L4.W[:, None], (E4, 2, 6))], axis=2))  # (E4, 2, 20)
        hs.append((alpha @ dual3(B).reshape(E4 * 2, 20).T).reshape(K3, E4, 2))
    # the normal is linear in the fifth tangent: a = σ Σ_c t_c M_row[c], M_row[c, m] = det[T₁;T₂;T₃;T₄;P₅c;e_m]
    eye = np.broadcast_to(np.eye(6)[None, None], (E4, 2, 6, 6))
    B = minors3(np.stack([np.broadcast_to(T4[:, None, None], (E4, 2, 6, 6)),
                          np.broadcast_to(P5.T[None, :, None], (E4, 2, 6, 6)), eye], axis=3))  # (E4, 2, 6, 20)
    Mrow = (alpha @ dual3(B).reshape(E4 * 12, 20).T).reshape(K3 * E4, 2, 6)  # [row, c, m]
    # the prefix's and the fourth edge's face vertices, minus the sink's point: slack = a·(D + Q5[f]) + vertex legs
    Dk = legs[three[0]].Q[gi[0]] + legs[three[1]].Q[gi[1]] + legs[three[2]].Q[gi[2]] - out.p  # (K3, 6)
    Drow = (Dk[:, None, :] + L4.Q[None, :E4, :]).reshape(K3 * E4, 6)
    others = [i for i in range(len(legs)) if i not in (*three, l4, last)]
    Vrow = Xv = None
    if xs is not None:  # lower bounds of the slacks: a·(Vrow) on a row, a·(Drow + Q₅[f] + Xv) for a facet
        Xv = sum((xs[i] for i in others if i in xs), np.zeros((K3, 6)))
        Vrow = (Drow.reshape(K3, E4, 6) + (Xv + xs[last])[:, None, :]).reshape(K3 * E4, 6)
    # fifth leg's own condition: sign(σ) = −sign(d5), d5 = det[T₁;T₂;T₃;T₄;P₅₀;P₅₁]
    d5 = alpha @ dual3(minors3(np.stack([T4, np.broadcast_to(P5[:, 0], (E4, 6)), np.broadcast_to(P5[:, 1], (E4, 6))],
                                        axis=1))).T  # (K3, E4)
    # its scale: |α∧P₅₀∧P₅₁| (the old |c4||b1×b2| with |c4| <= 1: a wider near-zero band, checked exactly)
    nb = alpha @ dual3(minors3(np.stack([np.broadcast_to(P5[:, 0], (6, 6)), np.broadcast_to(P5[:, 1], (6, 6)),
                                         np.eye(6)], axis=1))).T  # (K3, 6)
    scale5 = np.broadcast_to(np.sqrt(np.einsum("km,km->k", nb, nb))[:, None], (K3, E4))
    rows_k, rows_e = np.nonzero(np.ones((K3, E4), dtype=bool))
    hs = [h.reshape(-1, 2) for h in hs]
    gcut = [1e-12 * max(float(np.sqrt(np.einsum("kd,kd->k", h, h)).max(initial=0.0)), 1e-300) for h in hs]
    d5f, sc5f = d5.ravel(), scale5.ravel()
    for sigma in (1.0, -1.0):
        # σ admissible for the fifth leg (both near zero: the exact test decides); only those rows
        r0 = np.nonzero(-sigma * d5f > -1e-9 * sc5f)[0]
        if not r0.size:
            continue
        robust_row = -sigma * d5f[r0] > 1e-6 * sc5f[r0]  # the fifth leg's sign is safe
        ang, valid = [], []
        for h, cut in zip(hs, gcut):  # a (nearly) zero g leaves t free: no half-plane (the exact test decides)
            g = sigma * h[r0]
            gn = np.sqrt(np.einsum("kd,kd->k", g, g))
            ang.append(np.arctan2(g[:, 1], g[:, 0]))
            valid.append(gn > cut)
        ref = np.zeros(r0.size)
        anyv = np.zeros(r0.size, dtype=bool)
        for an, va in zip(reversed(ang), reversed(valid)):  # the first valid condition is the reference
            ref = np.where(va, an, ref)
            anyv |= va
            robust_row &= va
        lo = np.where(anyv, -math.pi / 2, -math.pi)
        hi = np.where(anyv, math.pi / 2, math.pi)
        for an, va in zip(ang, valid):
            d = np.mod(an - ref + math.pi, 2.0 * math.pi) - math.pi
            lo = np.where(va, np.maximum(lo, d - math.pi / 2), lo)
            hi = np.where(va, np.minimum(hi, d + math.pi / 2), hi)
        lo, hi = ref + lo - _ANGLE_SLACK, ref + hi + _ANGLE_SLACK
        keep = np.nonzero(hi > lo)[0]
        if not keep.size:
            continue
        r = r0[keep]
        lo, hi, robust_row = lo[keep], hi[keep], robust_row[keep]
        if Vrow is not None:  # the row's normals σ M t, t in [lo, hi]: bounds at the two ends (as the prefix's)
            Mr = Mrow[r]
            ends = np.stack([np.cos(lo), np.sin(lo), np.cos(hi), np.sin(hi)], axis=1).reshape(-1, 2, 2)
            ends = sigma * np.matmul(ends, Mr)  # (R, 2 ends, 6)
            skip = (hi - lo < math.pi - 1e-6) & _bounds_exceed(ends, np.einsum("kmd,kd->km", ends, Vrow[r]), out)
            if skip.any():
                sel = np.nonzero(~skip)[0]
                if not sel.size:
                    continue
                r, lo, hi, robust_row = r[sel], lo[sel], hi[sel], robust_row[sel]
        start, cnt, base, top, th2 = _runs(L5.theta, lo, hi)
        tot = int(cnt.sum())
        if tot == 0:
            continue
        rr = np.repeat(r, cnt)
        pos = np.repeat(start, cnt) + np.arange(tot) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        f = L5.order[pos % L5.theta.shape[0]]
        kk, ee = rows_k[rr], rows_e[rr]
        a = np.einsum("kcd,kc->kd", Mrow[rr], sigma * L5.t[f])
        an = np.sqrt(np.einsum("kj,kj->k", a, a))
        keep2 = an > 1e-9  # the old code's non-degenerate normals
        # A tangent well inside its run satisfies every half-plane with a clear margin, so the
        # old code's sign tests (tolerance 1e-9) pass; they are run on the others only.
        th = th2[pos]
        safe = np.repeat(robust_row, cnt) & (th - np.repeat(base, cnt) > 1e-6) & (np.repeat(top, cnt) - th > 1e-6)
        check = np.nonzero(~safe)[0]
        if check.size:
            ac, anc = a[check], an[check]
            ok = np.ones(check.size, dtype=bool)
            for i, ix in ((three[0], gi[0][kk[check]]), (three[1], gi[1][kk[check]]), (three[2], gi[2][kk[check]]),
                          (l4, ee[check]), (last, f[check])):
                L = legs[i]
                if L.W is None:
                    continue
                s_ = np.einsum("kj,kj->k", ac, L.W[ix])
                ok &= s_ > -1e-9 * anc * L.Wn[ix]
            keep2[check] &= ok
        if not keep2.all():
            if not keep2.any():
                continue
            a = a[keep2]
            rr, f = rr[keep2], f[keep2]
        slack = np.einsum("kj,kj->k", a, Drow[rr] + L5.Q[f])
        if Xv is not None and others:  # skip the facets whose bound (vertex legs at x_j) exceeds the minima
            ks = rr // E4
            lb = slack + np.einsum("kj,kj->k", a, Xv[ks])
            sel = np.nonzero(~_bounds_exceed(a[:, None, :], lb[:, None], out))[0]
            if sel.size < a.shape[0]:
                if not sel.size:
                    continue
                a, slack = a[sel], slack[sel]
        for i in others:  # legs at a vertex: their support value
            if legs[i].Q.shape[0]:
                slack += (a @ legs[i].Q.T).max(axis=1)
        out.add_slack(a, slack)


def _five_direct(legs: list[Leg], five: list[int], out: RowSink | MarginSink) -> None:
    """All five legs are segments or mixed without a polygon to run over: every combination."""
    g = np.meshgrid(*[np.arange(legs[i].T.shape[0]) for i in five], indexing="ij")
    gi = [ix.ravel() for ix in g]
    M = np.stack([legs[i].T[ix] for i, ix in zip(five, gi)], axis=1)  # (K, 5, 6)
    K = M.shape[0]
    a = np.empty((K, 6))
    cols = np.arange(6)
    for j in range(6):
        a[:, j] = (-1.0) ** j * np.linalg.det(M[:, :, cols != j])
    pos = np.linalg.norm(a, axis=1) > 1e-9
    neg = pos.copy()
    for i, ix in zip(five, gi):
        L = legs[i]
        if L.W is None:
            continue
        s = np.einsum("kj,kj->k", a, L.W[ix])
        tol = 1e-9 * np.linalg.norm(a, axis=1) * np.linalg.norm(L.W[ix], axis=1)
        pos &= s > -tol
        neg &= s < tol
    a2 = np.vstack([a[pos], -a[neg]])
    if a2.shape[0]:
        faces = {i: np.concatenate([ix[pos], ix[neg]]) for i, ix in zip(five, gi)}
        out.add(a2, _support_rows(a2, legs, faces, ()))


def _legs(mapped: list[Array], planes: list[Array], dims: list[int], zs: list[Array | None]) -> list[Leg] | None:
    legs = [Leg(Q, P, d, z if d == 2 else None) for Q, P, d, z in zip(mapped, planes, dims, zs)]
    gens = [L.P.T for L in legs if L.dim == 2] + [L.T for L in legs if L.dim == 1]
    if not gens or np.linalg.matrix_rank(np.vstack(gens), tol=1e-9) < 6:
        return None
    return legs


def _enumerate(legs: list[Leg], out: RowSink | MarginSink) -> None:
    _two_planes(legs, out)
    _one_plane(legs, out)
    _five_edges(legs, out)


def facet_rows(mapped: list[Array], planes: list[Array], dims: list[int], zs: list[Array | None]) -> tuple[Array, Array] | None:
    """Unit facet normals ``A`` (K, 6) and offsets ``b`` of ``⊕ conv(mapped[i])``;
    None if the sum is not full-dimensional (then every margin is 0)."""
    legs = _legs(mapped, planes, dims, zs)
    if legs is None:
        return None
    sink = RowSink()
    _enumerate(legs, sink)
    if not sink.parts:
        return np.zeros((0, 6)), np.zeros(0)
    a = np.vstack([o[0] for o in sink.parts])
    b = np.concatenate([o[1] for o in sink.parts])
    nrm = np.linalg.norm(a, axis=1)
    keep = nrm > 1e-12 * max(float(nrm.max(initial=0.0)), 1e-300)
    return a[keep] / nrm[keep][:, None], b[keep] / nrm[keep]


def facet_margins(mapped: list[Array], planes: list[Array], dims: list[int], zs: list[Array | None],
                  p: Array, r_p: float) -> tuple[float, float, float] | None:
    """(ζ, ζ_f, ζ_τ) of point ``p`` over the facets, without building the H-rep
    (``margins_from_hrep`` of :func:`facet_rows`); None if not full-dimensional."""
    legs = _legs(mapped, planes, dims, zs)
    if legs is None:
        return None
    sink = MarginSink(p, r_p)
    _enumerate(legs, sink)
    return sink.zeta, sink.zeta_f, sink.zeta_tau
