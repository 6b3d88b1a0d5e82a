"""``fpr-model``: print the robot model at a configuration.

Example::

    fpr-model --config config/robot.yaml --roll 5 --pitch -3 --theta 45
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys

import numpy as np

from onboard.configfile import ConfigError
from onboard.control.allocation import hover_thrusts
from onboard.model import FPRModel, StateError, load_robot, make_nu, make_q
from onboard.model.rotations import euler_zyx_to_quat

log = logging.getLogger("fpr-model")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fpr-model", description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="config/robot.yaml", help="robot YAML file (default: %(default)s)")
    ap.add_argument("--roll", type=float, default=0.0, help="platform roll [deg]")
    ap.add_argument("--pitch", type=float, default=0.0, help="platform pitch [deg]")
    ap.add_argument("--yaw", type=float, default=0.0, help="platform yaw [deg]")
    ap.add_argument("--theta", type=float, nargs="+", default=[45.0], help="leg angles [deg]: one for all, or n")
    ap.add_argument("--json", action="store_true", help="print JSON instead of text")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        params = load_robot(args.config)
        n = params.n
        if len(args.theta) not in (1, n):
            raise StateError(f"--theta needs 1 or n = {n} values, got {len(args.theta)}")
        theta = np.radians(args.theta * n if len(args.theta) == 1 else args.theta)
        quat = euler_zyx_to_quat(*(math.radians(a) for a in (args.roll, args.pitch, args.yaw)))
        q = make_q(np.zeros(3), quat, theta)
        model = FPRModel(params)
        terms = model.evaluate(q, make_nu(np.zeros(3), np.zeros(3), np.zeros(n)))
        f_hover = hover_thrusts(model, q)  # the minimum-norm f with Jᵀ f = g(q) (2.28, 2.86)
    except (ConfigError, StateError) as exc:
        print(f"fpr-model: {exc}", file=sys.stderr)
        return 2
    out = {
        "robot": params.name,
        "n": n,
        "q": q.tolist(),
        "multirotor_positions_m": model.igm(q).tolist(),
        "total_mass_kg": params.m_tot,
        "gravity_wrench": terms.g.tolist(),
        "hover_thrust_vectors_N": f_hover.tolist(),
        "hover_thrust_magnitudes_N": np.linalg.norm(f_hover, axis=1).tolist(),
        "inertia_matrix_eigenvalues": np.linalg.eigvalsh(terms.M).tolist(),
        "jacobian_condition_number": float(np.linalg.cond(terms.J)),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        np.set_printoptions(precision=4, suppress=True)
        print(f"robot {params.name}: n = {n}, total mass {params.m_tot:.3f} kg")
        print(f"q = {q}")
        print("multirotor positions [m]:\n" + str(np.array(out["multirotor_positions_m"])))
        print(f"gravity wrench g(q) = {terms.g}")
        print("hover thrust vectors [N]:\n" + str(f_hover))
        print(f"hover thrust magnitudes [N] = {np.array(out['hover_thrust_magnitudes_N'])}")
        print(f"cond(J) = {out['jacobian_condition_number']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
