"""Campaign files without flying: planning, seeds, grids, how values reach the configs."""

from __future__ import annotations

from pathlib import Path

import pytest

from onboard.configfile import ConfigError
from sitl.campaign import CampaignSpec, ParamSpec, base_documents, build_run, load_campaign, plan

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["hover-robustness", "vision-robustness", "envelope-4legs", "envelope-6legs"])
def test_shipped_campaigns_build_every_run(name: str) -> None:
    spec = load_campaign(ROOT / "config" / "campaigns" / f"{name}.yaml")
    runs = plan(spec)
    grid = [p for p in spec.parameters if p.dist == "grid"]
    assert len(runs) == spec.runs * (len(grid[0].values) if grid else 1)
    docs = base_documents(spec)
    for r in runs[:3]:
        sc, model, cfg = build_run(docs, list(spec.parameters), r.values)
        for p in spec.parameters:  # every drawn value is where its path says
            head, rest = p.path.split(".", 1)
            obj = {"scenario": sc, "sitl": cfg}.get(head)
            if obj is None or p.op != "set":
                continue
            for k in rest.split("."):
                obj = obj[int(k)] if k.isdigit() else getattr(obj, k)
            assert obj == pytest.approx(r.values[p.column])
        if name.startswith("envelope"):
            assert model.n == sc.ground_station.teleop.n_legs == len(cfg.battery.a_f[: model.n])


def test_values_scale_and_create_missing_structs() -> None:
    spec = CampaignSpec(
        name="t", scenario="config/scenarios/hover-45-C.yaml", runs=2, seed=3,
        parameters=[
            ParamSpec(path="sitl.battery.a_f.1", dist="normal", mean=1.0, std=0.05, op="scale", name="cal"),
            ParamSpec(path="scenario.wind.mean_m_s.0", dist="uniform", low=1.0, high=2.0, name="wind"),
            ParamSpec(path="scenario.theta_deg", dist="grid", values=[40.0, 50.0]),
        ],
    )
    docs = base_documents(spec)
    runs = plan(spec)
    assert [r.values["scenario.theta_deg"] for r in runs] == [40.0, 40.0, 50.0, 50.0]
    assert [r.grid_point for r in runs] == [0, 0, 1, 1]
    base_af = docs["sitl"]["battery"]["a_f"][1]
    sc, _, cfg = build_run(docs, list(spec.parameters), runs[0].values)
    assert cfg.battery.a_f[1] == pytest.approx(base_af * runs[0].values["cal"])
    assert sc.wind is not None and sc.wind.mean_m_s[0] == pytest.approx(runs[0].values["wind"])
    assert sc.wind.gust_time_s == 2.0  # the rest of the created struct has its defaults
    assert docs["scenario"]["wind"] is None  # the base is not modified
    # run k's values depend only on (seed, k)
    again = plan(CampaignSpec(**{**{f: getattr(spec, f) for f in spec.__struct_fields__}}))
    assert [r.values for r in again] == [r.values for r in runs]


def test_bad_values_and_specs_are_refused() -> None:
    with pytest.raises(ValueError, match="path"):
        ParamSpec(path="wind.mean", dist="uniform", low=0, high=1)
    with pytest.raises(ValueError, match="low"):
        ParamSpec(path="scenario.seed", dist="uniform")
    spec = CampaignSpec(name="t", scenario="config/scenarios/hover-45-C.yaml", runs=1,
                        parameters=[ParamSpec(path="scenario.theta_deg", dist="choice", values=[95.0])])
    with pytest.raises(ConfigError, match="theta_deg"):
        build_run(base_documents(spec), list(spec.parameters), plan(spec)[0].values)
