"""``fpr-sitl``: help, scenarios from config/scenarios, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from sitl.cli import main
from sitl.scenarios.runner import load_scenario
from tests.sitl.conftest import ROOT

SCENARIOS = sorted((ROOT / "config" / "scenarios").glob("*.yaml"))


def test_help_lists_the_modes() -> None:
    out = subprocess.run([sys.executable, "-m", "sitl.cli", "--help"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0
    for word in ("lockstep", "realtime", "scenario", "--autopilot"):
        assert word in out.stdout


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_scenario_file_loads(path) -> None:
    assert load_scenario(path).name == path.stem


def test_hover_scenario_passes(capsys) -> None:
    rc = main(["--robot", str(ROOT / "config/robot.yaml"), "--sitl", str(ROOT / "config/sitl.yaml"),
               "scenario", str(ROOT / "config/scenarios/hover-45.yaml"), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["passed"], out
    assert {c["name"] for c in out["criteria"]} >= {"roll_deg rmse", "pitch_deg rmse", "mean_theta_deg rmse"}


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--autopilot", "px4-sitl", "lockstep"], "only 'builtin'"),
        (["--robot", "/nonexistent.yaml", "lockstep"], "cannot read"),
        (["scenario", "/nonexistent.yaml"], "cannot read"),
    ],
)
def test_bad_input_is_one_line_and_nonzero(capsys, argv, fragment) -> None:
    base = ["--robot", str(ROOT / "config/robot.yaml"), "--sitl", str(ROOT / "config/sitl.yaml")]
    rc = main(base + argv if argv[0] != "--robot" else argv[:2] + base[2:] + argv[2:])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and fragment in err and "\n" not in err


def test_bad_scenario_field_names_file_and_field(tmp_path, capsys) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("name: bad\nduration_s: 20\ntheta_deg: 120\n")
    rc = main(["--robot", str(ROOT / "config/robot.yaml"), "--sitl", str(ROOT / "config/sitl.yaml"), "scenario", str(p)])
    err = capsys.readouterr().err
    assert rc == 2 and "bad.yaml" in err and "theta_deg" in err
