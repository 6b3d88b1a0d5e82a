"""Benchmarks of the robot model (run with --benchmark-enable).

Target (issue 2): J, M, c, g together for n = 3 <= 200 µs on this machine.
"""

from __future__ import annotations

import numpy as np
import pytest

from onboard.model import FPRModel, load_robot, make_nu, make_q
from onboard.model import dynamics_rne, dynamics_spatial
from onboard.model.geometry import frames


@pytest.fixture(scope="module")
def model() -> FPRModel:
    return FPRModel(load_robot("config/robot.yaml"))


_QUAT = np.array([0.98, 0.1, 0.15, 0.05])
Q = make_q([0.1, 0.2, 1.0], _QUAT / np.linalg.norm(_QUAT), [0.8, 0.75, 0.85])
NU = make_nu([0.1, 0.2, 0.0], [0.05, -0.1, 0.02], [0.1, 0.0, -0.1])


def test_bench_evaluate_J_M_c_g(benchmark, model: FPRModel) -> None:
    """The control loop's per-step model: J, M (CRBA), c (RNE), g (static)."""
    terms = benchmark(model.evaluate, Q, NU)
    assert terms.M.shape == (9, 9)


def test_bench_inertia_rne(benchmark, model: FPRModel) -> None:
    fr = frames(model.params, Q)
    M = benchmark(dynamics_rne.inertia_rne, model.params, fr)
    assert np.allclose(M, M.T)


def test_bench_inertia_coriolis_spatial(benchmark, model: FPRModel) -> None:
    """M and C with the robot's precomputed SpatialConstants, as the control loop calls it."""
    fr = frames(model.params, Q)
    sc = dynamics_spatial.spatial_constants(model.params)
    M, C = benchmark(dynamics_spatial.inertia_coriolis, model.params, fr, NU, sc)
    assert C.shape == (9, 9)


def _best_us(fn, number: int = 400, repeat: int = 7) -> float:
    """Best of ``repeat`` means over ``number`` calls [µs] (the least disturbed on a shared machine)."""
    import time

    fn()
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best * 1e6


@pytest.mark.parametrize("n", [3, 4, 6])
def test_evaluate_vs_pinocchio_same_run(n: int, capsys) -> None:
    """Issue 21: ``FPRModel.evaluate`` (default backend) within 3x of Pinocchio's own
    crba + rnea + computeGeneralizedGravity + frame Jacobians, measured in this run,
    interleaved; the numpy reference is printed too. Prints, never asserts a time."""
    pin = pytest.importorskip("pinocchio")
    from tests.model.conftest import params_for, random_state

    params = params_for(n)
    model = FPRModel(params)  # auto: Pinocchio when installed
    ref = FPRModel(params, backend="numpy")
    pf = FPRModel(params, backend="pinocchio")._pin
    q, nu = random_state(np.random.default_rng(n), n)
    qp, zero = q[pf._perm], np.zeros(6 + n)
    frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def raw() -> None:
        pin.crba(pf.model, pf.data, qp)
        pin.rnea(pf.model, pf.data, qp, nu, zero)
        pin.computeGeneralizedGravity(pf.model, pf.data, qp)
        pin.computeJointJacobians(pf.model, pf.data, qp)
        pin.updateFramePlacements(pf.model, pf.data)
        for f in pf.tips:
            pin.getFrameJacobian(pf.model, pf.data, f, frame)

    t_raw, t_eval, t_ref = [], [], []
    for _ in range(3):  # interleaved, so that load changes hit all three alike
        t_raw.append(_best_us(raw))
        t_eval.append(_best_us(lambda: model.evaluate(q, nu)))
        t_ref.append(_best_us(lambda: ref.evaluate(q, nu), number=100, repeat=5))
    r, e, f = min(t_raw), min(t_eval), min(t_ref)
    with capsys.disabled():
        print(f"\n[model n={n}] pinocchio raw {r:.1f} us, FPRModel.evaluate ({model.backend}) {e:.1f} us "
              f"(x{e / r:.2f} of Pinocchio), numpy reference {f:.1f} us (x{f / r:.1f})")
    assert np.allclose(model.evaluate(q, nu).M, ref.evaluate(q, nu).M, atol=1e-12)


def test_control_step_model_share_same_run(capsys) -> None:
    """Issue 21, control step <= 100 µs: what the model terms cost inside the shipped
    controller's step (onboard/control, n = 3) and what they would cost from the
    Pinocchio backend (``FPRModel.inertia_coriolis``: the same M and C to ~1e-14).
    Prints the figures; the controller itself is not changed here."""
    pytest.importorskip("pinocchio")
    from tests.bench.test_bench_control import _stepper
    from onboard.control import Law
    from onboard.control.terms import dynamics_terms, frames_and_jacobian

    params = load_robot("config/robot.yaml")
    fast = FPRModel(params, backend="pinocchio")
    sc = dynamics_spatial.spatial_constants(params)
    step = _stepper(Law.PID)
    fr, J = frames_and_jacobian(params, Q)
    rows = []
    for _ in range(3):
        rows.append((
            _best_us(step, number=200, repeat=5),
            _best_us(lambda: dynamics_terms(params, fr, J, NU, sc), number=400),
            _best_us(lambda: dynamics_spatial.inertia_coriolis(params, fr, NU, sc), number=400),
            _best_us(lambda: fast.inertia_coriolis(Q, NU), number=400),
        ))
    full, terms, mc_np, mc_pin = (min(r[k] for r in rows) for k in range(4))
    with capsys.disabled():
        print(f"\n[control n=3] full step {full:.1f} us; dynamics_terms {terms:.1f} us of which M, C (spatial, numpy) "
              f"{mc_np:.1f} us; M, C from Pinocchio {mc_pin:.1f} us -> step ~{full - mc_np + mc_pin:.1f} us")
    M, C = fast.inertia_coriolis(Q, NU)
    assert np.allclose(C, dynamics_spatial.inertia_coriolis(params, fr, NU, sc)[1], atol=1e-12)
