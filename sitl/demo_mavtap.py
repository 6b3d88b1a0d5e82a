"""The MAVLink "cable" of each quadrotor in a fault run: passes every datagram, notes the autopilot's state.

``fpr-sitl demo --fault ...`` (and ``--netns``) puts this process between
each autopilot and its agent. On the robot that link is a UART from the Pi
to the flight controller; here it is two UDP sockets per quadrotor, one
facing the autopilot (bound where the autopilot sends, in the simulator's
network namespace with ``--netns``) and one facing the agent (bound where the
agent expects its autopilot, in the agent's namespace). Datagrams pass
unchanged both ways (≈ 50 µs); nothing is generated, so neither side can tell.

What it adds, for the fault runs' end state:

- the **autopilot's own word**, independent of the agent (which may be dead):
  its HEARTBEAT (armed, mode) and EXTENDED_SYS_STATE (landed state), each change
  written as a JSON line ``{"t": wall s, "mono": monotonic s, "i": quadrotor,
  "armed": .., "main_mode": .., "sub_mode": .., "landed": ..}``;
- the agent's **setpoint stream** as the autopilot receives it
  (SET_ATTITUDE_TARGET): every gap longer than ``GAP_S``, as ``{"i": ..,
  "event": "setpoint_gap", "from_mono": .., "to_mono": .., "gap_s": ..}``;
- a **link cut** on command: ``cut I`` / ``join I`` on stdin drops (or passes
  again) quadrotor I's datagrams both ways.

    python -m sitl.demo_mavtap --spec SPEC.json --log TAP.jsonl

SPEC: ``[{"i": 0, "ap_ns": NS|null, "ap_bind": [host, port], "ap_addr": [host, port],
"agent_ns": NS|null, "agent_bind": [host, port], "agent_addr": [host, port]}, ...]``.
"""

from __future__ import annotations

import argparse
import json
import os
import selectors
import socket
import struct
import sys
import time
from typing import IO, Any

__all__ = ["GAP_S", "frames", "main"]

#: a pause in the setpoint stream longer than this is logged [s] (the stream runs at 50 Hz)
GAP_S = 0.1
_HEARTBEAT, _EXT_SYS_STATE, _SET_ATTITUDE_TARGET = 0, 245, 82
_stop = [False]


def frames(data: bytes):
    """``(sysid, compid, msgid, payload)`` of each MAVLink 1/2 frame in a datagram."""
    k, n = 0, len(data)
    while k + 8 <= n:
        stx = data[k]
        if stx == 0xFD:
            ln, incompat = data[k + 1], data[k + 2]
            end = k + 12 + ln + (13 if incompat & 1 else 0)
            sysid, compid = data[k + 5], data[k + 6]
            msgid = data[k + 7] | data[k + 8] << 8 | data[k + 9] << 16
            payload = data[k + 10:k + 10 + ln]
        elif stx == 0xFE:
            ln = data[k + 1]
            end = k + 8 + ln
            sysid, compid, msgid = data[k + 3], data[k + 4], data[k + 5]
            payload = data[k + 6:k + 6 + ln]
        else:
            return
        if end > n:
            return
        yield sysid, compid, msgid, payload
        k = end


class _Link:
    def __init__(self, spec: dict[str, Any], sel: selectors.BaseSelector) -> None:
        self.i = int(spec["i"])
        self.ap_addr = tuple(spec["ap_addr"])
        self.agent_addr = tuple(spec["agent_addr"])
        self.ap = _socket(spec.get("ap_ns"), tuple(spec["ap_bind"]))
        self.agent = _socket(spec.get("agent_ns"), tuple(spec["agent_bind"]))
        sel.register(self.ap, selectors.EVENT_READ, (self, "ap"))
        sel.register(self.agent, selectors.EVENT_READ, (self, "agent"))
        self.cut = False
        self.state: dict[str, Any] = {}
        self.last_sp: float | None = None
        self.passed = {"ap": 0, "agent": 0}
        self.dropped = 0


def _socket(ns: str | None, bind: tuple) -> socket.socket:
    if ns:
        from sitl.demo_netns import enter

        enter(ns)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(bind)
    s.setblocking(False)
    return s


