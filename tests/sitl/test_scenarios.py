"""Every scenario in config/scenarios passes its own criteria (the decentralized
C/NC controllers of onboard/control with 4.4.1 noise must beat Table 4.2)."""

from __future__ import annotations

import pytest

from onboard.model import FPRModel, load_robot
from sitl.config import load_sitl_config
from sitl.scenarios.runner import load_scenario, run_scenario
from tests.sitl.conftest import ROBOT_YAML, ROOT, SITL_YAML

from tests.sitl.test_failsafes import NOT_LEVEL

# hover-45: test_cli; NOT_LEVEL: the faults the robot cannot fly level through (test_failsafes)
FILES = [p for p in sorted((ROOT / "config" / "scenarios").glob("*.yaml")) if p.stem != "hover-45"
         and p.stem not in NOT_LEVEL]


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_scenario_passes(path, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)  # scenario files name config/gains.yaml relative to the repo
    sc = load_scenario(path)
    res = run_scenario(sc, FPRModel(load_robot(ROBOT_YAML)), load_sitl_config(SITL_YAML))
    assert res.armed
    assert res.criteria, "a scenario without criteria proves nothing"
    assert res.passed, [(c.name, c.value, c.limit) for c in res.criteria]


def test_decentralized_scheme_is_really_decentralized() -> None:
    """The shipped agents, C then NC on the same seed: NC gets no peer information
    (its scheme is NC throughout), and its flight differs from C's."""
    import msgspec
    import numpy as np

    from onboard.control import load_gains
    from sitl.loopback import BusHub
    from sitl.scenarios.fly import Operator, fly, lockstep_agents
    from sitl.scenarios.runner import Scenario, scenario_reference
    from tests.sitl.helpers import make_rig

    g = load_gains(ROOT / "config" / "gains.yaml")
    rows = {}
    for mode in ("C", "NC"):
        rig = make_rig()
        sc = msgspec.convert({"name": mode, "controller": mode, "duration_s": 5.0, "criteria": {"after_s": 1.0}}, Scenario)
        hub = BusHub(rig.params.n, lambda: rig.sim.time_s)
        agents = lockstep_agents(rig.sim, rig.autopilots, rig.params, g, hub, rate_hz=20.0)
        res = fly(rig.sim, agents, Operator(hub, scenario_reference(sc, rig.model, g, 20.0), rate_hz=20.0), 5.0)
        assert res.armed_ok
        assert set(res.modes) == {mode}
        rows[mode] = np.asarray(res.rows)
    assert not np.allclose(rows["C"], rows["NC"])


@pytest.mark.parametrize("name", ["battery-sag-regulated", "occlusion-2s-C"])
def test_json_output_of_every_criterion_kind(name, capsys, monkeypatch) -> None:
    import json

    from sitl.cli import main

    monkeypatch.chdir(ROOT)
    assert main(["scenario", f"config/scenarios/{name}.yaml", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["passed"] and all(isinstance(c["passed"], bool) for c in out["criteria"])
