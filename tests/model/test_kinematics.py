"""Geometry and kinematics: IGM, leg angles, J, J̇, FKM, τ = Jᵀf."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.model import FPRModel, make_nu, make_q
from onboard.model.rotations import omega_from_quat_dot, quat_conj, quat_mul, quat_to_rot
from tests.model.conftest import advance, params_for, random_state

Q_294 = np.array([0.815, 0.906, 0.127, 0.795, 0.550, 0.085, 0.242, 0.547, 0.958, 0.965])


def test_igm_flat_configuration(model3: FPRModel, params3) -> None:
    """At a flat platform the tips are at radius r + l cos θ, depth −l sin θ."""
    theta = math.radians(45)
    p = model3.igm(make_q([0.1, -0.2, 1.0], [1, 0, 0, 0], [theta] * 3))
    radial = np.hypot(p[:, 0] - 0.1, p[:, 1] + 0.2)
    assert np.allclose(radial, params3.r + params3.l * math.cos(theta))
    assert np.allclose(p[:, 2], 1.0 - params3.l * math.sin(theta))
    angles = np.degrees(np.arctan2(p[:, 1] + 0.2, p[:, 0] - 0.1)) % 360
    assert np.allclose(angles, [0.0, 120.0, 240.0])  # paper's α_i = 2π(i-1)/n


def test_igm_vs_jacobian_thesis_procedure(model3: FPRModel) -> None:
    """Thesis 2.6: p(q+δq) vs p(q) + J ν' with δq ~ N(0, 0.001) at q of (2.94).

    With σ = 0.001 the first-order remainder is itself ~1e-5 (median 9e-6
    over 200 draws): the thesis' "< 1e-5" holds only for part of the draws.
    So both orders are checked: first order < 1e-4 (a wrong J column gives
    > 1e-3), and with the second-order term ½ J̇ν'ν' (2.22) < 1e-7.
    """
    q = Q_294.copy()
    q[3:7] /= np.linalg.norm(q[3:7])
    rng = np.random.default_rng(0)
    J = model3.jacobian(q)
    p0 = model3.igm(q).ravel()
    for _ in range(20):
        dq = rng.normal(0.0, 0.001, size=10)
        q2 = q + dq
        q2[3:7] /= np.linalg.norm(q2[3:7])
        # ν' such that q2 = q advanced by ν' for unit time (body rate from the log map).
        dr = quat_mul(quat_conj(q[3:7]), q2[3:7])
        w = 2.0 * np.arctan2(np.linalg.norm(dr[1:]), dr[0]) * dr[1:] / np.linalg.norm(dr[1:])
        nu = np.concatenate([q2[0:3] - q[0:3], w, q2[7:] - q[7:]])
        # The thesis' (A.83) rate gives the same ν' to first order.
        w83 = omega_from_quat_dot(q[3:7], q2[3:7] - q[3:7])
        assert np.linalg.norm(w83 - w) < 1e-5
        first = model3.igm(q2).ravel() - (p0 + J @ nu)
        assert np.linalg.norm(first) < 1e-4
        second = first - 0.5 * model3.jacobian_dot(q, nu) @ nu
        assert np.linalg.norm(second) < 1e-7


@pytest.mark.parametrize("n", [3, 4, 6])
def test_jacobian_and_its_derivative_by_finite_differences(n: int) -> None:
    model = FPRModel(params_for(n))
    rng = np.random.default_rng(n)
    h = 1e-6
    for _ in range(5):
        q, nu = random_state(rng, n, theta_range=(-3, 3))
        v_fd = (model.igm(advance(q, nu, h)) - model.igm(advance(q, nu, -h))).ravel() / (2 * h)
        assert np.allclose(model.jacobian(q) @ nu, v_fd, atol=1e-8)
        Jd_fd = (model.jacobian(advance(q, nu, h)) - model.jacobian(advance(q, nu, -h))) / (2 * h)
        assert np.allclose(model.jacobian_dot(q, nu), Jd_fd, atol=1e-7)


@pytest.mark.parametrize("n", [3, 4, 6])
def test_forward_kinematics_recovers_nu(n: int) -> None:
    model = FPRModel(params_for(n))
    rng = np.random.default_rng(11)
    q, nu = random_state(rng, n)
    v = model.inverse_kinematics(q, nu)
    assert np.allclose(model.forward_kinematics(q, v), nu, atol=1e-10)
    nu_dot = rng.normal(size=6 + n)
    v_dot = model.jacobian(q) @ nu_dot + model.jacobian_dot(q, nu) @ nu  # (2.22)
    assert np.allclose(model.forward_kinematics_accel(q, nu, v_dot), nu_dot, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    theta=st.lists(st.floats(min_value=0.02, max_value=math.pi / 2 - 0.02), min_size=3, max_size=3),
    rpy=st.lists(st.floats(min_value=-1.0, max_value=1.0), min_size=3, max_size=3),
)
def test_jacobian_invertible_for_n3_in_open_quarter(theta, rpy) -> None:
    """J is invertible for θ_i in (0, π/2) when n = 3 (thesis 2.4.1, [Six, 2018b])."""
    from onboard.model.rotations import euler_zyx_to_quat

    model = FPRModel(params_for(3))
    J = model.jacobian(make_q([0, 0, 0], euler_zyx_to_quat(*rpy), theta))
    s = np.linalg.svd(J, compute_uv=False)
    assert s[-1] / s[0] > 1e-4


def test_jacobian_singular_at_zero_leg_angles(model3: FPRModel) -> None:
    """All legs horizontal (θ = 0): vertical force cannot be produced, J singular."""
    s = np.linalg.svd(model3.jacobian(make_q([0, 0, 0], [1, 0, 0, 0], [0.0, 0.0, 0.0])), compute_uv=False)
    assert s[-1] / s[0] < 1e-12


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(min_value=0, max_value=2**31 - 1), n=st.sampled_from([3, 4, 6]))
def test_power_balance(seed: int, n: int) -> None:
    """νᵀτ = vᵀf with τ = Jᵀf and v = Jν (2.29)."""
    model = FPRModel(params_for(n))
    rng = np.random.default_rng(seed)
    q, nu = random_state(rng, n, theta_range=(-3, 3))
    f = rng.normal(size=3 * n) * 10
    tau = model.actuation_wrench(q, f)
    v = model.inverse_kinematics(q, nu)
    assert nu @ tau == pytest.approx(v @ f, rel=1e-12, abs=1e-12)


def test_actuation_wrench_is_net_force_and_moment(model3: FPRModel) -> None:
    """τ's first block is Σ f_i; its moment block is Σ ᵖr_PBi × R_pᵀ f_i."""
    rng = np.random.default_rng(5)
    q, _ = random_state(rng, 3)
    f = rng.normal(size=9)
    tau = model3.actuation_wrench(q, f)
    fi = f.reshape(3, 3)
    assert np.allclose(tau[0:3], fi.sum(axis=0))
    R = quat_to_rot(q[3:7])
    arms = (model3.igm(q) - q[0:3]) @ R  # ᵖr_PBi
    assert np.allclose(tau[3:6], np.cross(arms, fi @ R).sum(axis=0))


