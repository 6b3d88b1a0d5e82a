"""Exact capacity margins of a Minkowski sum of polygons in R⁶, compiled (numba), n ≥ 5
(``_margins_any_n`` takes it for n ≥ 6: at n = 5 the numpy reference is as fast).

Same quantity as :func:`onboard.wrench.facets.facet_margins` (the numpy reference, kept as
the fallback when numba is not importable): ``min`` over the facets ``(a, b)`` of
``S = ⊕_i Q_i`` of ``(b − a·p)/‖a‖`` for the three norms of eq. 46 (ζ with moments scaled
by ``r_p``, ζ_f, ζ_τ), the facets being the candidates of the generator patterns (2,2,1),
(2,1,1,1), (1,1,1,1,1) that pass the reference's sign tests with its tolerances.

How the work is cut. The (2,2,1) pattern (``O(n³E)`` candidates) is enumerated whole and
gives the incumbent minima. The other two are enumerated inside cells of normal directions,
a branch and bound over the 5-sphere: a cell is the cone over a box on a face of the cube
``[−1, 1]⁶`` (``a_k = s``, ``a_m ∈ [u_m − w_m, u_m + w_m]``). For a cell,

* every leg's support vertex ``x_j`` at the cell's centre gives ``h(a) − a·p >= a·v`` with
  ``v = Σ_j x_j − p`` for every ``a`` (``h_j(a) >= a·x_j``), and ``a·v − t‖a‖`` is concave,
  so ``a·v > t‖a‖`` on the whole cone iff it holds at the box's 32 corners (``t >= 0``;
  for ``t < 0`` a separable bound ``min a·v − t·min‖a‖``): a cell is dropped only if this
  holds for all three margins with ``t`` the running minimum plus the reference's
  tolerance (``1e-6`` relative ``+ 1e-9``, above the sign tests' ``1e-9``) — exact;
* a facet with normal in the cell uses, from each leg, an edge whose outward normal
  (in the leg's plane coordinates ``y = P_jᵀa``) is a direction of ``{P_jᵀa : a in the
  cell}`` (a disc around the centre's image, radius ``Σ_m w_m |P_j[m]|``), or the leg's
  whole plane if that disc holds the origin: the candidate edges of every leg are an
  angular window of its sorted edge normals (then each edge's wall ``a·T_e = 0`` must meet
  the box). A cell is split (halving the side along which its candidate walls move most)
  until the candidate combinations of the two patterns are few, then they are enumerated
  with the reference's exact sign tests, keeping only the normals inside the cell (a
  facet's normal is in some cell: enumerated there, or in a dropped one). Cells are taken
  best first (lowest centre bound relative to the running minima), so the minima fall early.

A facet found twice (in two cells, or also by the (2,2,1) pass) changes no minimum, and a
facet whose normal lies in a dropped cell cannot lower any margin, so the minima are the
reference's. If the cells exceed a budget (degenerate input), the caller falls back to
the numpy reference (:func:`facet_margins_jit` returns None then).

The first call compiles the kernel (a few seconds; ``cache=True`` keeps it in
``__pycache__`` for the next processes): :func:`warm_up` does that on a tiny problem.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

try:  # numba is a dependency, but the package keeps working (numpy reference) without it
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    AVAILABLE = False

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        def deco(f):
            return f

        return deco if not (len(args) == 1 and callable(args[0])) else args[0]


# --- exterior algebra tables: k-vectors of R⁶ in lexicographic index order ------------------
def _tables() -> tuple[Array, Array, Array]:
    """``(A∧v)_K = Σ_p SGN[k,K,p] · A[IDX[k,K,p]] · v[VIX[k,K,p]]`` for a k-vector A (k = 0…4)."""
    basis = [list(itertools.combinations(range(6), k)) for k in range(7)]
    idx = np.zeros((5, 20, 5), dtype=np.int64)
    vix = np.zeros((5, 20, 5), dtype=np.int64)
    sgn = np.zeros((5, 20, 5))
    for k in range(5):
        for K, S in enumerate(basis[k + 1]):
            for p, i in enumerate(S):
                rest = tuple(x for x in S if x != i)
                idx[k, K, p] = basis[k].index(rest)
                vix[k, K, p] = i
                sgn[k, K, p] = -1.0 if (k - p) % 2 else 1.0  # e_rest ∧ e_i = (−1)^{k−p} e_S
    return idx, vix, sgn


_W_IDX, _W_VIX, _W_SGN = _tables()
_NCOMB = np.array([1, 6, 15, 20, 15, 6, 1], dtype=np.int64)


@njit(cache=True, inline="always")
def _wedge(pre, k, V, j, e):
    """pre[k+1] = pre[k] ∧ V[j, e] (pre[k] a k-vector, V[j, e] in R⁶)."""
    for K in range(_NCOMB[k + 1]):
        acc = 0.0
        for p in range(k + 1):
            acc += _W_SGN[k, K, p] * pre[k, _W_IDX[k, K, p]] * V[j, e, _W_VIX[k, K, p]]
        pre[k + 1, K] = acc


@njit(cache=True, inline="always")
def _dual5(pre, a):
    """The normal ``a`` of the 5-vector pre[5]: ``a·x = (pre[5]∧x)_{012345}``."""
    for m in range(6):
        a[m] = (-1.0 if (5 - m) % 2 else 1.0) * pre[5, 5 - m]


@njit(cache=True, inline="always")
def _norm(x, n):
    s = 0.0
    for i in range(n):
        s += x[i] * x[i]
    return math.sqrt(s)


@njit(cache=True, inline="always")
def _normrow(pre, g, n):
    s = 0.0
    for i in range(n):
        s += pre[g, i] * pre[g, i]
    return math.sqrt(s)


@njit(cache=True)
def _h(Q, nv, j, a, sign):
    """Support value of leg j in direction ``sign·a``."""
    best = -np.inf
    for v in range(nv[j]):
        d = 0.0
        for i in range(6):
            d += a[i] * Q[j, v, i]
        d *= sign
        best = max(best, d)
    return best


@njit(cache=True)
def _update(mins, a, sign, slack, r):
    """Running minima (ζ, ζ_f, ζ_τ) with the row ``(sign·a, slack)`` (as ``MarginSink``)."""
    nf2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
    nm2 = a[3] * a[3] + a[4] * a[4] + a[5] * a[5]
    an = math.sqrt(nf2 + nm2)
    if an <= 1e-12:
        return
    nf, nm = math.sqrt(nf2), math.sqrt(nm2)
    z = slack / math.sqrt(nf2 + r * r * nm2)
    mins[0] = min(mins[0], z)
    if nf > 1e-9 * an and slack / nf < mins[1]:
        mins[1] = slack / nf
    if nm > 1e-9 * an and slack / nm < mins[2]:
        mins[2] = slack / nm


@njit(cache=True, inline="always")
def _thresholds(mins, t):
    for i in range(3):
        t[i] = mins[i] + 1e-6 * abs(mins[i]) + 1e-9


@njit(cache=True)
def _row(Q, nv, n, a, face, used, p, r, mins, pos, neg, lbx, t):
    """Slack of the rows ``±a`` (faces summed in ``face``, legs in ``used`` fixed) and the minima.

    ``lbx``: Σ over the other legs of a vertex each (a lower bound of their support values):
    a row whose bound already beats the minima (all three, with the tolerances) is skipped
    before the other legs' support values."""
    for o in range(2):
        if (o == 0 and not pos) or (o == 1 and not neg):
            continue
        sg = 1.0 if o == 0 else -1.0
        base = 0.0
        lb = 0.0
        for i in range(6):
            base += a[i] * (face[i] - p[i])
            lb += a[i] * lbx[i]
        base *= sg
        lb = base + sg * lb
        nf2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
        nm2 = a[3] * a[3] + a[4] * a[4] + a[5] * a[5]
        if (lb > t[0] * math.sqrt(nf2 + r * r * nm2) and lb > t[1] * math.sqrt(nf2)
                and lb > t[2] * math.sqrt(nm2)):
            continue
        s = base
        for j in range(n):
            if not used[j]:
                s += _h(Q, nv, j, a, sg)
        if sg < 0:
            for i in range(6):
                a[i] = -a[i]
        _update(mins, a, 1.0, s, r)
        if sg < 0:
            for i in range(6):
                a[i] = -a[i]


