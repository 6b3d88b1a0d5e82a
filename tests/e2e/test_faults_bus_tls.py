"""The field bus (TLS + mutual authentication + the role table) under faults: a link cut, a node killed (issue 16).

The mesh of tests/e2e/test_faults_bus.py, on the field's transport: the ground
station's link and three agents' bus ports (:mod:`tests.e2e.bus_node`), each
in a network namespace of its own on a private bridge (:mod:`sitl.demo_netns`),
on the bus sections the demo writes (:func:`sitl.demo_configs.write_configs`:
one dialler per link, gossip off, 0.2 s redial) turned into the field's:
every endpoint ``tls/<address>:<port>``, each node's own certificate made by
``fpr-certs init`` (its real code, into ``tmp_path``), the role table of
:func:`tools.certs.acl.access_control` (``config/zenoh/field-tls.json5``'s),
no ``insecure``. No simulator: the role table carries nothing of the
simulator's to the agents (its camera key is outside it; on the robot each Pi
reads its own camera), so the field mesh is the ground station and the agents.
A stranger (its own zenoh session, no certificate, trusting the robot's CA)
dials every node, over TLS and plain TCP, every 0.2 s, publishing teleop.

1. the agent0 ↔ agent1 link is cut for 5 s (their bridge ports isolated: frames
   silently dropped), then restored: during the cut every node hears every
   node it still has a link to (teleop ≥ 40 of 50 per second, ζ ≥ 40 of 50),
   agents 0 and 1 not each other; after the restore they hear each other
   again within :data:`RESTORE_BOUND_S`;
2. agent 1 is killed (SIGKILL) for 3 s, then started again: meanwhile the
   others hear each other and not it; restarted, it hears every node and every
   node hears it within :data:`RESTART_BOUND_S` of its bus session opening;
3. throughout: every zenoh link of every node is ``tls/`` at both ends
   (``session.info.links()``), the stranger has no link at all, gets 0
   messages and puts 0 teleop through.

Measured (``python -m tests.e2e.test_faults_bus_tls --runs 5``, root: TLS and
plain TCP alternately, the figures in docs/failsafes.md, "Bus").
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
N = 3
STEADY_S = 2.0       # after the mesh is up, before the cut
CUT_S = 5.0
AFTER_CUT_S = 3.0
KILL_S = 4.0         # agent 1 dead this long
TAIL_S = 3.0
LEASE_S = 1.0        # the bus lease: a dead link is declared dead after this
MIN_TELEOP_HZ = 40   # of 50 sent
MIN_ZETA_HZ = 40     # of 50 sent
#: the cut pair hears each other again within this of the link's return [s]
#: (measured over TLS: see docs/failsafes.md, "Bus")
RESTORE_BOUND_S = 3.0
#: a restarted agent hears, and is heard by, every node within this of its bus opening [s]
RESTART_BOUND_S = 3.0

pytestmark = pytest.mark.slow

AGENTS = [f"agent{i}" for i in range(N)]
NODES = ["gcs", *AGENTS, "stranger"]


def _tls(ep: str) -> str:
    return "tls/" + ep.split("/", 1)[1]


def field_configs(out: Path, addr: dict[str, str], tls: bool) -> tuple[Any, list[Path], Path, Path | None]:
    """The demo's configs (:func:`sitl.demo_configs.write_configs`) for the nodes at ``addr``, without
    the simulator's endpoint; with ``tls``, on the field's transport: tls/ endpoints, the node's
    certificate from ``fpr-certs init``, the role table, no ``insecure``."""
    from gcs.config import load_gcs_config
    from onboard.configpaths import resolve
    from onboard.runtime.config import load_agent_config
    from sitl.config import load_sitl_config
    from sitl.demo_configs import Hosts, write_configs
    from sitl.demo_ports import Ports
    from tools.certs.acl import access_control
    from tools.certs.cli import main as fpr_certs
    from tools.certs.pki import agent_cn

    ports = Ports.standard(N)
    hosts = Hosts(gcs=addr["gcs"], sim=addr["stranger"], agents=tuple(addr[a] for a in AGENTS))
    sitl_path = resolve("config/sitl.yaml")
    agents, gcs = write_configs(out, ports, "fpr", resolve("config/robot.yaml").absolute(), N,
                                load_sitl_config(sitl_path), sitl_path, out, hosts)
    sim_ep = f"tcp/{hosts.sim}:{ports.sim_bus}"
    pki = acl = None
    if tls:
        pki = out / "pki"
        with contextlib.redirect_stdout(io.StringIO()):
            assert fpr_certs(["init", "--out", str(pki), "--agents", str(N), "--no-sim"]) == 0
        acl = out / "acl.json5"
        acl.write_text(json.dumps({"access_control": access_control(N)}, indent=1))
    for path, cn in [*((p, agent_cn(i)) for i, p in enumerate(agents)), (gcs, "gcs")]:
        raw = yaml.safe_load(path.read_text())
        bus = raw["bus"]
        bus["connect"] = [ep for ep in bus["connect"] if ep != sim_ep]
        if tls:
            bus["listen"] = [_tls(ep) for ep in bus["listen"]]
            bus["connect"] = [_tls(ep) for ep in bus["connect"]]
            bus.pop("insecure", None)
            bus["tls"] = {"root_ca": str(pki / "ca.pem"), "cert": str(pki / f"{cn}.pem"), "key": str(pki / f"{cn}.key")}
            bus["access_control"] = str(acl)
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
        (load_gcs_config if path == gcs else load_agent_config)(path)   # refused if not fit for a real network
    return ports, agents, gcs, pki


def _bins(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        with contextlib.suppress(ValueError):
            out.append(json.loads(line))
    return out


@dataclass
class MeshRun:
    """One run: the moments of the faults (wall s) and what every node wrote."""

    transport: str
    t: dict[str, float] = field(default_factory=dict)
    out: Path = Path()
    addr: dict[str, str] = field(default_factory=dict)

    def bins(self, node: str) -> list[dict]:
        return _bins(self.out / f"{node}.jsonl")

    def logs(self) -> dict[str, str]:
        return {p.stem: p.read_text()[-1500:] for p in sorted(self.out.glob("*.log"))}

    def first_heard(self, node: str, src: str, after: float) -> float | None:
        ts = [b["heard"][src] for b in self.bins(node) if src in b.get("heard", {}) and b["heard"][src] >= after]
        return min(ts, default=None)

    def restore_s(self) -> float | None:
        """The link's return until the cut pair hears each other (the later of the two)."""
        ts = [self.first_heard("agent0", "1", self.t["join"]), self.first_heard("agent1", "0", self.t["join"])]
        return None if None in ts else max(ts) - self.t["join"]

    def restart_heard(self) -> dict[str, float | None]:
        """When, after agent 1's restart, each node heard it and it heard each node."""
        t = self.t["restart"]
        return {"agent0<-1": self.first_heard("agent0", "1", t), "agent2<-1": self.first_heard("agent2", "1", t),
                "gcs<-1": self.first_heard("gcs", "1", t), "1<-agent0": self.first_heard("agent1b", "0", t),
                "1<-agent2": self.first_heard("agent1b", "2", t), "1<-gcs": self.first_heard("agent1b", "gcs", t)}

    def restart_opened(self) -> float | None:
        b = self.bins("agent1b")
        return b[0]["opened"] if b else None

    def rejoin_s(self) -> tuple[float | None, float | None]:
        """(from its bus session opening, from its process start) until agent 1 and every node hear each other."""
        heard = list(self.restart_heard().values())
        opened = self.restart_opened()
        if None in heard or opened is None:
            return None, None
        return max(heard) - opened, max(heard) - self.t["restart"]


