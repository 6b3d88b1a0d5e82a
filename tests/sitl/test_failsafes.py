"""Robot-level failsafes (issue 16): the faults of one part, flown by the shipped
agents in lockstep (config/scenarios/fault-*.yaml), and what the robot does.

Every fault scenario passes its criteria in tests/sitl/test_scenarios.py (platform
tilt < 30°, touchdown < 1 m/s, every quadrotor disarmed or every one flying).
Here: the failsafe mechanics — a quadrotor in its PX4's hands is joined in AUTO.LAND
by the others, short outages are flown through, a restarted agent joins — and the
one design that cannot fly a lost leg level (``failsafe.landing`` "offboard", for a
PX4 without a horizontal position), pinned at what it achieves.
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
NOT_LEVEL = ("fault-kill-agent-offboard-landing-C",)


def _fly(name: str):
    sc = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
    model = FPRModel(load_robot(ROBOT_YAML))
    res, cfg, sim, _ = fly_scenario(sc, model, load_sitl_config(SITL_YAML))
    return sc, res, assess(sc, res, model, cfg), sim


def test_a_lost_leg_swings_when_the_failsafe_landing_is_flown_in_offboard(monkeypatch) -> None:
    """failsafe.landing "offboard" (COM_OF_LOSS_T 2 s, peer_lost_s 1.5 s, the previous
    design): no split, a soft touchdown, but the lost quadrotor's leg swings."""
    monkeypatch.chdir(ROOT)
    sc, res, r, sim = _fly("fault-kill-agent-offboard-landing-C")
    assert r.armed
    crit = {c.name.split(" (")[0]: c for c in r.criteria}
    assert crit["no split: every quadrotor disarmed or every one armed at the end"].passed
    assert crit["every quadrotor disarmed after landing"].passed
    assert r.rmse["touchdown_speed_mps"] < 1.0
    assert r.rmse["others_landing_after_fault_s"] == pytest.approx(1.5, abs=0.15)  # peer_lost_s
    # measured 44-48°; before this issue 99-180° and a split
    assert r.rmse["tilt_max_deg"] < 55.0
    assert not crit["tilt max [deg] at most"].passed  # the 30° is not reached: say so


@pytest.mark.parametrize("name", ["fault-kill-agent-C", "fault-stall-agent-C", "fault-controller-both-agent-C"])
def test_a_quadrotor_in_its_px4s_hands_is_joined_in_auto_land(name, monkeypatch) -> None:
    """Its agent gone (kill -9 for good, a 1.2 s stall) or sending nothing (controller and
    fallback raising): its PX4 takes it into AUTO.LAND at COM_OF_LOSS_T (0.3 s), the others
    follow within peer_lost_s (0.5 s), or at once when it says so, and the robot lands level."""
    monkeypatch.chdir(ROOT)
    sc, res, r, sim = _fly(name)
    assert r.passed, [(c.name, c.value) for c in r.criteria]
    assert r.rmse["others_landing_after_fault_s"] <= 0.5 + 0.1  # peer_lost_s + two 20 Hz ticks
    assert r.rmse["tilt_max_deg"] < 20.0  # measured 10-13° (the OFFBOARD descent: 40-48°)
    assert not any(sim.plant.armed)
    t = np.asarray(res.times_s)
    k = np.searchsorted(t, 10.0)  # 2 s after the fault
    others = [s for j, s in enumerate(res.states[k]) if j != 1]
    assert others == ["landing", "landing"]


@pytest.mark.parametrize("name", ["fault-stall-short-agent-C", "fault-takeover-agent-C"])
def test_an_outage_shorter_than_the_offboard_loss_timeout_is_flown_through(name, monkeypatch) -> None:
    """SIGSTOP 0.2 s, or a new process 0.2 s after a kill (a warm standby): < COM_OF_LOSS_T
    (0.3 s) < peer_lost_s (0.5 s): NC meanwhile, then C; no landing."""
    monkeypatch.chdir(ROOT)
    sc, res, r, sim = _fly(name)
    assert r.passed, [(c.name, c.value) for c in r.criteria]
    assert all(s == "offboard" for s in res.states[-1]) and all(sim.plant.armed)
    t = np.asarray(res.times_s)
    assert "NC" in set(np.asarray(res.modes)[(t > 8.0) & (t < 8.4)])  # agent 0 saw agent 1 stale
    assert res.modes[-1] == "C"
    assert r.rmse["tilt_max_deg"] < 10.0


def test_a_restarted_agent_joins_the_landing_its_px4_began(monkeypatch) -> None:
    """kill -9 then a new process 0.8 s later (systemd Restart=always), after its PX4 took
    the quadrotor into AUTO.LAND: it joins the robot's landing rather than take off again."""
    monkeypatch.chdir(ROOT)
    sc, res, r, sim = _fly("fault-kill-restart-agent-C")
    assert r.passed, [(c.name, c.value) for c in r.criteria]
    t = np.asarray(res.times_s)
    k = np.searchsorted(t, 9.5)  # the new process is up
    assert res.states[k] == ("landing", "landing", "landing")
    assert not any(sim.plant.armed)


def test_the_ground_station_lost_lands_the_robot_and_says_why(monkeypatch) -> None:
    monkeypatch.chdir(ROOT)
    sc, res, r, _ = _fly("fault-gcs-lost-C")
    assert r.passed, [(c.name, c.value) for c in r.criteria]
    assert r.rmse["landing_after_fault_s"] == pytest.approx(5.0, abs=0.1)  # failsafe.gcs_lost_s
    assert r.rmse["touchdown_speed_mps"] < 0.6 and math.isfinite(r.rmse["landing_to_disarm_s"])
