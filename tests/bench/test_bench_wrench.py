"""Benchmarks of the wrench-capability analysis (run with --benchmark-enable).

Targets (issue 3, n = 3): three margins of one configuration <= 0.5 ms, a 1°
sweep (89 configurations) <= 50 ms, the 5° roll/pitch map with 1° leg steps
<= 30 s on 2 cores. n = 4 and n = 6 are reported. With benchmarks disabled
(the default run) each body runs once, on a small grid for the map.
"""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest

from onboard.model import RobotParams, load_robot, load_robot_config, make_q
from onboard.model.rotations import euler_zyx_to_quat
from onboard.wrench import capacity_margin, default_thrust_set, leg_sweep

ROOT = Path(__file__).resolve().parents[2]
CFG = ROOT / "config" / "robot.yaml"
INCLINED = euler_zyx_to_quat(math.radians(10), math.radians(25), 0.0)


def params_n(n: int) -> RobotParams:
    if n == 3:
        return load_robot(CFG)
    cfg = load_robot_config(CFG)
    qc = msgspec.structs.replace(cfg.quadrotors, masses=[1.02] * n)
    return RobotParams.from_config(msgspec.structs.replace(cfg, n_legs=n, quadrotors=qc))


@pytest.mark.parametrize("n", [3, 4, 6])
def test_bench_capacity_margin(benchmark, n: int) -> None:
    p = params_n(n)
    default_thrust_set(p)  # build the ATS once (cached)
    q = make_q([0, 0, 0], INCLINED, np.radians(np.linspace(35, 50, n)))
    if n == 6:
        benchmark.pedantic(capacity_margin, args=(p, q), rounds=3, iterations=1)
    else:
        m = benchmark(capacity_margin, p, q)
        assert m.feasible


@pytest.mark.parametrize("n", [3, 4])
def test_bench_leg_sweep(benchmark, n: int) -> None:
    p = params_n(n)
    default_thrust_set(p)
    if n == 3:
        sw = benchmark(leg_sweep, p, INCLINED)
    else:
        sw = benchmark.pedantic(leg_sweep, args=(p, INCLINED), rounds=3, iterations=1)
    assert sw.theta_deg.shape == (89,) and sw.feasible.any()


def test_bench_orientation_map_2_workers(benchmark, tmp_path: Path) -> None:
    from tools.wrench.cli import main

    out = tmp_path / "map.csv"
    full = not benchmark.disabled
    args = ["map", "--config", str(CFG), "--workers", "2", "--no-progress", "--format", "csv", "--output", str(out)]
    args += ["--step", "5", "--max", "90"] if full else ["--step", "45", "--max", "90", "--leg-step", "5"]
    rc = benchmark.pedantic(main, args=(args,), rounds=1, iterations=1)
    assert rc == 0
    assert len(out.read_text().splitlines()) == 1 + (19 * 19 if full else 9)