def _window(bins: list[dict], t0: float, t1: float) -> list[dict]:
    return [b for b in bins if t0 + 1.0 <= b["t"] <= t1]   # bins wholly inside [t0, t1]


def _hears_everyone(run: MeshRun, node: str, t0: float, t1: float, deaf_to: set[str] = frozenset()) -> None:
    """Every bin of ``node`` inside [t0, t1]: teleop and ζ of everyone not in ``deaf_to`` at rate; 0 of those.

    At rate: per the bin's own length (``dt``, about 1 s): when the node's own
    loop stalls (a busy machine) what waited is read in a longer bin, and the
    next is shorter."""
    win = _window(run.bins(node), t0, t1)
    assert len(win) >= int(t1 - t0) - 2, (node, t0, t1, run.bins(node)[-8:], run.logs().get(node))
    me = node.removeprefix("agent").rstrip("b") if node.startswith("agent") else None
    for b in win:
        dt = b.get("dt", 1.0)
        if me is not None:   # an agent: the ground station's teleop
            assert b["teleop"] >= MIN_TELEOP_HZ * dt - 1, (f"{node}: teleop", t0, t1, win)
        for j in range(N):
            if str(j) == me:
                continue
            got = b["zeta"].get(str(j), 0)
            if f"agent{j}" in deaf_to:
                assert got == 0, (f"{node} hears agent{j} across a cut/dead link", win)
            else:
                assert got >= MIN_ZETA_HZ * dt - 1, (f"{node}: ζ of agent{j}", t0, t1, win)


