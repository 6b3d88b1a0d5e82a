"""The shipped agents fly real PX4 SITL ×3 in lockstep (``fpr-sitl --autopilot px4-sitl
scenario``): each agent core on its own MAVLink link to its PX4, as on the robot.

* land-C: the landing ends in a touchdown PX4's land detector sees, and every
  agent disarms (issue 15: with real PX4 the agents never disarmed);
* fault-kill-agent-C: agent 1 killed for good (or its whole computer): its PX4 takes
  it into AUTO.LAND at COM_OF_LOSS_T (0.3 s), the others hand theirs to AUTO.LAND
  after peer_lost_s (0.5 s): the robot lands level (before: 94°; with PX4's
  MPC_THR_HOVER 0.5 each AUTO.LAND first climbed and 2 of ~21 runs tipped 61-79°);
* fault-kill-restart-agent-C: agent 1 killed and restarted 0.8 s later, after its PX4
  took it into AUTO.LAND: the new process joins the landing;
* fault-peers-cut-C: no ζ between the agents: NC, then every PX4's AUTO.LAND after peer_lost_s;
* fault-stall-agent-C (SIGSTOP 1.2 s), fault-gcs-lost-C, fault-controller-both-agent-C: as in
  the fault table (docs/failsafes.md);
* fault-marker-agent-C: agent 1's camera occluded 6 s: it holds blind, lands after 3 s,
  the others follow in OFFBOARD (before its blind corner drifted up 0.5 m unseen and 4 of
  17 runs tipped 29.5-78°);
* fault-autopilot-link-C: agent 1's MAVLink link cut 1.5 s: its PX4 lands it, the others
  join; when the link is back the agent must not stream again (real PX4's offboard-loss
  fallback clears when setpoints return: 3 of 8 runs tipped 47-50° before);
* fault-controller-agent-C: agent 1's controller raises for good; it flies its
  fallback law and the robot lands as one, level (before: 139°, a split).
"""

from __future__ import annotations

import json

import pytest

from tests.px4.test_px4_cli import _configs, _fpr_sitl


# fault-kill-restart-agent-C failed 1 run of 6 on real PX4 in session 6 (cause not captured, a
# loaded machine); 13 of 13 passed in session 7 (4.9-10.1 deg)
@pytest.mark.parametrize("name", ["land-C", "fault-kill-agent-C", "fault-kill-restart-agent-C", "fault-stall-agent-C",
                                  "fault-autopilot-link-C", "fault-peers-cut-C",
                                  "fault-gcs-lost-C", "fault-controller-agent-C", "fault-controller-both-agent-C",
                                  "fault-marker-agent-C"])
def test_scenario_on_three_real_px4(name, px4_build, ports, tmp_path, no_px4_left) -> None:
    common, _ = _configs(tmp_path, ports)
    r = _fpr_sitl([*common, "--autopilot", "px4-sitl", "--px4", str(px4_build.root),
                   "scenario", f"config/scenarios/{name}.yaml", "--json"], timeout=300.0)
    assert r.returncode in (0, 1), r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["armed"], r.stderr[-2000:]
    # a failure says which criterion, the run's figures and the agents' last events (an
    # intermittent one must be diagnosable from the CI log alone)
    assert out["passed"], ([(c["name"], c["value"], c["limit"]) for c in out["criteria"] if not c["passed"]],
                           out["rmse"], r.stderr[-6000:])
    m = out["rmse"]
    if name == "land-C":
        assert m["touchdown_speed_mps"] < 0.3 and m["landing_to_disarm_s"] < 10.0
    if name in ("fault-peers-cut-C", "fault-kill-agent-C"):  # peer_lost_s
        assert m["others_landing_after_fault_s"] == pytest.approx(0.5, abs=0.15)
    if name == "fault-controller-agent-C":  # controller_fail_s + its zeta over real UDP in wall-clock time
        assert m["others_landing_after_fault_s"] == pytest.approx(1.5, abs=0.3)
