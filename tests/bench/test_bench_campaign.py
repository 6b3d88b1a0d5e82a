"""Campaign throughput on Dask (issue 21): scenario-seconds per wall-second on 1
and 2 LocalCluster workers, and the overhead per run, measured in one run.

``FPR_BENCH_CAMPAIGN_RUNS`` (default 2; the figures in docs/performance.md: 6)
runs of a ``FPR_BENCH_CAMPAIGN_S``-second (default 2; docs: 3) C-controller hover
per worker count. Prints; never asserts a time.
"""

from __future__ import annotations

import os
import time

import pytest

from sitl.campaign import CampaignSpec, ParamSpec, run_campaign


def _spec(runs: int, duration: float) -> CampaignSpec:
    return CampaignSpec(
        name="bench", scenario="config/scenarios/hover-45-C.yaml", runs=runs, seed=1,
        overrides={"scenario": {"duration_s": duration, "climb_time_s": 1.0,
                                "criteria": {"after_s": min(2.0, duration - 0.5)}}},
        parameters=[ParamSpec(path="scenario.seed", dist="seed"), ParamSpec(path="sitl.noise.seed", dist="seed")],
        metrics=["roll_deg", "pitch_deg"],
    )


def test_campaign_throughput_1_and_2_workers(tmp_path, capsys) -> None:
    from distributed import Client, LocalCluster

    runs = int(os.environ.get("FPR_BENCH_CAMPAIGN_RUNS", "2"))
    dur = float(os.environ.get("FPR_BENCH_CAMPAIGN_S", "2"))
    out = {}
    for w in (1, 2):
        with LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=None) as lc, \
                Client(lc) as client:
            client.wait_for_workers(w)
            run_campaign(_spec(w, dur), client, tmp_path / f"warm{w}.csv", progress=False)  # imports on every worker
            t0 = time.perf_counter()
            res = run_campaign(_spec(runs, dur), client, tmp_path / f"w{w}.csv", progress=False)
            wall = time.perf_counter() - t0
        assert len(res.rows) == runs and all(r["error"] == "" for r in res.rows)
        run_wall = sum(float(r["wall_s"]) for r in res.rows)
        out[w] = (res.sim_s / wall, (w * wall - run_wall) / runs, wall, run_wall / runs)
    with capsys.disabled():
        r1, r2 = out[1][0], out[2][0]
        print(f"\n[campaign {runs} runs x {dur:g} s] 1 worker: {r1:.2f} scenario-s/wall-s "
              f"(run {out[1][3]:.2f} s, overhead {out[1][1]:.3f} s/run); 2 workers: {r2:.2f} "
              f"(run {out[2][3]:.2f} s, overhead {out[2][1]:.3f} s/run); speed-up x{r2 / r1:.2f}")
    if os.cpu_count() and os.cpu_count() < 2:
        pytest.skip("one core: no parallel speed-up to show")
