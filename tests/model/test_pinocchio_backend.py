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


def _paths(n: int):
    """PinocchioFPR on its two paths: fast (the default here) and the general one (copies,
    symmetrisation, joint-Jacobian pass)."""
    from onboard.model.pinocchio_backend import PinocchioFPR

    params = params_for(n)
    fast, general = PinocchioFPR(params), PinocchioFPR(params)
    general.fast = False
    return fast, general


def test_this_pinocchio_takes_the_fast_path() -> None:
    """Session 7 (issue 21): with the installed pin, evaluate uses the WORLD-convention CRBA's
    joint Jacobians and no copies (probed bit for bit)."""
    fast, _ = _paths(3)
    assert fast.fast


@settings(max_examples=25, deadline=None)
@given(n=st.integers(min_value=3, max_value=8), seed=st.integers(min_value=0, max_value=2**31 - 1))
def test_fast_and_general_paths_agree(n: int, seed: int) -> None:
    """J is the same to the bit on both paths; M, c, g to rounding (WORLD vs LOCAL CRBA), and all
    equal the numpy reference; inertia_coriolis_pin is the same to the bit with and without copies."""
    fast, general = _paths(n)
    ref = FPRModel(params_for(n), backend="numpy")
    rng = np.random.default_rng(seed)
    for _ in range(3):
        q, nu = random_state(rng, n, theta_range=(-3.0, 3.0))
        qp = fast.pin_q(q)
        a, c = (p.evaluate_pin(qp, nu) for p in (fast, general))
        r = ref.evaluate(q, nu)
        for k, x_ref in enumerate((r.J, r.M, r.c, r.g)):
            for x in (a[k], c[k]):
                _close(x, x_ref)
        np.testing.assert_array_equal(a[0], c[0])
        np.testing.assert_array_equal(a[1], a[1].T)
        for x, y in zip(fast.inertia_coriolis_pin(qp, nu), general.inertia_coriolis_pin(qp, nu)):
            np.testing.assert_array_equal(x, y)


def test_fast_terms_are_arrays_of_their_own() -> None:
    """Without the copies, no term aliases Pinocchio's Data, nor another call's terms."""
    fast, _ = _paths(4)
    rng = np.random.default_rng(11)
    q1, nu1 = random_state(rng, 4)
    q2, nu2 = random_state(rng, 4)
    first = fast.evaluate(q1, nu1)
    kept = [x.copy() for x in first]
    second = fast.evaluate(q2, nu2)
    for x, y in zip(first, kept):
        np.testing.assert_array_equal(x, y)
    d = fast.data
    for x in (*first, *second, *fast.inertia_coriolis(q1, nu1)):
        assert not any(np.shares_memory(x, y) for y in (d.M, d.tau, d.C, d.J, d.g))


def _error(fn, *args) -> str:
    from onboard.model import StateError

    with pytest.raises(StateError) as exc:
        fn(*args)
    return str(exc.value)


def test_bad_input_raises_the_reference_errors() -> None:
    """Pinocchio's evaluate refuses exactly what the numpy reference refuses, with its message;
    a quaternion within the tolerance (even within rounding of it) gives the reference terms."""
    from onboard.model.rotations import QUAT_NORM_TOL

    n = 3
    fast, ref = FPRModel(params_for(n), backend="pinocchio"), FPRModel(params_for(n), backend="numpy")
    q, nu = random_state(np.random.default_rng(3), n)

    def with_(x: np.ndarray, i: int, value: float) -> np.ndarray:
        y = x.copy()
        y[i] = value
        return y

    bad = [
        (q[:-1], nu), (list(q) + [0.0], nu), (q.reshape(2, 5), nu), (with_(q, 0, np.nan), nu),
        (with_(q, 8, np.inf), nu), (with_(q, 3, -np.inf), nu), (np.r_[q[:3], 2 * q[3:7], q[7:]], nu),
        (np.r_[q[:3], q[3:7] * (1 + 1.01 * QUAT_NORM_TOL), q[7:]], nu), (np.r_[q[:3], 0, 0, 0, 0, q[7:]], nu),
        (np.r_[q[:3], 1e200, 0, 0, 0, q[7:]], nu), (q, nu[:-1]), (q, with_(nu, 2, np.nan)),
        (q, with_(nu, 8, -np.inf)), (q, np.zeros((9, 1))), (with_(q, 0, np.nan), nu[:-1]),
    ]
    for qb, nub in bad:
        with np.errstate(over="ignore"):  # the reference's norm of the 1e200 quaternion
            assert _error(fast.evaluate, qb, nub) == _error(ref.evaluate, qb, nub)
    for scale in (1.0, 1 + 5e-4, 1 - 5e-4, 1 + QUAT_NORM_TOL * (1 - 1e-11), 1 - QUAT_NORM_TOL * (1 - 1e-11)):
        qd = np.r_[q[:3], q[3:7] * scale, q[7:]]
        qd_in = qd.copy()
        t, r = fast.evaluate(qd, nu), ref.evaluate(qd, nu)
        np.testing.assert_array_equal(qd, qd_in)  # the caller's q is not normalised in place
        for a, b in zip((t.J, t.M, t.c, t.g), (r.J, r.M, r.c, r.g)):
            _close(a, b)
    t, r = fast.evaluate(q.tolist(), tuple(nu)), ref.evaluate(q, nu)  # any ArrayLike
    for a, b in zip((t.J, t.M, t.c, t.g), (r.J, r.M, r.c, r.g)):
        _close(a, b)
