"""Shared fixtures for the model tests: the thesis robot and n-leg variants."""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np
import pytest

from onboard.model import FPRModel, RobotParams, load_robot, load_robot_config
from onboard.model.rotations import quat_integrate

ROOT = Path(__file__).resolve().parents[2]
ROBOT_YAML = ROOT / "config" / "robot.yaml"


def params_for(n: int, spread_kg: float = 0.01) -> RobotParams:
    """The thesis robot with ``n`` legs: masses cycled from Table B.1, leg i
    heavier by ``i · spread_kg`` so that legs differ."""
    cfg = load_robot_config(ROBOT_YAML)
    base = cfg.quadrotors.masses
    quads = msgspec.structs.replace(
        cfg.quadrotors, masses=[base[i % len(base)] + spread_kg * i for i in range(n)]
    )
    return RobotParams.from_config(msgspec.structs.replace(cfg, n_legs=n, quadrotors=quads))


@pytest.fixture(scope="session")
def params3() -> RobotParams:
    """The thesis robot exactly as in config/robot.yaml (Table B.1)."""
    return load_robot(ROBOT_YAML)


@pytest.fixture(scope="session")
def model3(params3: RobotParams) -> FPRModel:
    return FPRModel(params3)


def random_state(rng: np.random.Generator, n: int, theta_range=(0.1, 1.4)) -> tuple[np.ndarray, np.ndarray]:
    """A random (q, ν) with a unit quaternion and leg angles in ``theta_range``."""
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    q = np.concatenate([rng.normal(size=3), quat, rng.uniform(*theta_range, size=n)])
    nu = rng.normal(size=6 + n)
    return q, nu


def advance(q: np.ndarray, nu: np.ndarray, h: float) -> np.ndarray:
    """q after moving with constant ν for time h (world v, body ω, leg rates)."""
    out = q.copy()
    out[0:3] += h * nu[0:3]
    out[3:7] = quat_integrate(q[3:7], nu[3:6], h)
    out[7:] += h * nu[6:]
    return out