@pytest.mark.parametrize("n", [3, 5])
def test_leg_angles_from_positions(n: int) -> None:
    model = FPRModel(params_for(n))
    rng = np.random.default_rng(2)
    q, _ = random_state(rng, n, theta_range=(0.05, 3.0))
    p = model.igm(q)
    assert np.allclose(model.leg_angles(q[0:3], q[3:7], p), q[7:], atol=1e-12)  # (2.11)
    local = (p - q[0:3]) @ quat_to_rot(q[3:7])  # ᵖp_i
    assert np.allclose(model.leg_angles_local(local), q[7:], atol=1e-12)  # (4.18)


def test_gravity_force_block_is_total_weight(model3: FPRModel, params3) -> None:
    g = model3.gravity(make_q([0, 0, 0], [1, 0, 0, 0], [0.8, 0.8, 0.8]))
    assert np.allclose(g[0:3], [0.0, 0.0, params3.m_tot * 9.81])
    assert params3.m_tot == pytest.approx(0.250 + 3 * 0.066 + 1.007 + 1.028 + 1.018)


def test_make_nu_layout() -> None:
    nu = make_nu([1, 2, 3], [4, 5, 6], [7, 8, 9])
    assert nu.tolist() == [1, 2, 3, 4, 5, 6, 7, 8, 9]
