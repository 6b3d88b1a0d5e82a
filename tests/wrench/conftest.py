"""Shared fixtures for the wrench tests: thesis/paper robots and n-leg variants."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from onboard.model import RobotParams, load_robot, load_robot_config

ROOT = Path(__file__).resolve().parents[2]
THESIS = ROOT / "config" / "robot.yaml"
PAPER = ROOT / "config" / "robot-paper.yaml"


def params_with(n: int | None = None, masses: list[float] | None = None, path: Path = THESIS, **quad) -> RobotParams:
    """robot.yaml with another leg count / multirotor masses / thrust limits."""
    cfg = load_robot_config(path)
    n = n or cfg.n_legs
    masses = masses or ([1.02] * n if n != cfg.n_legs else list(cfg.quadrotors.masses))
    qc = msgspec.structs.replace(cfg.quadrotors, masses=masses, **quad)
    return RobotParams.from_config(msgspec.structs.replace(cfg, n_legs=n, quadrotors=qc))


@pytest.fixture(scope="session")
def thesis_params() -> RobotParams:
    return load_robot(THESIS)


@pytest.fixture(scope="session")
def paper_params() -> RobotParams:
    return load_robot(PAPER)
