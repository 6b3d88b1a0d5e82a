"""Who may command the robot, on the default (loopback) bus (issue 17, the core's rows).

On loopback no credential is needed to *publish*: any process of the machine
can put a command. What decides is the agent core: only commands and teleop
signed with the robot's command key (``onboard.auth``, the ground station's
:class:`~onboard.auth.Signer`) are used, never twice, never for another robot;
``land`` and ``kill`` always act; a teleop beyond the agent's own envelope is
clamped. The attacker here is a separate process with its own zenoh session
(``tests/security/stranger.py``); the agent is the real :class:`onboard.agent.Agent`
shell (real zenoh, real UDP to the PX4-like peer, :mod:`tests.agent.harness`);
in flight, the shipped agents fly the MuJoCo plant in lockstep.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import msgspec
import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from onboard import auth
from onboard.auth import CommandAuth, CommandKeyError, ReplayGuard, Signer, load_key, new_key
from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.messages import AgentInfo, Command, Teleop
from onboard.runtime.core import NO_KEY_ALERT
from tests.agent.harness import make_rig, write_command_key

ROOT = Path(__file__).resolve().parents[2]
ARM_DISARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
FORCE = 21196.0  # PX4's magic for a forced disarm (kill)


# -- the pieces -----------------------------------------------------------------
def test_sign_verify_tamper_replay() -> None:
    key = new_key()
    gcs, agent = Signer(key), CommandAuth(key)
    cmd = gcs.sign(Command(id=7, action="kill"))
    for wire in ("msgpack", "json"):  # what arrives decodes to what was signed
        c = Codec(Command, wire)
        assert auth.verify(key, c.decode(c.encode(cmd)))
    assert agent.check(cmd, "command") is None
    assert agent.check(cmd, "command") == "replayed"                     # the same message twice
    again = gcs.sign(Command(id=7, action="kill"))                      # a re-send: same id, new seq
    assert again.seq == cmd.seq + 1 and agent.check(again, "command") is None
    forged = msgspec.structs.replace(gcs.sign(Command(id=8, action="arm")), action="kill")
    assert agent.check(forged, "command") == "bad_signature"           # one field changed
    assert agent.check(Signer(new_key()).sign(Command(id=9, action="arm")), "command") == "bad_signature"
    assert agent.check(Command(id=10, action="arm", seq=99), "command") == "unsigned"
    # a teleop signature is no command's
    tele = gcs.sign(Teleop(roll_rad=0.1))
    assert agent.check(tele, "teleop") is None
    assert CommandAuth(None).check(cmd, "command") == "no_key"


def test_replay_guard_state_is_bounded() -> None:
    g = ReplayGuard(sessions=4)
    for s in range(1, 100):
        assert g.admit(s, "command", 1)
    assert len(g._high) <= 8
    assert not g.admit(99, "command", 1) and g.admit(99, "command", 2)


def test_key_files_one_line_errors(tmp_path) -> None:
    p, key = write_command_key(tmp_path)
    assert load_key(p) == key
    os.chmod(p, 0o644)
    with pytest.raises(CommandKeyError, match="chmod 600"):
        load_key(p)
    bad = tmp_path / "bad.key"
    bad.write_text("not a key\n")
    bad.chmod(0o600)
    with pytest.raises(CommandKeyError, match="64 hex"):
        load_key(bad)
    zero = tmp_path / "zero.key"
    zero.write_text("0" * 64 + "\n")
    zero.chmod(0o600)
    with pytest.raises(CommandKeyError, match="all-zero"):
        load_key(zero)
    with pytest.raises(CommandKeyError, match="cannot read"):
        load_key(tmp_path / "missing.key")


def test_agent_config_names_a_bad_key_in_one_line(tmp_path) -> None:
    from onboard.configfile import ConfigError
    from onboard.runtime.config import load_agent_config

    cfg = tmp_path / "uav1.yaml"
    cfg.write_text(f"agent: 0\ncommand_key: {tmp_path / 'nope.key'}\n")
    with pytest.raises(ConfigError) as e:
        load_agent_config(cfg)
    assert f"field 'command_key' = '{tmp_path / 'nope.key'}': cannot read" in str(e.value) and "\n" not in str(e.value)


# -- a stranger process against the real agent ------------------------------------
@pytest.fixture
def rig():
    # one agent alone: no peers' zeta, no teleop stream; its robot-level failsafes
    # (peer lost, ground station lost) would land it within seconds of the take-off
    r = make_rig(failsafe={"peer_lost_s": 600.0, "gcs_lost_s": 600.0})
    yield r
    r.close()


def stranger(rig, *args: str, timeout: float = 20.0) -> str:
    """Run the stranger process against the rig's agent while the agent ticks; its stdout."""
    ep = rig.agent.cfg.bus.listen[0]
    proc = subprocess.Popen([sys.executable, "-m", "tests.security.stranger", "--connect", ep, *args],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        rig.tick_until(lambda: proc.poll() is not None, timeout=timeout)
        out = proc.stdout.read()  # type: ignore[union-attr]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
    rig.ticks(0.3)  # what it put has been polled and judged
    return out


def put(key: str, msg) -> list[str]:
    return ["--put", key, Codec(type(msg)).encode(msg).hex()]


def arms(peer) -> int:
    return sum(1 for c, p in peer.rx.commands if c == ARM_DISARM and p[0] == 1.0)


def kills(peer) -> int:
    return sum(1 for c, p in peer.rx.commands if c == ARM_DISARM and p[0] == 0.0 and p[1] == FORCE)


def fly(rig) -> None:
    """Signed arm + offboard, then the peer says it is in the air."""
    a = rig.agent
    assert rig.tick_until(lambda: a.state == "ready")
    rig.command(1, "arm")
    assert rig.tick_until(lambda: a.state == "armed")
    rig.command(2, "offboard")
    assert rig.tick_until(lambda: a.state == "offboard")
    rig.peer.landed_state = mav.MAV_LANDED_STATE_IN_AIR
    assert rig.tick_until(lambda: a.link.state.landed_state == mav.MAV_LANDED_STATE_IN_AIR)


def test_a_stranger_cannot_arm_offboard_or_climb(rig) -> None:
    """Before: obeyed 3/3, the robot took off 1.6-3.7 m. Now: nothing reaches the autopilot."""
    a, peer, r = rig.agent, rig.peer, rig.robot
    assert rig.tick_until(lambda: a.state == "ready")
    forged_sig = Command(id=3, action="arm", session=12345, sig=os.urandom(32), seq=5)  # a guessed signature
    out = stranger(rig, *put(keys.command(r), Command(id=1, action="arm", seq=1)),
                   *put(keys.command(r), Command(id=2, action="offboard", seq=2)),
                   *put(keys.command(r), forged_sig),
                   *put(keys.teleop(r), Teleop(v_p_mps=(0.0, 0.0, 0.5), seq=3)), "--repeat", "5")
    assert "sent 20" in out
    rig.ticks(0.5)
    assert arms(peer) == 0 and not peer.armed and a.state == "ready"
    assert rig.ack(1) is None and rig.ack(2) is None and rig.ack(3) is None  # never answered
    ref = a.core.reference
    assert ref is not None and ref.chi_d[2] == 0.0  # the stranger's climb never became the reference
    ref_v = [x.chi_d[2] for x in rig.ctrl.refs]
    assert max(ref_v) == 0.0
    assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and t.refused.get("command_unsigned", 0) >= 10
                          and t.refused.get("command_bad_signature", 0) >= 1 and t.refused.get("teleop_unsigned", 0) >= 1)
    print("refused:", rig.telemetry().refused)
    assert any(x.startswith("refusing command") for x in rig.telemetry().alerts)
    # the ground station's own, signed, are obeyed
    rig.command(4, "arm")
    assert rig.tick_until(lambda: a.state == "armed") and arms(peer) == 1


