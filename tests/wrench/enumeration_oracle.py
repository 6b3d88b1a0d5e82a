"""Today's facet enumeration (before issue 21), kept as the test oracle.

Generalised hyperplane shifting over every pattern of 5 generator directions
(plane = 2, edge = 1), ``C(n,5)·E⁵`` candidates for the all-edge pattern; the
production code (``onboard.wrench.polytope.minkowski_hrep``) must give the same
facets. Copied verbatim from ``onboard/wrench/polytope.py`` at commit 7aae9a1.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from onboard.wrench.polytope import HRep

Array = NDArray[np.float64]


def _complement(vectors: Array) -> Array:
    """Orthonormal basis (6, k) of the orthogonal complement of the rows of ``vectors``."""
    if vectors.shape[0] == 0:
        return np.eye(6)
    _, s, vt = np.linalg.svd(vectors)
    r = int(np.sum(s > 1e-10 * s[0]))
    return vt[r:].T


def _cofactor_normals(M: Array) -> Array:
    """Vector orthogonal to the k−1 rows of each (K, k−1, k) matrix (generalised cross product)."""
    K, km1, k = M.shape
    out = np.empty((K, k))
    cols = np.arange(k)
    for j in range(k):
        sub = M[:, :, cols != j]
        if km1 == 3:  # explicit 3×3 determinant (much faster than batched LU)
            a, b, c = sub[:, 0, 0], sub[:, 0, 1], sub[:, 0, 2]
            d, e, f = sub[:, 1, 0], sub[:, 1, 1], sub[:, 1, 2]
            g, h, i = sub[:, 2, 0], sub[:, 2, 1], sub[:, 2, 2]
            det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
        else:
            det = np.linalg.det(sub) if km1 > 0 else np.ones(K)
        out[:, j] = (-1.0) ** j * det
    return out


def _patterns(dims: list[int]) -> list[tuple[int, ...]]:
    """Type per summand (0 vertex, 1 edge, 2 plane), at most its own dim, summing to 5."""
    choices = [range(min(d, 2) + 1) if d >= 0 else range(1) for d in dims]
    return [p for p in itertools.product(*choices) if sum(p) == 5]


def _combo_normals(edge_sets: list[Array]) -> Array:
    """Normals in R^k orthogonal to one vector from each of the k−1 sets (all combinations).

    Returns (E_1, …, E_{k−1}, k); k = 2 or 4 (k = 6 is :func:`_signed_normals5`).
    """
    k = edge_sets[0].shape[1] if edge_sets else 0
    m = len(edge_sets)
    if m == 1:  # k = 2
        e = edge_sets[0]
        return np.stack([-e[:, 1], e[:, 0]], axis=1)
    g = np.meshgrid(*[np.arange(s.shape[0]) for s in edge_sets], indexing="ij")
    M = np.stack([s[ix.ravel()] for s, ix in zip(edge_sets, g)], axis=1)
    return _cofactor_normals(M).reshape(tuple(s.shape[0] for s in edge_sets) + (k,))


def _signed_normals5(edges: list[Array], outw: list[Array | None], tol: float = 1e-9) -> tuple[Array, Array]:
    """Facet normals orthogonal to one edge from each of 5 summands (pattern 1·1·1·1·1).

    The 6-D normal is ``N (c4 × c5)`` with ``N`` the complement of the first
    three edges and ``c4, c5`` the other two projected on it. The sign test
    (each edge must be its polygon's face in the normal's direction) is done in
    the 3-D complement coordinates, and only the normals that pass are built.
    Returns the normals (K, 6) and the chosen edge of each summand (K, 5).
    """
    g = np.meshgrid(*[np.arange(e.shape[0]) for e in edges[:3]], indexing="ij")
    gi = [ix.ravel() for ix in g]
    M3 = np.stack([e[ix] for e, ix in zip(edges[:3], gi)], axis=1)  # (K3, 3, 6)
    _, s, vt = np.linalg.svd(M3)
    N = np.transpose(vt[:, 3:, :], (0, 2, 1))  # (K3, 6, 3)
    ok3 = s[:, 2] > tol * s[:, 0]
    c4 = edges[3] @ N  # (K3, E4, 3)
    c5 = edges[4] @ N  # (K3, E5, 3)
    cr = np.cross(c4[:, :, None, :], c5[:, None, :, :])  # (K3, E4, E5, 3)
    crn = np.sqrt(np.einsum("kabj,kabj->kab", cr, cr))
    pos = np.broadcast_to(ok3[:, None, None], crn.shape).copy()
    pos &= crn > tol
    neg = pos.copy()
    for j in range(5):
        w = outw[j]
        if w is None:
            continue
        if j < 3:
            nw = np.einsum("kij,ki->kj", N, w[gi[j]])  # (K3, 3)
            sj = np.einsum("kabj,kj->kab", cr, nw)
            wn = np.linalg.norm(w[gi[j]], axis=1)[:, None, None]
        elif j == 3:
            nw = w @ N  # (K3, E4, 3)
            sj = np.einsum("kabj,kaj->kab", cr, nw)
            wn = np.linalg.norm(w, axis=1)[None, :, None]
        else:
            nw = w @ N  # (K3, E5, 3)
            sj = np.einsum("kabj,kbj->kab", cr, nw)
            wn = np.linalg.norm(w, axis=1)[None, None, :]
        lim = tol * crn * wn
        pos &= sj > -lim  # near-zero: keep both signs (valid half-spaces, see minkowski_hrep)
        neg &= sj < lim
    rows, idx = [], []
    for mask, sign in ((pos, 1.0), (neg, -1.0)):
        k, a4, a5 = np.nonzero(mask)
        if k.size:
            rows.append(sign * np.einsum("kij,kj->ki", N[k], cr[k, a4, a5]))
            idx.append(np.stack([gi[0][k], gi[1][k], gi[2][k], a4, a5], axis=1))
    if not rows:
        return np.zeros((0, 6)), np.zeros((0, 5), dtype=np.int64)
    return np.vstack(rows), np.vstack(idx)


def minkowski_hrep_oracle(mapped: list[Array], planes: list[Array], dims: list[int], zs: list[Array] | None = None) -> HRep:
    """Facets of ``⊕_i conv(mapped[i])`` in R⁶ (generalised hyperplane shifting).

    ``mapped[i]``: (m_i, 6) polygon vertices in counter-clockwise order;
    ``planes[i]``: (6, 2) image of the polygon's plane basis; ``dims[i]``: 2, 1
    or 0; ``zs[i]``: (m_i, 2) in-plane coordinates (for the outward edge normals).
    A candidate normal from a pattern is kept only if every chosen polygon edge
    is the face of its polygon in that direction (sign test), i.e. only facets.
    """
    n = len(mapped)
    dirs: list[Array] = []  # unit edge directions in R⁶
    outw: list[Array | None] = []  # R⁶ images of outward in-plane edge normals
    for i, (Q, d) in enumerate(zip(mapped, dims)):
        if d == 2:
            e = np.roll(Q, -1, axis=0) - Q
            z = zs[i] if zs is not None else None
            if z is None:
                raise ValueError("in-plane coordinates are needed for 2-D summands")
            t = np.roll(z, -1, axis=0) - z
            outw.append(np.stack([t[:, 1], -t[:, 0]], axis=1) @ planes[i].T)
        elif d == 1:
            e = (Q[1] - Q[0])[None, :]
            outw.append(None)
        else:
            e = np.zeros((0, 6))
            outw.append(None)
        nrm = np.linalg.norm(e, axis=1)
        dirs.append(e / np.where(nrm > 0, nrm, 1.0)[:, None])
    gens = [planes[i].T for i in range(n) if dims[i] == 2] + [dirs[i] for i in range(n) if dims[i] == 1]
    if not gens or np.linalg.matrix_rank(np.vstack(gens), tol=1e-9) < 6:
        return HRep(np.zeros((0, 6)), np.zeros(0), False)
    rows_a, rows_b = [], []
    for pat in _patterns(dims):
        fixed = [planes[i].T for i in range(n) if pat[i] == 2]
        C = _complement(np.vstack(fixed) if fixed else np.zeros((0, 6)))  # (6, k)
        free = [i for i in range(n) if pat[i] == 1]
        if C.shape[1] != len(free) + 1:
            continue  # planes not independent
        if len(free) == 5:  # no plane: C = I
            a, idx = _signed_normals5([dirs[i] for i in free], [outw[i] for i in free])
        else:
            a = _combo_normals([dirs[i] @ C for i in free]) @ C.T  # (E_1, …, 6)
            shape = a.shape[:-1]
            pos = np.ones(shape, dtype=bool)
            neg = np.ones(shape, dtype=bool)
            cond = False
            for ax, i in enumerate(free):
                w = outw[i]
                if w is None:
                    continue
                cond = True
                bshape = [1] * len(shape)
                bshape[ax] = w.shape[0]
                # dot each normal with the outward normal of its own edge on this axis
                sg = np.einsum("...j,...j->...", a, w.reshape(tuple(bshape) + (6,)))
                scale = 1e-9 * np.linalg.norm(w, axis=1).reshape(bshape)
                pos &= sg > -scale  # |s| ~ 0: the polygon's face is larger than the edge;
                neg &= sg < scale  # keep the (valid) half-space rather than risk losing a facet
            a = a.reshape(-1, 6)
            allidx = np.indices(shape).reshape(len(shape), -1).T
            if not cond:
                pos = neg = np.ones(a.shape[0], dtype=bool)
            pos, neg = pos.ravel(), neg.ravel()
            a = np.vstack([a[pos], -a[neg]])
            idx = np.vstack([allidx[pos], allidx[neg]])
        if a.shape[0] == 0:
            continue
        # support value from the faces: plane summands are constant on a, edge
        # summands are maximal on their chosen edge, the rest need a maximum
        b = np.zeros(a.shape[0])
        for j, i in enumerate(free):
            b += np.einsum("kj,kj->k", a, mapped[i][idx[:, j]])
        for i in range(n):
            if pat[i] == 2:
                b += a @ mapped[i][0]
            elif pat[i] == 0 and mapped[i].shape[0]:
                b += (a @ mapped[i].T).max(axis=1)
        rows_a.append(a)
        rows_b.append(b)
    a = np.vstack(rows_a)
    b = np.concatenate(rows_b)
    nrm = np.linalg.norm(a, axis=1)
    keep = nrm > 1e-12 * max(float(nrm.max(initial=0.0)), 1e-300)
    a, b = a[keep] / nrm[keep][:, None], b[keep] / nrm[keep]
    return HRep(a, b, True)
