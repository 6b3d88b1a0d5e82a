"""The bus is a mesh: cutting one agent↔agent link costs only that link (issue 16).

Real processes, real zenoh, a real network: the ground station's link, three
agents' bus ports with their cameras, and the simulator's camera publisher
(:mod:`tests.e2e.bus_node`), each in a network namespace of its own on a
private bridge (:mod:`sitl.demo_netns`), on the bus sections the demo writes
(:func:`sitl.demo_configs.write_configs`: one dialler per link, gossip off,
0.2 s redial). The link between agent 0 and agent 1 is cut for 5 s the way a
radio drops out (their bridge ports isolated: frames silently dropped). During
the cut every agent must keep receiving the teleop and its camera frames, and
agent 2 both ζ; agents 0 and 1 must not hear each other (the cut is real);
after it, they must hear each other again within 1.5 s (peer_lost_s).

Before (issue 16; the previous connect lists, where both ends dial each link):
while one link is silently dead zenoh 1.10 delivers nothing to its two nodes,
from any peer — 0 of ~150 teleop samples (docs/failsafes.md, "Bus").
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from onboard.configpaths import resolve
from sitl.config import load_sitl_config
from sitl.demo_configs import Hosts, write_configs
from sitl.demo_ports import Ports

ROOT = Path(__file__).resolve().parents[2]
N = 3
CUT_AT_S, CUT_S = 8.0, 5.0
LEASE_S = 1.0        # the bus lease: a dead link is declared dead after this
MIN_TELEOP_HZ = 40   # of 50 sent
MIN_FRAMES_HZ = 15   # of 20 sent
MIN_ZETA_HZ = 40     # of 50 sent

pytestmark = pytest.mark.slow


def _netns(tmp_path: Path):
    from sitl.demo_netns import Netns, cleanup_stale, unavailable

    why = unavailable()
    if why:
        pytest.skip(why)
    cleanup_stale()
    import os

    return Netns(f"fpr{os.getpid()}-m", ["sim", *[f"agent{i}" for i in range(N)], "gcs"]).create()


def _bins(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_cutting_one_agent_link_costs_only_that_link(tmp_path: Path) -> None:
    ns = _netns(tmp_path)
    procs: list[subprocess.Popen] = []
    try:
        ports = Ports.standard(N)
        hosts = Hosts(gcs=ns.address("gcs"), sim=ns.address("sim"), agents=tuple(ns.address(f"agent{i}") for i in range(N)))
        sitl_path = resolve("config/sitl.yaml")
        agents, gcs = write_configs(tmp_path, ports, "fpr", resolve("config/robot.yaml").absolute(), N,
                                    load_sitl_config(sitl_path), sitl_path, tmp_path, hosts)
        py = [sys.executable, "-m", "tests.e2e.bus_node"]

        def start(node: str, *args: str) -> None:
            with open(tmp_path / f"{node}.log", "w") as log:  # the child keeps its own copy of the descriptor
                procs.append(subprocess.Popen(ns.exec_prefix(node) + py + list(args), cwd=ROOT, stdout=log,
                                              stderr=subprocess.STDOUT))

        start("sim", "sim", "--listen", f"tcp/{hosts.sim}:{ports.sim_bus}", "--insecure", "--n", str(N),
              "--out", str(tmp_path / "sim.jsonl"))
        for i, cfg in enumerate(agents):
            start(f"agent{i}", "agent", "--config", str(cfg), "--n", str(N), "--out", str(tmp_path / f"a{i}.jsonl"))
        start("gcs", "gcs", "--config", str(gcs), "--n", str(N), "--out", str(tmp_path / "gcs.jsonl"))
        t0 = time.time()
        time.sleep(CUT_AT_S)
        for p in procs:
            assert p.poll() is None, (p.args, p.returncode, [f.read_text()[-2000:] for f in tmp_path.glob("*.log")])
        t_cut = time.time()
        ns.cut("agent0", "agent1")
        time.sleep(CUT_S)
        ns.join()
        t_join = time.time()
        time.sleep(4.0)
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        ns.close()
    a = {i: _bins(tmp_path / f"a{i}.jsonl") for i in range(N)}
    logs = {i: (tmp_path / f"agent{i}.log").read_text()[-1500:] for i in range(N)}
    # the mesh was up before the cut: everyone hears everyone
    for i in range(N):
        before = [b for b in a[i] if t_cut - 3.0 <= b["t"] < t_cut]
        assert before, (i, logs[i])
        for b in before:
            assert b["teleop"] >= MIN_TELEOP_HZ and b["frames"] >= MIN_FRAMES_HZ, (i, before)
            assert all(b["zeta"].get(str(j), 0) >= MIN_ZETA_HZ for j in range(N) if j != i), (i, before)
    # during the cut (once the lease has declared the link dead): only agent0 <-> agent1 is lost
    during = {i: [b for b in a[i] if t_cut + LEASE_S + 1.0 <= b["t"] <= t_join] for i in range(N)}
    for i in range(N):
        assert len(during[i]) >= int(CUT_S - LEASE_S - 2), (i, during[i])
        for b in during[i]:
            assert b["teleop"] >= MIN_TELEOP_HZ, (f"agent {i}: teleop during the cut", during[i])
            assert b["frames"] >= MIN_FRAMES_HZ, (f"agent {i}: camera frames during the cut", during[i])
    for b in during[0]:
        assert b["zeta"].get("1", 0) == 0 and b["zeta"].get("2", 0) >= MIN_ZETA_HZ, during[0]
    for b in during[1]:
        assert b["zeta"].get("0", 0) == 0 and b["zeta"].get("2", 0) >= MIN_ZETA_HZ, during[1]
    for b in during[2]:
        assert b["zeta"].get("0", 0) >= MIN_ZETA_HZ and b["zeta"].get("1", 0) >= MIN_ZETA_HZ, during[2]
    # after: agents 0 and 1 hear each other again within peer_lost_s (1.5 s) of the link's return
    back = {i: next((b["t"] for b in a[i] if b["t"] > t_join and b["zeta"].get(str(1 - i), 0) > 0), None) for i in (0, 1)}
    for i, t in back.items():
        assert t is not None and t - t_join <= 1.5 + 1.0, (i, t and t - t_join, a[i][-6:])  # +1: 1 s bins
    print(f"mesh: t0 {t0:.1f}; cut {t_cut - t0:.1f} s .. {t_join - t0:.1f} s; back after "
          f"{', '.join(f'{(t or 0) - t_join:.1f} s' for t in back.values())}")
