"""A stranger process: its own zenoh session on the machine's loopback bus.

What any process of the machine can do on the default (loopback) bus, where
no credential is needed to publish: record what the ground station sends, put
hand-made payloads, replay recorded ones. Used by ``test_command_auth.py``::

    python -m tests.security.stranger --connect tcp/127.0.0.1:PORT \\
        [--record KEYEXPR --seconds S] [--put KEY HEX]... [--repeat N] [--period S] [--gap S]

Prints ``connected`` once its session has a peer, then, with ``--record``,
``rec <key> <hex>`` per sample received, with ``--put``, ``sent <n>``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import zenoh


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="stranger")
    ap.add_argument("--connect", required=True)
    ap.add_argument("--record", default=None, help="key expression to record")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--put", nargs=2, action="append", default=[], metavar=("KEY", "HEX"))
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--period", type=float, default=0.02)
    ap.add_argument("--gap", type=float, default=0.0, help="pause between two puts [s]")
    args = ap.parse_args(argv)
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("connect/endpoints", json.dumps([args.connect]))
    c.insert_json5("scouting/multicast/enabled", "false")
    s = zenoh.open(c)
    end = time.monotonic() + 10.0
    while not list(s.info.peers_zid()) and time.monotonic() < end:
        time.sleep(0.02)
    if not list(s.info.peers_zid()):
        print("no peer", flush=True)
        return 1
    got: list[str] = []
    sub = None
    if args.record:
        sub = s.declare_subscriber(args.record, lambda smp: got.append(f"rec {smp.key_expr} {smp.payload.to_bytes().hex()}"))
    time.sleep(0.5)  # declarations reach the peers
    print("connected", flush=True)
    sent = 0
    for _ in range(args.repeat):
        for key, hexdata in args.put:
            s.put(key, bytes.fromhex(hexdata))
            sent += 1
            if args.gap:
                time.sleep(args.gap)
        time.sleep(args.period)
    if args.put:
        print(f"sent {sent}", flush=True)
    if sub is not None:
        time.sleep(args.seconds)
        for line in list(got):
            print(line, flush=True)
    time.sleep(0.2)  # let the last puts leave
    s.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
