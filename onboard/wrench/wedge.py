"""Exterior algebra of R⁴ for the facet sign tests (pure math, broadcast over leading axes).

A facet normal orthogonal to three vectors ``x, v, z`` of R⁴ is their
generalised cross product ``c = ⋆(x ∧ v ∧ z)`` (:func:`cofactor4`), and its
sign test against a fourth vector ``y`` is ``c·y = det[y; x; v; z]``. By the
Laplace expansion along the first two rows this is a pairing of two
bivectors, ``det[y; x; v; z] = ⟨y ∧ x, v ∧ z⟩`` (:func:`wedge4`,
:func:`dual4`), so the sign tests of all ``E₁·E₂·E₃`` edge triples of three
legs are matrix products ``(E₁, 6) @ (6, E₂·E₃)`` — the normals themselves
are then built only for the triples that pass (the facets).
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_DUAL_IDX = [5, 4, 3, 2, 1, 0]
_DUAL_SIGN = np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0])


def wedge4(a: Array, b: Array) -> Array:
    """Bivector ``a ∧ b`` of vectors of R⁴, components (01, 02, 03, 12, 13, 23) on the last axis."""
    a0, a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    b0, b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([a0 * b1 - a1 * b0, a0 * b2 - a2 * b0, a0 * b3 - a3 * b0,
                     a1 * b2 - a2 * b1, a1 * b3 - a3 * b1, a2 * b3 - a3 * b2], axis=-1)


def dual4(p: Array) -> Array:
    """``⋆p`` with ``⟨m, p⟩ = m · ⋆p = det[y; x; v; z]`` for ``m = y ∧ x``, ``p = v ∧ z``."""
    return p[..., _DUAL_IDX] * _DUAL_SIGN


def cofactor4(u: Array, v: Array, w: Array) -> Array:
    """Vectors of R⁴ orthogonal to u, v, w (broadcast): ``c·y = det[y; u; v; w]``."""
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


def triple_signs(x: Array, v: Array, z: Array, wx: Array | None, wv: Array | None, wz: Array | None
                 ) -> tuple[Array | None, Array | None, Array | None]:
    """Sign tests ``c·w`` of every triple ``c = cofactor4(x[i], v[j], z[k])`` against
    the vectors ``wx[i]``, ``wv[j]``, ``wz[k]`` (None: no test), each (…, E₁, E₂, E₃).

    ``x, wx``: (…, E₁, 4); ``v, wv``: (…, E₂, 4); ``z, wz``: (…, E₃, 4); leading axes batch.
    ``c·wx = ⟨wx∧x, v∧z⟩``, ``c·wv = −⟨wv∧v, x∧z⟩``, ``c·wz = ⟨wz∧z, x∧v⟩`` (module docstring).
    """
    e1, e2, e3 = x.shape[-2], v.shape[-2], z.shape[-2]
    lead = x.shape[:-2]

    def pair(a: Array, b: Array) -> Array:  # (…, Ea·Eb, 6) duals of a[i] ∧ b[j], i-major
        return dual4(wedge4(a[..., :, None, :], b[..., None, :, :])).reshape(*lead, -1, 6)

    s0 = s1 = s2 = None
    if wx is not None:
        s0 = np.matmul(wedge4(wx, x), np.swapaxes(pair(v, z), -1, -2)).reshape(*lead, e1, e2, e3)
    if wv is not None:
        t = -np.matmul(wedge4(wv, v), np.swapaxes(pair(x, z), -1, -2)).reshape(*lead, e2, e1, e3)
        s1 = np.swapaxes(t, -3, -2)
    if wz is not None:
        t = np.matmul(wedge4(wz, z), np.swapaxes(pair(x, v), -1, -2)).reshape(*lead, e3, e1, e2)
        s2 = np.moveaxis(t, -3, -1)
    return s0, s1, s2


# --- R⁶: the all-edge pattern (five edges of five legs), without a basis of the complement
#
# ``det[T₁; T₂; T₃; X; Y; Z] = ⟨α, X∧Y∧Z⟩`` with ``α = T₁∧T₂∧T₃`` (generalised Laplace
# expansion along the first three rows, :func:`minors3`, :func:`dual3`), and
# ``det[T₁; T₂; T₃; W; X; Y] = ⟨γ, X∧Y⟩ = Xᵀ Δ Y`` with ``γ = α∧W`` (rows 1–4 against 5–6,
# :func:`pair42`; ``Δ`` the antisymmetric 6×6 matrix of its dual, :func:`ray`): the
# half-plane normals and the normals of every (prefix, fourth edge) row are matrix
# products of these, and α, γ of all edge triples come from the grid (:func:`grid_prefix`).

_S2 = list(itertools.combinations(range(6), 2))
_S3 = list(itertools.combinations(range(6), 3))
_S4 = list(itertools.combinations(range(6), 4))


def _parity(seq: tuple[int, ...]) -> float:
    inv = sum(1 for i in range(len(seq)) for j in range(i + 1, len(seq)) if seq[i] > seq[j])
    return -1.0 if inv % 2 else 1.0


def _complement(idx: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(i for i in range(6) if i not in idx)


_S3_ARR = np.array(_S3)
_DUAL3_IDX = np.array([_S3.index(_complement(I)) for I in _S3])
_DUAL3_SIGN = np.array([_parity(I + _complement(I)) for I in _S3])
#: γ_J = Σ_p (−1)^{3+p} W_{J_p} α_{J∖J_p}: expansion of the 4×4 minor along its last row (W)
_G4_W = np.array([list(J) for J in _S4])
_G4_A = np.array([[_S3.index(tuple(x for x in J if x != J[p])) for p in range(4)] for J in _S4])
_G4_SIGN = np.array([(-1.0) ** (3 + p) for p in range(4)])
#: Δ_ab (a < b) = parity(P^c, P) γ_{P^c}, P = (a, b)
_D_A = np.array([P[0] for P in _S2])
_D_B = np.array([P[1] for P in _S2])
_D_IDX = np.array([_S4.index(_complement(P)) for P in _S2])
_D_SIGN = np.array([_parity(_complement(P) + P) for P in _S2])


def minors3(M: Array) -> Array:
    """The 20 3×3 minors (column triples in lexicographic order) of ``M`` (…, 3, 6): ``M₀∧M₁∧M₂``."""
    X = M[..., _S3_ARR]  # (…, 3, 20, 3)
    a, b, c = X[..., 0, :, 0], X[..., 0, :, 1], X[..., 0, :, 2]
    d, e, f = X[..., 1, :, 0], X[..., 1, :, 1], X[..., 1, :, 2]
    g, h, i = X[..., 2, :, 0], X[..., 2, :, 1], X[..., 2, :, 2]
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def dual3(B: Array) -> Array:
    """``⋆B`` of trivectors (…, 20): ``α · ⋆B = det[α's three rows; B's three rows]``."""
    return B[..., _DUAL3_IDX] * _DUAL3_SIGN


def _wedge_tensor(k: int, l: int) -> Array:
    """Ω (C(6,k), C(6,l), C(6,k+l)): ``(A∧B)_K = Σ_{I,J} Ω[I,J,K] A_I B_J``."""
    bk = list(itertools.combinations(range(6), k))
    bl = list(itertools.combinations(range(6), l))
    bkl = list(itertools.combinations(range(6), k + l))
    om = np.zeros((len(bk), len(bl), len(bkl)))
    for i, I in enumerate(bk):
        for j, J in enumerate(bl):
            if not set(I) & set(J):
                om[i, j, bkl.index(tuple(sorted(I + J)))] = _parity(I + J)
    return om


_OM11, _OM12, _OM21, _OM22, _OM31 = (_wedge_tensor(1, 1), _wedge_tensor(1, 2), _wedge_tensor(2, 1), _wedge_tensor(2, 2),
                                     _wedge_tensor(3, 1))
_DUAL4_IDX = np.array([_S2.index(_complement(J)) for J in _S4])
_DUAL4_SIGN = np.array([_parity(J + _complement(J)) for J in _S4])
#: ray_m = Σ_t sign · W[other] · δ[pair]: (Δᵀ W)_m over the five pairs that hold m
_RAY_PAIR = np.array([[_S2.index(tuple(sorted((a, m)))) for a in range(6) if a != m] for m in range(6)])
_RAY_OTHER = np.array([[a for a in range(6) if a != m] for m in range(6)])
_RAY_SIGN = np.array([[1.0 if a < m else -1.0 for a in range(6) if a != m] for m in range(6)])


def grid_prefix(T1: Array, T2: Array, T3: Array, W: list[Array | None]) -> tuple[Array, list[Array | None]]:
    """``α = T₁∧T₂∧T₃`` (E₁·E₂·E₃, 20) and ``γ_m = α∧W_m`` (E₁·E₂·E₃, 15) for every edge
    triple (e₁-major, as ``np.meshgrid(..., indexing="ij")``), as matrix products over the grid:
    ``α = (T₁∧T₂)∧T₃``, ``γ₀ = (T₁∧W₁)∧(T₂∧T₃)``, ``γ₁ = −(T₁∧T₂∧W₂)∧T₃``, ``γ₂ = (T₁∧T₂)∧(T₃∧W₃)``.
    ``W[m]`` (E_m, 6) or None (no γ)."""
    e1, e2, e3 = T1.shape[0], T2.shape[0], T3.shape[0]
    P12 = np.einsum("ai,bj,ijk->abk", T1, T2, _OM11).reshape(e1 * e2, 15)
    alpha = (P12 @ np.einsum("ec,pck->pek", T3, _OM21).reshape(15, e3 * 20)).reshape(-1, 20)
    gam: list[Array | None] = [None, None, None]
    if W[0] is not None:
        Q1 = np.einsum("ai,aj,ijk->ak", T1, W[0], _OM11)  # (E1, 15)
        P23 = np.einsum("ai,bj,ijk->abk", T2, T3, _OM11).reshape(e2 * e3, 15)
        gam[0] = np.matmul(P23[None], np.einsum("ap,pqk->aqk", Q1, _OM22)).reshape(-1, 15)
    if W[1] is not None:
        Q2 = np.einsum("bi,bj,ijk->bk", T2, W[1], _OM11)  # (E2, 15)
        R12 = (T1 @ _OM12.reshape(6, -1)).reshape(e1, 15, 20)  # T₁∧(·) as a map of bivectors
        R12 = np.matmul(Q2[None], R12).reshape(e1 * e2, 20)
        gam[1] = -(R12 @ np.einsum("ec,rck->rek", T3, _OM31).reshape(20, e3 * 15)).reshape(-1, 15)
    if W[2] is not None:
        Q3 = np.einsum("ci,cj,ijk->ck", T3, W[2], _OM11)  # (E3, 15)
        gam[2] = (P12 @ np.einsum("eq,pqk->pek", Q3, _OM22).reshape(15, e3 * 15)).reshape(-1, 15)
    return alpha, gam


def pair42(gamma: Array, B2: Array) -> Array:
    """``det[T₁;T₂;T₃;W;X;Y]`` = ⟨γ, X∧Y⟩ for ``gamma`` (K, 15) and bivectors ``B2`` (M, 15): (K, M)."""
    return gamma @ (B2[:, _DUAL4_IDX] * _DUAL4_SIGN).T


def bivectors(X: Array, Y: Array) -> Array:
    """``X∧Y`` (…, 15) of vectors of R⁶ (…, 6)."""
    return np.einsum("...i,...j,ijk->...k", X, Y, _OM11)


def ray(gamma: Array, W: Array) -> Array:
    """The vector ``r`` with ``r·e_m = det[T₁;T₂;T₃;W_j;W;e_m]`` for ``gamma = α∧W_j`` (K, 15), ``W`` (K, 6)."""
    d = gamma[:, _D_IDX] * _D_SIGN  # (K, 15): δ_P, ⟨γ, X∧Y⟩ = Σ_P δ_P (X∧Y)_P = Xᵀ Δ Y
    return (W[:, _RAY_OTHER] * d[:, _RAY_PAIR] * _RAY_SIGN).sum(axis=2)
