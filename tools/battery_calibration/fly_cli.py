"""``fpr-calibrate-thrust fly``: the calibration flight itself (thesis App. C).

One quadrotor hovers on a PD position hold without integral term, through
MAVLink in OFFBOARD with SET_ATTITUDE_TARGET thrust, long enough for the
battery to sag; the log (NPZ/CSV, the format ``fpr-calibrate-thrust LOG``
reads) is written and, with ``--calibrate``, calibrated at once.

Examples::

    fpr-calibrate-thrust fly --sitl --out sitl-hover.npz --calibrate
    fpr-calibrate-thrust fly --url serial:///dev/ttyAMA0:921600 --mass 1.007 \\
        --out uav1-hover.npz --confirm-flight --calibrate --config config/agents/uav1.yaml --dry-run
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .calibrate import CalibrationOptions
from .controller import PDGains
from .flight import FlightProfile
from .hoverlog import write_csv, write_npz
from .mavlink_vehicle import FlightAborted, SafetyLimits
from .run import Outputs, run_calibration

__all__ = ["build_fly_parser", "fly_main"]

PROG = "fpr-calibrate-thrust fly"


def build_fly_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Fly the thrust-calibration hover (thesis App. C): one quadrotor, PD altitude/position "
                    "hold with no integral term, over MAVLink (OFFBOARD, SET_ATTITUDE_TARGET thrust). "
                    "--sitl flies the simulator's single-quadrotor plant in lockstep; otherwise --url names a "
                    "real PX4 and --confirm-flight is required.",
        epilog="On the robot: detach the quadrotor from the platform, clear 2 m around it, keep a safety pilot "
               "with the RC mode switch. The flight aborts (PX4 AUTO.LAND) when the link is lost, the telemetry "
               "goes stale, the vehicle leaves OFFBOARD (pilot takes over: nothing further is commanded) or the "
               "box around the start point. PX4's MC_BAT_SCALE_EN must be 0.")
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--sitl", action="store_true", help="fly in the simulator (single-quadrotor plant)")
    where.add_argument("--url", help="MAVLink URL of the real PX4, e.g. serial:///dev/ttyAMA0:921600 or udp://:14540")
    ap.add_argument("--sysid", type=int, default=1, help="the vehicle's MAV_SYS_ID (robot; default 1)")
    ap.add_argument("--mass", type=float, help="quadrotor mass in kg (robot: required; SITL: the plant's)")
    ap.add_argument("--confirm-flight", action="store_true",
                    help="robot only: I have read the checklist; arm and fly this vehicle")
    ap.add_argument("--robot", type=Path, default=Path("config/robot.yaml"), help="robot model (SITL plant)")
    ap.add_argument("--sitl-config", type=Path, default=Path("config/sitl.yaml"), help="simulator truths")
    ap.add_argument("--index", type=int, default=0, help="SITL: which quadrotor of the robot (default 0)")
    ap.add_argument("--sitl-truth", type=float, nargs=2, metavar=("A_F", "B_F"),
                    help="SITL: override the battery's true a_f [N/V], b_f [N]")
    ap.add_argument("--sitl-capacity-mah", type=float,
                    help="SITL: override the battery capacity (smaller sags faster)")
    ap.add_argument("--hover", type=float, default=120.0, help="hover seconds (default 120, as Fig. C.1)")
    ap.add_argument("--altitude", type=float, default=1.5, help="hover height above the start, m (default 1.5)")
    ap.add_argument("--land", type=float, default=6.0, help="descent duration, s (default 6)")
    ap.add_argument("--rate", type=float, default=100.0, help="control/log rate, Hz (default 100)")
    ap.add_argument("--f-max-nominal", type=float,
                    help="fixed f_max normalising u_f (eq. C.1), N; default: --prior at take-off voltage")
    ap.add_argument("--prior", type=float, nargs=2, default=(8.02, -61.66), metavar=("A_F", "B_F"),
                    help="previous calibration used for the nominal f_max (default Table C.1 quadrotor 1)")
    ap.add_argument("--kp-z", type=float, default=PDGains.kp_z, help="altitude P gain, 1/s^2")
    ap.add_argument("--kd-z", type=float, default=PDGains.kd_z, help="altitude D gain, 1/s")
    ap.add_argument("--connect-timeout", type=float, default=10.0, help="seconds to wait for the autopilot")
    ap.add_argument("--out", type=Path, help="write the flight log here (.npz or .csv)")
    ap.add_argument("--calibrate", action="store_true",
                    help="run the calibration on the flight log (the options below as for a log file)")
    ap.add_argument("--config", type=Path, help="with --calibrate: agent config to update")
    ap.add_argument("--gains", type=Path, help="with --calibrate: gains YAML to update (needs --agent)")
    ap.add_argument("--agent", type=int, help="with --gains: 0-based agent index")
    ap.add_argument("--plot", type=Path, help="with --calibrate: figure (PNG)")
    ap.add_argument("--dry-run", action="store_true", help="with --calibrate: show config changes only")
    return ap


def _err(msg: str) -> int:
    print(f"{PROG}: {msg}", file=sys.stderr)
    return 2


def fly_main(argv: list[str]) -> int:
    args = build_fly_parser().parse_args(argv)
    for name in ("hover", "altitude", "land", "rate", "connect_timeout"):
        v = getattr(args, name)
        if not (v > 0):
            return _err(f"--{name.replace('_', '-')} = {v!r}: must be > 0")
    if args.altitude > 3.0:
        return _err(f"--altitude = {args.altitude:g} m: at most 3 m for a calibration hover")
    if args.out is not None and args.out.suffix.lower() not in (".npz", ".csv"):
        return _err(f"--out {args.out}: must end in .npz or .csv")
    profile = FlightProfile(hover_s=args.hover, altitude=args.altitude, land_s=args.land)
    gains = PDGains(kp_z=args.kp_z, kd_z=args.kd_z)
    limits = SafetyLimits(connect_timeout_s=args.connect_timeout)
    try:  # before the flight: a bad --gains/--agent must not cost a battery
        outputs = Outputs(plot=args.plot, config=args.config, gains=args.gains, agent=args.agent,
                          dry_run=args.dry_run)
    except ValueError as exc:
        return _err(str(exc))
    truth = None
    try:
        if args.sitl:
            hl, truth = _fly_sitl(args, profile, gains, limits)
        else:
            if not args.confirm_flight:
                return _err(f"this arms and flies the vehicle at {args.url} for about {profile.duration:.0f} s "
                            f"({args.altitude:g} m hover): add --confirm-flight (see --help for the checklist)")
            if args.mass is None or not args.mass > 0:
                return _err("--mass KG is required on the robot (the quadrotor's mass with battery)")
            hl = _fly_robot(args, profile, gains, limits)
    except FlightAborted as exc:
        return _err(f"flight aborted: {exc}")
    except OSError as exc:
        return _err(f"{exc}")
    except ValueError as exc:  # bad configs (ConfigError) and bad arguments to the plant
        return _err(str(exc))
    print(f"flight done: {hl.duration:.1f} s logged, {len(hl)} samples, battery "
          f"{hl.voltage.max():.3f} -> {hl.voltage.min():.3f} V")
    if args.out is not None:
        (write_npz if args.out.suffix.lower() == ".npz" else write_csv)(hl, args.out)
        print(f"log written to {args.out}")
    if not args.calibrate:
        return 0
    rc = run_calibration(hl, hl.mass, CalibrationOptions(), outputs,
                         args.out.name if args.out is not None else "calibration flight", prog=PROG)
    if truth is not None:
        print(f"simulator truth: a_f = {truth[0]:.4f} N/V, b_f = {truth[1]:.4f} N")
    return rc


def _fly_sitl(args, profile, gains, limits):
    import msgspec

    from onboard.model import load_robot
    from sitl.config import load_sitl_config

    from .sitl_flight import fly_sitl, free_port_pair

    params = load_robot(args.robot)
    cfg = load_sitl_config(args.sitl_config)
    bat = cfg.battery
    if args.sitl_truth is not None:
        a, b = args.sitl_truth
        af, bf = list(bat.a_f), list(bat.b_f)
        if not 0 <= args.index < len(af):
            raise ValueError(f"--index {args.index}: the simulator config has {len(af)} batteries")
        af[args.index], bf[args.index] = a, b
        bat = msgspec.structs.replace(bat, a_f=af, b_f=bf)
    if args.sitl_capacity_mah is not None:
        bat = msgspec.structs.replace(bat, capacity_mah=args.sitl_capacity_mah)
    try:
        cfg = msgspec.structs.replace(cfg, battery=bat)  # re-validated by __post_init__
    except Exception as exc:  # noqa: BLE001 - msgspec raises its own validation errors
        raise ValueError(f"simulator battery override: {exc}") from None
    # lockstep and self-contained: ephemeral ports, so a running PX4 SITL or fpr-sitl is not disturbed
    r = fly_sitl(params, cfg, index=args.index, port_base=free_port_pair(), profile=profile,
                 f_max_nominal=args.f_max_nominal, prior=tuple(args.prior), rate_hz=args.rate, gains=gains,
                 limits=limits, log=print)
    if args.mass is not None:
        r.log.mass = args.mass
    print(f"SITL: {r.sim_s:.1f} s simulated, {r.setpoints} SET_ATTITUDE_TARGET received by the autopilot")
    return r.log, (r.true_a_f, r.true_b_f)


def _fly_robot(args, profile, gains, limits):
    from onboard.link.mavlink_link import LinkConfig, MavLink

    from .mavlink_vehicle import MavlinkVehicle, WallClock, fly_over_mavlink

    link = MavLink(LinkConfig(url=args.url, sysid=args.sysid))
    try:
        v = MavlinkVehicle(link, WallClock(), limits)
        hl = fly_over_mavlink(v, args.mass, profile, f_max_nominal=args.f_max_nominal, prior=tuple(args.prior),
                              rate_hz=args.rate, gains=gains, log=print)
        hl.source = f"<flight {args.url} sysid {args.sysid}>"
        return hl
    finally:
        link.close()
