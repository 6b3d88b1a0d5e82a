"""One node of the bus-mesh test (tests/e2e/test_faults_bus.py): the project's own bus code, no flight.

    python -m tests.e2e.bus_node gcs   --config gcs.yaml  --n 3 --out gcs.jsonl
    python -m tests.e2e.bus_node agent --config uav1.yaml --n 3 --out a0.jsonl
    python -m tests.e2e.bus_node sim   --listen tcp/10.77.0.1:7449 --n 3 --out sim.jsonl [--insecure]

- ``gcs``: the ground station's link (:class:`gcs.bus.GcsLink`: signed teleop at
  50 Hz, liveliness subscriber, a liveliness query every second as the station's
  presence refresh), on the bus section of a ``gcs.yaml`` the demo writes;
- ``agent``: the agent's bus port (:class:`onboard.bus.port.ZenohBusPort`: polled
  inboxes, ζ at 50 Hz, liveliness token) and its camera (:class:`onboard.bus.camera.ZenohCamera`),
  on the bus section of a ``uavN.yaml`` the demo writes;
- ``sim``: each agent's camera frames (:class:`onboard.bus.camera.CameraPublisher`,
  640x480 mono8 at 20 Hz), listening only (the others dial it).

Every second a JSON line: ``{"t": wall s, "teleop": k, "frames": k, "zeta": {"j": k}}``
(what this node received in that second). SIGTERM ends it.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from collections import Counter

import numpy as np

from onboard.bus.camera import CameraPublisher, ZenohCamera
from onboard.bus.config import BusConfig
from onboard.bus.port import ZenohBusPort
from onboard.bus.session import Bus
from onboard.messages import AgentInfo, Teleop

RATE_HZ = 50.0
FRAME_HZ = 20.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("role", choices=["gcs", "agent", "sim"])
    ap.add_argument("--config")
    ap.add_argument("--listen")
    ap.add_argument("--insecure", action="store_true")
    ap.add_argument("--n", type=int, default=3)
    ap.add_argument("--out", required=True)
    ap.add_argument("--duration", type=float, default=120.0)
    a = ap.parse_args(argv)
    stop = [False]
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))
    send = recv = None
    if a.role == "gcs":
        from gcs.bus import GcsLink
        from gcs.config import load_gcs_config

        cfg = load_gcs_config(a.config)
        bus = Bus(cfg.bus).open()
        link = GcsLink(bus.session, cfg.bus.robot, wire=cfg.bus.wire, command_key=cfg.command_key)
        seq = [0]
        t_alive = [0.0]

        def send(now: float) -> None:
            seq[0] += 1
            link.publish_teleop(Teleop(theta_rad=[0.785] * a.n, stamp_s=now, seq=seq[0]))
            if now - t_alive[0] >= 1.0:
                t_alive[0] = now
                link.refresh_alive(timeout_s=0.2)
    elif a.role == "agent":
        from onboard.runtime.config import load_agent_config

        cfg = load_agent_config(a.config)
        bus = Bus(cfg.bus).open()
        port = ZenohBusPort(bus, cfg.agent, a.n)
        cam = ZenohCamera.open(bus.session, cfg.bus.robot, cfg.agent)
        seq = [0]
        counts: Counter[str] = Counter()

        def send(now: float) -> None:
            seq[0] += 1
            port.publish_info(AgentInfo(agent=cfg.agent, theta_rad=0.785, v_fp_mps=(0.0, 0.0, 0.0), stamp_s=now,
                                        seq=seq[0]))

        def recv() -> None:
            counts["teleop"] += len(port.teleop_in.drain())
            for r in port.peers_in.drain():
                counts[f"zeta{r.msg.agent}"] += 1
            while cam.read() is not None:
                counts["frames"] += 1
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
    nxt, rep = t0, t0 + 1.0
    with open(a.out, "w") as out:
        while not stop[0] and time.monotonic() - t0 < a.duration:
            now = time.monotonic()
            send(now)
            if recv is not None:
                recv()
            if now >= rep:
                rep += 1.0
                if a.role == "agent":
                    c = dict(counts)
                    counts.clear()
                    out.write(json.dumps({"t": time.time(), "teleop": c.pop("teleop", 0), "frames": c.pop("frames", 0),
                                          "zeta": {k[4:]: v for k, v in c.items()}, "peers": len(bus.peers())}) + "\n")
                    out.flush()
            nxt += 1.0 / RATE_HZ
            time.sleep(max(0.0, nxt - time.monotonic()))
    bus.close()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
