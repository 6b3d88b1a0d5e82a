"""The default wrench model is the foundation model: Jᵀ, g(q); margins are exact (LP)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.model import FPRModel, make_q
from onboard.model.rotations import euler_zyx_to_quat
from onboard.wrench import capacity_margin, default_thrust_set, margins_of, wrench_problem, wrench_set
from onboard.wrench.lp import ray_length, support_lp
from onboard.wrench.margins import margins_from_hrep
from onboard.wrench.polytope import minkowski_hrep

from .conftest import params_with

CONFIGS = [
    ([0.0, 0.0, 0.0], [45.0, 45.0, 45.0]),
    ([10.0, 25.0, 0.0], [30.0, 50.0, 40.0]),
    ([-20.0, 5.0, 70.0], [20.0, 35.0, 60.0]),
]


def _q(p_rpy: list[float], legs: list[float], pos=(0.3, -1.0, 2.0)) -> np.ndarray:
    quat = euler_zyx_to_quat(*np.radians(p_rpy))
    return make_q(pos, quat, np.radians(legs))


@pytest.mark.parametrize(("rpy", "legs"), CONFIGS)
def test_mapping_is_jacobian_transpose_and_gravity_is_g(thesis_params, rpy, legs) -> None:
    q = _q(rpy, legs)
    model = FPRModel(thesis_params)
    pb = wrench_problem(thesis_params, q)
    f = np.random.default_rng(1).normal(size=9) * 10
    tau = model.actuation_wrench(q, f)  # Jᵀ f
    fi = f.reshape(3, 3)
    assert np.allclose(np.einsum("kij,kj->i", pb.A, fi), tau[0:6], atol=1e-12)
    assert np.allclose(np.einsum("kj,kj->k", pb.u, fi), tau[6:], atol=1e-12)
    g = model.gravity(q)
    assert np.allclose(pb.p, g[0:6]) and np.allclose(pb.c, g[6:])


@pytest.mark.parametrize(("rpy", "legs"), CONFIGS)
def test_paper_equations_with_consistent_26_equal_default(thesis_params, rpy, legs) -> None:
    q = _q(rpy, legs)
    m_def = capacity_margin(thesis_params, q)
    m_pap = capacity_margin(thesis_params, q, model="paper")
    assert m_def.zeta == pytest.approx(m_pap.zeta, abs=1e-9)
    assert m_def.zeta_f == pytest.approx(m_pap.zeta_f, abs=1e-9)
    assert m_def.zeta_tau == pytest.approx(m_pap.zeta_tau, abs=1e-9)


def test_paper_literal_shifts_the_gravity_moment_by_the_axis_moments(paper_params) -> None:
    q = _q([10.0, 25.0, 0.0], [45.0, 45.0, 45.0])
    cons = wrench_problem(paper_params, q, "paper")
    lit = wrench_problem(paper_params, q, "paper-literal")
    assert np.allclose(cons.A, lit.A) and np.allclose(cons.u, lit.u) and np.allclose(cons.c, lit.c)
    assert np.allclose(cons.p[0:3], lit.p[0:3])
    from onboard.model import geometry

    fr = geometry.frames(paper_params, q)
    k = fr.R_l[:, :, 2]
    # literal point = consistent point − Σ k_i τ_g,li, and τ_g,li = −c_i
    assert np.allclose(lit.p[3:6], cons.p[3:6] + (k * cons.c[:, None]).sum(axis=0))
    assert not np.allclose(lit.p[3:6], cons.p[3:6])


@pytest.mark.parametrize(("rpy", "legs"), CONFIGS)
def test_margins_agree_with_independent_lp(thesis_params, rpy, legs) -> None:
    q = _q(rpy, legs)
    ats = default_thrust_set(thesis_params)
    ws = wrench_set(wrench_problem(thesis_params, q), ats)
    pb, h = ws.problem, ws.hrep
    m = margins_of(ws)
    assert m.feasible
    slack = h.b - h.A @ pb.p
    # every H-rep row is a supporting hyperplane: b = max aᵀw by LP
    for j in np.random.default_rng(0).choice(h.A.shape[0], 6, replace=False):
        assert h.b[j] == pytest.approx(support_lp(pb, ats, h.A[j]), abs=1e-7)
    # ζ_f: the LP ray along the nearest facet's normal has exactly length ζ_f,
    # and no direction reaches the boundary sooner
    nf = np.linalg.norm(h.A[:, 0:3], axis=1)
    j = int(np.argmin(np.where(nf > 1e-9, slack / np.maximum(nf, 1e-12), np.inf)))
    assert ray_length(pb, ats, h.A[j, 0:3] / nf[j], "moment") == pytest.approx(m.zeta_f, abs=1e-7)
    nm = np.linalg.norm(h.A[:, 3:6], axis=1)
    j = int(np.argmin(np.where(nm > 1e-9, slack / np.maximum(nm, 1e-12), np.inf)))
    assert ray_length(pb, ats, h.A[j, 3:6] / nm[j], "force") == pytest.approx(m.zeta_tau, abs=1e-7)
    # ζ in scaled coordinates (moments / r_p)
    r = pb.r_p
    sc = np.sqrt(nf**2 + (r * nm) ** 2)
    j = int(np.argmin(slack / sc))
    d = np.concatenate([h.A[j, 0:3], r * r * h.A[j, 3:6]]) / sc[j]  # unit in scaled space, mapped back
    assert ray_length(pb, ats, d, "none") == pytest.approx(m.zeta, abs=1e-7)
    rng = np.random.default_rng(2)
    for v in rng.normal(size=(8, 3)):
        assert ray_length(pb, ats, v / np.linalg.norm(v), "moment") >= m.zeta_f - 1e-7
        assert ray_length(pb, ats, v / np.linalg.norm(v), "force") >= m.zeta_tau - 1e-7


def test_general_enumeration_equals_w_inverse_for_n3(thesis_params) -> None:
    q = _q([10.0, 25.0, 0.0], [30.0, 50.0, 40.0])
    ws = wrench_set(wrench_problem(thesis_params, q), default_thrust_set(thesis_params))
    pb = ws.problem
    mapped = [P.points @ pb.A[i].T for i, P in enumerate(ws.polygons)]
    planes = [pb.A[i] @ P.basis for i, P in enumerate(ws.polygons)]
    h = minkowski_hrep(mapped, planes, [P.dim for P in ws.polygons], [P.z for P in ws.polygons])
    assert np.allclose(margins_from_hrep(h, pb.p, pb.r_p), margins_from_hrep(ws.hrep, pb.p, pb.r_p), atol=1e-9)
    assert h.A.shape[0] == ws.hrep.A.shape[0]  # only facets are kept


@pytest.mark.parametrize("n", [4, 5])
def test_over_actuated_margins_agree_with_lp(n: int) -> None:
    p = params_with(n)
    q = make_q([0, 0, 0], euler_zyx_to_quat(0.1, -0.2, 0.3), np.radians(np.linspace(30, 50, n)))
    ats = default_thrust_set(p)
    ws = wrench_set(wrench_problem(p, q), ats)
    m = margins_of(ws)
    assert m.feasible
    pb, h = ws.problem, ws.hrep
    slack = h.b - h.A @ pb.p
    nf = np.linalg.norm(h.A[:, 0:3], axis=1)
    j = int(np.argmin(np.where(nf > 1e-9, slack / np.maximum(nf, 1e-12), np.inf)))
    assert ray_length(pb, ats, h.A[j, 0:3] / nf[j], "moment") == pytest.approx(m.zeta_f, abs=1e-6)
    for v in np.random.default_rng(3).normal(size=(6, 3)):
        assert ray_length(pb, ats, v / np.linalg.norm(v), "moment") >= m.zeta_f - 1e-6
    for j in np.random.default_rng(4).choice(h.A.shape[0], 4, replace=False):
        assert h.b[j] == pytest.approx(support_lp(pb, ats, h.A[j]), abs=1e-6)


def test_more_multirotors_give_more_margin() -> None:
    m3 = capacity_margin(params_with(3, [1.02] * 3), make_q([0, 0, 0], [1, 0, 0, 0], [math.radians(40)] * 3))
    m4 = capacity_margin(params_with(4), make_q([0, 0, 0], [1, 0, 0, 0], [math.radians(40)] * 4))
    assert m4.zeta_f > m3.zeta_f and m4.zeta_tau > m3.zeta_tau


def test_slice_through_a_vertex_keeps_it_once() -> None:
    from onboard.wrench import preset_thrust_set
    from onboard.wrench.polytope import slice_thrust_set

    ats = preset_thrust_set(25.0, math.radians(35.0), 17)
    u = np.array([0.3, -0.2, 1.0])
    v = ats.vertices[5]
    P = slice_thrust_set(ats, u, float(u @ v))
    assert P.dim == 2
    assert np.sum(np.linalg.norm(P.points - v, axis=1) < 1e-9) == 1
    assert np.allclose(P.points @ u, u @ v)
    assert np.all(ats.contains(P.points, tol=1e-9))
    # the apex plane of a zero joint moment meets the cone only at the apex
    P0 = slice_thrust_set(ats, np.array([0.0, 0.0, 1.0]), 0.0)
    assert P0.dim == 0 and np.allclose(P0.points, 0.0)


def test_zero_gravity_gives_a_flat_set_and_zero_margin(thesis_params) -> None:
    import dataclasses

    m = capacity_margin(dataclasses.replace(thesis_params, g=0.0), make_q([0, 0, 0], [1, 0, 0, 0], [0.2] * 3))
    assert not m.feasible and (m.zeta, m.zeta_f, m.zeta_tau) == (0.0, 0.0, 0.0) and "flat" in m.reason


@pytest.mark.parametrize(("rpy", "legs"), CONFIGS)
@pytest.mark.parametrize("model", ["default", "paper-literal"])
def test_paper_pipeline_w_inverse_gives_the_same_margins(thesis_params, rpy, legs, model) -> None:
    """Augmented ATS → GAWS (A_t W⁻¹, eq. 39) → limb equilibrium and projection (40–44)."""
    from onboard.wrench.gaws import aws_from_gaws, generalized_wrench_matrix

    q = _q(rpy, legs)
    pb = wrench_problem(thesis_params, q, model)
    ats = default_thrust_set(thesis_params)
    if model == "default":
        assert np.allclose(generalized_wrench_matrix(pb), FPRModel(thesis_params).jacobian(q).T)
    h = aws_from_gaws(pb, ats)
    ref = margins_of(wrench_set(pb, ats))
    assert np.allclose(margins_from_hrep(h, pb.p, pb.r_p), (ref.zeta, ref.zeta_f, ref.zeta_tau), atol=1e-9)


def test_w_inverse_refuses_over_actuated() -> None:
    from onboard.wrench import WrenchInputError
    from onboard.wrench.gaws import gaws_hrep

    p = params_with(4)
    pb = wrench_problem(p, make_q([0, 0, 0], [1, 0, 0, 0], [0.7] * 4))
    with pytest.raises(WrenchInputError, match="n = 3"):
        gaws_hrep(pb, default_thrust_set(p))
