"""Property tests: pose-independent force set, mirror symmetry, scaling by k."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from onboard.model import make_q
from onboard.model.rotations import euler_zyx_to_quat
from onboard.wrench import capacity_margin, default_thrust_set, wrench_problem, wrench_set
from onboard.wrench.sets import force_projection

from .conftest import params_with

angle = st.floats(min_value=-40.0, max_value=40.0)
leg = st.floats(min_value=12.0, max_value=80.0)
SETTINGS = settings(max_examples=30, deadline=None)


@SETTINGS
@given(r=angle, p=angle, y=st.floats(-180, 180), legs=st.lists(leg, min_size=3, max_size=3),
       pos=st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_available_force_set_does_not_depend_on_pose(thesis_params, r, p, y, legs, pos) -> None:
    """Thesis 5.3.4: F_p = T ⊕ T ⊕ T = 3·T whatever the pose (forces in F_0)."""
    ats = default_thrust_set(thesis_params)
    q = make_q(pos, euler_zyx_to_quat(*np.radians([r, p, y])), np.radians(legs))
    F = force_projection(wrench_problem(thesis_params, q), ats)
    assert F.shape[0] == ats.n_vertices
    assert np.allclose(np.sort(F, axis=0), np.sort(3.0 * ats.vertices, axis=0), atol=1e-9)
    assert math.isclose(ConvexHull(F).volume, 27.0 * ats.volume, rel_tol=1e-9)


@SETTINGS
@given(r=angle, p=angle, y=st.floats(-60, 60), legs=st.lists(leg, min_size=3, max_size=3),
       masses=st.lists(st.floats(0.8, 1.3), min_size=3, max_size=3))
def test_margins_are_symmetric_for_mirror_configurations(r, p, y, legs, masses) -> None:
    """Mirror y → −y: roll and yaw change sign, legs 2 and 3 (α = ±120°) swap."""
    a = params_with(3, masses)
    b = params_with(3, [masses[0], masses[2], masses[1]])
    qa = make_q([0, 0, 0], euler_zyx_to_quat(*np.radians([r, p, y])), np.radians(legs))
    qb = make_q([0, 0, 0], euler_zyx_to_quat(*np.radians([-r, p, -y])), np.radians([legs[0], legs[2], legs[1]]))
    ma, mb = capacity_margin(a, qa), capacity_margin(b, qb)
    assert ma.feasible == mb.feasible
    for x, z in ((ma.zeta, mb.zeta), (ma.zeta_f, mb.zeta_f), (ma.zeta_tau, mb.zeta_tau)):
        assert math.isclose(x, z, rel_tol=1e-7, abs_tol=1e-7)


@SETTINGS
@given(k=st.floats(0.2, 5.0), r=angle, p=angle, legs=st.lists(leg, min_size=3, max_size=3))
def test_scaling_thrust_set_and_load_by_k_scales_margins_by_k(thesis_params, k, r, p, legs) -> None:
    q = make_q([0, 0, 0], euler_zyx_to_quat(*np.radians([r, p, 0.0])), np.radians(legs))
    base = capacity_margin(thesis_params, q)
    scaled = dataclasses.replace(thesis_params, thrust_max=k * thesis_params.thrust_max, g=k * thesis_params.g)
    m = capacity_margin(scaled, q)
    assert m.feasible == base.feasible
    if base.feasible:
        assert math.isclose(m.zeta, k * base.zeta, rel_tol=1e-7)
        assert math.isclose(m.zeta_f, k * base.zeta_f, rel_tol=1e-7)
        assert math.isclose(m.zeta_tau, k * base.zeta_tau, rel_tol=1e-7)


@SETTINGS
@given(k=st.floats(0.2, 5.0), r=angle, legs=st.lists(leg, min_size=3, max_size=3))
def test_scaled_thrust_set_scales_the_wrench_set(thesis_params, k, r, legs) -> None:
    """ThrustSet.scaled(k) with the load scaled by k: the available wrench set is k times larger."""
    q = make_q([0, 0, 0], euler_zyx_to_quat(math.radians(r), 0.0, 0.0), np.radians(legs))
    ats = default_thrust_set(thesis_params)
    pk = dataclasses.replace(thesis_params, g=k * thesis_params.g)
    w1 = wrench_set(wrench_problem(thesis_params, q), ats)
    wk = wrench_set(wrench_problem(pk, q), ats.scaled(k))
    assert w1.hrep is not None and wk.hrep is not None
    assert np.allclose(wk.hrep.A, w1.hrep.A, atol=1e-9)
    assert np.allclose(wk.hrep.b, k * w1.hrep.b, rtol=1e-9, atol=1e-9)
    for P1, Pk in zip(w1.polygons, wk.polygons):
        assert np.allclose(Pk.points, k * P1.points, atol=1e-9)


@SETTINGS
@given(r=st.floats(-60, 60), p=st.floats(-60, 60), y=st.floats(-180, 180),
       legs=st.lists(st.floats(2.0, 88.0), min_size=3, max_size=3), model=st.sampled_from(["default", "paper-literal"]))
def test_fast_path_equals_general_path(thesis_params, r, p, y, legs, model) -> None:
    from onboard.wrench.margins import fast_margins, margins_of

    q = make_q([0, 0, 0], euler_zyx_to_quat(*np.radians([r, p, y])), np.radians(legs))
    pb = wrench_problem(thesis_params, q, model)
    ats = default_thrust_set(thesis_params)
    a, b = fast_margins(pb, ats), margins_of(wrench_set(pb, ats))
    assert a.feasible == b.feasible and a.reason == b.reason
    for x, z in ((a.zeta, b.zeta), (a.zeta_f, b.zeta_f), (a.zeta_tau, b.zeta_tau)):
        assert x == z or math.isclose(x, z, rel_tol=1e-9, abs_tol=1e-9)


@settings(max_examples=15, deadline=None)
@given(r=st.floats(-70, 70), p=st.floats(-70, 70), y=st.floats(-180, 180), model=st.sampled_from(["default", "paper-literal"]))
def test_batched_sweep_equals_one_by_one(thesis_params, r, p, y, model) -> None:
    from onboard.wrench import leg_sweep

    quat = euler_zyx_to_quat(*np.radians([r, p, y]))
    sw = leg_sweep(thesis_params, quat, step_deg=4.0, model=model)
    for k, th in enumerate(sw.theta_deg):
        m = capacity_margin(thesis_params, make_q([0, 0, 0], quat, [math.radians(th)] * 3), model=model)
        assert m.feasible == sw.feasible[k]
        for x, z in ((m.zeta, sw.zeta[k]), (m.zeta_f, sw.zeta_f[k]), (m.zeta_tau, sw.zeta_tau[k])):
            assert x == z or math.isclose(x, z, rel_tol=1e-9, abs_tol=1e-9)