@njit(cache=True)
def _two_planes(Q, nv, dim, ne, T, W, Wn, Ph, p, r, mins):
    """Pattern (2,2,1), every candidate (the incumbent)."""
    n = dim.shape[0]
    pre = np.zeros((6, 20))
    pre[0, 0] = 1.0
    a = np.zeros(6)
    face = np.zeros(6)
    used = np.zeros(n, dtype=np.bool_)
    lbx = np.zeros(6)
    t = np.full(3, np.inf)  # no row is skipped by a bound here
    for j in range(n):
        if dim[j] != 2:
            continue
        _wedge(pre, 0, Ph, j, 0)
        _wedge(pre, 1, Ph, j, 1)
        for k in range(j + 1, n):
            if dim[k] != 2:
                continue
            _wedge(pre, 2, Ph, k, 0)
            _wedge(pre, 3, Ph, k, 1)
            vol = _normrow(pre, 4, 15)
            if vol <= 1e-10:
                continue
            for l in range(n):
                if l == j or l == k or dim[l] < 1:
                    continue
                for e in range(ne[l]):
                    _wedge(pre, 4, T, l, e)
                    _dual5(pre, a)
                    for i in range(6):
                        a[i] /= vol
                    pos = True
                    neg = True
                    if dim[l] == 2:
                        s = 0.0
                        for i in range(6):
                            s += a[i] * W[l, e, i]
                        tol = 1e-9 * Wn[l, e]
                        pos = s > -tol
                        neg = s < tol
                    if not (pos or neg):
                        continue
                    for i in range(6):
                        face[i] = Q[j, 0, i] + Q[k, 0, i] + Q[l, e, i]
                    used[:] = False
                    used[j] = True
                    used[k] = True
                    used[l] = True
                    _row(Q, nv, n, a, face, used, p, r, mins, pos, neg, lbx, t)


