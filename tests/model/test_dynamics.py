"""Dynamics: the thesis' own validation (2.6, Table 2.1) and independent checks.

RNE (Khalil) and CRBA/Coriolis (Featherstone, Echeandia) are compared with
each other, and both with energies computed body by body from finite
differences of body positions — a third path that shares no code with them.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.model import FPRModel
from onboard.model.geometry import frames, joint_positions, leg_rotations
from onboard.model.rotations import quat_to_rot
from tests.model.conftest import advance, params_for, random_state

# Thesis eq. (2.94).
Q_294 = np.array([0.815, 0.906, 0.127, 0.795, 0.550, 0.085, 0.242, 0.547, 0.958, 0.965])
NU_294 = np.array([0.158, 0.971, 0.957, 0.485, 0.800, 0.142, 0.422, 0.916, 0.792])


def test_thesis_validation_294(model3: FPRModel) -> None:
    """Table 2.1: M_RNE = M_CRBA, c_RNE(g=0) = C ν, c_RNE(ν=0) = g_static."""
    q = Q_294.copy()
    q[3:7] /= np.linalg.norm(q[3:7])
    M_rne, M_crba = model3.inertia_rne(q), model3.inertia(q)
    assert np.max(np.abs(M_rne - M_crba)) < 1e-12
    C = model3.coriolis(q, NU_294)
    assert np.max(np.abs(model3.coriolis_vector(q, NU_294) - C @ NU_294)) < 1e-12
    g_rne = model3.bias(q, np.zeros(9))
    assert np.max(np.abs(g_rne - model3.gravity(q))) < 1e-12
    # Not all zeros: the comparison is between non-trivial quantities.
    assert np.linalg.norm(C @ NU_294) > 1.0 and np.linalg.norm(g_rne) > 30.0


def _kinetic_energy(params, q: np.ndarray, nu: np.ndarray, h: float = 1e-6) -> float:
    """½ Σ (m |ċ|² + ωᵀ I_c ω) per body, velocities by central differences."""

    def bodies(qq: np.ndarray):
        R = quat_to_rot(qq[3:7])
        Rl = R[None] @ leg_rotations(params.alpha, qq[7:])  # leg frames in F_0
        pa = qq[0:3] + joint_positions(params) @ R.T
        com_p = qq[0:3] + R @ (params.ms_p / params.m_p)
        com_l = pa + Rl @ (params.ms_l / params.m_l)
        tips = pa + params.l * Rl[:, :, 0]
        return R, Rl, com_p, com_l, tips

    qp, qm = advance(q, nu, h), advance(q, nu, -h)
    Rp1, Rl1, cp1, cl1, t1 = bodies(qp)
    Rp0, Rl0, cp0, cl0, t0 = bodies(qm)
    R, Rl, *_ = bodies(q)

    def omega_world(Ra, Rb, Rc):  # ω from Ṙ Rᵀ = [ω]x
        W = (Ra - Rb) / (2 * h) @ Rc.T
        return np.array([W[2, 1], W[0, 2], W[1, 0]])

    def inertia_at_com(I_o, m, s):
        return I_o - m * (np.dot(s, s) * np.eye(3) - np.outer(s, s))

    T = 0.5 * params.m_p * np.sum(((cp1 - cp0) / (2 * h)) ** 2)
    w = omega_world(Rp1, Rp0, R)
    Ic = R @ inertia_at_com(params.I_p, params.m_p, params.ms_p / params.m_p) @ R.T
    T += 0.5 * w @ Ic @ w
    s_l = params.ms_l / params.m_l
    Ic_l = inertia_at_com(params.I_l, params.m_l, s_l)
    for i in range(params.n):
        T += 0.5 * params.m_l * np.sum(((cl1[i] - cl0[i]) / (2 * h)) ** 2)
        wl = omega_world(Rl1[i], Rl0[i], Rl[i])
        T += 0.5 * wl @ (Rl[i] @ Ic_l @ Rl[i].T) @ wl
        T += 0.5 * params.m_b[i] * np.sum(((t1[i] - t0[i]) / (2 * h)) ** 2)
    return float(T)


def _potential_energy(params, q: np.ndarray) -> float:
    R = quat_to_rot(q[3:7])
    Rl = R[None] @ leg_rotations(params.alpha, q[7:])
    pa = q[0:3] + joint_positions(params) @ R.T
    z = params.m_p * (q[2] + (R @ (params.ms_p / params.m_p))[2])
    z += params.m_l * np.sum(pa[:, 2] + (Rl @ (params.ms_l / params.m_l))[:, 2])
    z += np.sum(params.m_b * (pa[:, 2] + params.l * Rl[:, 2, 0]))
    return float(params.g * z)


@pytest.mark.parametrize("n", [3, 4, 6])
def test_energies_match_bodywise_computation(n: int) -> None:
    """½νᵀMν is the kinetic energy and g(q)ᵀν the rate of potential energy."""
    params = params_for(n)
    model = FPRModel(params)
    rng = np.random.default_rng(n)
    for _ in range(5):
        q, nu = random_state(rng, n)
        T_model = 0.5 * nu @ model.inertia(q) @ nu
        assert T_model == pytest.approx(_kinetic_energy(params, q, nu), rel=1e-7)
        h = 1e-6
        dV = (_potential_energy(params, advance(q, nu, h)) - _potential_energy(params, advance(q, nu, -h))) / (2 * h)
        assert model.gravity(q) @ nu == pytest.approx(dV, rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("n", [3, 4, 6])
def test_rne_and_spatial_agree_for_any_n(n: int) -> None:
    model = FPRModel(params_for(n))
    rng = np.random.default_rng(100 + n)
    for _ in range(10):
        q, nu = random_state(rng, n, theta_range=(-3.0, 3.0))
        M = model.inertia(q)
        assert np.max(np.abs(model.inertia_rne(q) - M)) < 1e-12 * max(1.0, np.max(np.abs(M)))
        cv = model.coriolis_vector(q, nu)
        assert np.max(np.abs(model.coriolis(q, nu) @ nu - cv)) < 1e-11 * max(1.0, np.max(np.abs(cv)))
        assert np.max(np.abs(model.bias(q, np.zeros(6 + n)) - model.gravity(q))) < 1e-12


def test_inverse_and_forward_dynamics_are_inverse(model3: FPRModel) -> None:
    rng = np.random.default_rng(7)
    q, nu = random_state(rng, 3)
    nu_dot = rng.normal(size=9)
    tau = model3.inverse_dynamics(q, nu, nu_dot)
    assert np.allclose(model3.forward_dynamics(q, nu, tau), nu_dot, atol=1e-10)
    assert np.allclose(tau, model3.inertia(q) @ nu_dot + model3.bias(q, nu), atol=1e-11)


_angles = st.floats(min_value=-3.0, max_value=3.0)


@settings(max_examples=40, deadline=None)
@given(
    n=st.sampled_from([3, 4, 5]),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
)
def test_inertia_spd_and_mdot_minus_2c_skew(n: int, seed: int) -> None:
    """M symmetric positive definite; Ṁ − 2C skew-symmetric (2.64–2.65)."""
    model = FPRModel(params_for(n))
    rng = np.random.default_rng(seed)
    q, nu = random_state(rng, n, theta_range=(-3.0, 3.0))
    M = model.inertia(q)
    assert np.max(np.abs(M - M.T)) < 1e-13
    assert np.min(np.linalg.eigvalsh(M)) > 1e-6
    h = 1e-6
    M_dot = (model.inertia(advance(q, nu, h)) - model.inertia(advance(q, nu, -h))) / (2 * h)
    S = M_dot - 2 * model.coriolis(q, nu)
    scale = max(1.0, float(np.max(np.abs(M_dot))))
    assert np.max(np.abs(S + S.T)) < 1e-6 * scale


def test_printed_eq_282_is_not_admissible(params3) -> None:
    """Why the module deviates from (2.82): with its Ṡ_p, Ṁ ≠ C + Cᵀ."""
    from tests.model import spatial_reference as ref

    rng = np.random.default_rng(3)
    q, nu = random_state(rng, 3)

    def printed(R_p, nu_p):
        S, _ = ref.platform_subspace(R_p, nu_p)
        Sd = np.zeros((6, 6))
        w = nu_p[3:6]
        Sd[3:6, 0:3] = -np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])  # [ω]xᵀ
        return S, Sd

    model = FPRModel(params3)
    h = 1e-6
    M_dot = (model.inertia(advance(q, nu, h)) - model.inertia(advance(q, nu, -h))) / (2 * h)
    C_printed = ref.inertia_coriolis(params3, frames(params3, q), nu, subspace=printed)[1]
    assert np.max(np.abs(M_dot - C_printed - C_printed.T)) > 1e-2
    C = model.coriolis(q, nu)
    assert np.max(np.abs(M_dot - C - C.T)) < 1e-6
