"""One node of the bus-mesh tests (tests/e2e/test_faults_bus.py, test_faults_bus_tls.py): the project's own bus code, no flight.

    python -m tests.e2e.bus_node gcs   --config gcs.yaml  --n 3 --out gcs.jsonl
    python -m tests.e2e.bus_node agent --config uav1.yaml --n 3 --out a0.jsonl
    python -m tests.e2e.bus_node sim   --listen tcp/10.77.0.1:7449 --n 3 --out sim.jsonl [--insecure]
    python -m tests.e2e.bus_node stranger --connect tls/10.77.0.2:7451 [--ca ca.pem] --n 3 --out x.jsonl

- ``gcs``: the ground station's link (:class:`gcs.bus.GcsLink`: signed teleop at
  50 Hz, liveliness subscriber, a liveliness query every second as the station's
  presence refresh), on the bus section of a ``gcs.yaml`` the demo writes;
- ``agent``: the agent's bus port (:class:`onboard.bus.port.ZenohBusPort`: polled
  inboxes, ζ at 50 Hz, liveliness token) and its camera (:class:`onboard.bus.camera.ZenohCamera`),
  on the bus section of a ``uavN.yaml`` the demo writes;
- ``sim``: each agent's camera frames (:class:`onboard.bus.camera.CameraPublisher`,
  640x480 mono8 at 20 Hz), listening only (the others dial it);
- ``stranger``: a zenoh session of its own making with no certificate
  (``--ca``: it trusts the robot's CA, so only its missing certificate stands
  in its way), dialling every ``--connect`` (repeatable) every 0.2 s,
  publishing teleop at 50 Hz with ``seq = 2**62 + k`` (what an agent counts
  as ``foreign``) and counting what it receives of ``fpr/**``.

Every second a JSON line. An agent: ``{"t": wall s, "teleop": k, "frames": k,
"zeta": {"j": k}, "peers": k, "foreign": k, "heard": {src: wall s}, "opened":
wall s, "links": [[src, dst], ...]}`` — what it received in that second
(``foreign``: teleop with a stranger's seq, not in ``teleop``); ``heard``:
when the first sample from ``src`` (``"gcs"``: its teleop, ``"j"``: agent j's
ζ) after a silence of more than :data:`GAP_S` arrived, to the 20 ms of the
loop; ``opened``: when its bus session opened; ``links``: the locators of
the session's zenoh links (``session.info.links()``, e.g.
``tls/10.77.0.2:7451``). The ground station: ``t``, ``zeta``, ``heard``,
``opened``, ``links`` (the ζ its :class:`~gcs.bus.GcsLink` delivered); the
stranger: ``t``, ``links``, ``sent``, ``got``. Each line also has ``dt``, the
length of its bin [s] (about 1; a loop stalled by a busy machine makes one bin
longer and the next shorter). SIGTERM ends it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import threading
import time
from collections import Counter
from typing import Any

import numpy as np

from onboard.bus.camera import CameraPublisher, ZenohCamera
from onboard.bus.config import BusConfig
from onboard.bus.port import ZenohBusPort
from onboard.bus.session import Bus
from onboard.messages import AgentInfo, Teleop

RATE_HZ = 50.0
FRAME_HZ = 20.0
#: a sample after this much silence from its sender is a "heard again" event [s]
GAP_S = 0.5
#: teleop with a seq at or above this is the stranger's
FOREIGN_SEQ = 2**62


class _Hearing:
    """What a node received in the current second, and when each sender was heard again."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()
        self._last: dict[str, float] = {}
        self._heard: dict[str, float] = {}
        self._lock = threading.Lock()  # the ground station's samples arrive on zenoh threads

    def arrived(self, src: str, count_as: str, t: float) -> None:
        with self._lock:
            self.counts[count_as] += 1
            if t - self._last.get(src, -1e9) > GAP_S:
                self._heard[src] = t
            self._last[src] = t

    def take(self) -> tuple[dict[str, int], dict[str, float]]:
        with self._lock:
            c, h = dict(self.counts), dict(self._heard)
            self.counts.clear()
            self._heard.clear()
        return c, h


def _links(session: Any) -> list[list[str]]:
    """``[src, dst]`` locators of each zenoh link of the session."""
    try:
        return [[str(lk.src), str(lk.dst)] for lk in session.info.links()]
    except Exception:  # noqa: BLE001 - a closed session has none
        return []


