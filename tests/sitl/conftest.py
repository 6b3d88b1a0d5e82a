"""Shared fixtures for the simulator tests."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from onboard.model import RobotParams, load_robot, load_robot_config

ROOT = Path(__file__).resolve().parents[2]
ROBOT_YAML = ROOT / "config" / "robot.yaml"
SITL_YAML = ROOT / "config" / "sitl.yaml"


def skewed_params(n: int) -> RobotParams:
    """An ``n``-leg robot with off-diagonal inertias, an off-centre platform CoM,
    a leg CoM off the leg axis and uneven α_i: every term of M, c, g is exercised."""
    cfg = load_robot_config(ROBOT_YAML)
    base = cfg.quadrotors.masses
    quads = msgspec.structs.replace(cfg.quadrotors, masses=[base[i % len(base)] + 0.013 * i for i in range(n)])
    plat = msgspec.structs.replace(
        cfg.platform,
        com=(0.004, -0.003, 0.010),
        inertia=((6.0e-4, 2.0e-5, -1.0e-5), (2.0e-5, 5.0e-4, 3.0e-5), (-1.0e-5, 3.0e-5, 9.0e-4)),
    )
    legs = msgspec.structs.replace(
        cfg.legs,
        com=(0.599, 0.002, -0.001),
        inertia=((2.0e-4, 1.0e-6, 0.0), (1.0e-6, 0.035, 2.0e-6), (0.0, 2.0e-6, 0.0349)),
        alpha_deg=[0.0 + 360.0 * i / n + 7.0 * (i % 2) for i in range(n)],
    )
    return RobotParams.from_config(msgspec.structs.replace(cfg, n_legs=n, quadrotors=quads, platform=plat, legs=legs))


@pytest.fixture(scope="session")
def params3() -> RobotParams:
    return load_robot(ROBOT_YAML)
