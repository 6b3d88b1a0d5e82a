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
