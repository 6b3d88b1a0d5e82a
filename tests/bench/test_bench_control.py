"""Benchmarks of the onboard controller (run with --benchmark-enable).

Target (issue 5): one full control step — reference, model terms, law,
observer, setpoints — for n = 3 <= 500 µs on this machine.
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
from tests.control.zeta import RawZeta, zeta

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


def _stepper(law: Law, mode: Mode = Mode.AUTO):
    c = Controller(PARAMS, GAINS, 0)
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