@njit(cache=True)
def _cell_prunable(v, kk, s, u, hw, r, t, free, up):
    """-1 if ``a·v > t_i N_i(a)`` on the whole cell for the three norms (module docstring),
    else the first margin i where it may fail.

    ``t_i > 0``: ``a·v − t_i N_i(a)`` is concave, so it is checked at the box's 32 corners
    (walked in Gray-code order, ``L > t N`` as ``L > 0, L² > t² N²``); ``t_i <= 0``: the
    separable bound ``min a·v − t_i min N_i > 0``."""
    # the separable bound first: min a·v over the box against the largest norms (and,
    # for t_i <= 0 below, the smallest)
    Lmin = 0.0
    f2 = 0.0
    m2 = 0.0
    lf2 = 0.0
    lm2 = 0.0
    for m in range(6):
        if m == kk:
            Lmin += s * v[m]
            hi2 = 1.0
            lo2 = 1.0
        else:
            Lmin += u[m] * v[m] - abs(v[m]) * hw[m]
            a_, b_ = u[m] - hw[m], u[m] + hw[m]
            hi2 = (abs(u[m]) + hw[m]) ** 2
            lo2 = 0.0 if a_ <= 0.0 <= b_ else min(a_ * a_, b_ * b_)
        if m < 3:
            f2 += hi2
            lf2 += lo2
        else:
            m2 += hi2
            lm2 += lo2
    if (Lmin > 0.0 and Lmin > t[0] * math.sqrt(f2 + r * r * m2) and Lmin > t[1] * math.sqrt(f2)
            and Lmin > t[2] * math.sqrt(m2)):
        return -1
    for i in range(3):
        if not math.isfinite(t[i]):
            return i
    corners = t[0] > 0.0 or t[1] > 0.0 or t[2] > 0.0
    if corners:
        # start at the corner with every free coordinate at its low end
        L = 0.0
        nf2 = 0.0
        nm2 = 0.0
        q = 0
        for m in range(6):
            am = s if m == kk else u[m] - hw[m]
            up[m] = False
            if m != kk:
                free[q] = m
                q += 1
            L += am * v[m]
            if m < 3:
                nf2 += am * am
            else:
                nm2 += am * am
        t0 = t[0] * t[0]
        t1 = t[1] * t[1]
        t2 = t[2] * t[2]
        r2 = r * r
        for c in range(32):
            if c > 0:  # flip the coordinate of the lowest set bit of c (Gray code)
                b = 0
                while not (c >> b) & 1:
                    b += 1
                m = free[b]
                old = u[m] + hw[m] if up[m] else u[m] - hw[m]
                new = u[m] - hw[m] if up[m] else u[m] + hw[m]
                up[m] = not up[m]
                L += (new - old) * v[m]
                if m < 3:
                    nf2 += new * new - old * old
                else:
                    nm2 += new * new - old * old
            LL = L * L
            if t[0] > 0.0 and not (L > 0.0 and LL > t0 * (nf2 + r2 * nm2)):
                return 0
            if t[1] > 0.0 and not (L > 0.0 and LL > t1 * nf2):
                return 1
            if t[2] > 0.0 and not (L > 0.0 and LL > t2 * nm2):
                return 2
    for which in range(3):
        ti = t[which]
        if ti > 0.0:
            continue
        if which == 0:
            N = math.sqrt(lf2 + r * r * lm2)
        elif which == 1:
            N = math.sqrt(lf2)
        else:
            N = math.sqrt(lm2)
        if not Lmin - ti * N > 0.0:
            return which
    return -1


@njit(cache=True, inline="always")
def _span(c, kk, hw, V, j, e):
    """``a·V[j, e]`` over the cell's box: (value at the centre, radius, ‖V[j, e]‖₁)."""
    ct = 0.0
    rad = 0.0
    nv_ = 0.0
    for m in range(6):
        x = V[j, e, m]
        ct += c[m] * x
        nv_ += abs(x)
        if m != kk:
            rad += hw[m] * abs(x)
    return ct, rad, nv_


@njit(cache=True, inline="always")
def _crosses(c, kk, hw, V, j, e):
    """Whether the hyperplane ``a·V[j, e] = 0`` meets the cell."""
    ct, rad, nv_ = _span(c, kk, hw, V, j, e)
    return abs(ct) <= rad * (1.0 + 1e-7) + 1e-12 * nv_


@njit(cache=True, inline="always")
def _reaches(c, kk, hw, V, j, e):
    """Whether ``a·V[j, e] >= 0`` somewhere in the cell (up to the sign tests' tolerance)."""
    ct, rad, nv_ = _span(c, kk, hw, V, j, e)
    return ct + rad >= -1e-7 * (abs(ct) + rad) - 1e-12 * nv_


