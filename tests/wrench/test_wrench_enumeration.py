"""The output-sensitive facet enumeration (onboard/wrench/facets.py, issue 21)
against today's enumeration (tests/wrench/enumeration_oracle.py, the test
oracle) and against an independent qhull of the wrench set.

Property tests on random configurations and robots (leg count, masses,
thrust and tilt limits): same facets (same count), same margins to 1e-9.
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
from onboard.wrench.margins import margins_from_hrep
from onboard.wrench.polytope import HRep, minkowski_hrep

from .conftest import params_with
from .enumeration_oracle import minkowski_hrep_oracle

angle = st.floats(min_value=-35.0, max_value=35.0)
leg = st.floats(min_value=15.0, max_value=75.0)


def _parts(pb, ws):
    mapped = [P.points @ pb.A[i].T for i, P in enumerate(ws.polygons)]
    planes = [pb.A[i] @ P.basis for i, P in enumerate(ws.polygons)]
    return mapped, planes, [P.dim for P in ws.polygons], [P.z for P in ws.polygons]


def _both(n, rpy, legs, masses, f_max, tilt, ats=None):
    p = params_with(n, masses, thrust_max=f_max, tilt_max_deg=tilt)
    ats = ats or make_thrust_set(p.thrust_max, p.tilt_max)
    q = make_q([0, 0, 0], euler_zyx_to_quat(*np.radians(rpy)), np.radians(legs))
    pb = wrench_problem(p, q)
    ws = wrench_set(pb, ats)
    return p, q, pb, ws


@settings(max_examples=25, deadline=None)
@given(n=st.sampled_from([4, 5]), rpy=st.lists(angle, min_size=3, max_size=3), data=st.data(),
       f_max=st.floats(18.0, 32.0), tilt=st.floats(25.0, 45.0))
def test_new_enumeration_gives_the_oracles_facets(n, rpy, data, f_max, tilt) -> None:
    legs = data.draw(st.lists(leg, min_size=n, max_size=n))
    masses = data.draw(st.lists(st.floats(0.8, 1.3), min_size=n, max_size=n))
    _, _, pb, ws = _both(n, rpy, legs, masses, f_max, tilt)
    if ws.hrep is None:  # a leg cannot be balanced: nothing to enumerate
        return
    parts = _parts(pb, ws)
    new, old = minkowski_hrep(*parts), minkowski_hrep_oracle(*parts)
    assert new.full_dim == old.full_dim
    if not new.full_dim:
        return
    assert new.A.shape[0] == old.A.shape[0]
    m_new = margins_from_hrep(new, pb.p, pb.r_p)
    m_old = margins_from_hrep(old, pb.p, pb.r_p)
    assert np.allclose(m_new, m_old, rtol=0, atol=1e-9)
    # every row is a supporting hyperplane: b is the support value of its normal
    h = sum((Q @ new.A.T).max(axis=0) for Q in parts[0])
    assert np.allclose(new.b, h, atol=1e-9 * max(1.0, float(np.abs(h).max())))


def test_six_legs_same_as_oracle() -> None:
    _, _, pb, ws = _both(6, [10.0, 25.0, 0.0], list(np.linspace(35, 50, 6)), [1.02] * 6, 25.0, 35.0)
    parts = _parts(pb, ws)
    new, old = minkowski_hrep(*parts), minkowski_hrep_oracle(*parts)
    assert new.A.shape[0] == old.A.shape[0]
    assert np.allclose(margins_from_hrep(new, pb.p, pb.r_p), margins_from_hrep(old, pb.p, pb.r_p), atol=1e-9)


def _qhull_margins(pb, ws) -> tuple[float, float, float]:
    """Margins from scipy's qhull of all sums of polygon vertices (independent of any pattern logic)."""
    acc = None
    for i, P in enumerate(ws.polygons):
        Q = P.points @ pb.A[i].T
        acc = Q if acc is None else (acc[:, None, :] + Q[None]).reshape(-1, 6)
    hull = ConvexHull(acc)
    eq = hull.equations
    return margins_from_hrep(HRep(eq[:, :6], -eq[:, 6], True), pb.p, pb.r_p)


@pytest.mark.parametrize(("rpy", "legs"), [([10.0, 25.0, 0.0], [35.0, 40.0, 45.0, 50.0]),
                                           ([-15.0, 5.0, 30.0], [30.0, 55.0, 40.0, 60.0])])
def test_four_legs_match_qhull_of_the_wrench_set(rpy, legs) -> None:
    """qhull of every sum of polygon vertices (a coarse ATS, n_c = 6, keeps it to
    ≤ 6.6k points in R⁶, a few seconds). Fixed configurations: in 6-D qhull
    itself fails on some (a "dupridge" topology error with its default options)."""
    p = params_with(4)
    ats = make_thrust_set(p.thrust_max, p.tilt_max, n_c=6, n_sphere=8)
    _, q, pb, ws = _both(4, rpy, legs, [1.02] * 4, p.thrust_max, math.degrees(p.tilt_max), ats)
    m = capacity_margin(p, q, ats=ats)
    assert m.feasible
    assert np.allclose((m.zeta, m.zeta_f, m.zeta_tau), _qhull_margins(pb, ws), rtol=0, atol=1e-9)


@pytest.mark.parametrize("n", [4, 6])
def test_capacity_margin_uses_the_new_enumeration(n) -> None:
    """The public API (capacity_margin) gives the oracle's margins for n > 3."""
    p, q, pb, ws = _both(n, [5.0, -10.0, 20.0], list(np.linspace(30, 55, n)), [1.02] * n, 25.0, 35.0)
    m = capacity_margin(p, q, ats=make_thrust_set(p.thrust_max, p.tilt_max))
    ref = margins_from_hrep(minkowski_hrep_oracle(*_parts(pb, ws)), pb.p, pb.r_p)
    assert m.feasible
    assert np.allclose((m.zeta, m.zeta_f, m.zeta_tau), ref, rtol=0, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(rpy=st.lists(st.floats(-60.0, 60.0), min_size=3, max_size=3), legs=st.lists(st.floats(8.0, 82.0), min_size=4, max_size=4),
       masses=st.lists(st.floats(0.7, 1.6), min_size=4, max_size=4), f_max=st.floats(15.0, 32.0))
def test_four_leg_vectorised_path_equals_the_oracle(rpy, legs, masses, f_max) -> None:
    """onboard/wrench/four.py (n = 4 in one pass) against the old enumeration, feasible or not
    (wide legs, heavy multirotors, steep orientations make some of them infeasible)."""
    from onboard.wrench.four import margins_four
    from onboard.wrench.margins import _judge, margins_of

    _, _, pb, ws = _both(4, rpy, legs, masses, f_max, 35.0)
    m4 = margins_four(pb, make_thrust_set(f_max, math.radians(35.0)))
    if ws.hrep is None or not ws.hrep.full_dim:
        assert m4 is None or not _judge(*m4).feasible
        return
    ref = margins_of(ws)
    old = margins_from_hrep(minkowski_hrep_oracle(*_parts(pb, ws)), pb.p, pb.r_p)
    assert np.allclose((ref.zeta, ref.zeta_f, ref.zeta_tau), [min(x, 0.0) for x in old] if not ref.feasible else old,
                       atol=1e-9)
    if m4 is None:  # not generic: the general path is used
        return
    got = _judge(*m4)
    assert got.feasible == ref.feasible
    assert np.allclose((got.zeta, got.zeta_f, got.zeta_tau), (ref.zeta, ref.zeta_f, ref.zeta_tau), atol=1e-9)