def _stranger_session(connect: list[str], ca: str | None) -> Any:
    """The stranger's own zenoh session: a peer dialling ``connect`` every 0.2 s, no certificate."""
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("connect/endpoints", json.dumps(connect))
    c.insert_json5("connect/retry", json.dumps({"period_init_ms": 200, "period_max_ms": 200,
                                                "period_increase_factor": 1.0}))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    tls: dict[str, Any] = {"verify_name_on_connect": False}
    if ca:
        tls["root_ca_certificate"] = ca
    c.insert_json5("transport/link/tls", json.dumps(tls))
    return zenoh.open(c)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("role", choices=["gcs", "agent", "sim", "stranger"])
    ap.add_argument("--config")
    ap.add_argument("--listen")
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--ca")
    ap.add_argument("--robot", default="fpr")
    ap.add_argument("--insecure", action="store_true")
    ap.add_argument("--n", type=int, default=3)
    ap.add_argument("--out", required=True)
    ap.add_argument("--duration", type=float, default=120.0)
    a = ap.parse_args(argv)
    stop = [False]
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))
    send = recv = report = None
    hearing = _Hearing()
    if a.role == "gcs":
        from gcs.bus import GcsLink
        from gcs.config import load_gcs_config

        cfg = load_gcs_config(a.config)
        bus = Bus(cfg.bus).open()
        opened = time.time()
        link = GcsLink(bus.session, cfg.bus.robot, wire=cfg.bus.wire, command_key=cfg.command_key)
        link.on_info = lambda msg, _now: hearing.arrived(str(msg.agent), f"zeta{msg.agent}", time.time())
        seq = [0]
        t_alive = [0.0]

        def send(now: float) -> None:
            seq[0] += 1
            link.publish_teleop(Teleop(theta_rad=[0.785] * a.n, stamp_s=now, seq=seq[0]))
            if now - t_alive[0] >= 1.0:
                t_alive[0] = now
                link.refresh_alive(timeout_s=0.2)

        def report() -> dict[str, Any]:
            c, h = hearing.take()
            return {"t": time.time(), "zeta": {k[4:]: v for k, v in c.items()}, "heard": h, "opened": opened,
                    "links": _links(bus.session)}
    elif a.role == "agent":
        from onboard.runtime.config import load_agent_config

        cfg = load_agent_config(a.config)
        bus = Bus(cfg.bus).open()
        opened = time.time()
        port = ZenohBusPort(bus, cfg.agent, a.n)
        cam = ZenohCamera.open(bus.session, cfg.bus.robot, cfg.agent)
        seq = [0]

        def send(now: float) -> None:
            seq[0] += 1
            port.publish_info(AgentInfo(agent=cfg.agent, theta_rad=0.785, v_fp_mps=(0.0, 0.0, 0.0), stamp_s=now,
                                        seq=seq[0]))

        def recv() -> None:
            t = time.time()
            for r in port.teleop_in.drain():
                if r.msg.seq >= FOREIGN_SEQ:
                    hearing.arrived("stranger", "foreign", t)
                else:
                    hearing.arrived("gcs", "teleop", t)
            for r in port.peers_in.drain():
                hearing.arrived(str(r.msg.agent), f"zeta{r.msg.agent}", t)
            while cam.read() is not None:
                hearing.counts["frames"] += 1

        def report() -> dict[str, Any]:
            c, h = hearing.take()
            h.pop("stranger", None)
            return {"t": time.time(), "teleop": c.pop("teleop", 0), "frames": c.pop("frames", 0),
                    "foreign": c.pop("foreign", 0), "zeta": {k[4:]: v for k, v in c.items()},
                    "peers": len(bus.peers()), "heard": h, "opened": opened, "links": _links(bus.session)}
    elif a.role == "stranger":
        from onboard.bus import keys
        from onboard.bus.codec import Codec

        session = _stranger_session(a.connect, a.ca)
        got = [0]
        import zenoh

        sub = session.declare_subscriber(f"{keys.ROOT}/**", lambda _s: got.__setitem__(0, got[0] + 1),
                                         allowed_origin=zenoh.Locality.REMOTE)   # not its own teleop
        codec = Codec(Teleop)
        seq = [0]

        def send(now: float) -> None:
            seq[0] += 1
            with contextlib.suppress(Exception):  # a put with nobody linked is not an error here
                session.put(keys.teleop(a.robot), codec.encode(Teleop(theta_rad=[0.3] * a.n, stamp_s=now,
                                                                      seq=FOREIGN_SEQ + seq[0])))

        def report() -> dict[str, Any]:
            return {"t": time.time(), "links": _links(session), "sent": seq[0], "got": got[0]}

        class _Stranger:
            def close(self) -> None:
                sub.undeclare()
                session.close()

        bus = _Stranger()
    else:
        bus = Bus(BusConfig(listen=[a.listen], gossip=False, insecure=a.insecure)).open()
        pubs = [CameraPublisher(bus.session, "fpr", i) for i in range(a.n)]
        img = np.zeros((480, 640), np.uint8)
        k = [0]

        def send(now: float) -> None:
            k[0] += 1
            if k[0] % int(RATE_HZ / FRAME_HZ) == 0:
                for p in pubs:
                    p.push(img, now)
    t0 = time.monotonic()
    nxt, rep, last_rep = t0, t0 + 1.0, t0
    with open(a.out, "w") as out:
        while not stop[0] and time.monotonic() - t0 < a.duration:
            now = time.monotonic()
            send(now)
            if recv is not None:
                recv()
            if now >= rep:
                rep += 1.0
                if report is not None:
                    line = report()
                    line["dt"] = now - last_rep   # this bin's length: a stalled loop makes one long, the next short
                    out.write(json.dumps(line) + "\n")
                    out.flush()
                last_rep = now
            nxt += 1.0 / RATE_HZ
            time.sleep(max(0.0, nxt - time.monotonic()))
    bus.close()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