@njit(cache=True)
def _cell_legs(kk, s, u, hw, Q, Z, PT, Prn, WU, nv, ne, dim, T, W, cand, ncand, plane, X, c, BV):
    """Per leg: support vertex at the centre (X[j]), candidate edges (cand[j, :ncand[j]]),
    whether the leg's plane may be orthogonal to a normal of the cell (plane[j])."""
    n = dim.shape[0]
    for m in range(6):
        c[m] = s if m == kk else u[m]
    for j in range(n):
        ncand[j] = 0
        plane[j] = False
        if dim[j] == 2:
            y0 = 0.0
            y1 = 0.0
            rho = 0.0
            for m in range(6):
                y0 += c[m] * PT[j, 0, m]
                y1 += c[m] * PT[j, 1, m]
                if m != kk:
                    rho += hw[m] * Prn[j, m]
            # support vertex: hill climbing from the parent cell's (z·y0 is unimodal around a
            # convex polygon); a tie with a neighbour (a plateau) takes the full scan
            mv = nv[j]
            bv = BV[j]
            best = y0 * Z[j, bv, 0] + y1 * Z[j, bv, 1]
            tie = False
            for _step in range(mv):
                nx = bv + 1 if bv + 1 < mv else 0
                pv = bv - 1 if bv > 0 else mv - 1
                dn = y0 * Z[j, nx, 0] + y1 * Z[j, nx, 1]
                dp = y0 * Z[j, pv, 0] + y1 * Z[j, pv, 1]
                if dn > best and dn >= dp:
                    bv, best = nx, dn
                elif dp > best:
                    bv, best = pv, dp
                else:
                    tie = dn == best or dp == best
                    break
            if tie:
                best = -np.inf
                for vv in range(mv):
                    d = y0 * Z[j, vv, 0] + y1 * Z[j, vv, 1]
                    if d > best:
                        best = d
                        bv = vv
            BV[j] = bv
            for i in range(6):
                X[j, i] = Q[j, bv, i]
            ny = math.sqrt(y0 * y0 + y1 * y1)
            if (ny <= rho * (1.0 + 1e-7) + 1e-12 * (Prn[j, 0] + Prn[j, 1] + Prn[j, 2] + Prn[j, 3] + Prn[j, 4] + Prn[j, 5])
                    and _crosses(c, kk, hw, PT, j, 0) and _crosses(c, kk, hw, PT, j, 1)):
                plane[j] = True
                for e in range(ne[j]):
                    if _crosses(c, kk, hw, T, j, e) and _reaches(c, kk, hw, W, j, e):
                        cand[j, ncand[j]] = e
                        ncand[j] += 1
            elif ny <= rho * (1.0 + 1e-7) + 1e-12 * (Prn[j, 0] + Prn[j, 1] + Prn[j, 2] + Prn[j, 3] + Prn[j, 4] + Prn[j, 5]):
                for e in range(ne[j]):
                    if _crosses(c, kk, hw, T, j, e) and _reaches(c, kk, hw, W, j, e):
                        cand[j, ncand[j]] = e
                        ncand[j] += 1
            else:
                # the edges whose outward normal is within the disc's angle of y0: a run around
                # the support vertex bv (edges bv−1 and bv are its neighbours), walked both ways
                cd = math.sqrt(max(0.0, 1.0 - (rho / ny) ** 2)) - 1e-7
                yx = y0 / ny
                yy = y1 / ny
                m_ = ne[j]
                cnt = 0
                e = bv
                while cnt < m_ and WU[j, e, 0] * yx + WU[j, e, 1] * yy >= cd:
                    if _crosses(c, kk, hw, T, j, e):
                        cand[j, ncand[j]] = e
                        ncand[j] += 1
                    cnt += 1
                    e = e + 1 if e + 1 < m_ else 0
                e = bv - 1 if bv > 0 else m_ - 1
                while cnt < m_ and WU[j, e, 0] * yx + WU[j, e, 1] * yy >= cd:
                    if _crosses(c, kk, hw, T, j, e):
                        cand[j, ncand[j]] = e
                        ncand[j] += 1
                    cnt += 1
                    e = e - 1 if e > 0 else m_ - 1
                if ncand[j] == 1:  # one wall: the point of the edge that balances the two sides' losses
                    e = cand[j, 0]
                    e2 = e + 1 if e + 1 < nv[j] else 0
                    dc = 0.0
                    dr = 0.0
                    for m in range(6):
                        dm = Q[j, e, m] - Q[j, e2, m]
                        dc += c[m] * dm
                        if m != kk:
                            dr += abs(dm) * hw[m]
                    M1 = max(dc + dr, 0.0)  # max over the cell of a·(x_e − x_e2)
                    M2 = max(dr - dc, 0.0)
                    if M1 + M2 > 0.0:
                        lam = M1 / (M1 + M2)
                        for i in range(6):
                            X[j, i] = lam * Q[j, e, i] + (1.0 - lam) * Q[j, e2, i]
        elif dim[j] == 1:
            d0 = 0.0
            d1 = 0.0
            ct = 0.0
            rad = 0.0
            for m in range(6):
                d0 += c[m] * Q[j, 0, m]
                d1 += c[m] * Q[j, 1, m]
                ct += c[m] * T[j, 0, m]
                if m != kk:
                    rad += hw[m] * abs(T[j, 0, m])
            bv = 0 if d0 >= d1 else 1
            for i in range(6):
                X[j, i] = Q[j, bv, i]
            if abs(ct) <= rad * (1.0 + 1e-7) + 1e-12:
                cand[j, 0] = 0
                ncand[j] = 1
        else:
            for i in range(6):
                X[j, i] = Q[j, 0, i] if nv[j] > 0 else 0.0