class _Procs:
    def __init__(self, ns: Any, out: Path) -> None:
        self.ns, self.out, self.p = ns, out, {}

    def start(self, name: str, node: str, *args: str) -> None:
        with open(self.out / f"{name}.log", "w") as log:  # the child keeps its own copy of the descriptor
            self.p[name] = subprocess.Popen(self.ns.exec_prefix(node) + [sys.executable, "-m", "tests.e2e.bus_node",
                                                                         *args, "--out", str(self.out / f"{name}.jsonl")],
                                            cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)

    def alive(self) -> None:
        for name, p in self.p.items():
            assert p.poll() is None, (name, p.returncode, (self.out / f"{name}.log").read_text()[-2000:])

    def stop_all(self) -> None:
        for p in self.p.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.p.values():
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _wait(pred: Callable[[], bool], timeout: float) -> bool:
    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return True
        time.sleep(0.2)
    return pred()


@contextlib.contextmanager
def _namespaces(tag: str) -> Iterator[Any]:
    from sitl.demo_netns import Netns, cleanup_stale

    cleanup_stale()
    ns = Netns(f"fpr{os.getpid()}-{tag}", NODES).create()
    try:
        yield ns
    finally:
        ns.close()


def run_mesh(out: Path, tls: bool) -> MeshRun:
    """Start the mesh in namespaces, cut agent0 ↔ agent1, restore it, kill agent 1 and restart it."""
    run = MeshRun("tls" if tls else "tcp", out=out)
    with _namespaces("t" if tls else "p") as ns:
        run.addr = dict(ns.addresses)
        ports, agents, gcs, pki = field_configs(out, run.addr, tls)
        procs = _Procs(ns, out)
        try:
            n_arg = ("--n", str(N))
            # the stranger dials every node, with TLS (no certificate) and plain TCP, on each node's port
            targets = [(run.addr["gcs"], ports.gcs)] + [(run.addr[a], ports.agent_bus[i]) for i, a in enumerate(AGENTS)]
            eps = [f"{proto}/{h}:{p}" for h, p in targets for proto in ("tls", "tcp")]
            procs.start("stranger", "stranger", "stranger", *n_arg, *(x for ep in eps for x in ("--connect", ep)),
                        *(("--ca", str(pki / "ca.pem")) if pki else ()))
            for i, cfg in enumerate(agents):
                procs.start(f"agent{i}", f"agent{i}", "agent", "--config", str(cfg), *n_arg)
            procs.start("gcs", "gcs", "gcs", "--config", str(gcs), *n_arg)   # last, as the demo: it dials everyone
            run.t["start"] = time.time()

            def up() -> bool:
                last = {n: (run.bins(n) or [None])[-1] for n in (*AGENTS, "gcs")}
                if any(b is None for b in last.values()):
                    return False
                return (all(last[a]["teleop"] >= MIN_TELEOP_HZ for a in AGENTS)
                        and all(last[n]["zeta"].get(str(j), 0) >= MIN_ZETA_HZ
                                for n in (*AGENTS, "gcs") for j in range(N) if n != f"agent{j}"))

            assert _wait(up, 25.0), ("the mesh never came up", {n: run.bins(n)[-3:] for n in NODES}, run.logs())
            run.t["up"] = time.time()
            time.sleep(STEADY_S)
            procs.alive()
            run.t["cut"] = time.time()
            ns.cut("agent0", "agent1")
            time.sleep(CUT_S)
            run.t["join"] = time.time()    # before the first port is let go: the bound counts from here
            ns.join()
            time.sleep(AFTER_CUT_S)
            procs.alive()
            run.t["kill"] = time.time()
            dead = procs.p.pop("agent1")
            dead.kill()
            dead.wait()
            time.sleep(KILL_S)
            run.t["restart"] = time.time()
            procs.start("agent1b", "agent1", "agent", "--config", str(agents[1]), *n_arg)
            _wait(lambda: None not in run.restart_heard().values(), 20.0)
            run.t["rejoined"] = time.time()
            time.sleep(TAIL_S)
            procs.alive()
            run.t["stop"] = time.time()
        finally:
            procs.stop_all()
            run.t["end"] = time.time()
    return run


