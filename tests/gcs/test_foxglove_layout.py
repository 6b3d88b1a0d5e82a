"""The shipped Foxglove layout (config/foxglove/fpr-layout.json) is the SDK-built
layout of gcs.live.layout, and plots only topics and fields the view publishes."""

from __future__ import annotations

import json
import re
from pathlib import Path


from gcs.live.foxglove_msgs import MARGIN_TOPIC, SCENE_TOPIC, agent_topic
from gcs.live.layout import fpr_layout, main
from gcs.live.view import AgentPlot, MarginPlot

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "config" / "foxglove" / "fpr-layout.json"


def _walk(node, out):
    if isinstance(node, dict):
        if node.get("type") == "panel":
            out.append(node)
        for v in node.values():
            _walk(v, out)
    elif isinstance(node, list):
        for v in node:
            _walk(v, out)
    return out


def test_shipped_layout_is_the_generated_one():
    assert json.loads(SHIPPED.read_text(encoding="utf-8")) == json.loads(fpr_layout(3).to_json())


def test_layout_has_a_3d_panel_and_plots_of_published_fields():
    panels = _walk(json.loads(SHIPPED.read_text(encoding="utf-8")), [])
    kinds = [p["panelType"] for p in panels]
    assert kinds.count("ThreeDee") == 1 and kinds.count("Plot") >= 8
    three_d = next(p for p in panels if p["panelType"] == "ThreeDee")
    assert SCENE_TOPIC in three_d["config"]["topics"] and three_d["config"]["fixedFrame"] == "world"
    fields = {agent_topic(i): set(AgentPlot.__struct_fields__) for i in range(3)}
    fields[MARGIN_TOPIC] = set(MarginPlot.__struct_fields__)
    assert kinds.count("StateTransitions") == 1
    paths = [s["value"] for p in panels if p["panelType"] in ("Plot", "StateTransitions") for s in p["config"]["paths"]]
    assert len(paths) > 40 and f"{agent_topic(2)}.state" in paths
    for path in paths:
        m = re.fullmatch(r"(/[\w/]+)\.(\w+)", path)
        assert m is not None, path
        assert m.group(2) in fields[m.group(1)], path


def test_layout_cli(capsys):
    assert main(["--legs", "4"]) == 0
    assert "/fpr/agent/3/plot.theta_est_deg" in capsys.readouterr().out
    assert main(["--legs", "2"]) == 2
    assert capsys.readouterr().err.strip() == "gcs.live.layout: an FPR has n >= 3 legs, got 2"
