"""Benchmarks of the onboard controller (run with --benchmark-enable).

Target (issue 5): one full control step — reference, model terms, law,
observer, setpoints — for n = 3 <= 500 µs on this machine; issue 21:
<= 100 µs. The step's M and C come from the controller's backend
(``Controller.backend``: Pinocchio when ``pin`` is installed, else numpy;
``FPR_MODEL_BACKEND=numpy`` forces the reference): both are timed, and the
fused pieces of issue 21 are pinned here to what they replace (identical
floats; Pinocchio's M, C to 1e-12).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from onboard.control import ControlInput, Controller, Law, Mode, load_gains, make_chi
from onboard.control.observers import FirstOrderObserver
from onboard.control.reference import teleop_reference
from onboard.control.setpoints import saturate_thrusts, setpoint
from onboard.control.terms import dynamics_terms, frames_and_jacobian
from onboard.model import load_robot
from onboard.model.dynamics_spatial import spatial_constants
from onboard.model.rotations import euler_zyx_to_quat, quat_from_axis_angle
from tests.control.zeta import RawZeta, zeta  # noqa: F401

PARAMS = load_robot("config/robot.yaml")
GAINS = load_gains("config/gains.yaml")
THETA = np.radians([50.0, 52.0, 48.0])
AGENTS = [
    zeta(theta=float(THETA[j]),
        v=np.array([0.05, -0.02, 0.01]) * (j + 1),
        quat=quat_from_axis_angle([0.1 * j, 1.0, 0.2], 0.15),
        thrust=11.5 + 0.1 * j,
    )
    for j in range(3)
]
CHI = make_chi([0.1, 0.0, 0.05], 0.1, math.radians(3), math.radians(-2), np.radians([55.0, 55.0, 55.0]))
CHI_DOT = make_chi([0.0, 0.0, 0.0], 0.0, 0.01, 0.0, [0.01, 0.0, 0.0])
QUAT_P = euler_zyx_to_quat(0.05, -0.03, 0.0)


def _stepper(law: Law, mode: Mode = Mode.AUTO, backend: str | None = None):
    c = Controller(PARAMS, GAINS, 0, backend=backend)
    ticks = itertools.count()

    def step():
        return c.step(
            ControlInput(
                t=0.004 * next(ticks),
                quat_p=QUAT_P,
                agents=AGENTS,
                chi_d=CHI,
                chi_d_dot=CHI_DOT,
                yaw_local=0.7,
                battery_v=11.8,
                contact_force=1.0,
                mode=mode,
                law=law,
            )
        )

    step()
    return step


@pytest.mark.parametrize("law", [Law.PID, Law.IMPEDANCE])
def test_bench_full_control_step(benchmark, law: Law) -> None:
    """Reference + state (FKM) + J, M, C, c, g + observer + law + setpoints, n = 3, C mode."""
    out = benchmark(_stepper(law))
    assert np.isfinite(out.u_f) and out.mode is Mode.C


@pytest.mark.parametrize("backend", ["numpy", "pinocchio"])
def test_bench_full_control_step_backend(benchmark, backend: str) -> None:
    """The PID step with M, C from each backend (Pinocchio skipped without ``pin``)."""
    from onboard.model import pinocchio_backend

    if backend == "pinocchio" and not pinocchio_backend.available():
        pytest.skip("pin not installed")
    out = benchmark(_stepper(Law.PID, backend=backend))
    assert np.isfinite(out.u_f)


def _inputs(rng: np.random.Generator, k: int, idx: int) -> ControlInput:
    th = np.radians(50 + 5 * rng.standard_normal(3))
    agents = [zeta(theta=float(th[j]), v=rng.normal(0, 0.1, 3), quat=quat_from_axis_angle(rng.normal(0, 1, 3), rng.normal(0, 0.2)),
                   thrust=float(11 + rng.normal(0, 1))) for j in range(3)]
    if k % 7 == 3:
        agents[(idx + 1) % 3] = None
    chi = make_chi(rng.normal(0, .2, 3), rng.normal(0, .2), rng.normal(0, .1), rng.normal(0, .1),
                   np.radians(50 + 10 * rng.standard_normal(3)))
    chid = make_chi(rng.normal(0, .1, 3), rng.normal(0, .1), rng.normal(0, .05), rng.normal(0, .05), rng.normal(0, .05, 3))
    return ControlInput(t=0.004 * k, quat_p=euler_zyx_to_quat(rng.normal(0, .1), rng.normal(0, .1), 0.0), agents=agents,
                        chi_d=chi, chi_d_dot=chid, yaw_local=float(rng.normal(0, 1)), battery_v=float(11 + rng.normal(0, 2)),
                        contact_force=float(abs(rng.normal(0, 2))), wrench_d=None if k % 5 else rng.normal(0, 1, 9),
                        mode=[Mode.AUTO, Mode.C, Mode.NC][(k // 3) % 3], law=[Law.PID, Law.IMPEDANCE][k % 2])


def test_pinocchio_control_step_equals_the_numpy_one() -> None:
    """The controller with Pinocchio's M, C: every output within 1e-12 of the numpy reference's."""
    from onboard.model import pinocchio_backend

    if not pinocchio_backend.available():
        pytest.skip("pin not installed")
    worst = 0.0
    for idx in range(3):
        a, b = Controller(PARAMS, GAINS, idx, backend="numpy"), Controller(PARAMS, GAINS, idx, backend="pinocchio")
        ra, rb = np.random.default_rng(idx), np.random.default_rng(idx)
        for k in range(60):
            oa, ob = a.step(_inputs(ra, k, idx)), b.step(_inputs(rb, k, idx))
            assert (oa.mode, oa.law, oa.saturated_any, oa.singular) == (ob.mode, ob.law, ob.saturated_any, ob.singular)
            for name in ("tau", "tau_e_hat", "f", "f_raw", "quat", "nu", "eps"):
                x, y = getattr(oa, name), getattr(ob, name)
                worst = max(worst, float(np.max(np.abs(x - y) / np.maximum(1.0, np.abs(x)))))
            worst = max(worst, abs(oa.u_f - ob.u_f), abs(oa.thrust - ob.thrust) / max(1.0, abs(oa.thrust)))
    assert worst <= 1e-12, worst


def test_bench_full_control_step_nc(benchmark) -> None:
    out = benchmark(_stepper(Law.PID, Mode.NC))
    assert out.mode is Mode.NC


def test_bench_model_terms(benchmark) -> None:
    """Frames, J, M, C, c, g with the precomputed spatial constants (as the controller calls them)."""
    q = np.concatenate([[0, 0, 0], QUAT_P, THETA])
    nu = np.linspace(-0.1, 0.1, 9)
    sc = spatial_constants(PARAMS)

    def terms():
        fr, J = frames_and_jacobian(PARAMS, q)
        return dynamics_terms(PARAMS, fr, J, nu, sc)

    assert benchmark(terms).M.shape == (9, 9)


def test_bench_reference_observer_setpoint(benchmark) -> None:
    obs = FirstOrderObserver(np.ones(9))
    obs.update(0.0, np.zeros(9), np.zeros(9))
    f = np.array([[0.5, 0.2, 11.0], [-0.3, 0.4, 11.2], [0.1, -0.5, 11.4]])

    def pieces():
        teleop_reference(CHI, CHI_DOT, 0.05, -0.03, GAINS.reference)
        obs.update(0.004, np.ones(9), np.ones(9))
        fs, _ = saturate_thrusts(f, PARAMS.thrust_max, PARAMS.tilt_max)
        return setpoint(fs[0], np.array([0.6, 0.0, 0.8]), PARAMS.beta, 0.1, 0.7, 25.0)

    assert benchmark(pieces).thrust > 0
