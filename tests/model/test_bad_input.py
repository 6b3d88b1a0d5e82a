"""Bad input to the robot config and the model: clear one-line errors."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from onboard.configfile import ConfigError, convert, load
from onboard.model import FPRModel, RobotConfig, StateError, load_robot, make_q
from tests.model.conftest import ROBOT_YAML

ROOT = ROBOT_YAML.parents[1]
RAW = yaml.safe_load(ROBOT_YAML.read_text())


def _mutated(fn) -> dict:
    raw = copy.deepcopy(RAW)
    fn(raw)
    return raw


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda r: r.__setitem__("n_legs", 2), "field 'n_legs' = 2: must be >= 3"),
        (lambda r: r["platform"].__setitem__("mass", -0.25), "field 'platform.mass' = -0.25: must be > 0"),
        (lambda r: r["platform"].__setitem__("mass", "heavy"), "field 'platform.mass' = 'heavy': Expected `float`"),
        (lambda r: r["platform"].pop("radius"), "field 'platform.radius' is missing"),
        (lambda r: r["legs"].__setitem__("lenght", 1.0), "field 'legs.lenght' = 1.0: unknown field"),
        (lambda r: r["quadrotors"]["masses"].__setitem__(2, math.inf), "field 'quadrotors.masses[2]' = inf"),
        (lambda r: r["quadrotors"].__setitem__("masses", [1.0, 1.0]), "needs exactly n_legs = 3 values"),
        (lambda r: r["quadrotors"].__setitem__("tilt_max_deg", 95.0), "tilt_max_deg' = 95.0: must be in (0, 90)"),
        (lambda r: r["legs"].__setitem__("inertia", [[1, 2, 0], [0, 1, 0], [0, 0, 1]]), "must be symmetric"),
        (lambda r: r["legs"].__setitem__("alpha_deg", [0, 90]), "legs.alpha_deg"),
    ],
)
def test_bad_robot_config_names_file_field_value(mutate, expected: str) -> None:
    with pytest.raises(ConfigError) as exc:
        convert(_mutated(mutate), RobotConfig, "config/robot.yaml")
    msg = str(exc.value)
    assert msg.startswith("config/robot.yaml: ") and expected in msg and "\n" not in msg


def test_unreadable_and_invalid_yaml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load(tmp_path / "missing.yaml", RobotConfig)
    bad = tmp_path / "bad.yaml"
    bad.write_text("n_legs: [3\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: not valid YAML \(line"):
        load(bad, RobotConfig)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ConfigError, match="file is empty"):
        load(empty, RobotConfig)


def test_alpha_override_is_used(tmp_path: Path) -> None:
    raw = _mutated(lambda r: r["legs"].__setitem__("alpha_deg", [0.0, 100.0, 250.0]))
    f = tmp_path / "robot.yaml"
    f.write_text(yaml.safe_dump(raw))
    assert np.allclose(np.degrees(load_robot(f).alpha), [0.0, 100.0, 250.0])


def test_both_shipped_configs_load() -> None:
    for name in ("robot.yaml", "robot-paper.yaml"):
        p = load_robot(ROOT / "config" / name)
        assert p.n == 3 and p.thrust_max == 25.0


def test_state_errors(model3: FPRModel) -> None:
    good = make_q([0, 0, 0], [1, 0, 0, 0], [0.7] * 3)
    with pytest.raises(StateError, match="7 \\+ n = 10"):
        model3.jacobian(good[:-1])
    with pytest.raises(StateError, match="non-finite"):
        model3.inertia(np.where(np.arange(10) == 8, np.nan, good))
    with pytest.raises(StateError, match="too far from 1"):
        model3.gravity(make_q([0, 0, 0], [2, 0, 0, 0], [0.7] * 3))
    with pytest.raises(StateError, match="nu must have 9"):
        model3.bias(good, np.zeros(8))
    with pytest.raises(StateError, match="nu has non-finite"):
        model3.bias(good, np.full(9, np.inf))
    # Small drift is normalised, not refused, and gives the unit-quaternion result.
    drift = make_q([0, 0, 0], [1.0004, 0, 0, 0], [0.7] * 3)
    assert np.allclose(model3.inertia(drift), model3.inertia(good))


def test_cli_prints_model_and_refuses_bad_input(tmp_path: Path) -> None:
    ok = subprocess.run(
        [sys.executable, "-m", "onboard.model.cli", "--config", str(ROBOT_YAML), "--json", "--theta", "45"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert ok.returncode == 0, ok.stderr
    import json

    out = json.loads(ok.stdout)
    assert out["gravity_wrench"][2] == pytest.approx(3.501 * 9.81)
    bad = tmp_path / "robot.yaml"
    bad.write_text(yaml.safe_dump(_mutated(lambda r: r["platform"].__setitem__("mass", -1.0))))
    res = subprocess.run(
        [sys.executable, "-m", "onboard.model.cli", "--config", str(bad)], capture_output=True, text=True, cwd=ROOT
    )
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "field 'platform.mass' = -1.0: must be > 0" in res.stderr
