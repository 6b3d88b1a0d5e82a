"""``pip install .`` (non-editable) into a fresh venv; the programs run from another folder.

The package is built from a copy of the source tree (the checkout gets no
``build/``) and installed with ``pip install --no-deps --target`` into the
site-packages of a new venv whose only other entry is a ``.pth`` naming the
test venv's site-packages, for the dependencies. ``.pth`` files of that folder
are not processed, so the editable install's finder is not loaded: the checkout
is not on the path, which the first test proves. Every program then runs with
the working directory in an empty temporary folder, without ``PYTHONPATH``.

Measured on the 2-core CI machine: venv + install 5 s; ``fpr-model`` 0.5 s;
``fpr-sitl demo --short`` with the 4-leg robot 47 s (the 3-leg one 46 s) —
so the installed demo flies the 4-leg robot: one run covers "runs from any
folder" and "n from one place" (tests/e2e/test_demo.py flies the 3-leg robot
from the checkout).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

from .helpers import port_base

ROOT = Path(__file__).resolve().parents[2]
TOP = ("onboard", "gcs", "sitl", "tools")


@dataclass(frozen=True)
class Installed:
    python: Path
    bin: Path
    site: Path
    cwd: Path
    env: dict[str, str]

    def run(self, *argv: str, timeout: float = 120, **env: str) -> subprocess.CompletedProcess[str]:
        exe = [str(self.python)] if argv[0] == "python" else [str(self.bin / argv[0])]
        return subprocess.run(exe + list(argv[1:]), cwd=self.cwd, env={**self.env, **env}, capture_output=True,
                              text=True, timeout=timeout)


def test_the_package_list_is_the_tree() -> None:
    """pyproject.toml names every package (packages.find cannot map config/ to fpr_config)."""
    listed = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    found = sorted(".".join(p.parent.relative_to(ROOT).parts) for top in TOP for p in (ROOT / top).rglob("__init__.py"))
    assert sorted(set(listed) - {"fpr_config"}) == found


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Installed:
    tmp = tmp_path_factory.mktemp("install")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, src / name)
    for name in (*TOP, "config"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    (site / "fpr-test-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")   # numpy, zenoh, pip, ...
    cwd = tmp / "elsewhere"
    cwd.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "FPR_CONFIG_DIR", "VIRTUAL_ENV")}
    env["PYTHONNOUSERSITE"] = "1"
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--disable-pip-version-check",
                        "--target", str(site), str(src)], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return Installed(py, site / "bin", site, cwd, env)


def test_the_installed_package_not_the_checkout_is_imported(installed: Installed) -> None:
    r = installed.run("python", "-c", "import json, sys, onboard, fpr_config, onboard.configpaths as c; print(json.dumps("
                      "[onboard.__file__, list(fpr_config.__path__), sys.path, [str(d) for _, d in c.search_dirs()]]))")
    assert r.returncode == 0, r.stderr
    onboard_file, config_dirs, path, search = json.loads(r.stdout)
    assert Path(onboard_file).is_relative_to(installed.site)
    assert [Path(d) for d in config_dirs] == [installed.site / "fpr_config"]
    in_checkout = [p for p in path if p and Path(p).is_relative_to(ROOT) and not Path(p).is_relative_to(ROOT / ".venv")]
    assert not in_checkout   # only the test venv's site-packages (dependencies), no source folder
    assert [Path(d) for d in search] == [installed.cwd / "config", installed.site / "fpr_config"]  # no checkout
    assert (installed.site / "fpr_config" / "demo" / "agent.yaml").is_file()


def test_programs_find_their_configs_in_the_documented_order(installed: Installed, tmp_path: Path) -> None:
    """Packaged defaults, then ./config, then $FPR_CONFIG_DIR over both; an explicit path over all."""
    r = installed.run("fpr-model")
    assert r.returncode == 0 and "robot fpr-thesis: n = 3" in r.stdout, r.stderr
    text = (ROOT / "config" / "robot.yaml").read_text()
    (installed.cwd / "config").mkdir(exist_ok=True)
    (installed.cwd / "config" / "robot.yaml").write_text(text.replace("name: fpr-thesis", "name: from-cwd"))
    (tmp_path / "robot.yaml").write_text(text.replace("name: fpr-thesis", "name: from-env"))
    mine = tmp_path / "mine.yaml"
    mine.write_text(text.replace("name: fpr-thesis", "name: explicit"))
    try:
        assert "robot from-cwd:" in installed.run("fpr-model").stdout
        assert "robot from-env:" in installed.run("fpr-model", FPR_CONFIG_DIR=str(tmp_path)).stdout
        assert "robot explicit:" in installed.run("fpr-model", "--config", str(mine), FPR_CONFIG_DIR=str(tmp_path)).stdout
    finally:
        shutil.rmtree(installed.cwd / "config")
    r = installed.run("python", "-c", "from onboard.runtime.config import load_agent_config as load; "
                      "c = load('config/agents/uav1.yaml'); print(c.robot_config); print(c.gains_config)")
    assert r.returncode == 0, r.stderr
    assert [Path(p) for p in r.stdout.split()] == [installed.site / "fpr_config" / f for f in ("robot.yaml", "gains.yaml")]
    r = installed.run("fpr-model", "--config", "config/nope.yaml")
    assert r.returncode != 0
    assert "config/nope.yaml: cannot read" in r.stderr and "the packaged defaults" in r.stderr
    for prog in ("fpr-agent", "fpr-gcs", "fpr-sitl", "fpr-log", "fpr-wrench", "fpr-calibrate-thrust", "fpr-deploy"):
        r = installed.run(prog, "--help")
        assert r.returncode == 0 and "usage" in r.stdout, (prog, r.stderr[-500:])


@pytest.mark.slow
def test_installed_demo_flies_a_four_leg_robot_from_another_folder(installed: Installed) -> None:
    """``fpr-sitl demo --short --robot config/robot-4legs.yaml``: n = 4 from the robot config only."""
    r = installed.run("fpr-sitl", "demo", "--short", "--robot", "config/robot-4legs.yaml", "--port-base",
                      str(port_base(4)), "--out", "demo", timeout=300)
    assert r.returncode == 0, (r.stdout[-2500:], r.stderr[-1500:])
    assert "PASSED" in r.stdout and "(4 agents)" in r.stdout
    out = installed.cwd / "demo"
    a = json.loads((out / "assessment.json").read_text())
    assert a["passed"] and a["n"] == 4 and a["missing_topics"] == []
    assert a["final_states"] == {str(i): "disarmed" for i in range(4)}
    assert sorted(p.name for p in (out / "config").glob("uav*.yaml")) == [f"uav{i}.yaml" for i in range(1, 5)]
    assert (out / "report" / "report.html").is_file()
