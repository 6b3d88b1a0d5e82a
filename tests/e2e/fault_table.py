"""The real-process fault table of docs/failsafes.md ("Real processes"), measured.

Runs ``fpr-sitl demo --fault ...`` (one run at a time: real time) for every
fault below, ``--reps`` times, and prints a Markdown table of the end states
from each run's ``faults.json`` (ranges over the repetitions), plus the raw
rows as JSON::

    python -m tests.e2e.fault_table [--reps 3] [--only kill,stop12] [--out DIR] [--json FILE]

About 45 s per run. ``--netns`` faults need root (network namespaces); they
are left out, with the reason, where the machine cannot.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]

#: key: (what, fault specs, needs --netns)
FAULTS: dict[str, tuple[str, list[str], bool]] = {
    "kill": ("kill -9 of agent 1, for good", ["kill:agent1@10"], False),
    "stop12": ("SIGSTOP of agent 1 for 1.2 s", ["stop:agent1@10+1.2"], False),
    "stop3": ("SIGSTOP of agent 1 for 3 s", ["stop:agent1@10+3"], False),
    "restart": ("kill -9 of agent 1, started again 0.8 s later", ["restart:agent1@10+0.8"], False),
    "gcs": ("kill -9 of the ground station", ["kill:gcs@10"], False),
    "cut": ("bus link agent 0 ↔ agent 1 cut 4 s (network namespaces)", ["cut:agent0-agent1@10+4"], True),
    "mavlink": ("MAVLink link of agent 1 cut 1.5 s", ["cut:mavlink1@10+1.5"], False),
}


def _free_base() -> int:
    sys.path.insert(0, str(ROOT))
    from tests.e2e.helpers import port_base

    return port_base()


def run_one(specs: list[str], netns: bool, out: Path) -> dict[str, Any]:
    argv = [sys.executable, "-m", "sitl.cli", "demo", "--out", str(out), "--no-report"]
    argv += ["--netns"] if netns else ["--port-base", str(_free_base())]
    for s in specs:
        argv += ["--fault", s]
    t = time.monotonic()
    p = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)
    res_path = out / "faults.json"
    if not res_path.is_file():
        return {"error": (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1], "wall_s": time.monotonic() - t}
    r = json.loads(res_path.read_text())
    r["rc"], r["wall_s"] = p.returncode, time.monotonic() - t
    return r


def row(r: dict[str, Any]) -> dict[str, Any]:
    """The figures of one run."""
    if "error" in r:
        return {"error": r["error"]}
    agents = r.get("agents", {})
    reasons = sorted({a.get("land_reason") for a in agents.values() if a.get("land_reason")})
    hit = {f["target"] for f in r.get("faults", []) if f["kind"] in ("kill", "restart", "stop")}
    others = [a.get("landing_after_fault_s") for i, a in agents.items() if f"agent{i}" not in hit]
    out = {
        "outcome": "landed" if r.get("failsafe_landing") else "flown through",
        "reasons": reasons,
        "tilt_max_deg": r.get("tilt_max_deg"),
        "touchdown_mps": r.get("touchdown_speed_mps"),
        "landing_after_fault_s": max(others) if r.get("failsafe_landing") and others and None not in others else None,
        "disarmed_after_fault_s": r.get("all_disarmed_after_fault_s"),
        "split": bool(r.get("split_end")) or r.get("split_in_air_s", 0) >= 0.5,
        "all_disarmed": r.get("all_disarmed"),
        "checks_passed": r.get("passed"),
    }
    for during in (r.get("during") or {}).values():
        out["teleop_fresh_during"] = {i: f"{d['teleop_fresh']}/{d['samples']}" for i, d in during.items()}
        out["detection_hz_during"] = {i: round(d["detection_rate_hz_mean"], 1) for i, d in during.items()}
    for rs in r.get("restarts") or []:
        out["restart"] = rs
    gaps = [g["gap_s"] for g in r.get("setpoint_gaps", []) if g.get("at_s") and 9.5 <= g["at_s"] <= 14.0]
    if gaps:
        out["setpoint_gap_s"] = max(gaps)
    return out


def _rng(xs: list[Any], fmt: str = "{:.1f}") -> str:
    xs = [x for x in xs if isinstance(x, (int, float)) and math.isfinite(x)]
    if not xs:
        return "—"
    lo, hi = min(xs), max(xs)
    return fmt.format(lo) if fmt.format(lo) == fmt.format(hi) else f"{fmt.format(lo)}–{fmt.format(hi)}"


def table(results: dict[str, list[dict[str, Any]]]) -> str:
    lines = ["| fault | runs | outcome | every live agent landing after the fault [s] | tilt max [°] | touchdown [m/s] "
             "| all disarmed, after [s] | split | notes |", "|---|---|---|---|---|---|---|---|---|"]
    for key, rows in results.items():
        ok = [x for x in rows if "error" not in x]
        outcomes = sorted({x["outcome"] for x in ok})
        notes = []
        if key == "cut" and any(x.get("teleop_fresh_during") for x in ok):
            notes.append("teleop fresh during the cut " + "; ".join(
                ", ".join(f"a{i} {v}" for i, v in x["teleop_fresh_during"].items()) for x in ok))
        rs = [x["restart"] for x in ok if x.get("restart")]
        if rs:
            notes.append("ζ back " + _rng([x["zeta_outage_s"] for x in rs], "{:.2f}") + " s after the kill, setpoints "
                         + _rng([x["setpoint_outage_s"] for x in rs], "{:.2f}") + " s")
        if any(x.get("setpoint_gap_s") for x in ok) and key.startswith("stop"):
            notes.append("setpoint gap " + _rng([x.get("setpoint_gap_s") for x in ok], "{:.2f}") + " s")
        errs = [x["error"] for x in rows if "error" in x]
        if errs:
            notes.append(f"{len(errs)} run(s) failed: {errs[0]}")
        reasons = sorted({r for x in ok for r in x["reasons"] if r != "land command"})
        outcome = "/".join(outcomes) + (f" ({'; '.join(reasons)})" if reasons else "")
        lines.append(f"| {FAULTS[key][0]} | {len(rows)} | {outcome} | "
                     f"{_rng([x['landing_after_fault_s'] for x in ok], '{:.2f}')} | {_rng([x['tilt_max_deg'] for x in ok])} | "
                     f"{_rng([x['touchdown_mps'] for x in ok], '{:.2f}')} | "
                     f"{sum(bool(x['all_disarmed']) for x in ok)}/{len(ok)}, "
                     f"{_rng([x['disarmed_after_fault_s'] for x in ok])} | {sum(x['split'] for x in ok)}/{len(ok)} | "
                     f"{'; '.join(notes)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.e2e.fault_table", description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--only", help=f"comma-separated subset of {','.join(FAULTS)}")
    ap.add_argument("--out", type=Path, help="keep the runs here (default: a temporary folder)")
    ap.add_argument("--json", type=Path, help="write every run's figures here")
    ap.add_argument("--table", type=Path, metavar="DIR", help="print the table of the runs kept in DIR (--out), run nothing")
    a = ap.parse_args(argv)
    if a.table:
        done: dict[str, list[dict[str, Any]]] = {}
        for key in FAULTS:
            for f in sorted(a.table.glob(f"{key}-*/faults.json")):
                done.setdefault(key, []).append(row(json.loads(f.read_text())))
        print(table(done))
        return 0
    keys = a.only.split(",") if a.only else list(FAULTS)
    base = a.out or Path(tempfile.mkdtemp(prefix="fpr-faults-"))
    sys.path.insert(0, str(ROOT))
    from sitl.demo_netns import unavailable

    why = unavailable()
    results: dict[str, list[dict[str, Any]]] = {}
    for key in keys:
        what, specs, netns = FAULTS[key]
        if netns and why:
            print(f"{what}: skipped: {why}", flush=True)
            continue
        for k in range(a.reps):
            r = row(run_one(specs, netns, base / f"{key}-{k}"))
            results.setdefault(key, []).append(r)
            print(f"{what} #{k + 1}: {json.dumps(r, default=str)}", flush=True)
    print()
    print(table(results))
    if a.json:
        a.json.write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
