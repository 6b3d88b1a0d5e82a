"""Failsafes through the real agent: C<->NC, teleop silence, marker loss, bad payloads."""

from __future__ import annotations

import math

import msgspec
import pytest

from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.messages import AgentInfo, Teleop
from onboard.runtime.sensing import PlaceholderEstimator
from tests.agent.harness import info, make_rig


def test_peers_stale_fall_back_to_nc_and_back():
    rig = make_rig(failsafe={"peer_timeout_s": 0.2, "c_resume_s": 0.3})
    try:
        a = rig.agent
        seq = {"n": 0}
        publish = {1: True, 2: True}

        def peers(now):
            seq["n"] += 1
            for j in (1, 2):
                if publish[j]:
                    rig.gcs.session.put(keys.agent_info(rig.robot, j), Codec(AgentInfo).encode(info(j, seq["n"])))

        assert rig.tick_until(lambda: a.core.comm_mode == "C", each=peers)
        assert rig.ctrl.refs[-1].comm_mode == "C"
        got = rig.ctrl.peers[-1]
        assert got[0] is None and got[1].agent == 1 and got[2].theta_rad == pytest.approx(0.78)
        publish[2] = False  # agent 2 goes silent
        assert rig.tick_until(lambda: a.core.comm_mode == "NC", each=peers)
        assert rig.ctrl.peers[-1][2] is None and rig.ctrl.refs[-1].comm_mode == "NC"
        assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and t.comm_mode == "NC" and 2 not in t.peers_fresh, each=peers)
        assert "peers stale: NC" in rig.telemetry().alerts
        publish[2] = True
        assert rig.tick_until(lambda: a.core.comm_mode == "C", each=peers)
    finally:
        rig.close()


def test_nc_requested_by_operator_and_invalid_peer():
    rig = make_rig()
    try:
        a = rig.agent
        n = {"s": 0}

        def each(now):
            n["s"] += 1
            rig.send(Teleop(theta_rad=[0.8] * 3, comm_mode="NC", seq=n["s"]))
            for j in (1, 2):
                msg = msgspec.structs.replace(info(j, n["s"]), valid=(j == 1))  # agent 2 lost its marker
                rig.gcs.session.put(keys.agent_info(rig.robot, j), Codec(AgentInfo).encode(msg))

        rig.ticks(1.0, each=each)
        assert a.core.comm_mode == "NC"
        assert a.core.peers[1] is not None and a.core.peers[2] is None  # fresh, and the invalid one dropped
        assert rig.ctrl.peers[-1] == [None] * 3  # NC: no peer information reaches the controller (4.3.2)
    finally:
        rig.close()


def test_teleop_silence_holds_current_chi():
    rig = make_rig(failsafe={"teleop_timeout_s": 0.4})
    try:
        n = {"s": 0, "on": True}

        def each(now):
            if n["on"]:
                n["s"] += 1
                rig.send(Teleop(v_p_mps=(0.2, 0.0, 0.1), yaw_rate_rps=0.1, pitch_rad=0.05, theta_rad=[0.7, 0.8, 0.9], seq=n["s"]))

        assert rig.tick_until(lambda: rig.ctrl.refs and rig.ctrl.refs[-1].chi_d[0] == pytest.approx(0.2), each=each)
        assert rig.agent.core.teleop_fresh
        n["on"] = False
        assert rig.tick_until(lambda: not rig.agent.core.teleop_fresh)
        chi = rig.ctrl.refs[-1].chi_d
        assert chi[:4] == [0.0, 0.0, 0.0, 0.0]  # velocities and yaw rate held at zero
        # the current χ: own θ from the estimate (placeholder: 45°), peers' θ from the last reference
        assert chi[6] == pytest.approx(math.radians(45)) and chi[7:9] == pytest.approx([0.8, 0.9])
        assert rig.ctrl.refs[-1].chi_d_dot == [0.0] * 9
        held = list(chi)
        rig.ticks(0.2)
        assert rig.ctrl.refs[-1].chi_d == held  # latched, not drifting
        assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and not t.teleop_fresh)
        assert "teleop silent: holding chi" in rig.telemetry().alerts
        n["on"] = True
        assert rig.tick_until(lambda: rig.ctrl.refs[-1].chi_d[0] == pytest.approx(0.2), each=each)
    finally:
        rig.close()