@njit(cache=True)
def _count(ncand, plane, n, e, f):
    """Candidate combinations of the patterns (2,1,1,1) and (1,1,1,1,1) in a cell."""
    e[:] = 0.0
    e[0] = 1.0
    for j in range(n):
        c = float(ncand[j])
        for d in range(5, 0, -1):
            e[d] += c * e[d - 1]
    tot = e[5]
    for j in range(n):
        if plane[j]:
            f[:] = 0.0
            f[0] = 1.0
            for i in range(n):
                if i == j:
                    continue
                c = float(ncand[i])
                for d in range(3, 0, -1):
                    f[d] += c * f[d - 1]
            tot += f[3]
    return tot


@njit(cache=True)
def _enum_combo(legs, r_, plane_leg, cand, ncand, Q, nv, dim, T, W, Wn, Ph, p, r, mins, X, Xsum, t, pre, digit,
                a, face, used, lbx, kk, s_, u, hw, stats):
    """Every choice of one candidate edge per leg in ``legs[:r_]`` (odometer, prefix wedges
    cached), with the plane of ``plane_leg`` (or none, −1): normals, sign tests, rows."""
    n = dim.shape[0]
    g0 = 0
    pre[0, 0] = 1.0
    if plane_leg >= 0:
        _wedge(pre, 0, Ph, plane_leg, 0)
        _wedge(pre, 1, Ph, plane_leg, 1)
        g0 = 2
    for q in range(r_):
        digit[q] = 0
    q0 = 0  # first digit whose prefix wedge must be recomputed
    five = plane_leg < 0
    while True:
        for q in range(q0, r_):
            j = legs[q]
            _wedge(pre, g0 + q, T, j, cand[j, digit[q]])
        stats[3] += 1
        ok = True
        vol = 1.0
        if five:
            vol = _normrow(pre, 3, 20)
            ok = vol > 1e-9
        if ok:
            _dual5(pre, a)
            if five:
                for i in range(6):
                    a[i] /= vol
                ok = _norm(a, 6) > 1e-9
        if ok:  # only the normals in this cell (the others are in theirs, enumerated or dropped)
            lam = a[kk] * s_
            lim = abs(lam)
            for m in range(6):
                if m != kk and abs(a[m] - u[m] * s_ * a[kk]) > (hw[m] * (1.0 + 1e-7) + 1e-9) * lim:
                    ok = False
                    break
            ok = ok and lim > 0.0
        if ok:
            stats[4] += 1
            an = _norm(a, 6)
            pos = lam > 0.0
            neg = lam < 0.0
            for q in range(r_):
                j = legs[q]
                if dim[j] != 2:
                    continue
                e = cand[j, digit[q]]
                sv = 0.0
                for i in range(6):
                    sv += a[i] * W[j, e, i]
                tol = 1e-9 * Wn[j, e] * (an if five else 1.0)
                pos = pos and sv > -tol
                neg = neg and sv < tol
            if pos or neg:
                stats[5] += 1
                used[:] = False
                for i in range(6):
                    face[i] = 0.0
                    lbx[i] = Xsum[i]
                if plane_leg >= 0:
                    used[plane_leg] = True
                    for i in range(6):
                        face[i] += Q[plane_leg, 0, i]
                        lbx[i] -= X[plane_leg, i]
                for q in range(r_):
                    j = legs[q]
                    e = cand[j, digit[q]]
                    used[j] = True
                    for i in range(6):
                        face[i] += Q[j, e, i]
                        lbx[i] -= X[j, i]
                # lbx = Σ of the other legs' centre support vertices: a lower bound only for +a
                # (for −a their support values are >= −a·x as well: the same vertices)
                _row(Q, nv, n, a, face, used, p, r, mins, pos, neg, lbx, t)
        # advance the odometer
        q = r_ - 1
        while q >= 0:
            digit[q] += 1
            if digit[q] < ncand[legs[q]]:
                break
            digit[q] = 0
            q -= 1
        if q < 0:
            return
        q0 = q


