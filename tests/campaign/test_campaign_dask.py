"""Campaigns on a real Dask cluster (issue 21): ``dask scheduler`` and two
``dask worker`` processes on 127.0.0.1, started here; one worker is killed
(SIGKILL) while it flies a run. Every run must be in the table exactly once,
the run the dead worker held is flown again by the other worker, and a run is
reproducible from the campaign seed and its index alone.

Runs are short lockstep scenarios of the shipped agents (3 s hover, C-controller).
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import msgspec
import pytest

from sitl.campaign import CampaignSpec, ParamSpec, plan, read_rows, rerun, run_campaign

ROOT = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def short_spec(runs: int = 6, seed: int = 21) -> CampaignSpec:
    return CampaignSpec(
        name="dask-test", scenario="config/scenarios/hover-45-C.yaml", runs=runs, seed=seed,
        overrides={"scenario": {"duration_s": 3.0, "climb_time_s": 1.0, "criteria": {"after_s": 2.0}}},
        parameters=[
            ParamSpec(path="scenario.seed", dist="seed"),
            ParamSpec(path="sitl.noise.seed", dist="seed"),
            ParamSpec(path="scenario.theta_deg", dist="uniform", low=40.0, high=50.0),
        ],
        metrics=["roll_deg", "pitch_deg", "mean_theta_deg"],
    )


class Cluster:
    """``dask scheduler`` + ``dask worker`` child processes (no nanny: a killed worker stays dead)."""

    def __init__(self, n_workers: int) -> None:
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
        self.procs: list[subprocess.Popen] = []
        self.scheduler = self._start([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                      "--port", str(self.port), "--no-dashboard"], env)
        self.workers = [
            self._start([sys.executable, "-m", "distributed.cli.dask_worker", self.address, "--nthreads", "1",
                         "--no-nanny", "--no-dashboard", "--name", f"w{i}", "--host", "127.0.0.1"], env)
            for i in range(n_workers)
        ]

    def _start(self, cmd: list[str], env: dict[str, str]) -> subprocess.Popen:
        p = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
        self.procs.append(p)
        return p

    def close(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture
def cluster():
    c = Cluster(2)
    try:
        yield c
    finally:
        c.close()


def test_killed_worker_run_is_retried_once_and_reproducible(cluster, tmp_path: Path) -> None:
    from distributed import Client

    spec = short_spec()
    client = Client(cluster.address, timeout=30)
    try:
        client.wait_for_workers(2, timeout=60)
        pids = client.run(os.getpid)  # worker address -> its process id (they are our children)
        by_pid = {p.pid: p for p in cluster.workers}
        assert set(pids.values()) == set(by_pid)
        killed: dict[str, object] = {}

        def kill_a_busy_worker(row: dict) -> None:
            if killed:
                return
            for _ in range(200):  # the other worker is flying its run now
                busy = {w: list(t) for w, t in client.processing().items() if t}
                if busy:
                    addr, keys = next(iter(busy.items()))
                    proc = by_pid[pids[addr]]
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.wait(timeout=10)
                    killed.update(addr=addr, keys=keys, t=time.monotonic())
                    return
                time.sleep(0.01)

        out = tmp_path / "runs.csv"
        res = run_campaign(spec, client, out, tmp_path / "runs.html", progress=False, on_result=kill_a_busy_worker)
    finally:
        client.close()
    assert killed, "no worker was busy to be killed"
    rows = read_rows(out)
    runs = [int(r["run"]) for r in rows]
    assert sorted(runs) == list(range(len(plan(spec))))  # none lost, none twice
    assert all(r["error"] == "" for r in rows)
    assert all(r["armed"] == "True" for r in rows)
    lost = [int(str(k).rsplit("-", 1)[1]) for k in killed["keys"]]
    survivor = {r["run"]: r["worker"] for r in rows}
    for k in lost:  # the dead worker's run was flown (again) by the other worker
        assert survivor[str(k)] != killed["addr"]
    assert res.n_workers == 2 and len(res.rows) == len(runs)
    html = (tmp_path / "runs.html").read_text()
    assert "Worst runs" in html and f"/ {len(runs)} runs passed" in html
    # reproducible from its seed: the retried run, flown again here, gives the same metrics
    again = rerun(spec, lost[0])
    row = next(r for r in rows if int(r["run"]) == lost[0])
    for m in spec.metrics:
        assert math.isclose(float(row[m]), again["metrics"][m], rel_tol=1e-9, abs_tol=1e-12), m


def test_resume_skips_done_runs_and_plan_is_deterministic(tmp_path: Path) -> None:
    """Same file, same runs (values from default_rng([seed, k])); --resume flies only the missing ones."""
    from distributed import Client, LocalCluster

    spec = short_spec(runs=3)
    assert [r.values for r in plan(spec)] == [r.values for r in plan(spec)]
    assert plan(spec)[0].values != plan(msgspec.structs.replace(spec, seed=22))[0].values
    out = tmp_path / "r.csv"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as lc, \
            Client(lc) as client:
        first = run_campaign(msgspec.structs.replace(spec, runs=2), client, out, progress=False)
        assert len(first.rows) == 2
        second = run_campaign(spec, client, out, progress=False, resume=True)
    assert second.skipped == 2
    rows = read_rows(out)
    assert sorted(int(r["run"]) for r in rows) == [0, 1, 2]
