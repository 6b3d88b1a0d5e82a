"""The Foxglove layout of the live view and the recordings (config/foxglove/fpr-layout.json).

Built with the Foxglove SDK's layout types (:mod:`foxglove.layouts`), so the
file is what the Foxglove app imports; regenerate the shipped file with::

    python -m gcs.live.layout [--legs N] > config/foxglove/fpr-layout.json

(``tests/gcs/test_foxglove_layout.py`` checks the shipped file is this output.)
Tab "Robot": the 3D scene (truth solid, the agents' estimate as a ghost, ζ on
the platform) beside θ estimate vs truth vs reference, platform roll/pitch, ζ
and thrust plots. Tab "Agents": estimate errors, loop timing, battery and
detections per agent, and their states (ready / offboard / landing ..., C/NC, ζ_i valid).
"""

from __future__ import annotations

import argparse
import json
import sys

import foxglove.layouts as fl

from .foxglove_msgs import MARGIN_TOPIC, SCENE_TOPIC, agent_topic

__all__ = ["fpr_layout", "main"]

_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"]


def _s(topic: str, field: str, label: str, color: str | None = None) -> fl.PlotSeries:
    return fl.PlotSeries(value=f"{topic}.{field}", label=label, color=color, timestamp_method="receiveTime",
                         enabled=True)


def _plot(title: str, series: list[fl.PlotSeries]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=series, show_legend=True, legend_display="top"))


def _per_agent(n: int, field: str, what: str) -> list[fl.PlotSeries]:
    return [_s(agent_topic(i), field, f"uav{i + 1} {what}", _COLORS[i % len(_COLORS)]) for i in range(n)]


def fpr_layout(n: int = 3) -> fl.Layout:
    """The layout for a robot of ``n`` legs (agents 0..n-1 = uav1..uavn)."""
    if n < 3:
        raise ValueError(f"an FPR has n >= 3 legs, got {n}")
    three_d = fl.ThreeDeePanel(title="FPR (truth solid, estimate ghost)", config=fl.ThreeDeeConfig(
        fixed_frame="world",
        follow_mode="follow-none",
        camera_state=fl.ThreeDeeCameraState(distance=5.0, perspective=True, phi=60.0, theta_offset=45.0,
                                            target=(0.0, 0.0, 1.0)),
        topics={SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True, show_outlines=True)},
    ))
    theta = []
    for i in range(n):
        c = _COLORS[i % len(_COLORS)]
        theta += [_s(agent_topic(i), "theta_est_deg", f"θ{i + 1} estimate", c),
                  _s(agent_topic(i), "theta_true_deg", f"θ{i + 1} truth", c),
                  _s(agent_topic(i), "theta_ref_deg", f"θ{i + 1} reference", c)]
    a0 = agent_topic(0)
    attitude = [_s(a0, "roll_est_deg", "roll estimate (uav1)"), _s(a0, "roll_true_deg", "roll truth"),
                _s(a0, "roll_ref_deg", "roll reference"), _s(a0, "pitch_est_deg", "pitch estimate (uav1)"),
                _s(a0, "pitch_true_deg", "pitch truth"), _s(a0, "pitch_ref_deg", "pitch reference")]
    zeta = [_s(MARGIN_TOPIC, "zeta_n", "ζ [N]", "#2ca02c"), _s(MARGIN_TOPIC, "zeta_f_n", "ζ_f [N]"),
            _s(MARGIN_TOPIC, "zeta_tau_nm", "ζ_τ [N m]"), _s(MARGIN_TOPIC, "threshold_n", "envelope threshold", "#d62728")]
    thrust = [s for i in range(n) for s in (
        _s(agent_topic(i), "thrust_cmd_n", f"uav{i + 1} f^d commanded [N]", _COLORS[i % len(_COLORS)]),
        _s(agent_topic(i), "thrust_true_n", f"uav{i + 1} rotor thrust [N]", _COLORS[i % len(_COLORS)]))]
    robot_tab = fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=three_d),
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=_plot("leg angles θ [deg]: estimate / truth / reference", theta)),
            fl.SplitItem(content=_plot("platform roll, pitch in F_Fp [deg]", attitude)),
            fl.SplitItem(content=_plot("wrench margin ζ", zeta)),
            fl.SplitItem(content=_plot("thrust [N]", thrust)),
        ])),
    ])
    errors = _per_agent(n, "theta_err_deg", "θ err") + _per_agent(n, "roll_err_deg", "roll err") + \
        _per_agent(n, "pitch_err_deg", "pitch err")
    states = fl.StateTransitionsPanel(title="agent state, C/NC, ζ_i valid", config=fl.StateTransitionsConfig(
        paths=[fl.StateTransitionsSeries(value=f"{agent_topic(i)}.{f}", label=f"uav{i + 1} {what}",
                                         timestamp_method="receiveTime", enabled=True)
               for i in range(n) for f, what in (("state", "state"), ("comm_mode", "C/NC"), ("valid", "ζ valid"))],
        show_legend=True))
    agents_tab = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=0.6, content=states),
        fl.SplitItem(content=fl.SplitContainer(direction="row", items=[
            fl.SplitItem(content=_plot("estimate − truth [deg]", errors)),
            fl.SplitItem(content=_plot("loop rate [Hz]", _per_agent(n, "loop_rate_hz", "rate"))),
        ])),
        fl.SplitItem(content=fl.SplitContainer(direction="row", items=[
            fl.SplitItem(content=_plot("loop jitter p99 / mean period [ms]",
                                       _per_agent(n, "loop_jitter_p99_ms", "jitter p99")
                                       + _per_agent(n, "loop_period_mean_ms", "period"))),
            fl.SplitItem(content=_plot("battery [V], f_max [N]", _per_agent(n, "battery_v", "V")
                                       + _per_agent(n, "f_max_n", "f_max"))),
            fl.SplitItem(content=_plot("ArUco detections [Hz], normalised thrust",
                                       _per_agent(n, "detection_rate_hz", "detections")
                                       + _per_agent(n, "thrust_norm", "thrust 0..1"))),
        ])),
    ])
    return fl.Layout(content=fl.TabContainer(tabs=[fl.TabItem(title="Robot", content=robot_tab),
                                                   fl.TabItem(title="Agents", content=agents_tab)]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gcs.live.layout", description="print the FPR Foxglove layout (JSON)")
    ap.add_argument("--legs", type=int, default=3, help="number of legs/agents (default: %(default)s)")
    args = ap.parse_args(argv)
    try:
        text = json.dumps(json.loads(fpr_layout(args.legs).to_json()), indent=1, ensure_ascii=False)
    except ValueError as exc:
        print(f"gcs.live.layout: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
