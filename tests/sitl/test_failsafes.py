"""Robot-level failsafes (issue 16): the faults of one part, flown by the shipped
agents in lockstep (config/scenarios/fault-*.yaml), and what the robot does.

The survivable faults pass their scenario's criteria in tests/sitl/test_scenarios.py
(platform tilt < 30°, touchdown < 1 m/s, every quadrotor disarmed or every one
flying). Here: the two faults that take one quadrotor out of the robot's control
for good, which this plant shows cannot be flown level (docs/failsafes.md), are
pinned at what the design achieves — never a split, every quadrotor disarmed, a
soft touchdown, and a tilt bound far below the issue's "before" (99-180°) — and
the failsafe mechanics are checked on the survivable ones.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.model import FPRModel, load_robot
from sitl.config import load_sitl_config
from sitl.scenarios.runner import assess, fly_scenario, load_scenario
from tests.sitl.conftest import ROBOT_YAML, ROOT, SITL_YAML

#: the faults the robot cannot fly level through on this plant (docs/failsafes.md); their
#: scenario files keep the issue's criteria (tilt < 30°), which they fail
NOT_LEVEL = ("fault-kill-agent-C", "fault-controller-both-agent-C")


def _fly(name: str):
    sc = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
    model = FPRModel(load_robot(ROBOT_YAML))
    res, cfg, sim, _ = fly_scenario(sc, model, load_sitl_config(SITL_YAML))
    return sc, res, assess(sc, res, model, cfg), sim


@pytest.mark.parametrize("name", NOT_LEVEL)
def test_a_quadrotor_out_of_control_for_good_lands_the_robot_as_one(name, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)
    sc, res, r, sim = _fly(name)
    assert r.armed
    crit = {c.name.split(" (")[0]: c for c in r.criteria}
    assert crit["no split: every quadrotor disarmed or every one armed at the end"].passed
    assert crit["every quadrotor disarmed after landing"].passed
    assert r.rmse["touchdown_speed_mps"] < 1.0
    # the others land within failsafe.peer_lost_s / controller_fail_s (1.5 s) + a tick or two
    assert r.rmse["others_landing_after_fault_s"] == pytest.approx(1.5, abs=0.15)
    # measured 48° (kill) and 40° (controller and fallback law); before this issue 99-180° and a split
    assert r.rmse["tilt_max_deg"] < 55.0
    assert not crit["tilt max [deg] at most"].passed  # the 30° is not reached: say so


def test_a_lost_peer_is_followed_by_a_landing_of_everyone_else(monkeypatch) -> None:
    monkeypatch.chdir(ROOT)
    sc, res, r, _ = _fly("fault-kill-agent-C")
    t = np.asarray(res.times_s)
    k = np.searchsorted(t, 10.0)  # 2 s after the kill
    assert res.states[k][0] == "landing" and res.states[k][2] == "landing"


def test_a_stall_shorter_than_the_peer_timeout_is_flown_through(monkeypatch) -> None:
    """SIGSTOP 1.2 s < peer_lost_s (1.5 s) < COM_OF_LOSS_T (2 s): NC meanwhile, then C; no landing."""
    monkeypatch.chdir(ROOT)
    sc, res, r, sim = _fly("fault-stall-agent-C")
    assert r.passed, [(c.name, c.value) for c in r.criteria]
    assert all(s == "offboard" for s in res.states[-1]) and all(sim.plant.armed)
    t = np.asarray(res.times_s)
    assert set(np.asarray(res.modes)[(t > 8.4) & (t < 9.2)]) == {"NC"}  # agent 0 saw agent 1 stale
    assert res.modes[-1] == "C"


def test_a_restarted_agent_takes_over_its_quadrotor_in_flight(monkeypatch) -> None:
    """kill -9 then a new process 0.8 s later (systemd Restart=always): it resumes OFFBOARD at once."""
    monkeypatch.chdir(ROOT)
    sc, res, r, sim = _fly("fault-kill-restart-agent-C")
    assert r.passed, [(c.name, c.value) for c in r.criteria]
    assert r.rmse["tilt_max_deg"] < 10.0
    assert all(s == "offboard" for s in res.states[-1]) and all(sim.plant.armed)


def test_the_ground_station_lost_lands_the_robot_and_says_why(monkeypatch) -> None:
    monkeypatch.chdir(ROOT)
    sc, res, r, _ = _fly("fault-gcs-lost-C")
    assert r.passed, [(c.name, c.value) for c in r.criteria]
    assert r.rmse["landing_after_fault_s"] == pytest.approx(5.0, abs=0.1)  # failsafe.gcs_lost_s
    assert r.rmse["touchdown_speed_mps"] < 0.6 and math.isfinite(r.rmse["landing_to_disarm_s"])
