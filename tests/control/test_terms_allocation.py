"""Model terms of the control step and the thrust distribution (3.32)."""

from __future__ import annotations

import numpy as np
import pytest

from onboard.control.allocation import distribute
from onboard.control.terms import dynamics_terms, frames_and_jacobian
from onboard.model import FPRModel

from tests.control.conftest import params_for


def _random_state(rng, n):
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    q = np.concatenate([rng.normal(size=3), quat, rng.uniform(0.2, 1.4, size=n)])
    return q, rng.normal(size=6 + n)


@pytest.mark.parametrize("n", [3, 4, 6])
def test_terms_match_the_foundation_model(rng, n: int) -> None:
    params = params_for(n)
    model = FPRModel(params)
    for _ in range(5):
        q, nu = _random_state(rng, n)
        fr, J = frames_and_jacobian(params, q)
        t = dynamics_terms(params, fr, J, nu)
        ref = model.evaluate(q, nu)
        np.testing.assert_allclose(t.J, ref.J, atol=1e-12)
        np.testing.assert_allclose(t.M, ref.M, atol=1e-12)
        np.testing.assert_allclose(t.c, ref.c, atol=1e-10)  # C ν + g = RNE bias
        np.testing.assert_allclose(t.g, ref.g, atol=1e-10)  # g M[:, 2] = static model
        np.testing.assert_allclose(t.Ct_nu, model.coriolis(q, nu).T @ nu, atol=1e-10)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_distribution_reproduces_tau_with_minimum_norm(rng, n: int) -> None:
    params = params_for(n)
    q, _ = _random_state(rng, n)
    _, J = frames_and_jacobian(params, q)
    tau = rng.normal(size=6 + n) * 10
    f, singular = distribute(J, tau)
    assert not singular
    np.testing.assert_allclose(J.T @ f, tau, atol=1e-9)  # τ = Jᵀ f (2.28)
    np.testing.assert_allclose(f, np.linalg.pinv(J.T) @ tau, atol=1e-9)
    if n > 3:  # any other solution f + z, z in null(Jᵀ), is longer
        z = np.linalg.svd(J.T)[2][-1]
        assert np.linalg.norm(f) < np.linalg.norm(f + 0.1 * z)


def test_distribution_stays_finite_when_singular() -> None:
    params = params_for(3)
    q = np.concatenate([[0, 0, 0], [1.0, 0, 0, 0], [0.0, 0.0, 0.0]])  # flat legs: singular
    _, J = frames_and_jacobian(params, q)
    f, singular = distribute(J, np.arange(9.0))
    assert np.all(np.isfinite(f))
    assert singular


@pytest.mark.parametrize("n", [3, 4, 5])
def test_direct_lapack_solves_equal_numpy_solve(rng, n: int) -> None:
    """The dgesv fast path gives np.linalg.solve's (3.32) and (2.21) to rounding."""
    from onboard.control.allocation import forward_kinematics

    params = params_for(n)
    for _ in range(20):
        q, _ = _random_state(rng, n)
        _, J = frames_and_jacobian(params, q)
        tau, v = rng.normal(size=6 + n) * 10, rng.normal(size=3 * n)
        if n == 3:
            f_ref, nu_ref = np.linalg.solve(J.T, tau), np.linalg.solve(J, v)
        else:
            f_ref, nu_ref = J @ np.linalg.solve(J.T @ J, tau), np.linalg.solve(J.T @ J, J.T @ v)
        (f, s1), (nu, s2) = distribute(J, tau), forward_kinematics(J, v)
        assert not s1 and not s2
        np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(nu, nu_ref, rtol=1e-12, atol=1e-12)


def test_exactly_singular_falls_back_to_least_squares() -> None:
    """A zero pivot (dgesv info > 0) takes the lstsq path, like LinAlgError did."""
    from onboard.control.allocation import forward_kinematics

    J = np.eye(9)
    J[4, 4] = 0.0
    f, singular = distribute(J, np.arange(9.0))
    assert singular and np.all(np.isfinite(f)) and f[4] == 0.0
    nu, singular = forward_kinematics(J, np.arange(9.0))
    assert singular and nu[4] == 0.0
