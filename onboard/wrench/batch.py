"""Margins of many ``n = 3`` configurations at once (vectorised eq. 39 path).

Used by the leg sweeps and orientation maps: the limb-equilibrium slices of
all configurations are computed with padded arrays, the facets of each
``S = G(P_1×P_2×P_3) + c_0`` come from one batched solve with ``Gᵀ``. Any
configuration that is not generic (a vertex on a slicing plane, a slice that
is not a proper polygon, a nearly singular ``G``) is recomputed by the
general path, so the result always equals :func:`margins.margins_of`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from onboard.wrench.margins import Margins, _judge, margins_of, wrench_set
from onboard.wrench.models import WrenchProblem
from onboard.wrench.thrust_set import ThrustSet

Array = NDArray[np.float64]


def _plane_bases(U: Array) -> Array:
    """Orthonormal bases (..., 3, 2) of the planes ``uᵀx = 0`` (same rule as ``plane_basis``)."""
    un = U / np.linalg.norm(U, axis=-1, keepdims=True)
    ab = np.abs(un)
    x, y, z = un[..., 0], un[..., 1], un[..., 2]
    kx = (ab[..., 0] <= ab[..., 1]) & (ab[..., 0] <= ab[..., 2])
    ky = ~kx & (ab[..., 1] <= ab[..., 2])
    zero = np.zeros_like(x)
    b1 = np.where(
        kx[..., None], np.stack([zero, z, -y], -1),
        np.where(ky[..., None], np.stack([-z, zero, x], -1), np.stack([y, -x, zero], -1)),
    )
    b1 /= np.linalg.norm(b1, axis=-1, keepdims=True)
    b2 = np.cross(un, b1)
    return np.stack([b1, b2], axis=-1)


def batch_margins(problems: list[WrenchProblem], ats: ThrustSet) -> list[Margins]:
    """``[margins_of(wrench_set(p, ats)) for p in problems]`` for n = 3, vectorised."""
    K = len(problems)
    if K == 0:
        return []
    if any(p.A.shape[0] != 3 for p in problems):
        from onboard.wrench.margins import fast_margins

        return [fast_margins(p, ats) for p in problems]  # n > 3: facets.py / four.py, same results
    V = ats.vertices
    e0, e1 = ats.edges[:, 0], ats.edges[:, 1]
    ne = e0.shape[0]
    U = np.stack([p.u for p in problems])  # (K,3,3)
    c = np.stack([p.c for p in problems])  # (K,3)
    A = np.stack([p.A for p in problems])  # (K,3,6,3)
    P = np.stack([p.p for p in problems])  # (K,6)
    r = np.array([p.r_p for p in problems])
    uu = np.einsum("klx,klx->kl", U, U)
    un = np.sqrt(uu)
    S = (np.einsum("vx,klx->klv", V, U) - c[..., None]) / un[..., None]  # (K,3,nv)
    bad = np.any(np.abs(S) <= 1e-9 * ats.f_max, axis=(1, 2))
    sa, sb = S[..., e0], S[..., e1]  # (K,3,ne)
    cr = (sa > 0) != (sb > 0)
    m = cr.sum(axis=-1)  # (K,3)
    bad |= np.any(m < 3, axis=1)
    den = np.where(cr, sa - sb, 1.0)
    t = np.where(cr, sa / den, 0.0)
    Va, dV = V[e0], V[e1] - V[e0]
    pts = Va + t[..., None] * dV  # (K,3,ne,3)
    B = _plane_bases(U)  # (K,3,3,2)
    z = np.einsum("klex,klxj->klej", pts, B)  # (K,3,ne,2)
    mm = np.maximum(m, 1)[..., None]
    cen = (z * cr[..., None]).sum(axis=2) / mm  # (K,3,2)
    zc = z - cen[:, :, None, :]
    ang = np.where(cr, np.arctan2(zc[..., 1], zc[..., 0]), np.inf)
    order = np.argsort(ang, axis=-1)
    zs = np.take_along_axis(z, order[..., None], axis=2)
    idx = np.arange(ne)
    valid = idx[None, None, :] < m[..., None]  # (K,3,ne)
    nxt = np.where(idx[None, None, :] + 1 < m[..., None], idx[None, None, :] + 1, 0)
    zn = np.take_along_axis(zs, nxt[..., None], axis=2)
    area2 = np.where(valid, zs[..., 0] * zn[..., 1] - zn[..., 0] * zs[..., 1], 0.0).sum(axis=-1)
    bad |= np.any(area2 <= 1e-10 * ats.f_max**2, axis=1)
    tt = zn - zs
    nu = np.stack([tt[..., 1], -tt[..., 0]], axis=-1) * valid[..., None]  # (K,3,ne,2)
    off = np.einsum("klej,klej->kle", nu, zs)  # (K,3,ne)
    AB = np.einsum("klwx,klxj->klwj", A, B)  # (K,3,6,2)
    G = np.transpose(AB, (0, 2, 1, 3)).reshape(K, 6, 6)
    origin = U * (c / uu)[..., None]
    c0 = np.einsum("klwx,klx->kw", A, origin)  # (K,6)
    cn = np.prod(np.linalg.norm(G, axis=1), axis=1)
    det = np.linalg.det(G)
    bad |= np.abs(det) <= 1e-12 * cn
    Z = np.zeros((K, 3, 2, 3, ne))
    for leg in range(3):
        Z[:, leg, :, leg, :] = np.transpose(nu[:, leg], (0, 2, 1))
    Z = Z.reshape(K, 6, 3 * ne)
    Gt = np.transpose(G, (0, 2, 1)).copy()
    Gt[bad] = np.eye(6)
    a = np.transpose(np.linalg.solve(Gt, Z), (0, 2, 1))  # (K,3ne,6)
    b = off.reshape(K, 3 * ne) + np.einsum("kej,kj->ke", a, c0)
    slack = b - np.einsum("kej,kj->ke", a, P)
    nf = np.linalg.norm(a[..., 0:3], axis=-1)
    nmo = np.linalg.norm(a[..., 3:6], axis=-1)
    vmask = valid.reshape(K, 3 * ne)
    eps = 1e-9 * np.sqrt(nf * nf + nmo * nmo)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(vmask, slack / np.sqrt(nf * nf + (r[:, None] * nmo) ** 2), np.inf).min(axis=1)
        zf = np.where(vmask & (nf > eps), slack / nf, np.inf).min(axis=1)
        zt = np.where(vmask & (nmo > eps), slack / nmo, np.inf).min(axis=1)
    out = []
    for k, pb in enumerate(problems):
        if bad[k]:
            out.append(margins_of(wrench_set(pb, ats)))
        else:
            out.append(_judge(float(zeta[k]), float(zf[k]), float(zt[k])))
    return out
