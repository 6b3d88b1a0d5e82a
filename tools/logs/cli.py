"""``fpr-log``: analyse a flight recording (MCAP), optionally with PX4 ULogs.

    fpr-log flight.mcap --out report/                  # tables, PNGs, report.html
    fpr-log flight.mcap --ulog 0=quad0.ulg --from 5 --to 60
    fpr-log flight.mcap --assess config/demo/script.yaml --assessment checks.json
    fpr-log flight.mcap --script config/demo/script.yaml --config out/demo-X/config --out r/

Tables are per phase (the script's, from ``--script`` or ``--assess``; else the
detected flight / ground segments) and count in-flight samples only unless
``--whole``. The header names the configuration found in the recording's
metadata, in ``--config DIR`` or in ``config/`` beside the recording.

With ``--assess`` the flight is checked against the phases of the scripted
operator that flew it (:mod:`.assess`); the exit status is then 1 when a
check fails (2 for bad input, as always).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gcs.teleop.phases import load_phases
from onboard.configfile import ConfigError

from .assess import assess
from .flight import extract_flight
from .metrics import compute_metrics
from .recording import LogReadError, read_recording
from .report import header_lines, make_figures, missing_channels, write_report
from .runinfo import gather_run_info
from .segments import detect_segments, script_segments
from .ulog_merge import AgentIdentity, MergeError, merge_ulog


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fpr-log", description="Flight log analysis: thesis-style tables "
                                 "(RMSE, estimation error, detections, saturation, loop timing), PNG "
                                 "plots and a self-contained HTML report from an MCAP recording.")
    ap.add_argument("recording", type=Path, help="MCAP recording of the bus (a truncated one is fine)")
    ap.add_argument("--ulog", action="append", default=[], metavar="AGENT=PATH",
                    help="merge a PX4 .ulg as agent AGENT (0-based), clocks aligned by thrust")
    ap.add_argument("--from", dest="t_from", type=float, help="analyse from this time [s since start]")
    ap.add_argument("--to", dest="t_to", type=float, help="analyse up to this time [s]")
    ap.add_argument("--saturation", type=float, default=0.98, help="u_f threshold of a saturation event")
    ap.add_argument("--script", type=Path, metavar="SCRIPT",
                    help="GCS script the flight was flown with: its phases head the tables (default: --assess, "
                         "else the detected flight / ground segments)")
    ap.add_argument("--whole", action="store_true",
                    help="count the whole recording, ground time included (default: in flight only)")
    ap.add_argument("--config", dest="config_dir", type=Path, metavar="DIR",
                    help="the run's configs (uavN.yaml, gcs.yaml) when the recording does not carry them "
                         "(default: config/ beside the recording)")
    ap.add_argument("--out", type=Path, help="directory for the PNGs and report.html")
    ap.add_argument("--progress", choices=["auto", "on", "off"], default="auto",
                    help="progress bar while reading (auto: when stderr is a terminal)")
    ap.add_argument("--assess", type=Path, metavar="SCRIPT",
                    help="check the flight against this scripted-operator file (GCS script format; needs the "
                         "simulator's ground truth): PASS/FAIL lines, exit 1 if a check fails")
    ap.add_argument("--assessment", type=Path, metavar="FILE.json",
                    help="with --assess: also write the checks and metrics as JSON (and FILE.txt beside it)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def fail(msg: str) -> int:
        print(f"fpr-log: {msg}", file=sys.stderr)
        return 2

    if args.assessment is not None and args.assess is None:
        return fail("--assessment needs --assess SCRIPT")
    phases = None
    if args.assess is not None:
        try:
            phases = load_phases(args.assess)
        except ConfigError as exc:
            return fail(str(exc))
    script_ph, script_path = phases, args.assess
    if args.script is not None:
        try:
            script_ph, script_path = load_phases(args.script), args.script
        except ConfigError as exc:
            return fail(str(exc))
    if args.config_dir is not None and not args.config_dir.is_dir():
        return fail(f"--config {args.config_dir}: not a directory")
    ulogs: list[tuple[int, Path]] = []
    for spec in args.ulog:
        agent, sep, path = spec.partition("=")
        if not sep or not agent.strip().isdigit():
            return fail(f"--ulog {spec!r}: expected AGENT=PATH with AGENT a 0-based agent index")
        ulogs.append((int(agent), Path(path)))
    show = args.progress == "on" or (args.progress == "auto" and sys.stderr.isatty())
    try:
        if show:
            from rich.progress import (
                BarColumn,
                DownloadColumn,
                Progress,
                TimeRemainingColumn,
            )
            with Progress("reading", BarColumn(), DownloadColumn(), TimeRemainingColumn(),
                          transient=True) as prog:
                task = prog.add_task("read", total=None)
                rec = read_recording(args.recording, lambda done, total: prog.update(task, completed=done, total=total))
        else:
            rec = read_recording(args.recording)
    except LogReadError as exc:
        return fail(str(exc))
    fl = extract_flight(rec)
    run = gather_run_info(args.recording, rec.t0, args.config_dir)
    flights = detect_segments(fl)
    if script_ph is not None:
        segs, seg_src = script_segments(rec, fl, script_ph), f"phases of the GCS script {script_path}"
    else:
        segs, seg_src = flights, "detected flight / ground segments (no --script)"
    seg_src += "; in flight: " + ("platform above its ground height (truth)" if fl.truth_t.size
                                  else "every agent armed in offboard")
    tracks, merge_errors = [], []
    for agent, path in ulogs:
        cfg = run.agents.get(agent)
        ident = AgentIdentity(cfg.sysid, None, cfg.source) if cfg is not None else None
        try:
            tracks.append(merge_ulog(fl, agent, path, ident, run.utc_t0))
        except MergeError as exc:
            merge_errors.append(f"ULog not merged: {exc}")
    met = compute_metrics(fl, args.t_from, args.t_to, args.saturation, segs, not args.whole, run)
    print(f"{rec.path}: {rec.messages} messages, {len(rec.topics)} topics, robot {fl.robot or '?'}, "
          f"agents {', '.join(str(i) for i in fl.agents) or 'none'}")
    for k, v in header_lines(rec, fl, run)[:1] + header_lines(rec, fl, run)[3:]:
        print(f"{k}: {v}")
    print(f"phases: {seg_src}")
    if rec.damage:
        print(f"WARNING: recording damaged, {rec.damage}; analysed up to there")
    for tr in tracks:
        print(f"ULog {tr.path} -> agent {tr.agent}: {tr.quality()}")
    for e in merge_errors:
        print(f"WARNING: {e}")
    for t in met.tables:
        print()
        print(t.text())
    for n in met.notes + run.notes:
        print(f"note: {n}")
    for n in missing_channels(fl):
        print(f"not recorded: {n}")
    if args.out:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
            figs = make_figures(fl, tracks, segs, run, args.saturation, flights)
            for name, png in figs.items():
                (args.out / f"{name}.png").write_bytes(png)
            rp = write_report(args.out / "report.html", rec, fl, met, figs, tracks, merge_errors, run, segs, seg_src)
        except OSError as exc:
            return fail(f"{args.out}: cannot write the report: {exc.strerror or exc}")
        print(f"report written to {rp} ({len(figs)} figures)")
    if phases is None:
        return 0
    a = assess(rec, phases)
    print()
    print(f"Assessment against {args.assess} (robot {a.robot or '?'}, n = {a.n}):")
    for line in a.lines():
        print(line)
    if args.assessment is not None:
        try:
            args.assessment.parent.mkdir(parents=True, exist_ok=True)
            args.assessment.write_text(json.dumps(a.to_json(), indent=1))
            args.assessment.with_suffix(".txt").write_text("\n".join(a.lines()) + "\n")
        except OSError as exc:
            return fail(f"{args.assessment}: cannot write the assessment: {exc.strerror or exc}")
    print("assessment: PASSED" if a.passed else f"assessment: FAILED: {a.failure()}")
    return 0 if a.passed else 1


if __name__ == "__main__":
    sys.exit(main())
