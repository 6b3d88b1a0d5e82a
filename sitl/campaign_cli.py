"""``fpr-sitl campaign FILE``: the command line of :mod:`sitl.campaign`."""

from __future__ import annotations

import argparse
import json
import math

import msgspec

__all__ = ["add_parser", "cmd_campaign"]


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    cp = sub.add_parser("campaign", help="run a campaign of randomized/gridded scenarios on Dask")
    cp.add_argument("file", help="campaign YAML (config/campaigns/*.yaml)")
    cp.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                    help="an existing Dask scheduler (default: an embedded LocalCluster)")
    cp.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (default: %(default)s)")
    cp.add_argument("--output", metavar="CSV", help="results table (default: campaign-<name>.csv)")
    cp.add_argument("--html", metavar="HTML", help="summary page (default: the CSV's name with .html)")
    cp.add_argument("--runs", type=int, help="override the file's runs (per grid point)")
    cp.add_argument("--resume", action="store_true", help="skip the runs already in the CSV")
    cp.add_argument("--rerun", type=int, metavar="RUN", help="fly run RUN again here and print its row")
    cp.add_argument("--no-progress", action="store_true", help="no progress bar")
    cp.add_argument("--json", action="store_true", help="print the summary as JSON")


def cmd_campaign(args: argparse.Namespace) -> int:
    from onboard.configfile import ConfigError
    from sitl.campaign import default_paths, load_campaign, make_client, rerun, run_campaign
    from sitl.campaign_report import summary

    spec = load_campaign(args.file)
    if args.runs is not None:
        if args.runs < 1:
            raise ConfigError(f"--runs {args.runs}: must be >= 1")
        spec = msgspec.structs.replace(spec, runs=args.runs)
    if args.rerun is not None:
        row = rerun(spec, args.rerun)
        print(json.dumps(row, default=str))
        return 0 if row["passed"] else 1
    if args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: must be >= 1")
    csv_path, html_path = default_paths(spec, args.output, args.html)
    client, cluster = make_client(args.scheduler, args.workers)
    try:
        res = run_campaign(spec, client, csv_path, html_path, resume=args.resume, progress=not args.no_progress,
                           campaign_file=args.file)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    metrics = list(spec.metrics) or ["roll_deg", "pitch_deg", "mean_theta_deg", "tilt_max_deg"]
    s = summary(res.rows, metrics)
    out = {"campaign": spec.name, "runs": s["runs"], "passed": s["passed"], "errors": s["errors"],
           "wall_s": res.wall_s, "sim_s": res.sim_s, "workers": res.n_workers,
           "scenario_s_per_wall_s": res.sim_s / res.wall_s if res.wall_s > 0 else math.nan,
           "csv": str(csv_path), "html": str(html_path)}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{spec.name}: {s['passed']}/{s['runs']} passed, {s['errors']} errors; {res.sim_s:.0f} scenario-s in "
              f"{res.wall_s:.1f} s on {res.n_workers} worker(s) ({out['scenario_s_per_wall_s']:.2f}x); "
              f"{csv_path}, {html_path}")
    return 0 if s["passed"] == s["runs"] else 1