def _note(out: IO[str], rec: dict[str, Any]) -> None:
    rec = {"t": round(time.time(), 4), "mono": round(time.monotonic(), 4), **rec}
    out.write(json.dumps(rec) + "\n")
    out.flush()


def _from_autopilot(link: _Link, data: bytes, out: IO[str]) -> None:
    st = dict(link.state)
    for _sys, comp, msgid, p in frames(data):
        if comp != 1:
            continue
        if msgid == _HEARTBEAT:
            p = p.ljust(9, b"\0")
            custom, base = struct.unpack_from("<I", p)[0], p[6]
            st.update(armed=bool(base & 128), main_mode=(custom >> 16) & 0xFF, sub_mode=(custom >> 24) & 0xFF)
        elif msgid == _EXT_SYS_STATE:
            st["landed"] = p.ljust(2, b"\0")[1]
    if st != link.state:
        link.state = st
        _note(out, {"i": link.i, **st})


def _from_agent(link: _Link, data: bytes, out: IO[str]) -> None:
    if any(m == _SET_ATTITUDE_TARGET for _s, _c, m, _p in frames(data)):
        now = time.monotonic()
        if link.last_sp is not None and now - link.last_sp > GAP_S:
            _note(out, {"i": link.i, "event": "setpoint_gap", "from_mono": round(link.last_sp, 4),
                        "to_mono": round(now, 4), "gap_s": round(now - link.last_sp, 4)})
        elif link.last_sp is None:
            _note(out, {"i": link.i, "event": "setpoint_first"})
        link.last_sp = now


def _command(line: str, links: dict[int, _Link], out: IO[str]) -> None:
    parts = line.split()
    if len(parts) == 2 and parts[0] in ("cut", "join") and parts[1].isdigit() and int(parts[1]) in links:
        link = links[int(parts[1])]
        link.cut = parts[0] == "cut"
        _note(out, {"i": link.i, "event": parts[0]})


def run(spec: list[dict[str, Any]], log_path: str, duration_s: float) -> int:
    sel = selectors.DefaultSelector()
    links = {int(s["i"]): _Link(s, sel) for s in spec}
    try:
        sel.register(sys.stdin, selectors.EVENT_READ, None)
    except (ValueError, PermissionError, OSError):  # stdin not selectable (a file): no commands
        pass
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))  # as the agents' loops (root only)
    except (OSError, AttributeError):
        pass
    end = time.monotonic() + duration_s
    with open(log_path, "a") as out:
        _note(out, {"event": "start", "links": sorted(links)})
        while time.monotonic() < end and not _stop[0]:
            for key, _ in sel.select(timeout=0.5):
                if key.data is None:
                    line = sys.stdin.readline()
                    if not line:
                        sel.unregister(sys.stdin)
                        continue
                    _command(line, links, out)
                    continue
                link, side = key.data
                while True:
                    try:
                        data = key.fileobj.recv(65535)  # type: ignore[union-attr]
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    if side == "ap":
                        _from_autopilot(link, data, out)
                    else:
                        _from_agent(link, data, out)
                    if link.cut:
                        link.dropped += 1
                        continue
                    try:
                        if side == "ap":
                            link.agent.sendto(data, link.agent_addr)
                        else:
                            link.ap.sendto(data, link.ap_addr)
                        link.passed[side] += 1
                    except OSError:
                        link.dropped += 1
        for link in links.values():
            _note(out, {"i": link.i, "event": "stats", "from_autopilot": link.passed["ap"],
                        "from_agent": link.passed["agent"], "dropped": link.dropped})
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl.demo_mavtap", description=__doc__.splitlines()[0])
    ap.add_argument("--spec", required=True, help="JSON file: one entry per quadrotor")
    ap.add_argument("--log", required=True, help="JSON lines out (appended)")
    ap.add_argument("--duration", type=float, default=3600.0)
    args = ap.parse_args(argv)
    import signal

    signal.signal(signal.SIGTERM, lambda *_: _stop.__setitem__(0, True))
    signal.signal(signal.SIGINT, lambda *_: _stop.__setitem__(0, True))
    with open(args.spec) as f:
        spec = json.load(f)
    try:
        return run(spec, args.log, args.duration)
    except OSError as exc:
        print(f"demo-mavtap: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