@njit(cache=True)
def _enum_cell(cand, ncand, plane, Q, nv, dim, T, W, Wn, Ph, p, r, mins, X, t, kk, s_, u, hw, stats,
               pre, digit, a, face, used, lbx, Xsum, el, legs, idx, sub):
    """The candidate combinations of a cell (patterns (2,1,1,1) and (1,1,1,1,1)); the rest are work buffers."""
    n = dim.shape[0]
    pre[0, 0] = 1.0
    Xsum[:] = 0.0
    for j in range(n):
        for i in range(6):
            Xsum[i] += X[j, i]
    ne_ = 0
    for j in range(n):
        if ncand[j] > 0:
            el[ne_] = j
            ne_ += 1
    for pl in range(-1, n):
        if pl >= 0 and not plane[pl]:
            continue
        r_ = 5 if pl < 0 else 3
        # the legs with candidate edges other than the plane's
        ns = 0
        for q in range(ne_):
            if el[q] != pl:
                sub[ns] = el[q]
                ns += 1
        if ns < r_:
            continue
        for q in range(r_):
            idx[q] = q
        while True:
            for q in range(r_):
                legs[q] = sub[idx[q]]
            _thresholds(mins, t)
            _enum_combo(legs, r_, pl, cand, ncand, Q, nv, dim, T, W, Wn, Ph, p, r, mins, X, Xsum, t, pre, digit,
                        a, face, used, lbx, kk, s_, u, hw, stats)
            q = r_ - 1
            while q >= 0 and idx[q] == ns - r_ + q:
                q -= 1
            if q < 0:
                break
            idx[q] += 1
            for q2 in range(q + 1, r_):
                idx[q2] = idx[q2 - 1] + 1


SPLIT_EPS = 1.0  #: weight of the cell's own extent against its walls' in the choice of the side to split


@njit(cache=True)
def _key(v, kk, s_, u, r, mins):
    """Priority of a cell: the relative excess of its centre's bound ``a·v/N_i(a)`` over the
    running minima, the smallest over the three margins (lower: examined first)."""
    L = 0.0
    nf2 = 0.0
    nm2 = 0.0
    for m in range(6):
        am = s_ if m == kk else u[m]
        L += am * v[m]
        if m < 3:
            nf2 += am * am
        else:
            nm2 += am * am
    key = 0.0
    first = True
    for i in range(3):
        if not math.isfinite(mins[i]):
            continue
        N = math.sqrt(nf2 + r * r * nm2) if i == 0 else (math.sqrt(nf2) if i == 1 else math.sqrt(nm2))
        if N <= 1e-300:
            continue
        k = (L / N - mins[i]) / (abs(mins[i]) + 1e-9)
        if first or k < key:
            key = k
            first = False
    return key


@njit(cache=True)
def _heap_push(hk, hs, size, key, slot):
    i = size
    hk[i] = key
    hs[i] = slot
    while i > 0:
        par = (i - 1) // 2
        if hk[par] <= hk[i]:
            break
        hk[par], hk[i] = hk[i], hk[par]
        hs[par], hs[i] = hs[i], hs[par]
        i = par
    return size + 1


@njit(cache=True)
def _heap_pop(hk, hs, size):
    slot = hs[0]
    size -= 1
    hk[0] = hk[size]
    hs[0] = hs[size]
    i = 0
    while True:
        l_ = 2 * i + 1
        if l_ >= size:
            break
        c_ = l_
        if l_ + 1 < size and hk[l_ + 1] < hk[l_]:
            c_ = l_ + 1
        if hk[i] <= hk[c_]:
            break
        hk[c_], hk[i] = hk[i], hk[c_]
        hs[c_], hs[i] = hs[i], hs[c_]
        i = c_
    return slot, size


