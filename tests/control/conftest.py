"""Fixtures for the control tests: the thesis robot, its gains, n-leg variants."""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np
import pytest

from onboard.control import ControlGains, load_gains
from onboard.model import FPRModel, RobotParams, load_robot, load_robot_config

ROOT = Path(__file__).resolve().parents[2]
ROBOT_YAML = ROOT / "config" / "robot.yaml"
GAINS_YAML = ROOT / "config" / "gains.yaml"


def params_for(n: int) -> RobotParams:
    """The thesis robot with ``n`` legs (masses cycled from Table B.1)."""
    cfg = load_robot_config(ROBOT_YAML)
    base = cfg.quadrotors.masses
    quads = msgspec.structs.replace(cfg.quadrotors, masses=[base[i % len(base)] for i in range(n)])
    return RobotParams.from_config(msgspec.structs.replace(cfg, n_legs=n, quadrotors=quads))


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
