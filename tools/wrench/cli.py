"""``fpr-wrench``: available thrust/wrench sets, capacity margins, optimal legs.

Examples::

    fpr-wrench ats
    fpr-wrench margin --legs 45 --rpy 10 25 0 --format json --model paper-literal
    fpr-wrench sweep --rpy 0 0 0 --plot sweep.png
    fpr-wrench map --max 90 --step 5 --workers 2 --format csv --output map.csv --plot map.png
    fpr-wrench map --scheduler tcp://HOST:8786 --format csv --output map.csv   # a lab's Dask cluster
    fpr-wrench design --l 0.8 1.043 1.2 --n 3 4 --f-max 20 25 --max 30 --step 10 --format csv
    fpr-wrench sets --legs 25 45 65 --rpy 10 25 0 --plot sets.png
    fpr-wrench check          # against thesis Tables 5.1, 5.4 and Figs 5.10-5.11
    fpr-wrench check --case-angles rad   # Table 5.4 at θ = 0.28/0.785/1.30 rad

``check --case-angles rad`` evaluates Table 5.4 at the leg angles 0.28, 0.785
and 1.30 rad (16.04°, 44.98°, 74.48°) instead of 15°, 45°, 75°: the reading
under which the thesis' 15° and 75° columns are reproduced (within 3 %, see
docs/performance.md, "Wrench capability"). The default is the exact angles.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from onboard.configfile import ConfigError
from onboard.model import RobotParams, load_robot, make_q
from onboard.model.rotations import euler_zyx_to_quat, quat_to_euler_zyx
from onboard.wrench import (
    MODELS,
    PRESETS,
    OrientationMap,
    WrenchInputError,
    admissible_leg_range,
    capacity_margin,
    default_thrust_set,
    leg_sweep,
    orientation_map,
    wrench_problem,
    wrench_set,
)
from onboard.wrench.api import MARGIN_NAMES, checked_q
from tools.wrench.output import FORMATS, render

log = logging.getLogger("fpr-wrench")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="fpr-wrench", description=__doc__.splitlines()[0].replace("``", ""), formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.splitlines()[2:]),
    )
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--config", default="config/robot.yaml", help="robot YAML (default: %(default)s)")
    common.add_argument("--ats", type=int, choices=sorted(PRESETS), default=17, help="ATS preset, vertices (default 17)")
    common.add_argument("--model", choices=MODELS, default="default", help="wrench model (default: Jᵀ, g(q))")
    common.add_argument("--format", choices=FORMATS, default="table", help="output format (default: table)")
    common.add_argument("--output", type=Path, help="write the table/CSV/JSON here instead of stdout")
    common.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = ap.add_subparsers(dest="cmd", required=True)

    sub.add_parser("ats", parents=[common], help="the discretised thrust set (thesis Table 5.1)")

    def orientation(p: argparse.ArgumentParser) -> None:
        g = p.add_mutually_exclusive_group()
        g.add_argument("--rpy", type=float, nargs=3, metavar=("ROLL", "PITCH", "YAW"), help="platform ZYX Euler [deg]")
        g.add_argument("--quat", type=float, nargs=4, metavar=("W", "X", "Y", "Z"), help="platform quaternion")

    pm = sub.add_parser("margin", parents=[common], help="ζ, ζ_f, ζ_τ of one configuration")
    orientation(pm)
    pm.add_argument("--legs", type=float, nargs="+", default=[45.0], help="leg angles [deg]: one for all, or n")

    ps = sub.add_parser("sweep", parents=[common], help="margins over equal leg angles (paper Fig. 9)")
    orientation(ps)
    ps.add_argument("--step", type=float, default=1.0, help="leg-angle step [deg] (default 1)")
    ps.add_argument("--threshold", type=float, default=0.0, help="margin required for the admissible range")
    ps.add_argument("--which", choices=MARGIN_NAMES, default="zeta", help="margin for the range (default ζ)")
    ps.add_argument("--plot", type=Path, help="PNG of the margins against the leg angle")

    pp = sub.add_parser("map", parents=[common], help="optimal legs over roll/pitch (thesis Figs 5.13-5.14)")
    pp.add_argument("--min", type=float, default=0.0, help="lowest roll and pitch [deg] (default 0)")
    pp.add_argument("--max", type=float, default=90.0, help="highest roll and pitch [deg] (default 90)")
    pp.add_argument("--step", type=float, default=5.0, help="roll/pitch step [deg] (default 5)")
    pp.add_argument("--leg-step", type=float, default=1.0, help="leg-angle step [deg] (default 1)")
    pp.add_argument("--workers", type=int, default=2,
                    help="Dask LocalCluster worker processes (default 2; 1: in this process)")
    pp.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask scheduler instead")
    pp.add_argument("--plot", type=Path, help="PNG of the maps")
    pp.add_argument("--no-progress", action="store_true", help="no progress bar")

    pd = sub.add_parser("design", parents=[common],
                        help="geometry sweeps (l, r, n, f_max, gamma) over the orientation map, on Dask")
    pd.add_argument("--l", type=float, nargs="+", help="leg lengths [m] (default: the robot's)")
    pd.add_argument("--r", type=float, nargs="+", help="platform radii [m] (default: the robot's)")
    pd.add_argument("--n", type=int, nargs="+", help="leg counts (default: the robot's)")
    pd.add_argument("--f-max", type=float, nargs="+", help="thrust limits [N] (default: the robot's)")
    pd.add_argument("--gamma", type=float, nargs="+", help="tilt limits [deg] (default: the robot's)")
    pd.add_argument("--max", type=float, default=30.0, help="roll/pitch grid 0..max [deg] (default 30)")
    pd.add_argument("--step", type=float, default=10.0, help="roll/pitch step [deg] (default 10)")
    pd.add_argument("--leg-step", type=float, default=2.0, help="leg-angle step [deg] (default 2)")
    pd.add_argument("--threshold", type=float, default=0.0, help="zeta [N] a leg angle must exceed (default 0)")
    pd.add_argument("--workers", type=int, default=2,
                    help="Dask LocalCluster worker processes (default 2; 1: in this process)")
    pd.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask scheduler instead")
    pd.add_argument("--no-progress", action="store_true", help="no progress bar")

    pc = sub.add_parser("check", parents=[common], help="compare with thesis Table 5.1, Table 5.4, Figs 5.10-5.11")
    pc.add_argument(
        "--case-angles", choices=sorted(CASE_ANGLES), default="exact",
        help="leg angles of Table 5.4: exact 15/45/75 deg (default) or rad = 0.28/0.785/1.30 rad, "
        "the reading that reproduces the thesis' 15 and 75 deg columns",
    )

    pt = sub.add_parser("sets", parents=[common], help="available force/moment sets (paper Figs 7-8)")
    orientation(pt)
    pt.add_argument("--legs", type=float, nargs="+", default=[25.0, 45.0, 65.0], help="equal leg angles [deg], one set each")
    pt.add_argument("--static", action="store_true", help="static sets F_p^s, M_p^s (thesis Fig. 5.7) instead of projections")
    pt.add_argument("--plot", type=Path, required=True, help="PNG file")
    return ap


def _quat(args: argparse.Namespace) -> np.ndarray:
    if getattr(args, "quat", None):
        return np.asarray(args.quat, dtype=float)
    rpy = args.rpy if getattr(args, "rpy", None) else [0.0, 0.0, 0.0]
    return euler_zyx_to_quat(*(math.radians(a) for a in rpy))


def _orient_label(quat: np.ndarray) -> str:
    r, p, y = (round(float(a), 6) + 0.0 for a in np.degrees(quat_to_euler_zyx(quat)))  # + 0.0: no "-0.0"
    return f"roll {r:.1f}°, pitch {p:.1f}°, yaw {y:.1f}°"


def _legs(params: RobotParams, legs: list[float]) -> np.ndarray:
    n = params.n
    if len(legs) not in (1, n):
        raise WrenchInputError(f"--legs needs 1 or n = {n} values, got {len(legs)}")
    return np.radians(legs * n if len(legs) == 1 else legs)


def cmd_ats(params: RobotParams, args: argparse.Namespace) -> list[dict[str, Any]]:
    rows = []
    for nv in sorted(PRESETS):
        t = default_thrust_set(params, nv)
        rows.append({
            "vertices": t.n_vertices, "n_c": t.n_c, "n_s": t.n_s, "halfspaces": t.n_halfspaces,
            "triangles": t.n_triangles, "coverage_pct": round(100 * t.coverage, 2),
            "f_max_n": t.f_max, "gamma_max_deg": round(math.degrees(t.gamma), 3),
        })
    return rows


def cmd_margin(params: RobotParams, args: argparse.Namespace) -> list[dict[str, Any]]:
    quat = _quat(args)
    th = _legs(params, args.legs)
    m = capacity_margin(params, make_q(np.zeros(3), quat, th), args.ats, args.model)
    row: dict[str, Any] = {"legs_deg": " ".join(f"{x:.2f}" for x in np.degrees(th)), "orientation": _orient_label(quat)}
    row.update(m.as_dict())
    return [row]


def cmd_sweep(params: RobotParams, args: argparse.Namespace) -> list[dict[str, Any]]:
    quat = _quat(args)
    sw = leg_sweep(params, quat, args.step, args.ats, args.model)
    rng = admissible_leg_range(params, quat, args.threshold, args.which, sweep=sw)
    log.info(
        "%s: admissible %s in [%s, %s] deg (%s > %g); optimum %s deg (%.3f)", _orient_label(quat), args.which,
        rng.low_deg, rng.high_deg, args.which, args.threshold, rng.optimum_deg, rng.optimum_margin,
    )
    for k in MARGIN_NAMES:
        th, v = sw.optimum(k)
        log.info("optimum of %s: %.0f deg, %.3f", k, th, v)
    if args.plot:
        from tools.wrench.plots import plot_sweep

        plot_sweep(args.plot, [sw], [_orient_label(quat)], f"{params.name}, {args.model} model, ATS {args.ats}")
    return [
        {"theta_deg": float(t), "zeta_n": float(a), "zeta_f_n": float(b), "zeta_tau_nm": float(c), "feasible": bool(f)}
        for t, a, b, c, f in zip(sw.theta_deg, sw.zeta, sw.zeta_f, sw.zeta_tau, sw.feasible)
    ]


def _map_cell(params: RobotParams, job: tuple[float, float, float, int, str]) -> OrientationMap:
    roll, pitch, leg_step, ats, model = job
    return orientation_map(params, [roll], [pitch], leg_step, ats, model)


def _progress(disable: bool):  # type: ignore[no-untyped-def]
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    cols = (TextColumn("jobs"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn())
    return Progress(*cols, disable=disable, transient=False)


def cmd_map(params: RobotParams, args: argparse.Namespace) -> list[dict[str, Any]]:
    if not (math.isfinite(args.step) and args.step > 0 and args.max >= args.min):
        raise WrenchInputError(f"--step {args.step} / --min {args.min} / --max {args.max}: need step > 0, max >= min")
    if args.workers < 1:
        raise WrenchInputError(f"--workers {args.workers}: must be >= 1")
    grid = [float(a) for a in np.arange(args.min, args.max + 1e-9, args.step)]
    jobs = [(r, p, args.leg_step, args.ats, args.model) for r in grid for p in grid]
    default_thrust_set(params, args.ats)  # validate limits before starting workers
    leg_sweep(params, [1.0, 0.0, 0.0, 0.0], args.leg_step, args.ats, args.model)  # validate the leg step
    from tools.wrench.jobs import run_jobs

    with _progress(args.no_progress) as prog:
        task = prog.add_task("map", total=len(jobs))
        cells: list[OrientationMap] = run_jobs(_map_cell, jobs, params, args.workers, args.scheduler,
                                               lambda: prog.advance(task), name="map")
    nr = len(grid)

    def grid_of(get) -> np.ndarray:  # type: ignore[no-untyped-def]
        return np.array([float(get(c)[0, 0]) for c in cells]).reshape(nr, nr)

    om = OrientationMap(
        roll_deg=np.asarray(grid), pitch_deg=np.asarray(grid),
        opt_theta_deg={k: grid_of(lambda c, k=k: c.opt_theta_deg[k]) for k in MARGIN_NAMES},
        opt_margin={k: grid_of(lambda c, k=k: c.opt_margin[k]) for k in MARGIN_NAMES},
        admissible_low_deg=grid_of(lambda c: c.admissible_low_deg),
        admissible_high_deg=grid_of(lambda c: c.admissible_high_deg),
    )
    if args.plot:
        from tools.wrench.plots import plot_map

        plot_map(args.plot, om, f"{params.name}: optimal equal leg angles, {args.model} model, ATS {args.ats}")
    out = []
    for i, r in enumerate(om.roll_deg):
        for j, p in enumerate(om.pitch_deg):
            row: dict[str, Any] = {"roll_deg": float(r), "pitch_deg": float(p)}
            for k in MARGIN_NAMES:
                row[f"opt_theta_{k}_deg"] = float(om.opt_theta_deg[k][i, j])
                row[f"max_{k}"] = float(om.opt_margin[k][i, j])
            row["admissible_low_deg"] = float(om.admissible_low_deg[i, j])
            row["admissible_high_deg"] = float(om.admissible_high_deg[i, j])
            out.append(row)
    return out


def cmd_design(params: RobotParams, args: argparse.Namespace) -> list[dict[str, Any]]:
    """Geometry sweep (tools/wrench/design.py), one Dask job per design."""
    from onboard.model import load_robot_config
    from tools.wrench.design import DesignGrid, design_params, designs, evaluate_design
    from tools.wrench.jobs import run_jobs

    if args.workers < 1:
        raise WrenchInputError(f"--workers {args.workers}: must be >= 1")
    if not (math.isfinite(args.step) and args.step > 0 and args.max >= 0):
        raise WrenchInputError(f"--step {args.step} / --max {args.max}: need step > 0, max >= 0")
    base = load_robot_config(args.config)
    q = base.quadrotors
    ds = designs(args.l or [base.legs.length], args.r or [base.platform.radius], args.n or [base.n_legs],
                 args.f_max or [q.thrust_max], args.gamma or [q.tilt_max_deg])
    for d in ds:  # refuse a bad design here, with one line, not on a worker
        try:
            p = design_params(base, d)
        except (ValueError, ConfigError) as exc:
            raise WrenchInputError(f"design {d}: {exc}") from None
        default_thrust_set(p, args.ats)
        if p.n < 3:
            raise WrenchInputError(f"design {d}: n = {p.n} legs: needs n >= 3")
    grid = DesignGrid(tuple(float(a) for a in np.arange(0.0, args.max + 1e-9, args.step)),
                      args.leg_step, args.threshold, args.ats, args.model)
    leg_sweep(params, [1.0, 0.0, 0.0, 0.0], args.leg_step, args.ats, args.model)  # validate the leg step
    with _progress(args.no_progress) as prog:
        task = prog.add_task("designs", total=len(ds))
        return run_jobs(evaluate_design, [(d, grid) for d in ds], base, args.workers, args.scheduler,
                        lambda: prog.advance(task), name="design")


def cmd_sets(params: RobotParams, args: argparse.Namespace) -> list[dict[str, Any]]:
    from onboard.wrench.sets import (
        force_projection,
        moment_projection,
        nearest_boundary,
        static_force_set,
        static_moment_set,
    )
    from tools.wrench.plots import plot_sets

    quat = _quat(args)
    ats = default_thrust_set(params, args.ats)
    labels, forces, moments, points, rows, nbs = [], [], [], [], [], []
    for deg in args.legs:
        q = checked_q(params, make_q(np.zeros(3), quat, _legs(params, [deg])))
        pb = wrench_problem(params, q, args.model)
        ws = wrench_set(pb, ats)
        if args.static:
            F, M = static_force_set(ws), static_moment_set(ws)
        else:
            F = force_projection(pb, ats, ws) if ws.hrep is not None else None
            M = moment_projection(pb, ats, ws) if ws.hrep is not None else None
        if F is None or M is None:
            log.warning("legs %.1f deg: gravity cannot be held, no set to draw", deg)
            rows.append({"legs_deg": deg, "force_vertices": 0, "moment_vertices": 0})
            continue
        labels.append(f"θ = {deg:g}°")
        forces.append(F)
        moments.append(M)
        points.append((pb.p[0:3], pb.p[3:6]))
        nbs.append((nearest_boundary(ws, "force"), nearest_boundary(ws, "moment")))
        rows.append({"legs_deg": deg, "force_vertices": int(F.shape[0]), "moment_vertices": int(M.shape[0])})
    if not forces:
        raise WrenchInputError("no configuration can hold gravity: nothing to plot")
    kind = "static sets F_p^s, M_p^s" if args.static else "available sets (limb equilibrium)"
    plot_sets(args.plot, labels, forces, moments, f"{params.name}: {kind}, {_orient_label(quat)}",
              points if args.static else None, nbs if args.static else None)
    return rows


# Thesis values (chapter 5) for `check`: Table 5.4 and the optima of Figs 5.10-5.11.
THESIS_TABLE_5_4 = {
    ("flat", 15): (4.10, 2.42), ("flat", 45): (8.22, 6.90), ("flat", 75): (5.01, 4.99),
    ("inclined", 15): (3.02, 1.78), ("inclined", 45): (7.07, 6.03), ("inclined", 75): (2.96, 3.04),
}
THESIS_OPTIMA = {"flat": (32.0, 8.66, 48.0, 6.92), "inclined": (32.0, 8.23, 41.0, 6.13)}
#: Leg angles [rad] at which Table 5.4 is evaluated: the nominal 15/45/75 deg, or
#: two-decimal radians (45 deg as 0.785, like eq. 5.25) that reproduce the thesis.
CASE_ANGLES: dict[str, dict[int, float]] = {
    "exact": {d: math.radians(d) for d in (15, 45, 75)},
    "rad": {15: 0.28, 45: 0.785, 75: 1.30},
}


def cmd_check(params: RobotParams, args: argparse.Namespace) -> list[dict[str, Any]]:
    quats = {"flat": np.array([1.0, 0.0, 0.0, 0.0]), "inclined": euler_zyx_to_quat(math.radians(10), math.radians(25), 0.0)}
    rows: list[dict[str, Any]] = []
    for nv, cov in ((17, 90.3), (38, 96.4)):
        t = default_thrust_set(params, nv)
        rows.append({"item": f"Table 5.1 ATS {nv} coverage [%]", "thesis": cov, "ours": round(100 * t.coverage, 2)})
    angles = CASE_ANGLES[getattr(args, "case_angles", "exact")]
    for (case, deg), (f_ref, m_ref) in THESIS_TABLE_5_4.items():
        th = angles[deg]
        m = capacity_margin(params, make_q(np.zeros(3), quats[case], [th] * params.n), args.ats, args.model)
        at = f"{deg} deg" if math.isclose(th, math.radians(deg)) else f"{deg} deg (θ = {th:g} rad)"
        rows.append({"item": f"Table 5.4 {case} {at} F_p^s [N]", "thesis": f_ref, "ours": round(m.zeta_f, 3)})
        rows.append({"item": f"Table 5.4 {case} {at} M_p^s [N m]", "thesis": m_ref, "ours": round(m.zeta_tau, 3)})
    for case, (tf, vf, tm, vm) in THESIS_OPTIMA.items():
        sw = leg_sweep(params, quats[case], 1.0, args.ats, args.model)
        (of, mf), (om, mm) = sw.optimum("zeta_f"), sw.optimum("zeta_tau")
        rows.append({"item": f"Fig. 5.1x {case} force optimum [deg]", "thesis": tf, "ours": of})
        rows.append({"item": f"Fig. 5.1x {case} force margin [N]", "thesis": vf, "ours": round(mf, 3)})
        rows.append({"item": f"Fig. 5.1x {case} moment optimum [deg]", "thesis": tm, "ours": om})
        rows.append({"item": f"Fig. 5.1x {case} moment margin [N m]", "thesis": vm, "ours": round(mm, 3)})
    for r in rows:
        r["diff_pct"] = round(100.0 * (r["ours"] - r["thesis"]) / r["thesis"], 1)
    return rows


COMMANDS = {"ats": cmd_ats, "margin": cmd_margin, "sweep": cmd_sweep, "map": cmd_map, "design": cmd_design,
            "sets": cmd_sets, "check": cmd_check}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        params = load_robot(args.config)
        rows = COMMANDS[args.cmd](params, args)
        text = render(rows, args.format, title=f"{params.name}: {args.cmd}")
    except (ConfigError, WrenchInputError, OSError) as exc:
        print(f"fpr-wrench: {exc}", file=sys.stderr)
        return 2
    if args.output:
        try:
            args.output.write_text(text)
        except OSError as exc:
            print(f"fpr-wrench: cannot write {args.output}: {exc}", file=sys.stderr)
            return 2
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