@njit(cache=True)
def _kernel(Q, Z, PT, Prn, Ph, T, W, Wn, WU, nv, ne, dim, p, r, leaf_max, depth_max, cell_max, mins):
    """(ζ, ζ_f, ζ_τ), and (cells visited, leaves enumerated, status: 0 ok, 1 over budget).
    ``mins``: the running minima (in: +inf or an upper bound that is a facet's margin).
    Best first: the cells with the lowest centre bound relative to the minima are examined first."""
    n = dim.shape[0]
    _two_planes(Q, nv, dim, ne, T, W, Wn, Ph, p, r, mins)
    t = np.empty(3)
    stats = np.zeros(6, dtype=np.int64)
    cap = 4096
    sk = np.empty(cap, dtype=np.int64)
    ss = np.empty(cap)
    su = np.empty((cap, 6))
    sh = np.empty((cap, 6))
    sd = np.empty(cap, dtype=np.int64)
    sbv = np.zeros((cap, n), dtype=np.int64)  # the legs' support vertices at the cell's parent
    BV = np.zeros(n, dtype=np.int64)
    hk = np.empty(cap)
    hs = np.empty(cap, dtype=np.int64)
    free = np.empty(cap, dtype=np.int64)  # free slots (a stack)
    nfree = 0
    used_slots = 0
    size = 0
    for kk in range(6):
        for s_ in (1.0, -1.0):
            sk[used_slots] = kk
            ss[used_slots] = s_
            su[used_slots, :] = 0.0
            sh[used_slots, :] = 1.0
            sh[used_slots, kk] = 0.0
            sd[used_slots] = 0
            size = _heap_push(hk, hs, size, 0.0, used_slots)
            used_slots += 1
    M = Q.shape[1]
    cand = np.zeros((n, M), dtype=np.int64)
    ncand = np.zeros(n, dtype=np.int64)
    plane = np.zeros(n, dtype=np.bool_)
    X = np.zeros((n, 6))
    v = np.zeros(6)
    u = np.zeros(6)
    hw = np.zeros(6)
    cbuf = np.zeros(6)
    ebuf = np.zeros(6)
    fbuf = np.zeros(4)
    cu = np.zeros(6)
    gfree = np.empty(5, dtype=np.int64)
    gup = np.zeros(6, dtype=np.bool_)
    w_pre = np.zeros((6, 20))
    w_digit = np.zeros(5, dtype=np.int64)
    w_a = np.zeros(6)
    w_face = np.zeros(6)
    w_used = np.zeros(n, dtype=np.bool_)
    w_lbx = np.zeros(6)
    w_xsum = np.zeros(6)
    w_el = np.empty(n, dtype=np.int64)
    w_legs = np.empty(5, dtype=np.int64)
    w_idx = np.empty(5, dtype=np.int64)
    w_sub = np.empty(n, dtype=np.int64)
    while size > 0:
        slot, size = _heap_pop(hk, hs, size)
        kk = sk[slot]
        s_ = ss[slot]
        for i in range(6):
            u[i] = su[slot, i]
            hw[i] = sh[slot, i]
        depth = sd[slot]
        free[nfree] = slot
        nfree += 1
        stats[0] += 1
        if stats[0] > cell_max:
            stats[2] = 1
            break
        for j in range(n):
            BV[j] = sbv[slot, j]
        _cell_legs(kk, s_, u, hw, Q, Z, PT, Prn, WU, nv, ne, dim, T, W, cand, ncand, plane, X, cbuf, BV)
        for i in range(6):
            v[i] = -p[i]
        for j in range(n):
            for i in range(6):
                v[i] += X[j, i]
        _thresholds(mins, t)
        if _cell_prunable(v, kk, s_, u, hw, r, t, gfree, gup) < 0:
            continue
        cnt = _count(ncand, plane, n, ebuf, fbuf)
        if cnt == 0.0:
            continue
        if cnt <= leaf_max or depth >= depth_max:
            stats[1] += 1
            _enum_cell(cand, ncand, plane, Q, nv, dim, T, W, Wn, Ph, p, r, mins, X, t, kk, s_, u, hw, stats,
                       w_pre, w_digit, w_a, w_face, w_used, w_lbx, w_xsum, w_el, w_legs, w_idx, w_sub)
            continue
        # split the side along which the candidate edges' walls move the most (their
        # linearisation loss), plus the cell's own extent
        vn = _norm(v, 6)
        mm = 0
        wmax = -1.0
        smax = -1.0
        for m in range(6):
            if m == kk:
                continue
            sc = 0.0
            for j in range(n):
                for q in range(ncand[j]):
                    e = cand[j, q]
                    e2 = e + 1 if e + 1 < nv[j] else 0
                    sc += abs(Q[j, e2, m] - Q[j, e, m])
            sc = hw[m] * (sc + SPLIT_EPS * vn)
            if sc > smax:
                smax = sc
                wmax = hw[m]
                mm = m
        if size + 2 > cap or nfree < 2 and used_slots + 2 > cap:
            cap2 = 2 * cap
            sk = np.concatenate((sk, np.empty(cap2 - cap, dtype=np.int64)))
            ss = np.concatenate((ss, np.empty(cap2 - cap)))
            su = np.concatenate((su, np.empty((cap2 - cap, 6))))
            sh = np.concatenate((sh, np.empty((cap2 - cap, 6))))
            sd = np.concatenate((sd, np.empty(cap2 - cap, dtype=np.int64)))
            sbv = np.concatenate((sbv, np.zeros((cap2 - cap, n), dtype=np.int64)))
            hk = np.concatenate((hk, np.empty(cap2 - cap)))
            hs = np.concatenate((hs, np.empty(cap2 - cap, dtype=np.int64)))
            free = np.concatenate((free, np.empty(cap2 - cap, dtype=np.int64)))
            cap = cap2
        h2 = wmax / 2.0
        for side in range(2):
            if nfree > 0:
                nfree -= 1
                sl = free[nfree]
            else:
                sl = used_slots
                used_slots += 1
            sk[sl] = kk
            ss[sl] = s_
            for i in range(6):
                su[sl, i] = u[i]
                sh[sl, i] = hw[i]
            su[sl, mm] = u[mm] + (h2 if side == 1 else -h2)
            sh[sl, mm] = h2
            sd[sl] = depth + 1
            for j in range(n):
                sbv[sl, j] = BV[j]
            for i in range(6):
                cu[i] = su[sl, i]
            size = _heap_push(hk, hs, size, _key(v, kk, s_, cu, r, mins), sl)
    return mins[0], mins[1], mins[2], stats