def check_mesh(run: MeshRun) -> None:
    """The assertions of the test, on one run."""
    t = run.t
    for n in (*AGENTS, "gcs"):
        _hears_everyone(run, n, t["up"], t["cut"])                     # the mesh was up before the cut
    # during the cut, once the lease has declared the link dead: only agent0 <-> agent1 is lost
    during = (t["cut"] + LEASE_S, t["join"])
    _hears_everyone(run, "agent0", *during, deaf_to={"agent1"})
    _hears_everyone(run, "agent1", *during, deaf_to={"agent0"})
    _hears_everyone(run, "agent2", *during)
    _hears_everyone(run, "gcs", *during)
    restore = run.restore_s()
    assert restore is not None and restore <= RESTORE_BOUND_S, (restore, run.bins("agent0")[-20:])
    # agent 1 dead: the others still hear each other, and not it
    dead = (t["kill"] + LEASE_S, t["restart"])
    for n in ("agent0", "agent2", "gcs"):
        _hears_everyone(run, n, *dead, deaf_to={"agent1"})
    rejoin_open, _ = run.rejoin_s()
    assert rejoin_open is not None and rejoin_open <= RESTART_BOUND_S, (run.restart_heard(), run.restart_opened(),
                                                                        run.logs().get("agent1b"))
    for n in ("agent0", "agent2", "gcs", "agent1b"):
        _hears_everyone(run, n, t["rejoined"] + 1.0, t["stop"])     # and at rate once its start is over


