"""Stand-in for fpr-agent in the deployment tests: declares the zenoh liveliness
token the real agent declares, unless its config has ``theta0_deg: 13.0`` (the
tests' way of shipping a config that makes the agent die at start). With
``--standby`` it takes the real agent's lock (onboard.runtime.standby, named
after its endpoint as the real one's is after its link) and waits for it."""

import argparse
import json
import signal
import sys
import time

import yaml
import zenoh

ap = argparse.ArgumentParser()
ap.add_argument("--listen", required=True)
ap.add_argument("--key", required=True)
ap.add_argument("--config", required=True)
ap.add_argument("--standby", action="store_true")
a = ap.parse_args()
cfg = yaml.safe_load(open(a.config)) or {}
if cfg.get("theta0_deg") == 13.0:
    print("refusing this config", flush=True)
    sys.exit(3)
signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
if a.standby:  # one lock per link, whatever the release (the real one: default_lock_path(link.url))
    from onboard.runtime.standby import AgentLock, default_lock_path

    lock = AgentLock(default_lock_path(a.listen))
    print("standby, waiting", flush=True)
    lock.acquire(wait=True)
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("listen/endpoints", json.dumps([a.listen]))
conf.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(conf)
token = session.liveliness().declare_token(a.key)
print(f"alive on {a.listen} as {a.key} with {cfg}", flush=True)
while True:
    time.sleep(1)