def test_an_agent_without_a_key_refuses_everyone():
    """Secure by default: no command_key, no command (an alert says so)."""
    rig = make_rig(signed=False)
    try:
        a, peer = rig.agent, rig.peer
        assert rig.tick_until(lambda: a.state == "ready")
        rig.send(Signer(new_key()).sign(Command(id=1, action="arm")))
        rig.send(Command(id=2, action="arm", seq=2))
        rig.ticks(0.5)
        assert arms(peer) == 0 and a.state == "ready" and rig.ack(1) is None and rig.ack(2) is None
        assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and NO_KEY_ALERT in t.alerts
                              and t.refused.get("command_no_key") == 2)
    finally:
        rig.close()


def test_a_forged_kill_in_flight_does_nothing_the_real_one_kills(rig) -> None:
    """Before: one hand-made msgpack kill: free fall 0.65 m, 3.6 m/s impact. Now ignored."""
    a, peer, r = rig.agent, rig.peer, rig.robot
    fly(rig)
    stranger(rig, *put(keys.command(r), Command(id=3, action="kill", seq=3)),
             *put(keys.command(r), Command(id=4, action="kill", seq=2**62, session=1, sig=bytes(32))), "--repeat", "3")
    rig.ticks(0.5)
    assert peer.armed and kills(peer) == 0 and a.state == "offboard"
    assert a.core.refused.get("command_unsigned") == 3 and a.core.refused.get("command_bad_signature") == 3
    rig.command(5, "kill")
    assert rig.tick_until(lambda: rig.ack(5) is not None)
    assert rig.ack(5).result == "accepted" and not peer.armed and kills(peer) == 1


