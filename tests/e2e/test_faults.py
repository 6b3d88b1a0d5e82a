"""End to end: faults in the real-time demo's real processes (issue 16; docs/failsafes.md "Real processes").

``fpr-sitl demo --fault SPEC`` (:mod:`sitl.demo_faults`): the simulator, three
``fpr-agent`` processes (camera → ArUco → EKF → control) and ``fpr-gcs`` over
real UDP and zenoh, the default fault script (config/demo/script-hover.yaml:
take off, hover level at θ = 45°, land at 24 s), the fault 3 s into the
hover (script t = 10 s, ~0.75 m up). The end state comes from the demo's black
box (the ground truth) and each autopilot's own armed state
(:mod:`sitl.demo_mavtap`), in ``faults.json``.

What is asserted is what the design promises (docs/failsafes.md):

- kill -9 of one agent for good: its PX4 takes it into AUTO.LAND at COM_OF_LOSS_T
  (0.3 s), the others hand theirs to AUTO.LAND within peer_lost_s (0.5 s) + 0.5 s:
  tilt < 30° (before the design: 99–180°; the OFFBOARD descent: 51–82°),
  touchdown < 1 m/s, no split, every quadrotor disarmed;
- SIGSTOP of one agent for 1.2 s (> COM_OF_LOSS_T): the same landing, level;
- kill -9 of the ground station: every agent lands gcs_lost_s (5 s) later
  (within 0.6 s), at least one says "ground station lost" in its telemetry
  (the others follow its ζ "landing"), tilt < 30°, touchdown < 1 m/s, all disarmed;
- one agent↔agent bus link cut 4 s (``--netns``: each process in its own
  network namespace, the two bridge ports isolated): teleop and camera frames
  keep reaching every agent (the bus is a mesh), the two cut agents lose each
  other and land (peer_lost_s), the third with them; tilt < 30°, touchdown
  < 1 m/s, all disarmed.

A kill -9 and a SIGSTOP 3 s with a warm standby (``--standby``): the kill is flown
through (the standby is back before COM_OF_LOSS_T), the SIGSTOP lands level (its
watchdog's 0.5 s is longer than COM_OF_LOSS_T; the standby joins the landing).
SIGSTOP for 3 s and a restart after 0.8 s run with ``FPR_FAULTS_ALL=1`` (CI
time); ``python -m tests.e2e.fault_table`` runs them all, repeatedly, for the
docs' figures. Real time on a shared 2-core machine: one run at a time.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from .helpers import port_base

ROOT = Path(__file__).resolve().parents[2]
PEER_LOST_S = 0.5
COM_OF_LOSS_T = 0.3
GCS_LOST_S = 5.0

pytestmark = pytest.mark.slow


def run_fault(out: Path, *faults: str, netns: bool = False, standby: bool = False, px4: str | None = None,
              timeout_s: float = 240.0) -> tuple[int, str, str, dict[str, Any]]:
    """One fault run of the demo (on real PX4 SITL with ``px4``: a build); (exit code, stdout, stderr, faults.json)."""
    argv = [sys.executable, "-m", "sitl.cli"] + (["--autopilot", "px4-sitl", "--px4", px4] if px4 else [])
    argv += ["demo", "--out", str(out), "--no-report"] + (["--standby"] if standby else [])
    argv += ["--netns"] if netns else ["--port-base", str(port_base())]
    for f in faults:
        argv += ["--fault", f]
    p = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s, check=False)
    res_path = out / "faults.json"
    assert res_path.is_file(), (p.returncode, p.stdout[-3000:], p.stderr[-2000:])
    return p.returncode, p.stdout, p.stderr, json.loads(res_path.read_text())


def _guarantees(r: dict[str, Any], why: str, touchdown_mps: float = 1.0) -> None:
    """What every fault run must end in: one robot, landed and disarmed, softly."""
    assert r.get("z_max_m", 0.0) - r.get("z_ground_m", 0.0) > 0.3, (why, "the robot never took off", r["lines"])
    assert not r["split_end"] and r["split_in_air_s"] < 0.5, (why, r["armed_end"], r["split_in_air_s"], r["lines"])
    assert r["all_disarmed"], (why, r["autopilots_final"], r["lines"])
    assert r.get("touchdown_speed_mps", math.inf) < touchdown_mps, (why, r.get("touchdown_speed_mps"), r["lines"])


def _show(name: str, r: dict[str, Any]) -> None:
    print(f"\n{name}: tilt max {r['tilt_max_deg']:.1f} deg, touchdown {r.get('touchdown_speed_mps', float('nan')):.2f} m/s, "
          f"others landing {r.get('others_landing_after_fault_s')} s after the fault, "
          f"disarmed {r.get('all_disarmed_after_fault_s')} s after, land reasons "
          f"{ {i: a.get('land_reason') for i, a in r['agents'].items()} }")


def _joined_in_auto_land(r: dict[str, Any], lost: int = 1) -> None:
    """Agent ``lost``'s PX4 took it into AUTO.LAND; every other agent handed its own to
    AUTO.LAND within peer_lost_s + 0.5 s; the robot landed level."""
    assert r["failsafe_landing"]
    for i, a in r["agents"].items():
        if int(i) != lost:
            assert a["landing_after_fault_s"] is not None and a["landing_after_fault_s"] <= PEER_LOST_S + 0.5, (i, a)
    assert any(f"agent {lost} lost" in (a["land_reason"] or "") for a in r["agents"].values()), r["agents"]
    for i, ap in r["autopilots_final"].items():  # every PX4 landed its quadrotor (AUTO.LAND: 4, 6)
        assert (ap["main_mode"], ap["sub_mode"]) == (4, 6), (i, r["autopilots_final"])
    assert r["tilt_max_deg"] < 30.0, r["lines"]


def test_agent_killed_for_good_the_robot_lands_as_one(tmp_path: Path) -> None:
    rc, _out, err, r = run_fault(tmp_path / "demo", "kill:agent1@10")
    _show("kill -9 agent1", r)
    _guarantees(r, "kill")
    _joined_in_auto_land(r)
    assert rc == 0 and r["passed"], (rc, r["lines"], err[-2000:])


def _px4_build() -> str | None:
    from sitl.hil.px4_sitl import default_build_spec

    return default_build_spec()


@pytest.mark.parametrize("autopilot", ["builtin", "px4"])
def test_agent_killed_for_good_its_standby_takes_over_and_the_robot_flies_on(tmp_path: Path, autopilot: str) -> None:
    """The kill above, with a warm standby beside every agent (``fpr-agent --standby``): the
    kernel drops the dead one's lock, the standby opens the link, the bus and the camera and
    resumes OFFBOARD before the peers count the agent lost: the robot flies on, level, and lands
    when the script says."""
    px4 = None
    if autopilot == "px4":
        px4 = _px4_build()
        if px4 is None:
            pytest.skip("no PX4 SITL build ($FPR_PX4 or ../shared/px4/px4_sitl.tar.gz)")
    rc, out, err, r = run_fault(tmp_path / "demo", "kill:agent1@10", standby=True, px4=px4)
    _show(f"kill -9 agent1, standby ({autopilot})", r)
    print("takeover:", r.get("takeovers"))
    _guarantees(r, "kill with standby")
    assert rc == 0 and r["passed"], (rc, r["lines"], err[-2000:])
    assert r["tilt_max_deg"] < 30.0, r["lines"]
    (t,) = r["takeovers"]
    assert t["agent"] == 1 and t["struck"] == "agent1", t
    # back before the peers count it lost, and before its PX4's offboard-loss failsafe (None:
    # no pause longer than the black box's / the tap's resolution, 0.15 / 0.1 s; the tap's gap
    # is read to its resolution: 0.32 s once on real PX4 at load 8, no failsafe — asserted below)
    # (ζ: "before the peers count it lost" is the no-failsafe assertion at the end, the peers'
    # own view; the black box's ζ outage is printed, not asserted: a SCHED_OTHER observer under
    # the real-time processes, it once saw 0.72 s while no peer saw peer_lost_s, 0.5 s)
    assert t["setpoint_outage_s"] is None or t["setpoint_outage_s"] < COM_OF_LOSS_T + t["resolution_s"]["setpoint"], t
    log = (tmp_path / "demo" / "logs" / "agent1-standby.log").read_text()
    assert "standby taking over" in log and "link_down -> offboard" in log, log[-2000:]
    # no failsafe: the robot landed when the script said, every agent for "land command"
    assert not r["failsafe_landing"], {i: a.get("land_reason") for i, a in r["agents"].items()}


def test_agent_stalled_3_s_its_standby_kills_it_and_joins_the_landing(tmp_path: Path) -> None:
    """SIGSTOP for 3 s (before: the robot landed tipped, 57–141°): the stopped agent keeps its
    lock, but its loop stops beating; its PX4 takes it into AUTO.LAND at COM_OF_LOSS_T (0.3 s),
    the others follow; its standby's watchdog (``standby_watchdog_s`` 0.5 s) kills it, takes
    over and joins the landing: level, one robot."""
    rc, out, err, r = run_fault(tmp_path / "demo", "stop:agent1@10+3", standby=True)
    _show("SIGSTOP agent1 3 s, standby", r)
    print("takeover:", r.get("takeovers"))
    _guarantees(r, "stop with standby")
    assert rc == 0 and r["passed"], (rc, r["lines"], err[-2000:])
    _joined_in_auto_land(r)
    (t,) = r["takeovers"]
    assert t["agent"] == 1 and t["struck"] == "agent1" and t["fault"] == "stop", t
    log = (tmp_path / "demo" / "logs" / "agent1-standby.log").read_text()
    assert "has not ticked for" in log and "killing it" in log, log[-2000:]
    assert "flies it alone (AUTO.LAND)" in log, log[-2000:]  # it joined the landing, it did not take off again


def test_agent_stalled_1_2_s_the_robot_lands_as_one(tmp_path: Path) -> None:
    rc, out, err, r = run_fault(tmp_path / "demo", "stop:agent1@10+1.2")
    _show("SIGSTOP agent1 1.2 s", r)
    assert rc == 0, (out[-2000:], err[-1000:])
    gap = [g for g in r["setpoint_gaps"] if g["agent"] == 1 and 9.5 < g["at_s"] < 11.0]
    # the stall really happened (and the stream never resumed: every agent hands its quadrotor
    # to AUTO.LAND and stops commanding it)
    assert gap and gap[0]["gap_s"] >= 1.1, r["setpoint_gaps"]
    _guarantees(r, "stop 1.2 s")
    _joined_in_auto_land(r)


def test_ground_station_killed_the_robot_lands_after_gcs_lost_s(tmp_path: Path) -> None:
    rc, out, err, r = run_fault(tmp_path / "demo", "kill:gcs@10")
    _show("kill -9 gcs", r)
    assert rc == 0, (out[-2000:], err[-1000:])
    reasons = [a.get("land_reason") or "" for a in r["agents"].values()]
    assert any(x.startswith("ground station lost") for x in reasons), reasons
    # counted from the last teleop sample, which left the GCS up to one period (50 Hz, 20 ms)
    # before the kill: CI saw 4.995 s
    for i, a in r["agents"].items():
        assert GCS_LOST_S - 0.05 <= a["landing_after_fault_s"] <= GCS_LOST_S + 0.6, (i, a)
    assert r["tilt_max_deg"] < 30.0, r["lines"]
    _guarantees(r, "kill gcs")


def test_one_agent_link_cut_teleop_still_reaches_every_agent(tmp_path: Path) -> None:
    from sitl.demo_netns import unavailable

    why = unavailable()
    if why:
        pytest.skip(why)
    rc, out, err, r = run_fault(tmp_path / "demo", "cut:agent0-agent1@10+4", netns=True)
    _show("cut agent0-agent1 4 s", r)
    assert rc == 0, (out[-2000:], err[-1000:])
    during = r["during"]["cut:agent0-agent1@10+4"]
    for i, d in during.items():  # from 1 s after the cut (the lease) to its end
        assert d["samples"] >= 20, (i, d)  # its telemetry reached the black box too
        assert d["teleop_fresh"] == d["samples"], (f"agent {i}: teleop silent during the cut", d)
        assert d["detection_rate_hz_mean"] >= 10.0, (f"agent {i}: camera frames during the cut", d)
    assert during["0"]["peers_fresh"] == [2] and during["1"]["peers_fresh"] == [2], during  # the cut is real
    assert during["2"]["peers_fresh"] == [0, 1], during
    for i in ("0", "1"):
        assert "lost" in r["agents"][i]["land_reason"] or "landing" in r["agents"][i]["land_reason"], r["agents"]
        assert r["agents"][i]["landing_after_fault_s"] <= PEER_LOST_S + 0.5, r["agents"][i]
    assert r["others_landing_after_fault_s"] <= PEER_LOST_S + 0.5, r["agents"]
    assert r["tilt_max_deg"] < 30.0, r["lines"]
    _guarantees(r, "cut")


@pytest.mark.skipif(not os.environ.get("FPR_FAULTS_ALL"), reason="CI time: FPR_FAULTS_ALL=1 runs it "
                    "(python -m tests.e2e.fault_table gives the figures)")
def test_agent_stalled_3_s_the_robot_lands_as_one(tmp_path: Path) -> None:
    _rc, _out, _err, r = run_fault(tmp_path / "demo", "stop:agent1@10+3")
    _show("SIGSTOP agent1 3 s", r)
    _guarantees(r, "stop 3 s")
    _joined_in_auto_land(r)


@pytest.mark.skipif(not os.environ.get("FPR_FAULTS_ALL"), reason="CI time: FPR_FAULTS_ALL=1 runs it "
                    "(python -m tests.e2e.fault_table gives the figures)")
def test_agent_restarted_no_split(tmp_path: Path) -> None:
    _rc, _out, _err, r = run_fault(tmp_path / "demo", "restart:agent1@10+0.8")
    _show("kill -9 agent1 + restart 0.8 s", r)
    print("restart:", r.get("restarts"))
    _guarantees(r, "restart")
    _joined_in_auto_land(r)
