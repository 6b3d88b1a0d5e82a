"""Fixtures for the control tests: the thesis robot, its gains, n-leg variants."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from onboard.control import ControlGains, load_gains
from onboard.model import FPRModel, RobotParams, load_robot
from tests.model.conftest import params_for as _model_params_for

ROOT = Path(__file__).resolve().parents[2]
ROBOT_YAML = ROOT / "config" / "robot.yaml"
GAINS_YAML = ROOT / "config" / "gains.yaml"


def params_for(n: int) -> RobotParams:
    """The thesis robot with ``n`` legs, masses cycled from Table B.1 unperturbed."""
    return _model_params_for(n, spread_kg=0.0)


@pytest.fixture(scope="session")
def params3() -> RobotParams:
    return load_robot(ROBOT_YAML)


@pytest.fixture(scope="session")
def model3(params3: RobotParams) -> FPRModel:
    return FPRModel(params3)


@pytest.fixture(scope="session")
def gains() -> ControlGains:
    return load_gains(GAINS_YAML)


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