def test_recorded_commands_and_teleop_replayed_are_refused(rig) -> None:
    """The stranger records the ground station's signed arm and teleop, then replays them."""
    a, peer, r = rig.agent, rig.peer, rig.robot
    assert rig.tick_until(lambda: a.state == "ready")
    ep = rig.agent.cfg.bus.listen[0]
    rec = subprocess.Popen([sys.executable, "-m", "tests.security.stranger", "--connect", ep,
                            "--record", f"fpr/{r}/*", "--seconds", "3"],
                           cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert rec.stdout.readline().strip() == "connected"  # type: ignore[union-attr]
        rig.send(Teleop(v_p_mps=(0.0, 0.0, 0.3)))
        rig.command(1, "arm")
        assert rig.tick_until(lambda: a.state == "armed")
        rig.command(2, "disarm")
        assert rig.tick_until(lambda: a.state == "disarmed") and not peer.armed
        rig.tick_until(lambda: rec.poll() is not None, timeout=15)
        lines = rec.stdout.read().split("\n")  # type: ignore[union-attr]
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.wait()
    recorded = {k: h for _, k, h in (ln.split(" ") for ln in lines if ln.startswith("rec "))
                if k.endswith("/command") and Codec(Command).decode(bytes.fromhex(h)).action == "arm"}
    tele = [h for _, k, h in (ln.split(" ") for ln in lines if ln.startswith("rec ")) if k.endswith("/teleop")]
    assert recorded and tele, lines
    arm_hex = next(iter(recorded.values()))
    assert auth.verify(load_key(a.cfg.command_key), Codec(Command).decode(bytes.fromhex(arm_hex)))  # authentic
    stranger(rig, "--put", keys.command(r), arm_hex, "--put", keys.teleop(r), tele[0], "--repeat", "5")
    rig.ticks(0.5)
    assert not peer.armed and arms(peer) == 1 and a.state == "disarmed"
    assert a.core.refused.get("command_replayed") == 5 and a.core.refused.get("teleop_replayed", 0) >= 1


def test_pre_answered_ids_do_not_block_land_or_kill(rig) -> None:
    """Before: acks cached by id alone, so 255 pre-answered ids made the operator's
    land and kill no-ops. Now: a stranger's commands are never answered, the cache
    is keyed by (session, id), and land / kill always act."""
    a, peer, r = rig.agent, rig.peer, rig.robot
    fly(rig)
    base = 1000
    args = [x for k in range(255) for x in put(keys.command(r), Command(id=base + k, action="arm", seq=k))]
    stranger(rig, *args, "--gap", "0.005")  # the agent's command queue holds 64 at a time
    assert rig.tick_until(lambda: a.core.refused.get("command_unsigned", 0) == 255)
    assert all(rig.ack(base + k) is None for k in range(255))
    rig.command(base + 1, "land")  # the ground station's next ids
    assert rig.tick_until(lambda: rig.ack(base + 1) is not None)
    assert rig.ack(base + 1).result == "accepted" and a.state == "landing"
    rig.command(base + 2, "kill")
    assert rig.tick_until(lambda: rig.ack(base + 2) is not None)
    assert rig.ack(base + 2).result == "accepted" and not peer.armed and kills(peer) == 1
    # another (restarted) ground station reusing an id already answered: a new command
    other = Signer(load_key(a.cfg.command_key))
    peer.armed = True  # PX4 armed again (say, by a pilot)
    assert rig.tick_until(lambda: a.state == "armed")
    rig.send_raw(other.sign(Command(id=base + 2, action="kill")))
    assert rig.tick_until(lambda: kills(peer) == 2) and not peer.armed
    # the same kill re-sent after its ack: it acts again, it is not answered from the cache
    peer.armed = True
    assert rig.tick_until(lambda: a.state == "armed")
    rig.send_raw(other.sign(Command(id=base + 2, action="kill")))
    assert rig.tick_until(lambda: kills(peer) == 3) and not peer.armed


def test_teleop_beyond_the_agents_envelope_is_clamped(rig) -> None:
    """Before: roll 80 deg accepted (the agent's only limit was 90 deg): 33 deg tilt.
    Now clamped to the agent's teleop_limits (20 deg, as the ground station's envelope)."""
    a = rig.agent
    assert rig.tick_until(lambda: a.state == "ready")
    lim = a.cfg.teleop_limits
    rig.send(Teleop(roll_rad=math.radians(80.0), pitch_rad=-1.2, theta_rad=[0.1, 0.8, 1.5], theta_rate_rps=[0.2] * 3,
                    v_p_mps=(3.0, 0.0, -2.0), contact_force_n=50.0, roll_rate_rps=0.5))
    assert rig.tick_until(lambda: a.core.teleop_clamped >= 1 and rig.ctrl.refs and a.core.teleop_fresh)
    chi, chi_dot = rig.ctrl.refs[-1].chi_d, rig.ctrl.refs[-1].chi_d_dot
    assert chi[5] == pytest.approx(math.radians(lim.roll_deg)) and chi_dot[5] == 0.0
    assert chi[4] == pytest.approx(-math.radians(lim.pitch_deg))
    assert chi[6:] == pytest.approx([math.radians(lim.theta_min_deg), 0.8, math.radians(lim.theta_max_deg)])
    assert chi_dot[6:] == pytest.approx([0.0, 0.2, 0.0])
    assert chi[0] == lim.vxy_mps and chi[2] == -lim.vz_mps and rig.ctrl.refs[-1].contact_force_n == lim.contact_force_n
    assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and t.teleop_clamped >= 1
                          and "teleop clamped to the agent's envelope" in t.alerts)
    rig.send(Teleop(roll_rad=0.1))  # back within: used as is, the alert goes
    assert rig.tick_until(lambda: rig.ctrl.refs[-1].chi_d[5] == pytest.approx(0.1))
    assert "teleop clamped to the agent's envelope" not in a.core.alerts


