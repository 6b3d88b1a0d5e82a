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
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import NDArray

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


def _cofactor4(u: Array, v: Array, w: Array) -> Array:
    """Vectors of R⁴ orthogonal to u, v, w (broadcast), the generalised cross product."""
    p01 = v[..., 0] * w[..., 1] - v[..., 1] * w[..., 0]
    p02 = v[..., 0] * w[..., 2] - v[..., 2] * w[..., 0]
    p03 = v[..., 0] * w[..., 3] - v[..., 3] * w[..., 0]
    p12 = v[..., 1] * w[..., 2] - v[..., 2] * w[..., 1]
    p13 = v[..., 1] * w[..., 3] - v[..., 3] * w[..., 1]
    p23 = v[..., 2] * w[..., 3] - v[..., 3] * w[..., 2]
    n0 = u[..., 1] * p23 - u[..., 2] * p13 + u[..., 3] * p12
    n1 = -(u[..., 0] * p23 - u[..., 2] * p03 + u[..., 3] * p02)
    n2 = u[..., 0] * p13 - u[..., 1] * p03 + u[..., 3] * p01
    n3 = -(u[..., 0] * p12 - u[..., 1] * p02 + u[..., 2] * p01)
    return np.stack([n0, n1, n2, n3], axis=-1)


def _one_plane(legs: list[Leg], out: RowSink | MarginSink) -> None:
    """Pattern (2, 1, 1, 1): the normal is in the 4-D complement of one plane."""
    n = len(legs)
    for j in range(n):
        if legs[j].dim != 2:
            continue
        C = _complement(legs[j].P.T)
        if C is None:
            continue
        others = [i for i in range(n) if i != j and legs[i].dim >= 1]
        for trio in itertools.combinations(others, 3):
            L1, L2, L3 = (legs[i] for i in trio)
            u = (L1.T @ C)[:, None, None, :]
            v = (L2.T @ C)[None, :, None, :]
            w = (L3.T @ C)[None, None, :, :]
            nc = _cofactor4(u, v, w)  # (E1, E2, E3, 4)
            shape = nc.shape[:3]
            pos = np.ones(shape, dtype=bool)
            neg = np.ones(shape, dtype=bool)
            cond = False
            for ax, L in enumerate((L1, L2, L3)):
                if L.W is None:
                    continue
                cond = True
                wc = L.W @ C  # (E, 4)
                bs = [1, 1, 1]
                bs[ax] = wc.shape[0]
                s = np.einsum("...j,...j->...", nc, wc.reshape(*bs, 4))
                p_, n_ = _sign_masks(s, 1e-9 * np.linalg.norm(L.W, axis=1).reshape(bs))
                pos &= p_
                neg &= n_
            if not cond:
                pos = np.ones(shape, dtype=bool)
                neg = np.ones(shape, dtype=bool)
            idx_p = np.nonzero(pos)
            idx_n = np.nonzero(neg)
            a = np.vstack([nc[idx_p] @ C.T, -(nc[idx_n] @ C.T)])
            if not a.shape[0]:
                continue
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


def _prefix(legs: list[Leg], three: list[int]) -> tuple[list[Array], Array, Array]:
    g = np.meshgrid(*[np.arange(legs[i].T.shape[0]) for i in three], indexing="ij")
    gi = [ix.ravel() for ix in g]
    M3 = np.stack([legs[i].T[ix] for i, ix in zip(three, gi)], axis=1)  # (K3, 3, 6)
    _, s, vt = np.linalg.svd(M3)
    N = np.transpose(vt[:, 3:, :], (0, 2, 1))  # (K3, 6, 3)
    ok = s[:, 2] > 1e-9 * s[:, 0]
    return gi, N, ok


