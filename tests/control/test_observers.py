"""Wrench observers (3.2): time constants on a simple plant, and on the FPR."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.control import Controller, Law, ObserverKind, make_chi
from onboard.control.config import ObserverGains, StateGroups
from onboard.control.observers import (
    FirstOrderObserver,
    SecondOrderObserver,
    SlidingModeObserver,
    make_observer,
    sgn_star,
)

from tests.control.plant import Plant, run_closed_loop

DT = 0.002


def simulate_simple_plant(obs, tau_e: np.ndarray, duration: float, t_step: float = 0.5):
    """Point masses ``M ν̇ = τ + τ_e`` with a known input τ; the external wrench
    steps from 0 to ``tau_e`` at ``t_step``. Returns times and estimates."""
    N = tau_e.shape[0]
    M = np.diag(np.linspace(1.0, 3.0, N))
    nu = np.zeros(N)
    ts, est = [], []
    tau_prev = np.zeros(N)
    for k in range(int(duration / DT)):
        t = k * DT
        # β = Cᵀν − g + τ with C = 0, g = 0; τ is the one held over the last step.
        ts.append(t)
        est.append(obs.update(DT if k else 0.0, M @ nu, tau_prev).copy())
        tau = np.sin(np.arange(N) + t)  # some known actuation
        te = tau_e if t >= t_step else np.zeros(N)
        nu = nu + DT * np.linalg.solve(M, tau + te)
        tau_prev = tau
    return np.array(ts), np.array(est)


def test_first_order_time_constant_is_one_over_K_O() -> None:
    k_o = np.array([2.0, 1.0, 0.5, 4.0])
    tau_e = np.array([1.0, -2.0, 0.5, 3.0])
    ts, est = simulate_simple_plant(FirstOrderObserver(k_o), tau_e, 0.5 + 6.0)
    for j in range(4):
        k = int(round((0.5 + 1.0 / k_o[j]) / DT))  # one time constant after the step
        assert est[k, j] / tau_e[j] == pytest.approx(1 - math.exp(-1), abs=0.01)  # (3.10–3.11)
        assert est[-1, j] == pytest.approx(tau_e[j], rel=0.01 if k_o[j] >= 1 else 0.06)
    assert np.allclose(est[ts < 0.5], 0.0, atol=1e-9)  # nothing before the step


def test_second_order_step_response_matches_3_14() -> None:
    k1 = np.array([4.0, 2.0])
    k2 = np.array([1.0, 0.5])  # ω_n = 2, ζ = 1 and ω_n = 1, ζ = 1 (Table 3.1)
    tau_e = np.array([2.0, -1.0])
    ts, est = simulate_simple_plant(SecondOrderObserver(k1, k2), tau_e, 0.5 + 8.0)
    for j, wn in enumerate([2.0, 1.0]):
        for t in (0.5, 1.0, 2.0, 4.0):
            k = int(round((0.5 + t) / DT))
            expected = 1 - (1 + wn * t) * math.exp(-wn * t)  # critically damped (3.16–3.17)
            assert est[k, j] / tau_e[j] == pytest.approx(expected, abs=0.015)


def test_sliding_mode_converges_in_finite_time() -> None:
    obs = SlidingModeObserver(np.array([4.0, 1.0]), np.array([3.2, 1.6]), epsilon=0.01)
    tau_e = np.array([1.5, -0.8])
    ts, est = simulate_simple_plant(obs, tau_e, 0.5 + 8.0)
    late = est[ts > 5.0]
    np.testing.assert_allclose(late, np.broadcast_to(tau_e, late.shape), atol=0.05)


def test_sgn_star_is_continuous() -> None:
    s = np.array([-1.0, -0.01, -0.005, 0.0, 0.005, 0.01, 1.0])
    np.testing.assert_allclose(sgn_star(s, 0.01), [-1, -1, -0.5, 0, 0.5, 1, 1])


def test_make_observer_picks_the_kind() -> None:
    for kind, cls in [
        (ObserverKind.FIRST_ORDER, FirstOrderObserver),
        (ObserverKind.SECOND_ORDER, SecondOrderObserver),
        (ObserverKind.SLIDING_MODE, SlidingModeObserver),
    ]:
        obs = make_observer(ObserverGains(kind=kind, k_o=StateGroups(2, 1, 1)), 3)
        assert isinstance(obs, cls) and obs.estimate.shape == (9,)


@pytest.mark.parametrize("kind", list(ObserverKind))
def test_external_wrench_on_the_fpr_is_estimated(params3, model3, gains, kind) -> None:
    """Constant external wrench on the hovering FPR under PID: τ̂_e → τ_e, and the
    first-order observer's platform-force estimate crosses 63 % at 1/K_O."""
    import msgspec

    g = msgspec.structs.replace(gains, observer=msgspec.structs.replace(gains.observer, kind=kind))
    plant = Plant.hovering(model3, np.radians([50, 50, 50]))
    ctrls = [Controller(params3, g, i) for i in range(3)]
    chi = make_chi([0, 0, 0], 0, 0, 0, np.radians([50, 50, 50]))
    tau_e = np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0, 0.2, 0.2, 0.2])  # payload-like
    t_on = 1.0
    est = []

    def hook(k, t, plant, outs):
        plant.tau_ext = tau_e if t >= t_on - 1e-9 else None
        est.append((t, outs[0].tau_e_hat))

    run_closed_loop(plant, ctrls, chi, 7.0, dt=0.01, on_step=hook, law=Law.PID)
    ts = np.array([e[0] for e in est])
    tau_hat = np.array([e[1] for e in est])
    np.testing.assert_allclose(tau_hat[-1], tau_e, atol=0.05)
    np.testing.assert_allclose(tau_hat[ts < t_on - 0.02], 0.0, atol=0.02)  # no false estimate before
    if kind is ObserverKind.FIRST_ORDER:
        k_o = gains.observer.k_o.position
        # The estimate at step k reflects the wrench applied over the step before: one-step lag.
        k = int(np.searchsorted(ts, t_on + 1.0 / k_o)) + 1
        assert tau_hat[k, 2] / tau_e[2] == pytest.approx(1 - math.exp(-1), abs=0.03)