def test_inputs_that_do_not_fit_the_robot_are_dropped_and_counted(rig) -> None:
    """Before: teleop with 2 leg angles for a 3-leg robot (schema-valid): all three
    controllers raised. Now dropped and counted; so are a peer's zeta with a leg angle
    outside (0, pi/2) and a command for agents the robot does not have."""
    a, r = rig.agent, rig.robot
    assert rig.tick_until(lambda: a.state == "ready")
    rig.send(Teleop(theta_rad=[0.8, 0.8], roll_rad=0.05))
    rig.command(7, "arm", targets=[0, 5])
    zeta = AgentInfo(agent=1, theta_rad=1.7, v_fp_mps=(0.0, 0.0, 0.0), seq=1)  # decodes (in [0, pi]), misfits
    rig.gcs.session.put(keys.agent_info(r, 1), Codec(AgentInfo).encode(zeta))
    assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and t.refused.get("teleop_misfit") == 1
                          and t.refused.get("command_misfit") == 1 and t.refused.get("info_misfit") == 1)
    assert all(len(x.chi_d) == 9 for x in rig.ctrl.refs) and not a.core.teleop_fresh
    assert a.core.peers[1] is None and a.core.controller_errors == 0 and a.state == "ready" and rig.ack(7) is None


# -- in flight: the shipped agents, lockstep ------------------------------------
def _roll_80_flight(agent_overrides: dict | None = None):
    """The shipped agents (C-controller) fly the plant: climb, then from t = 5 s the
    operator asks for roll 80 deg, from t = 11 s with 2 leg angles for 3 legs."""
    from onboard.control import load_gains
    from sitl.loopback import BusHub
    from sitl.scenarios.fly import Operator, fly as fly_lockstep, lockstep_agents
    from sitl.scenarios.runner import Scenario, scenario_reference
    from tests.sitl.helpers import make_rig as sitl_rig

    g = load_gains(ROOT / "config" / "gains.yaml")
    srig = sitl_rig()
    sc = msgspec.convert({"name": "roll80", "controller": "C", "duration_s": 14.0, "criteria": {"after_s": 1.0}}, Scenario)
    hub = BusHub(srig.params.n, lambda: srig.sim.time_s)
    agents = lockstep_agents(srig.sim, srig.autopilots, srig.params, g, hub, rate_hz=50.0,
                             agent_overrides=agent_overrides)
    base = scenario_reference(sc, srig.model, g, 50.0)
    th0 = [math.radians(45.0)] * srig.params.n

    def reference(t, sim):
        if t >= 11.0:
            return Teleop(roll_rad=math.radians(80.0), theta_rad=th0[:2])  # 2 leg angles: dropped
        if t >= 5.0:
            return Teleop(roll_rad=math.radians(80.0), theta_rad=th0)
        return base(t, sim)

    res = fly_lockstep(srig.sim, agents, Operator(hub, reference, rate_hz=50.0), 14.0)
    assert res.armed_ok
    return agents, res, np.asarray(res.times_s), np.asarray(res.tilt_deg)