def pack(mapped: list[Array], planes: list[Array], dims: list[int], zs: list[Array | None]) -> tuple:
    """The kernel's arrays (legs padded to the largest vertex count)."""
    n = len(mapped)
    M = max(1, max(Q.shape[0] for Q in mapped))
    Q = np.zeros((n, M, 6))
    Z = np.zeros((n, M, 2))
    P = np.zeros((n, 6, 2))
    Ph = np.zeros((n, 6, 2))
    T = np.zeros((n, M, 6))
    W = np.zeros((n, M, 6))
    Wn = np.zeros((n, M))
    WU = np.zeros((n, M, 2))
    nv = np.zeros(n, dtype=np.int64)
    ne = np.zeros(n, dtype=np.int64)
    dim = np.asarray(dims, dtype=np.int64)
    for j, (Qj, Pj, d, zj) in enumerate(zip(mapped, planes, dims, zs)):
        m = Qj.shape[0]
        Q[j, :m] = Qj
        nv[j] = m
        P[j] = Pj
        Ph[j] = np.linalg.qr(Pj)[0]
        if d == 2:
            Z[j, :m] = zj
            t = np.roll(zj, -1, axis=0) - zj
            Tj = np.roll(Qj, -1, axis=0) - Qj
            w = np.stack([t[:, 1], -t[:, 0]], axis=1)
            W[j, :m] = w @ Pj.T
            Wn[j, :m] = np.linalg.norm(W[j, :m], axis=1)
            WU[j, :m] = w / np.maximum(np.linalg.norm(w, axis=1), 1e-300)[:, None]
            ne[j] = m
        elif d == 1:
            Tj = (Qj[1] - Qj[0])[None, :]
            ne[j] = 1
        else:
            Tj = np.zeros((0, 6))
        if Tj.shape[0]:
            nrm = np.linalg.norm(Tj, axis=1)
            T[j, :Tj.shape[0]] = Tj / np.where(nrm > 0, nrm, 1.0)[:, None]
    Prn = np.sqrt(np.einsum("jmc,jmc->jm", P, P))
    PT = np.ascontiguousarray(P.transpose(0, 2, 1))
    Ph = np.ascontiguousarray(Ph.transpose(0, 2, 1))  # rows: an orthonormal basis of each plane
    return Q, Z, PT, Prn, Ph, T, W, Wn, WU, nv, ne, dim


LEAF_MAX = 48.0  #: a cell with at most this many candidate combinations is enumerated
DEPTH_MAX = 200  #: … and so is any cell this deep (halvings of one side)
CELL_MAX = 2_000_000  #: beyond this many cells: the numpy reference (degenerate input)


def facet_margins_jit(mapped: list[Array], planes: list[Array], dims: list[int], zs: list[Array | None],
                      p: Array, r_p: float, *, stats: dict | None = None) -> tuple[float, float, float] | None:
    """(ζ, ζ_f, ζ_τ) as :func:`onboard.wrench.facets.facet_margins` (which it falls back to when
    numba is missing or the cells exceed their budget); None if not full-dimensional."""
    from onboard.wrench.facets import _legs, facet_margins

    if not AVAILABLE or _legs(mapped, planes, dims, zs) is None:
        return facet_margins(mapped, planes, dims, zs, p, r_p)
    arrs = pack(mapped, planes, dims, zs)
    z, zf, zt, st = _kernel(*arrs, np.asarray(p, dtype=np.float64), float(r_p), LEAF_MAX, DEPTH_MAX, CELL_MAX,
                            np.full(3, np.inf))
    if stats is not None:
        stats.update(cells=int(st[0]), leaves=int(st[1]), status=int(st[2]))
    if st[2] != 0:
        return facet_margins(mapped, planes, dims, zs, p, r_p)
    return float(z), float(zf), float(zt)


def warm_up() -> float:
    """Compile the kernel (or load it from numba's cache) on a tiny problem: five random
    polygons in R⁶. Returns the seconds it took (0 without numba). Call it once at start-up
    in any process that will ask for margins at n >= 5 where latency matters."""
    import time

    if not AVAILABLE:
        return 0.0
    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    mapped, planes, zs = [], [], []
    for _ in range(5):
        P = rng.normal(size=(6, 2))
        ang = np.linspace(0.0, 2.0 * math.pi, 5, endpoint=False) + rng.uniform(0.0, 1.0)
        z = 3.0 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        mapped.append(rng.normal(size=6) + z @ P.T)
        planes.append(P)
        zs.append(z)
    p = sum(Q.mean(axis=0) for Q in mapped)
    facet_margins_jit(mapped, planes, [2] * 5, zs, p, 0.127)
    return time.perf_counter() - t0
