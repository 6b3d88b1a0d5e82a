"""Health model: bounds → one alert per condition, cleared when back in bounds."""

from __future__ import annotations

import pytest

from onboard.messages import AgentTelemetry
from onboard.configfile import ConfigError, convert

from gcs.alerts import AlertLog, Severity
from gcs.health import HealthBounds, HealthModel

GOOD = dict(link_ok=True, battery_v=12.2, f_max_n=30.0, detection_rate_hz=20.0, marker_age_s=0.05, ekf_stale=False,
            loop_jitter_p99_s=0.001, loop_rate_hz=50.0, px4_mode="OFFBOARD", armed=True, comm_mode="C")


def tel(**kw) -> AgentTelemetry:
    return AgentTelemetry(agent=0, state="offboard", **{**GOOD, **kw})


def test_good_agent_has_no_problems() -> None:
    h = HealthModel(expected=[0])
    h.set_alive(0, True, 0.0)
    h.update_telemetry(tel(), 0.0)
    (row,) = h.evaluate(0.1)
    assert row.ok and row.link == "up" and row.telemetry.comm_mode == "C"
    assert h.alerts.active() == []


@pytest.mark.parametrize(
    "kw,kind,sev",
    [
        ({"battery_v": 10.0}, "battery", Severity.CRITICAL),
        ({"f_max_n": 9.0}, "f_max", Severity.WARNING),
        ({"detection_rate_hz": 4.0}, "detection", Severity.WARNING),
        ({"ekf_stale": True}, "ekf", Severity.CRITICAL),
        ({"marker_age_s": 0.9}, "ekf", Severity.CRITICAL),
        ({"loop_jitter_p99_s": 0.02}, "jitter", Severity.WARNING),
        ({"loop_rate_hz": 30.0}, "loop_rate", Severity.WARNING),
        ({"link_ok": False}, "px4", Severity.CRITICAL),
        ({"mc_bat_scale_en": 1}, "bat_scale", Severity.WARNING),
    ],
)
def test_out_of_bounds_alerts_once_and_clears(kw, kind, sev) -> None:
    alerts = AlertLog()
    h = HealthModel(alerts=alerts, expected=[0])
    h.set_alive(0, True, 0.0)
    h.update_telemetry(tel(**kw), 0.0)
    h.evaluate(0.1)
    h.evaluate(0.2)
    (a,) = alerts.active()
    assert a.key == f"health.0.{kind}" and a.severity == sev
    assert len([x for x in alerts.recent() if x.key == a.key]) == 1  # not repeated
    h.update_telemetry(tel(), 0.3)
    h.evaluate(0.4)
    assert alerts.active() == []
    assert "back in bounds" in alerts.recent()[-1].text


def test_link_states_from_liveliness_and_staleness() -> None:
    h = HealthModel(HealthBounds(link_timeout_s=1.0), expected=[0, 1])
    rows = h.evaluate(0.0)
    assert [r.link for r in rows] == ["absent", "absent"]
    h.set_alive(0, True, 0.0)
    assert h.evaluate(0.0)[0].problems == ["present but no telemetry yet"]
    h.update_telemetry(tel(), 0.0)
    assert h.evaluate(0.5)[0].link == "up"
    assert h.evaluate(2.0)[0].link == "stale"
    h.set_alive(0, False, 2.0)
    assert h.evaluate(2.1)[0].link == "down"
    assert h.alive_agents() == [] and h.known() == [0, 1]


def test_unknown_agent_telemetry_adds_a_row() -> None:
    h = HealthModel(expected=[0])
    h.update_telemetry(AgentTelemetry(agent=5, state="ready"), 0.0)
    assert h.known() == [0, 5]


def test_bounds_config_error() -> None:
    with pytest.raises(ConfigError, match="battery_min_v"):
        convert({"battery_min_v": -1}, HealthBounds, "gcs.yaml")


def test_agent_own_alerts_become_operator_alerts_once_and_clear() -> None:
    """What the agent says of itself (telemetry.alerts, land_reason) is read, alerted once, cleared."""
    alerts = AlertLog()
    h = HealthModel(alerts=alerts, expected=[0])
    h.set_alive(0, True, 0.0)
    h.update_telemetry(tel(alerts=["placeholder estimator", "marker stale"]), 0.0)
    (row,) = h.evaluate(0.1)
    h.evaluate(0.2)
    assert row.state == "offboard" and row.agent_alerts == ["placeholder estimator", "marker stale"]
    assert row.problems == []  # the station's own checks are separate
    by_text = {a.text: a for a in alerts.active()}
    assert by_text["placeholder estimator"].severity == Severity.WARNING
    assert by_text["marker stale"].severity == Severity.CRITICAL
    assert [a.text for a in alerts.recent()].count("placeholder estimator") == 1
    h.update_telemetry(tel(alerts=["placeholder estimator"]), 0.3)
    h.evaluate(0.4)
    assert [a.text for a in alerts.active()] == ["placeholder estimator"]
    assert alerts.recent()[-1].text == "no longer reports: marker stale"


def test_agent_state_changes_are_logged() -> None:
    alerts = AlertLog()
    h = HealthModel(alerts=alerts, expected=[0])
    h.set_alive(0, True, 0.0)
    h.update_telemetry(AgentTelemetry(agent=0, state="ready", **GOOD), 0.0)
    h.evaluate(0.1)
    h.evaluate(0.2)
    h.update_telemetry(AgentTelemetry(agent=0, state="landing", land_reason="ground station lost", **GOOD), 0.3)
    (row,) = h.evaluate(0.4)
    states = [(a.severity, a.text) for a in alerts.recent() if a.text.startswith("state")]
    assert states == [(Severity.INFO, "state ready"), (Severity.WARNING, "state ready → landing (ground station lost)")]
    assert row.agent_alerts == ["landing: ground station lost"]  # land_reason, when the alerts do not say it


def test_ages_on_the_receiver_clock() -> None:
    h = HealthModel(expected=[0])
    (row,) = h.evaluate(5.0)
    assert row.age_s == float("inf") and row.state == "" and row.agent_alerts == []
    h.update_telemetry(tel(), 5.0)
    (row,) = h.evaluate(6.5)
    assert row.age_s == pytest.approx(1.5) and row.info_age_s == float("inf")
