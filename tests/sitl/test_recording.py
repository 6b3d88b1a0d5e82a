"""Scenario runs recorded to MCAP: typed truth messages, autopilot states, the result."""

from __future__ import annotations

import json

import msgspec
import pytest
from mcap.reader import make_reader

from onboard.messages import SimTruth
from sitl.cli import main
from sitl.recording import AutopilotState
from tests.sitl.conftest import ROOT


def test_scenario_run_is_recorded(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(ROOT)
    out = tmp_path / "run.mcap"
    rc = main(["scenario", "config/scenarios/comm-cut-C.yaml", "--mcap", str(out)])
    assert rc == 0
    with open(out, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        counts = {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()}
        schemas = {s.name: s for s in summary.schemas.values()}
        assert counts["fpr/fpr-thesis/sim/scenario"] == 1
        assert json.loads(schemas["fpr.SimTruth"].data)["$id"].startswith("fpr.SimTruth")
        truths, states, result = [], [], None
        for _, ch, m in r.iter_messages():
            if ch.topic.endswith("/sim/truth"):
                truths.append(msgspec.json.decode(m.data, type=SimTruth))  # validates
                assert m.log_time == round(truths[-1].t_s * 1e9)
            elif "/sim/autopilot/" in ch.topic:
                states.append(msgspec.json.decode(m.data, type=AutopilotState))
            else:
                result = json.loads(m.data)
    assert result["passed"] and result["name"] == "comm-cut-C"
    # 50 Hz truth over the whole run: the 16 s after take-off and the agents' start-up before it
    span = truths[-1].t_s - truths[0].t_s
    assert 16.0 < span < 18.0 and len(truths) == pytest.approx(span * 50 + 1, abs=2)
    assert truths[-1].q[2] > truths[0].q[2] + 0.5  # it flew
    assert any(s.armed and s.main_mode == 6 for s in states)


def test_unwritable_mcap_path_is_a_clear_error(capsys, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)
    rc = main(["scenario", "config/scenarios/hover-45.yaml", "--mcap", "/nonexistent-dir/x.mcap"])
    assert rc == 2 and "cannot write MCAP" in capsys.readouterr().err
