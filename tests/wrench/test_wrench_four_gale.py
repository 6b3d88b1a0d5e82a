"""The n = 4 margins through the kernel of the thrust-plane map (onboard/wrench/four.py, issue 21)
against today's enumeration (tests/wrench/enumeration_oracle.py) and scipy's qhull of the
wrench set: same facets (count, normals, offsets), same margins to 1e-9, feasible or not;
non-generic slices (a vertex on a limb-equilibrium plane, a point slice) leave the kernel path
(None) and the general path still gives the oracle's margins.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, cKDTree

from onboard.model import make_q
from onboard.model.rotations import euler_zyx_to_quat
from onboard.wrench import capacity_margin, make_thrust_set, wrench_problem, wrench_set
from onboard.wrench.four import facet_rows_four, margins_four
from onboard.wrench.margins import _judge, fast_margins, margins_from_hrep
from onboard.wrench.polytope import HRep

from .conftest import params_with
from .enumeration_oracle import minkowski_hrep_oracle


def _problem(rpy, legs, masses, f_max, tilt=35.0):
    p = params_with(4, list(masses), thrust_max=f_max, tilt_max_deg=tilt)
    q = make_q([0, 0, 0], euler_zyx_to_quat(*np.radians(rpy)), np.radians(legs))
    return p, q, wrench_problem(p, q)


def _oracle(pb, ats) -> HRep | None:
    ws = wrench_set(pb, ats)
    if ws.hrep is None:
        return None
    parts = ([P.points @ pb.A[i].T for i, P in enumerate(ws.polygons)],
             [pb.A[i] @ P.basis for i, P in enumerate(ws.polygons)],
             [P.dim for P in ws.polygons], [P.z for P in ws.polygons])
    return minkowski_hrep_oracle(*parts)


def _qhull(pb, ats) -> HRep:
    acc = None
    for i, P in enumerate(wrench_set(pb, ats).polygons):
        Q = P.points @ pb.A[i].T
        acc = Q if acc is None else (acc[:, None, :] + Q[None]).reshape(-1, 6)
    eq = ConvexHull(acc).equations
    return HRep(eq[:, :6], -eq[:, 6], True)


def _distinct(rows: np.ndarray, tol: float = 1e-9) -> int:
    """Rows that are not within ``tol`` of an earlier one."""
    dup = {j for _, j in cKDTree(rows).query_pairs(tol)}
    return rows.shape[0] - len(dup)


def _assert_same_rows(pb, ats, old: HRep) -> bool:
    """Every facet of the kernel path is one of the oracle's rows and conversely (unit normal,
    offset). False (nothing compared) if a circuit is near zero: a degenerate (e.g. symmetric)
    configuration, where both enumerations keep some extra supporting rows, not the same ones."""
    a, slack, both = facet_rows_four(pb, ats)
    if both.any():
        return False
    an = np.linalg.norm(a, axis=1)
    rows = np.c_[a / an[:, None], (slack + a @ pb.p) / an]
    ref = np.c_[old.A, old.b]
    scale = max(1.0, float(np.abs(ref[:, 6]).max()))
    ref_s, rows_s = ref.copy(), rows.copy()
    ref_s[:, 6] /= scale
    rows_s[:, 6] /= scale
    # the same facets, each counted once: where a facet is reached by two patterns (legs of
    # equal angles, e.g. 8° ×4 at pitch 13°) both enumerations keep it twice, not always equally
    assert _distinct(rows_s) == _distinct(ref_s)
    d1, _ = cKDTree(ref_s).query(rows_s)
    d2, _ = cKDTree(rows_s).query(ref_s)
    assert max(d1.max(), d2.max()) < 1e-9
    return True


@settings(max_examples=40, deadline=None)
@given(rpy=st.lists(st.floats(-60.0, 60.0), min_size=3, max_size=3),
       legs=st.lists(st.floats(8.0, 82.0), min_size=4, max_size=4),
       masses=st.lists(st.floats(0.7, 1.6), min_size=4, max_size=4),
       f_max=st.floats(11.0, 32.0), tilt=st.floats(25.0, 45.0))
@example(rpy=[0.0, 13.0, 0.0], legs=[8.0] * 4, masses=[1.0] * 4, f_max=11.0, tilt=25.0)  # a CI run's: 1614 vs 1612 rows
def test_kernel_path_gives_the_oracles_facets_and_margins(rpy, legs, masses, f_max, tilt) -> None:
    """Random robots and configurations (low thrust limits make many of them infeasible)."""
    ats = make_thrust_set(f_max, math.radians(tilt))
    p, q, pb = _problem(rpy, legs, masses, f_max, tilt)
    old = _oracle(pb, ats)
    m = capacity_margin(p, q, ats=ats)
    if old is None:
        assert not m.feasible and (m.zeta, m.zeta_f, m.zeta_tau) == (-math.inf,) * 3
        return
    ref = _judge(*margins_from_hrep(old, pb.p, pb.r_p))
    assert m.feasible == ref.feasible
    assert np.allclose((m.zeta, m.zeta_f, m.zeta_tau), (ref.zeta, ref.zeta_f, ref.zeta_tau), rtol=1e-11, atol=1e-9)
    m4 = margins_four(pb, ats)
    if m4 is None:  # not generic: the general path answered above
        return
    assert np.allclose(m4, margins_from_hrep(old, pb.p, pb.r_p), rtol=1e-11, atol=1e-9)  # signed, unclamped
    _assert_same_rows(pb, ats, old)


def test_kernel_path_is_taken_on_generic_configurations() -> None:
    """The tests above exercise the new path: it answers (not None) on ordinary configurations."""
    rng = np.random.default_rng(7)
    ats = make_thrust_set(25.0, math.radians(35.0))
    got = 0
    for _ in range(20):
        _, _, pb = _problem(rng.uniform(-30, 30, 3), rng.uniform(20, 70, 4), [1.02] * 4, 25.0)
        got += margins_four(pb, ats) is not None
    assert got == 20


@pytest.mark.parametrize(("rpy", "legs", "masses", "f_max", "sign"), [
    ([10.0, 25.0, 0.0], [35.0, 40.0, 45.0, 50.0], [1.02] * 4, 25.0, 1),  # the benchmark's inclined case
    ([-15.0, 5.0, 30.0], [30.0, 55.0, 40.0, 60.0], [1.02] * 4, 25.0, 1),
    ([-23.6, 21.5, 15.9], [79.6, 56.7, 74.8, 71.5], [1.15, 1.28, 0.97, 1.05], 15.2, 1),  # ζ ≈ 0.024 N
    ([19.8, 21.1, -19.7], [58.7, 24.5, 60.7, 18.7], [1.03, 0.95, 1.25, 1.29], 15.35, -1),  # ζ ≈ −0.07 N
    ([30.2, -29.3, 35.3], [38.8, 19.3, 14.2, 59.5], [1.27, 1.27, 1.07, 1.35], 15.63, -1),  # ζ ≈ −0.13 N
])
def test_kernel_path_matches_qhull_of_the_wrench_set(rpy, legs, masses, f_max, sign) -> None:
    """qhull of every sum of polygon vertices (coarse ATS, n_c = 6), independent of any pattern
    logic; near-infeasible and infeasible cases compare the signed (unclamped) minima."""
    p = params_with(4)
    ats = make_thrust_set(f_max, p.tilt_max, n_c=6, n_sphere=8)
    _, _, pb = _problem(rpy, legs, masses, f_max, math.degrees(p.tilt_max))
    m4 = margins_four(pb, ats)
    assert m4 is not None
    assert sign * m4[0] > 0
    assert np.allclose(m4, margins_from_hrep(_qhull(pb, ats), pb.p, pb.r_p), rtol=0, atol=1e-9)
    assert _assert_same_rows(pb, ats, _oracle(pb, ats))


def _through_vertex(pb, ats, leg: int, rank: str):
    """The problem with leg ``leg``'s equilibrium plane moved onto an ATS vertex: the middle one
    along ``u`` (a polygon with a vertex of the ATS) or the highest (a point slice)."""
    s = ats.vertices @ pb.u[leg]
    k = int(np.argsort(s)[s.shape[0] // 2]) if rank == "middle" else int(np.argmax(s))
    c = pb.c.copy()
    c[leg] = float(s[k])
    return dataclasses.replace(pb, c=c)


@pytest.mark.parametrize("rank", ["middle", "top"])
def test_degenerate_slices_take_the_general_path(rank) -> None:
    ats = make_thrust_set(25.0, math.radians(35.0))
    _, _, pb = _problem([10.0, 25.0, 0.0], [35.0, 40.0, 45.0, 50.0], [1.02] * 4, 25.0)
    pb = _through_vertex(pb, ats, 1, rank)
    assert margins_four(pb, ats) is None
    old = _oracle(pb, ats)
    m = fast_margins(pb, ats)
    if not old.full_dim:
        assert not m.feasible and (m.zeta, m.zeta_f, m.zeta_tau) == (0.0, 0.0, 0.0)
        return
    ref = _judge(*margins_from_hrep(old, pb.p, pb.r_p))
    assert np.allclose((m.zeta, m.zeta_f, m.zeta_tau), (ref.zeta, ref.zeta_f, ref.zeta_tau), atol=1e-9)
