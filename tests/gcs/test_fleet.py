"""Fleet commands over real zenoh sessions, answered by TEST PEERS (tests/gcs/peers.py)."""

from __future__ import annotations

import time

import pytest
import zenoh

from onboard.messages import CommandAck

from gcs.bus import GcsLink, loopback_config
from gcs.fleet import CommandReport, FleetCommander, UnknownAgentError
from gcs.health import HealthModel
from gcs.recorder import Recorder, RecorderConfig, recover

from .peers import FakeAgent, free_port


def _alive(link: GcsLink, health: HealthModel, want: list[int]) -> bool:
    """Presence from the liveliness subscription, with the link's explicit query as a backstop."""
    if health.alive_agents() == want:
        return True
    link.refresh_alive(0.2)
    return health.alive_agents() == want


def _wait(cond, timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "condition not reached"
        time.sleep(0.01)


@pytest.fixture()
def ground(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    session = zenoh.open(loopback_config(listen=[endpoint]))
    rec = Recorder(RecorderConfig(directory=str(tmp_path))).start()
    link = GcsLink(session, "t", recorder=rec)
    health = HealthModel(expected=[0, 1, 2])
    link.on_alive = health.set_alive
    link.on_telemetry = health.update_telemetry
    fleet = FleetCommander(link.send_command, health.known, timeout_s=1.5, resend_s=0.2)
    link.on_ack = fleet.on_ack
    agents: list[FakeAgent] = []
    yield endpoint, link, health, fleet, agents, rec
    for a in agents:
        a.close()
    link.close()
    session.close()
    rec.stop()


def test_every_agent_acks_each_command(ground) -> None:
    endpoint, link, health, fleet, agents, rec = ground
    agents += [FakeAgent("t", i, endpoint) for i in range(3)]
    _wait(lambda: _alive(link, health, [0, 1, 2]))
    for action in ("arm", "offboard", "land", "disarm", "kill"):
        rep = fleet.command(action)
        assert rep.ok, rep.summary()
        assert sorted(rep.acks) == [0, 1, 2]
        assert all(a.handled.get(rep.id) == action for a in agents)
        assert "3/3 accepted" in rep.summary()
    # each command id was acted on exactly once per agent even if re-sent
    assert all(len(a.handled) == 5 for a in agents)
    stats = rec.stop()
    topics = {m.topic for p in stats.files for m in recover(p)[0]}
    assert "fpr/t/command" in topics and "fpr/t/agent/1/ack" in topics


def test_silent_agent_is_named_after_timeout(ground) -> None:
    endpoint, link, health, fleet, agents, rec = ground
    agents += [FakeAgent("t", 0, endpoint), FakeAgent("t", 1, endpoint, mute=True), FakeAgent("t", 2, endpoint)]
    _wait(lambda: _alive(link, health, [0, 1, 2]))
    rep = fleet.command("arm", timeout_s=0.8)
    assert not rep.ok and rep.missing == [1]
    assert "no answer from agent 1" in rep.summary()
    assert agents[1].received >= 2  # it was re-sent while waiting


def test_refusal_is_reported(ground) -> None:
    endpoint, link, health, fleet, agents, rec = ground
    agents += [FakeAgent("t", 0, endpoint), FakeAgent("t", 1, endpoint), FakeAgent("t", 2, endpoint, refuse="offboard")]
    _wait(lambda: _alive(link, health, [0, 1, 2]))
    rep = fleet.command("offboard")
    assert not rep.ok and rep.missing == [] and list(rep.refused) == [2]
    assert "agent 2 rejected: test peer refuses" in rep.summary()


def test_unknown_agent_is_a_clear_error(ground) -> None:
    endpoint, link, health, fleet, agents, rec = ground
    with pytest.raises(UnknownAgentError, match=r"unknown agent 7: known agents are 0, 1, 2"):
        fleet.command("arm", targets=[7])
    with pytest.raises(ValueError, match="unknown action 'fly'"):
        fleet.command("fly")


def test_no_agents_known() -> None:
    f = FleetCommander(lambda m: None, lambda: [], timeout_s=0.1)
    with pytest.raises(UnknownAgentError, match="no agents known"):
        f.command("arm")


def test_stray_acks_are_counted_not_crashing() -> None:
    f = FleetCommander(lambda m: None, lambda: [0], timeout_s=0.05)
    f.on_ack(CommandAck(id=123, agent=0, action="arm", result="accepted", state="armed"))
    assert f.stray_acks == 1
    rep = f.command("arm")
    assert rep.missing == [0] and isinstance(rep, CommandReport)


def test_health_from_bus_telemetry_and_liveliness(ground) -> None:
    endpoint, link, health, fleet, agents, rec = ground
    a = FakeAgent("t", 0, endpoint)
    agents.append(a)
    _wait(lambda: _alive(link, health, [0]))
    a.publish_telemetry(link_ok=True, battery_v=10.0, detection_rate_hz=20.0, ekf_stale=False, marker_age_s=0.05,
                        f_max_n=20.0, loop_rate_hz=50.0)
    _wait(lambda: health.evaluate(time.monotonic())[0].telemetry is not None)
    row = health.evaluate(time.monotonic())[0]
    assert row.link == "up" and row.alive
    assert any("battery 10.00 V" in p for p in row.problems)
    a.close()
    agents.remove(a)
    _wait(lambda: health.alive_agents() == [])
    row = health.evaluate(time.monotonic())[0]
    assert row.link == "down"
    assert any("liveliness" in al.text for al in health.alerts.active())