def check_field_transport(run: MeshRun) -> None:
    """Only TLS links, each between two nodes of the mesh; the stranger linked to nobody, 0 messages either way."""
    names = {a: n for n, a in run.addr.items()}
    for node in (*AGENTS, "agent1b", "gcs"):
        bins = run.bins(node)
        assert bins, node
        for b in bins:
            for src, dst in b["links"]:
                assert src.startswith("tls/") and dst.startswith("tls/"), (node, b["t"], b["links"])
    # before the cut every agent and the GCS is linked to every other node of the mesh, and to nothing else
    for node in (*AGENTS, "gcs"):
        me = run.addr[node]
        for b in _window(run.bins(node), run.t["up"], run.t["cut"]):
            peers = {names.get(ep.split("/", 1)[1].rsplit(":", 1)[0]) for lk in b["links"] for ep in lk} - {node}
            assert peers == {*AGENTS, "gcs"} - {node}, (node, me, b["links"])
    stranger = run.bins("stranger")
    # it was dialling and publishing from before the cut until after the restart
    assert stranger and stranger[0]["t"] <= run.t["cut"] and stranger[-1]["t"] >= run.t["rejoined"], stranger
    assert stranger[-1]["sent"] - stranger[0]["sent"] >= 40 * (stranger[-1]["t"] - stranger[0]["t"]), stranger
    assert all(b["links"] == [] and b["got"] == 0 for b in stranger), [b for b in stranger if b["links"] or b["got"]]
    for node in (*AGENTS, "agent1b"):
        assert sum(b["foreign"] for b in run.bins(node)) == 0, (node, [b["foreign"] for b in run.bins(node)])


def _root_or_skip() -> None:
    from sitl.demo_netns import unavailable

    why = unavailable()
    if why:
        pytest.skip(why)


def test_field_mesh_over_tls_survives_a_link_cut_and_a_restart(tmp_path: Path) -> None:
    _root_or_skip()
    run = run_mesh(tmp_path, tls=True)
    check_field_transport(run)
    check_mesh(run)
    rejoin_open, rejoin_start = run.rejoin_s()
    print(f"tls mesh: restore {run.restore_s():.2f} s after the link is back; restarted agent 1 rejoined "
          f"{rejoin_open:.2f} s after its bus opened ({rejoin_start:.2f} s after its start)")


def _summary(vals: list[float | None]) -> str:
    ok = [v for v in vals if v is not None]
    if not ok:
        return "-"
    missing = f", {len(vals) - len(ok)} missing" if len(ok) < len(vals) else ""
    return f"{min(ok):.2f} / {statistics.median(ok):.2f} / {max(ok):.2f} s (n={len(ok)}{missing})"


def main(argv: list[str] | None = None) -> int:
    """Measure the recovery times, TLS and plain TCP alternately (root: network namespaces)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--transports", default="tls,tcp")
    a = ap.parse_args(argv)
    from sitl.demo_netns import unavailable

    why = unavailable()
    if why:
        print(f"cannot run: {why}", file=sys.stderr)
        return 2
    res: dict[str, list[dict[str, Any]]] = {}
    for k in range(a.runs):
        for tr in a.transports.split(","):
            with tempfile.TemporaryDirectory(prefix=f"fpr-mesh-{tr}-") as d:
                run = run_mesh(Path(d), tls=tr == "tls")
                errors = []
                for check in ((check_field_transport, check_mesh) if tr == "tls" else (check_mesh,)):
                    try:
                        check(run)
                    except AssertionError as exc:
                        errors.append(f"{check.__name__}: {str(exc)[:300]}")
                rejoin_open, rejoin_start = run.rejoin_s()
                foreign = sum(b.get("foreign", 0) for n in (*AGENTS, "agent1b") for b in run.bins(n))
                stranger_links = max((len(b["links"]) for b in run.bins("stranger")), default=0)
                r = {"run": k, "transport": tr, "restore_s": run.restore_s(), "rejoin_open_s": rejoin_open,
                     "rejoin_start_s": rejoin_start, "heard": {s: (v and round(v - run.t["restart"], 3))
                                                              for s, v in run.restart_heard().items()},
                     "stranger_teleop_through": foreign, "stranger_links": stranger_links, "errors": errors}
                res.setdefault(tr, []).append(r)
                print(json.dumps(r), flush=True)
    for tr, rs in res.items():
        print(f"{tr}: restore {_summary([r['restore_s'] for r in rs])}; restart, from its bus opening "
              f"{_summary([r['rejoin_open_s'] for r in rs])}, from its start {_summary([r['rejoin_start_s'] for r in rs])}; "
              f"failed checks in {sum(bool(r['errors']) for r in rs)} of {len(rs)} runs")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