def _five_runs(legs: list[Leg], rest: list[int], last: int, out: RowSink | MarginSink) -> None:
    three, l4 = rest[:3], rest[3]
    gi, N, ok = _prefix(legs, three)
    gi = [ix[ok] for ix in gi]
    N = N[ok]
    K3 = N.shape[0]
    if K3 == 0:
        return
    L4, L5 = legs[l4], legs[last]
    E4 = L4.T.shape[0]
    # rows = (prefix, e4)
    c4 = np.einsum("kjc,ej->kec", N, L4.T)  # (K3, E4, 3)
    B5 = np.einsum("kjc,jd->kcd", N, L5.P)  # (K3, 3, 2): N^T P_5
    hs = []  # half-plane normals g (K3, E4, 2) on the fifth tangent t
    for m, i in enumerate(three):
        L = legs[i]
        if L.W is None:
            continue
        o = np.einsum("kjc,kj->kc", N, L.W[gi[m]])  # (K3, 3)
        oc = np.cross(o[:, None, :], c4)  # (K3, E4, 3)
        hs.append(np.einsum("kec,kcd->ked", oc, B5))
    if L4.W is not None:
        o4 = np.einsum("kjc,ej->kec", N, L4.W)  # (K3, E4, 3)
        hs.append(np.einsum("kec,kcd->ked", np.cross(o4, c4), B5))
    # the normal is linear in the fifth tangent: a = σ N [c4]x B5 t =: σ M_row t, (K3·E4, 6, 2)
    cB = np.cross(c4[:, :, None, :], np.transpose(B5, (0, 2, 1))[:, None, :, :])  # (K3, E4, 2, 3)
    Mrow = np.einsum("kjc,kedc->kejd", N, cB).reshape(K3 * E4, 6, 2)
    # the prefix's and the fourth edge's face vertices, minus the sink's point: slack = a·(D + Q5[f]) + vertex legs
    Dk = legs[three[0]].Q[gi[0]] + legs[three[1]].Q[gi[1]] + legs[three[2]].Q[gi[2]] - out.p  # (K3, 6)
    Drow = (Dk[:, None, :] + L4.Q[None, :E4, :]).reshape(K3 * E4, 6)
    others = [i for i in range(len(legs)) if i not in (*three, l4, last)]
    nb = np.cross(B5[:, :, 0], B5[:, :, 1])  # (K3, 3): b1 × b2
    d5 = np.einsum("kec,kc->ke", c4, nb)  # fifth leg's own condition: sign(σ) = −sign(d5)
    scale5 = np.linalg.norm(c4, axis=2) * np.linalg.norm(nb, axis=1)[:, None]
    rows_k, rows_e = np.nonzero(np.ones((K3, E4), dtype=bool))
    for sigma in (1.0, -1.0):
        # σ admissible for the fifth leg (both near zero: the exact test decides)
        allow = (-sigma * d5 > -1e-9 * scale5).ravel()
        if not allow.any():
            continue
        R = K3 * E4
        robust_row = (-sigma * d5 > 1e-6 * scale5).ravel()  # the fifth leg's sign is safe
        ang, valid = [], []
        for h in hs:  # a (nearly) zero g leaves t free: no half-plane (the exact test decides)
            g = sigma * h.reshape(-1, 2)
            gn = np.linalg.norm(g, axis=1)
            ang.append(np.arctan2(g[:, 1], g[:, 0]))
            valid.append(gn > 1e-12 * max(float(gn.max(initial=0.0)), 1e-300))
        ref = np.zeros(R)
        anyv = np.zeros(R, dtype=bool)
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
        keep = allow & (hi > lo)
        if not keep.any():
            continue
        r = np.nonzero(keep)[0]
        start, cnt, base, top, th2 = _runs(L5.theta, lo[r], hi[r])
        tot = int(cnt.sum())
        if tot == 0:
            continue
        rr = np.repeat(r, cnt)
        pos = np.repeat(start, cnt) + np.arange(tot) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        f = L5.order[pos % L5.theta.shape[0]]
        kk, ee = rows_k[rr], rows_e[rr]
        a = np.einsum("kdc,kc->kd", Mrow[rr], sigma * L5.t[f])
        an = np.sqrt(np.einsum("kj,kj->k", a, a))
        keep2 = an > 1e-9  # the old code's non-degenerate normals
        # A tangent well inside its run satisfies every half-plane with a clear margin, so the
        # old code's sign tests (tolerance 1e-9) pass; they are run on the others only.
        th = th2[pos]
        safe = np.repeat(robust_row[r], cnt) & (th - np.repeat(base, cnt) > 1e-6) & (np.repeat(top, cnt) - th > 1e-6)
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