def test_roll_80_in_flight_tilts_the_platform_only_to_the_agents_limit() -> None:
    """The platform tilts to the agents' 20 deg and holds; the misfit reference is
    dropped, nothing raises. The same flight with the agents' envelope opened to
    the old +-90 deg tilts it to 33 deg (the issue's figure): the test can tell."""
    agents, res, t, tilt = _roll_80_flight()
    limit = agents[0].core.cfg.teleop_limits.roll_deg
    late = t >= 8.0
    print(f"tilt max {tilt.max():.1f} deg, after the step {tilt[late].mean():.1f} deg mean")
    assert tilt.max() < limit + 4.1               # the Table 4.2 roll RMSE above the limit, at most
    assert abs(tilt[late].mean() - limit) < 3.0   # it does roll, to the limit
    assert all(d.core.teleop_clamped > 0 and d.core.refused.get("teleop_misfit", 0) > 0 for d in agents)
    assert all(d.core.controller_errors == 0 for d in agents)
    assert all(s == "offboard" for s in res.states[-1])
    wide = {"teleop_limits": {"roll_deg": 89.9, "pitch_deg": 89.9, "theta_min_deg": 0.1, "theta_max_deg": 89.9}}
    _, _, t_w, tilt_w = _roll_80_flight(wide)
    print(f"without the agents' envelope: tilt max {tilt_w.max():.1f} deg")
    assert tilt_w.max() > limit + 8.0
