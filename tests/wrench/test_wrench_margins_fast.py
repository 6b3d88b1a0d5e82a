"""capacity_margin for n = 4…8 (session 4: the sign tests of the one-plane pattern as
bivector pairings, onboard/wrench/wedge.py, in four.py and facets.py) against the
oracle enumeration (tests/wrench/enumeration_oracle.py) and an independent qhull.

Random robots and configurations, feasible or not; margins equal to 1e-9 (1e-11 relative
for violations of thousands of N m).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from onboard.model import make_q
from onboard.model.rotations import euler_zyx_to_quat
from onboard.wrench import capacity_margin, make_thrust_set, wrench_problem, wrench_set
from onboard.wrench.margins import _judge, margins_from_hrep
from onboard.wrench.polytope import HRep
from onboard.wrench.wedge import cofactor4, triple_signs

from .conftest import params_with
from .enumeration_oracle import minkowski_hrep_oracle


def _parts(pb, ws):
    mapped = [P.points @ pb.A[i].T for i, P in enumerate(ws.polygons)]
    planes = [pb.A[i] @ P.basis for i, P in enumerate(ws.polygons)]
    return mapped, planes, [P.dim for P in ws.polygons], [P.z for P in ws.polygons]


def _case(n, rpy, legs, masses, f_max, tilt, ats):
    p = params_with(n, masses, thrust_max=f_max, tilt_max_deg=tilt)
    q = make_q([0, 0, 0], euler_zyx_to_quat(*np.radians(rpy)), np.radians(legs))
    pb = wrench_problem(p, q)
    return p, q, pb, wrench_set(pb, ats)


def _assert_as_oracle(p, q, pb, ws, ats) -> None:
    m = capacity_margin(p, q, ats=ats)
    got = (m.zeta, m.zeta_f, m.zeta_tau)
    if ws.hrep is None:  # a leg cannot be balanced
        assert not m.feasible and got == (-math.inf,) * 3
        return
    old = minkowski_hrep_oracle(*_parts(pb, ws))
    if not old.full_dim:
        assert not m.feasible and got == (0.0, 0.0, 0.0)
        return
    ref = _judge(*margins_from_hrep(old, pb.p, pb.r_p))
    assert m.feasible == ref.feasible
    # 1e-9, or 1e-11 relative for huge violations (a facet with |a_m| ≪ |a| divides its slack by
    # |a_m|: ζ_τ = −14 877 N m once, where session 3's code already differed from the oracle by 1.5e-8)
    assert np.allclose(got, (ref.zeta, ref.zeta_f, ref.zeta_tau), rtol=1e-11, atol=1e-9)


def test_triple_signs_are_the_cofactor_dot_products() -> None:
    rng = np.random.default_rng(3)
    x, v, z = rng.normal(size=(5, 4)), rng.normal(size=(6, 4)), rng.normal(size=(7, 4))
    wx, wv, wz = rng.normal(size=(5, 4)), rng.normal(size=(6, 4)), rng.normal(size=(7, 4))
    c = cofactor4(x[:, None, None], v[None, :, None], z[None, None, :])  # (5, 6, 7, 4)
    for got, w, ax in zip(triple_signs(x, v, z, wx, wv, wz), (wx, wv, wz), range(3)):
        shape = [1, 1, 1, 4]
        shape[ax] = w.shape[0]
        assert np.allclose(got, np.einsum("ijkc,ijkc->ijk", c, np.broadcast_to(w.reshape(shape), c.shape)), atol=1e-12)
    # the cofactor is orthogonal to its three vectors and c·y = det[y; x; v; z]
    assert np.allclose(np.einsum("ijkc,ic->ijk", c, x), 0.0, atol=1e-12)
    y = rng.normal(size=4)
    assert math.isclose(float(c[1, 2, 3] @ y), float(np.linalg.det(np.stack([y, x[1], v[2], z[3]]))), abs_tol=1e-12)


@settings(max_examples=30, deadline=None)
@given(n=st.sampled_from([4, 5, 6]), rpy=st.lists(st.floats(-45.0, 45.0), min_size=3, max_size=3), data=st.data(),
       f_max=st.floats(16.0, 32.0), tilt=st.floats(25.0, 45.0))
def test_capacity_margin_equals_the_oracle_n_4_5_6(n, rpy, data, f_max, tilt) -> None:
    """17-vertex ATS for n = 4, 5; a coarser one (n_c = 8) at n = 6 keeps the oracle's
    C(6,5)·E⁵ candidates to a fraction of a second."""
    legs = data.draw(st.lists(st.floats(12.0, 78.0), min_size=n, max_size=n))
    masses = data.draw(st.lists(st.floats(0.7, 1.5), min_size=n, max_size=n))
    ats = make_thrust_set(f_max, math.radians(tilt), *((8, 16) if n == 6 else (12, 37)))
    _assert_as_oracle(*_case(n, rpy, legs, masses, f_max, tilt, ats), ats)


@pytest.mark.parametrize(("rpy", "legs"), [
    ([10.0, 25.0, 0.0], list(np.linspace(35, 50, 8))),
    ([-20.0, 5.0, 40.0], [30.0, 55.0, 40.0, 60.0, 25.0, 45.0, 50.0, 35.0]),
    ([35.0, -30.0, 10.0], [20.0, 70.0, 40.0, 65.0, 15.0, 45.0, 50.0, 30.0]),
])
def test_capacity_margin_equals_the_oracle_n_8(rpy, legs) -> None:
    """Eight legs on a coarse ATS (n_c = 6: the oracle's C(8,5)·E⁵ candidates stay small)."""
    p = params_with(8)
    ats = make_thrust_set(p.thrust_max, p.tilt_max, n_c=6, n_sphere=8)
    _assert_as_oracle(*_case(8, rpy, legs, [1.02] * 8, p.thrust_max, math.degrees(p.tilt_max), ats), ats)


def test_five_legs_match_qhull_of_the_wrench_set() -> None:
    """qhull of every sum of polygon vertices (independent of any pattern logic), n = 5, on a
    coarse ATS (n_c = 4: polygons of 4–6 vertices, a few thousand points in R⁶)."""
    p = params_with(5)
    ats = make_thrust_set(p.thrust_max, p.tilt_max, n_c=4, n_sphere=8)
    _, q, pb, ws = _case(5, [10.0, 25.0, 0.0], [35.0, 40.0, 45.0, 50.0, 42.0], [1.02] * 5,
                         p.thrust_max, math.degrees(p.tilt_max), ats)
    acc = None
    for i, P in enumerate(ws.polygons):
        Qi = P.points @ pb.A[i].T
        acc = Qi if acc is None else (acc[:, None, :] + Qi[None]).reshape(-1, 6)
    eq = ConvexHull(acc).equations
    ref = margins_from_hrep(HRep(eq[:, :6], -eq[:, 6], True), pb.p, pb.r_p)
    m = capacity_margin(p, q, ats=ats)
    assert m.feasible
    assert np.allclose((m.zeta, m.zeta_f, m.zeta_tau), ref, rtol=0, atol=1e-9)


def test_six_dimensional_wedge_products_are_the_determinants() -> None:
    """grid_prefix / pair42 / ray / minors3·dual3 (the all-edge pattern's algebra) against np.linalg.det."""
    from onboard.wrench.wedge import bivectors, dual3, grid_prefix, minors3, pair42, ray

    rng = np.random.default_rng(5)
    T = [rng.normal(size=(k, 6)) for k in (3, 4, 2)]
    W = [rng.normal(size=(k, 6)) for k in (3, 4, 2)]
    alpha, gam = grid_prefix(*T, W)
    X, Y, Z = rng.normal(size=(3, 6))
    for row, (i, j, k) in enumerate(np.ndindex(3, 4, 2)):  # e1-major, as the enumeration's meshgrid
        t = np.stack([T[0][i], T[1][j], T[2][k]])
        assert np.allclose(alpha[row], minors3(t), atol=1e-12)
        assert math.isclose(float(alpha[row] @ dual3(minors3(np.stack([X, Y, Z])))),
                            float(np.linalg.det(np.vstack([t, X, Y, Z]))), abs_tol=1e-10)
        for m, w in enumerate((W[0][i], W[1][j], W[2][k])):
            ref = np.linalg.det(np.vstack([t, w, X, Y]))
            assert math.isclose(float(pair42(gam[m][row:row + 1], bivectors(X, Y)[None])[0, 0]), ref, abs_tol=1e-10)
            r = ray(gam[m][row:row + 1], X[None])[0]
            assert np.allclose(r, [np.linalg.det(np.vstack([t, w, X, e])) for e in np.eye(6)], atol=1e-10)
