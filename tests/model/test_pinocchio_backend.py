"""The Pinocchio backend of ``FPRModel.evaluate`` (onboard/model/pinocchio_backend.py,
issue 21) equals the pure-numpy reference (CRBA, RNE, static gravity, J of
2.20) on random states and robots, to 1e-12 relative to max(1, |x|); the
backend choice and the pickling of a model."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.model import FPRModel
from onboard.model.model import select_backend
from tests.model.conftest import params_for, random_state

pytest.importorskip("pinocchio")

TOL = 1e-12


def _close(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape
    err = np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)), initial=0.0)
    assert err <= TOL, err


@settings(max_examples=40, deadline=None)
@given(n=st.integers(min_value=3, max_value=8), seed=st.integers(min_value=0, max_value=2**31 - 1))
def test_pinocchio_terms_equal_the_reference(n: int, seed: int) -> None:
    params = params_for(n)
    fast = FPRModel(params, backend="pinocchio")
    rng = np.random.default_rng(seed)
    for _ in range(3):
        q, nu = random_state(rng, n, theta_range=(-3.0, 3.0))
        nu = nu * 3.0
        t, ref = fast.evaluate(q, nu), fast.evaluate_reference(q, nu)
        for a, b in ((t.J, ref.J), (t.M, ref.M), (t.c, ref.c), (t.g, ref.g)):
            _close(a, b)
        np.testing.assert_array_equal(t.M, t.M.T)
        M, C = fast.inertia_coriolis(q, nu)
        _close(M, ref.M)
        _close(C, fast.coriolis(q, nu))  # the same factorisation as Echeandia & Wensing's (2.84)


def test_terms_are_not_overwritten_by_the_next_call() -> None:
    m = FPRModel(params_for(3), backend="pinocchio")
    rng = np.random.default_rng(5)
    q1, nu1 = random_state(rng, 3)
    q2, nu2 = random_state(rng, 3)
    a = m.evaluate(q1, nu1)
    M1, c1 = a.M.copy(), a.c.copy()
    m.evaluate(q2, nu2)
    np.testing.assert_array_equal(a.M, M1)
    np.testing.assert_array_equal(a.c, c1)


def test_backend_choice(monkeypatch) -> None:
    assert select_backend("numpy") == "numpy"
    assert select_backend("pinocchio") == "pinocchio"
    assert select_backend("auto") == "pinocchio"  # pin is installed here
    monkeypatch.setenv("FPR_MODEL_BACKEND", "numpy")
    assert FPRModel(params_for(3)).backend == "numpy"
    with pytest.raises(ValueError, match="backend"):
        select_backend("matlab")


def test_pickled_model_rebuilds_pinocchio() -> None:
    m = FPRModel(params_for(4), backend="pinocchio")
    m2 = pickle.loads(pickle.dumps(m))
    q, nu = random_state(np.random.default_rng(1), 4)
    np.testing.assert_array_equal(m2.evaluate(q, nu).M, m.evaluate(q, nu).M)


def test_bad_state_is_refused_the_same_way() -> None:
    from onboard.model import StateError

    m = FPRModel(params_for(3), backend="pinocchio")
    q, nu = random_state(np.random.default_rng(2), 3)
    bad = q.copy()
    bad[3:7] *= 2.0
    with pytest.raises(StateError, match="norm"):
        m.evaluate(bad, nu)
    bad = q.copy()
    bad[8] = np.nan
    with pytest.raises(StateError, match="non-finite"):
        m.evaluate(bad, nu)
    with pytest.raises(StateError, match="nu"):
        m.evaluate(q, nu[:-1])
