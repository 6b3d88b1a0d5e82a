"""``fpr-calibrate-thrust``: battery-dependent max thrust from a hover log (thesis App. C).

Examples::

    fpr-calibrate-thrust flight.ulg --mass 1.007 --plot cal.png
    fpr-calibrate-thrust hover.npz --config config/agents/agent1.yaml --dry-run
    fpr-calibrate-thrust logs/fpr_20261214-101500_001.mcap --agent 0   # our recording
    fpr-calibrate-thrust fly --sitl --calibrate          # the calibration flight (fly_cli.py)
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from onboard.configpaths import resolve

from .calibrate import CalibrationOptions, CalibrationRefused
from .fly_cli import fly_main
from .hover import HoverCriteria
from .hoverlog import LogError
from .log_formats import read_log
from .run import Outputs, run_calibration

log = logging.getLogger("fpr-calibrate-thrust")

#: the agents' default robot config (AgentConfig.robot_config), mass of quadrotor I for .mcap logs
#: (a config name: found as onboard.configpaths says)
DEFAULT_ROBOT = "config/robot.yaml"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="fpr-calibrate-thrust",
        description="Estimate f_max = a_f V + b_f (thesis eq. C.2) from a hover flight log "
                    "(PX4 .ulg, our ground-station .mcap recording, or .csv/.npz) with the observers of eqs. (C.4)/(C.6), "
                    "and write battery: {a_f, b_f} into an agent config.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Our own logs: CSV with columns t,u_f,acc_z,qw,qx,qy,qz,vx,vy,vz,voltage[,z] "
               "(s, 0..1, m/s^2 body-z specific force, body-in-world quaternion w first, world "
               "z-up velocity m/s, V, altitude m) and an optional '# mass: KG' line, or NPZ "
               "with the same arrays (quat (N,4) and v_world (N,3) allowed). MCAP recordings of "
               "the ground station: agent I's telemetry channel (--agent I; the mass defaults "
               "to quadrotor I of --robot). Set telemetry_hz: 50 in the agent config for "
               "calibration flights.")
    ap.add_argument("log", help="hover log: PX4 .ulg, our .mcap recording, or .csv / .npz (see docs); or 'fly' to fly the "
                    "calibration hover (see 'fpr-calibrate-thrust fly --help')")
    ap.add_argument("--mass", type=float, help="vehicle mass in kg (required unless the log has it; "
                    "for .mcap default: quadrotor I's mass in --robot)")
    ap.add_argument("--robot", type=Path, default=None,
                    help="robot YAML giving the mass of quadrotor I for .mcap logs "
                         "(default config/robot.yaml if it exists)")
    ap.add_argument("--method", choices=["auto", "velocity", "acceleration"], default="auto",
                    help="observer for the fit: velocity = eq. (C.6), acceleration = eq. (C.4); "
                         "auto picks C.6 when the log has velocity (default)")
    ap.add_argument("--gain", type=float, default=1.0, help="observer gain K_I [1/s] (default 1)")
    ap.add_argument("--min-hover", type=float, default=5.0, help="hover seconds needed (default 5)")
    ap.add_argument("--min-voltage-span", type=float, default=0.2,
                    help="voltage variation needed during hover, V (default 0.2)")
    ap.add_argument("--voltage-field", default="voltage_filtered_v",
                    help="ULog battery_status field (default voltage_filtered_v)")
    ap.add_argument("--allow-insignificant", action="store_true",
                    help="accept a slope whose confidence interval contains 0")
    ap.add_argument("--plot", type=Path, help="write the estimate/regression/residual figure (PNG)")
    ap.add_argument("--config", type=Path, help="agent config YAML to update (battery: {a_f, b_f})")
    ap.add_argument("--gains", type=Path, help="controller gains YAML to update (setpoints.battery[AGENT], "
                    "e.g. config/gains.yaml); needs --agent")
    ap.add_argument("--agent", type=int, help="0-based agent index: the telemetry channel of a .mcap "
                    "log (may be omitted if it holds one agent), and the entry for --gains")
    ap.add_argument("--dry-run", action="store_true", help="print the config change, do not write")
    ap.add_argument("-v", "--verbose", action="store_true")
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["fly"]:  # the calibration flight itself (fly_cli.py)
        return fly_main(argv[1:])
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(name)s: %(message)s")
    opts = CalibrationOptions(K_I=args.gain, method=args.method, min_hover_s=args.min_hover,
                              min_voltage_span=args.min_voltage_span,
                              require_significant=not args.allow_insignificant,
                              hover=HoverCriteria())
    try:
        outputs = Outputs(plot=args.plot, config=args.config, gains=args.gains, agent=args.agent,
                          dry_run=args.dry_run)
    except ValueError as exc:
        print(f"fpr-calibrate-thrust: {exc}", file=sys.stderr)
        return 2
    try:
        if not (args.gain > 0):
            raise CalibrationRefused(f"--gain = {args.gain!r}: must be > 0")
        robot = args.robot if args.robot is not None else (
            DEFAULT_ROBOT if args.mass is None and resolve(DEFAULT_ROBOT).is_file() else None)
        hl = read_log(args.log, mcap_options={"agent": args.agent, "robot_config": robot, "mass": args.mass},
                      **({"voltage_field": args.voltage_field}
                         if str(args.log).lower().endswith(".ulg") else {}))
    except (LogError, CalibrationRefused) as exc:
        print(f"fpr-calibrate-thrust: {exc}", file=sys.stderr)
        return 2
    return run_calibration(hl, args.mass, opts, outputs, Path(args.log).name)


if __name__ == "__main__":
    sys.exit(main())
