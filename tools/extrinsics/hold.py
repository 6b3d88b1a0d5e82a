"""Hold error of the shipped agents with nominal vs calibrated Table D.1 (lockstep, vision).

``python -m tools.extrinsics.hold [--seed 0]``: the true camera mounting and
marker pose are Table D.1 perturbed (``--rot-deg``, ``--pos-m``); a simulated
bench calibration (:mod:`.synthetic`, :func:`.handeye.calibrate`) estimates
them; then ``config/scenarios/vision-hover-C.yaml`` (rendered cameras →
ArUco → EKF → C-controller → built-in autopilots → MuJoCo) is flown three
times, the agents configured with the nominal, the calibrated and the true
transforms, the simulated cameras always rendering with the true ones.
Prints the hold RMSE (after the scenario's ``after_s``) of each run.

A measurement script, not a test: the lockstep fleet
(:func:`sitl.scenarios.fly.lockstep_agents`) builds the cameras and the
agents' estimation from one ``EstimationConfig()``, so this script swaps,
for the duration of a run, that constructor (what the agents use) and
:func:`sitl.camera.attach_cameras` (what the simulator renders with). A
simulator option giving the truth separately would make it a test.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from collections.abc import Iterator

import msgspec
import numpy as np
from scipy.spatial.transform import Rotation

from onboard.configpaths import resolve
from onboard.estimation.config import (
    CameraConfig,
    EstimationConfig,
    FixedTransform,
    MarkerConfig,
)
from onboard.model import FPRModel
from onboard.model.params import load_robot

from .cli import table_d1
from .handeye import attitude_at, calibrate
from .synthetic import bench_sequence, joint_position, perturb


def _fixed(T: np.ndarray) -> FixedTransform:
    tr, ang = table_d1(T)
    return FixedTransform(tuple(tr), tuple(ang))


def _mean_transform(Ts: list[np.ndarray]) -> np.ndarray:
    R = Rotation.from_matrix(np.array([T[:3, :3] for T in Ts])).mean().as_matrix()
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = R, np.mean([T[:3, 3] for T in Ts], axis=0)
    return out


@contextlib.contextmanager
def _truth_and_agents(truth: EstimationConfig, agents: EstimationConfig) -> Iterator[None]:
    import sitl.camera as cam_mod
    import sitl.scenarios.fly as fly_mod

    orig_attach, orig_ec = cam_mod.attach_cameras, fly_mod.EstimationConfig

    def attach(sim, cameras, marker, cfg, sinks=None, occluded=None):
        return orig_attach(sim, [truth.camera] * len(cameras), truth.marker, cfg, sinks, occluded)

    cam_mod.attach_cameras = attach
    fly_mod.EstimationConfig = lambda: agents  # type: ignore[assignment]
    try:
        yield
    finally:
        cam_mod.attach_cameras, fly_mod.EstimationConfig = orig_attach, orig_ec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.extrinsics.hold", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rot-deg", type=float, default=3.0)
    ap.add_argument("--pos-m", type=float, default=0.01)
    ap.add_argument("--scenario", default="config/scenarios/vision-hover-C.yaml")
    args = ap.parse_args(argv)
    from sitl.config import load_sitl_config
    from sitl.scenarios.runner import fly_scenario, load_scenario

    params = load_robot(resolve("config/robot.yaml"))
    cam0, mk0 = CameraConfig(), MarkerConfig()
    rng = np.random.default_rng(300 + args.seed)
    X = perturb(cam0.body_T_camera.matrix(), rng, args.rot_deg, args.pos_m)  # Table D.1: one mounting for all
    Y = perturb(mk0.platform_T_marker.matrix(), rng, args.rot_deg, args.pos_m)
    samples = {}
    for a in range(params.n):
        s = bench_sequence(params, a, X, Y, cam0, mk0, duration_s=15.0, seed=40 + a)
        samples[a] = (attitude_at(s.t_att, s.q_att, s.t_cam), s.T_cm)
    cal = calibrate(samples, lambda a, th: joint_position(params, a, th), np.radians(45.0), n_boot=20)
    Xc = _mean_transform(list(cal.body_T_cam.values()))
    truth = EstimationConfig(msgspec.structs.replace(cam0, body_T_camera=_fixed(X)),
                             msgspec.structs.replace(mk0, platform_T_marker=_fixed(Y)))
    configs = {
        "nominal Table D.1": EstimationConfig(cam0, mk0),
        "calibrated": EstimationConfig(msgspec.structs.replace(cam0, body_T_camera=_fixed(Xc)),
                                       msgspec.structs.replace(mk0, platform_T_marker=_fixed(cal.platform_T_marker))),
        "true transforms": truth,
    }
    sc = load_scenario(resolve(args.scenario))
    cfg = load_sitl_config(resolve("config/sitl.yaml"))
    model = FPRModel(params)
    for name, ec in configs.items():
        t0 = time.perf_counter()
        with _truth_and_agents(truth, ec):
            res, *_ = fly_scenario(sc, model, cfg)
        r = res.rmse(sc.criteria.after_s) if res.times_s else {}
        why = getattr(res, "operator_failure", None)
        print(f"{name}: hold RMSE roll {r.get('roll_deg', float('nan')):.2f} deg, pitch "
              f"{r.get('pitch_deg', float('nan')):.2f} deg, mean theta {r.get('mean_theta_deg', float('nan')):.2f} deg"
              f"{f' ({why})' if why else ''} [{time.perf_counter() - t0:.0f} s]", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