def test_marker_loss_holds_then_descends():
    est = PlaceholderEstimator(0, math.radians(45), always_fresh=False)
    # no peer publishes here: peer_lost_s long, so that the marker failsafe acts first
    rig = make_rig(estimator=est, failsafe={"marker_stale_s": 0.3, "descent_after_s": 0.8, "descent_rate_mps": 0.25,
                                            "peer_lost_s": 60.0})
    try:
        a = rig.agent
        marker = {"on": True, "s": 0}

        def each(now):
            if marker["on"]:
                est.detection(now)
            marker["s"] += 1
            rig.send(Teleop(v_p_mps=(0.3, 0.0, 0.0), theta_rad=[0.8] * 3, seq=marker["s"]))

        assert rig.tick_until(lambda: a.state == "ready", each=each)
        rig.command(1, "arm")
        assert rig.tick_until(lambda: a.state == "armed", each=each)
        rig.command(2, "offboard")
        assert rig.tick_until(lambda: a.state == "offboard", each=each)
        assert rig.ctrl.refs[-1].chi_d[0] == pytest.approx(0.3)
        marker["on"] = False
        assert rig.tick_until(lambda: a.core.holding, each=each)
        chi = rig.ctrl.refs[-1].chi_d
        assert chi[:4] == [0.0] * 4 and chi[6:] == pytest.approx([0.8] * 3)  # last safe reference, stopped
        assert a.state == "offboard"
        assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and t.holding and "marker stale" in t.alerts, each=each)
        info_rec = rig.gcs.inbox(keys.agent_info(rig.robot, 0), AgentInfo)
        assert rig.tick_until(lambda: (r := info_rec.latest(keys.agent_info(rig.robot, 0))) is not None and not r.msg.valid, each=each)
        assert rig.tick_until(lambda: a.state == "landing", each=each)
        # a failsafe landing: at the autopilot's MPC_LAND_SPEED, here (the peer does not
        # report it) failsafe.descent_rate_mps, with no slow touchdown phase
        assert rig.ctrl.refs[-1].chi_d[2] == pytest.approx(-0.25) and rig.ctrl.refs[-1].chi_d[0] == 0.0
        assert a.core.land_reason.startswith("marker lost") and a.core.failsafe
        assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and t.land_reason.startswith("marker lost"),
                              each=each)
        assert rig.tick_until(lambda: (r := info_rec.latest(keys.agent_info(rig.robot, 0))) is not None and r.msg.landing,
                              each=each)  # the peers are told: the robot lands as one
    finally:
        rig.close()


def test_bad_bus_payloads_are_counted_not_raised():
    rig = make_rig()
    try:
        a = rig.agent
        s = rig.gcs.session
        s.put(keys.command(rig.robot), b"\x00\x01garbage")
        s.put(keys.command(rig.robot), Codec(Teleop).encode(Teleop()))  # wrong schema on the key
        raw = msgspec.msgpack.decode(Codec(AgentInfo).encode(info(1, 1)))
        s.put(keys.agent_info(rig.robot, 1), msgspec.msgpack.encode({**raw, "v": 7}))  # wrong version
        s.put(keys.agent_info(rig.robot, 2), Codec(AgentInfo).encode(info(1, 1)))  # ζ_1 on agent 2's key
        s.put(keys.teleop(rig.robot), Codec(Teleop, "json").encode(Teleop()))  # JSON on the msgpack bus
        assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and t.bus_rx_dropped >= 4)
        assert a.port.peers_in.drops["version"] == 1 and a.port.cmd_in.drops.total == 2
        assert rig.tick_until(lambda: a.core.mismatched_info >= 1)  # dropped, never used as zeta_2
        assert rig.tick_until(lambda: a.state == "ready")  # the link locks on the autopilot meanwhile
        assert a.core.controller_errors == 0
    finally:
        rig.close()


def test_a_raising_controller_flies_the_fallback_law_and_says_so():
    """Issue 16: a controller error never leaves the quadrotor without a setpoint while
    the fallback law flies (NC, its own state); with the fallback raising too there is
    none (its PX4 holds the last one); the controller back, it flies again."""
    from onboard.model import FPRModel, load_robot
    from onboard.runtime.control_law import HoverHoldControl
    from sitl.faults import FailingLaw
    from tests.agent.harness import ROBOT_YAML, RecordingController

    broken = {"primary": False, "fallback": False}
    backup = RecordingController(HoverHoldControl(FPRModel(load_robot(ROBOT_YAML)), 0, 8.02, -61.66))
    rig = make_rig(control=lambda law: FailingLaw(law, lambda t: broken["primary"]),
                   fallback=FailingLaw(backup, lambda t: broken["fallback"]))
    try:
        core = rig.agent.core
        zeta = rig.gcs.inbox(keys.agent_info(rig.robot, 0), AgentInfo)

        def alerts() -> list[str]:
            t = rig.telemetry()
            return t.alerts if t is not None else []

        assert rig.tick_until(lambda: core.setpoints_sent > 5)
        assert not backup.refs  # the fallback idles while the controller works
        broken["primary"] = True
        n0 = core.setpoints_sent
        assert rig.tick_until(lambda: core.controller_errors >= 10)
        assert core.setpoints_sent >= n0 + 9  # every tick still has a setpoint: the fallback's
        assert backup.refs[-1].comm_mode == "NC" and backup.peers[-1] == [None] * 3
        assert rig.tick_until(lambda: "flying the fallback law" in alerts() and "controller error" in alerts())
        assert rig.tick_until(lambda: (z := zeta.latest(keys.agent_info(rig.robot, 0))) is not None
                              and not z.msg.valid)  # the peers fly NC
        broken["fallback"] = True
        assert rig.tick_until(lambda: core.fallback_errors >= 3)
        n1 = core.setpoints_sent
        rig.ticks(0.2)
        assert core.setpoints_sent == n1  # nothing left to fly: no setpoint
        assert "fallback law error" in core.alerts
        broken["primary"] = broken["fallback"] = False
        assert rig.tick_until(lambda: core.setpoints_sent > n1 + 5 and not core.on_fallback)
        assert rig.tick_until(lambda: not {"flying the fallback law", "fallback law error"} & set(alerts()))
        assert rig.tick_until(lambda: (z := zeta.latest(keys.agent_info(rig.robot, 0))) is not None and z.msg.valid)
    finally:
        rig.close()
