"""Figures for docs/performance.md: extrinsics recovery on simulated bench runs, and what it buys.

``python -m tools.extrinsics.evaluate [--seeds 5]`` prints, per seed (true
transforms = Table D.1 perturbed by 3 deg / 1 cm, a different mounting per
camera), the recovery errors of ``ᵇT_C`` (per agent) and ``ᵖT_M`` and whether
the truth lies inside the 95 % intervals; then the error of the agent's own
measurement ``ᵖT_bᵢ`` (4.2, :class:`onboard.estimation.aruco.MarkerDetector`
on rendered frames of a hovering robot) with the nominal Table D.1 config vs
the calibrated one: position [mm], attitude [deg], leg angle θ [deg] — the
bias a hold controller would keep.
"""

from __future__ import annotations

import argparse
import time

import msgspec
import numpy as np

from onboard.configpaths import resolve
from onboard.estimation.aruco import MarkerDetector
from onboard.estimation.camera import Frame
from onboard.estimation.config import CameraConfig, FixedTransform, MarkerConfig
from onboard.estimation.render import Effects, render_marker
from onboard.estimation.synthetic import hover_truth
from onboard.estimation.transforms import rot_angle
from onboard.model.geometry import leg_angles_local
from onboard.model.params import load_robot

from .cli import table_d1
from .handeye import ExcitationError, attitude_at, calibrate
from .synthetic import bench_sequence, joint_position, perturb


def _err(T, T_ref):
    return float(np.degrees(rot_angle(T[:3, :3], T_ref[:3, :3]))), float(np.linalg.norm(T[:3, 3] - T_ref[:3, 3])) * 1e3


def _inside(ci, T_hat, T_true) -> bool:
    from scipy.spatial.transform import Rotation

    dr = np.degrees(Rotation.from_matrix(T_hat[:3, :3].T @ T_true[:3, :3]).as_rotvec())
    dp = (T_true[:3, 3] - T_hat[:3, 3]) * 1e3
    return bool(np.all((dr >= ci.rot_lo_deg) & (dr <= ci.rot_hi_deg)) and np.all((dp >= ci.pos_lo_mm) & (dp <= ci.pos_hi_mm)))


def _fixed(T) -> FixedTransform:
    tr, ang = table_d1(T)
    return FixedTransform(tuple(tr), tuple(ang))


def measurement_errors(params, X_true, Y_true, cams: list[CameraConfig], marker: MarkerConfig, seed: int = 0,
                       duration_s: float = 10.0):
    """RMS errors of the detector's ``ᵖT_bᵢ`` (position mm, rotation deg, θ deg) over all agents."""
    ht = hover_truth(params, X_true[0], duration_s=duration_s, rate_hz=20.0, seed=seed)
    rng = np.random.default_rng(seed)
    truth_cam = CameraConfig()
    ep, er, eth = [], [], []
    for i in range(params.n):
        det = MarkerDetector(cams[i], marker)
        prev = None
        Xi = np.linalg.inv(X_true[i])
        for k in range(len(ht.t)):
            T_pb = ht.T_pb[k, i]
            img = render_marker(truth_cam, marker, Xi @ np.linalg.inv(T_pb) @ Y_true, rng, Effects(noise_std=2.0))
            d = det.detect(Frame(img, float(ht.t[k]), k), prev)
            if d is None:
                continue
            prev = d.T_platform_body
            e_rot, e_pos = _err(d.T_platform_body, T_pb)
            P = ht.T_pb[k, :, :3, 3].copy()
            th_true = leg_angles_local(params, P)[i]
            P[i] = d.T_platform_body[:3, 3]
            eth.append(np.degrees(leg_angles_local(params, P)[i] - th_true))
            ep.append(e_pos)
            er.append(e_rot)
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))
    return rms(ep), rms(er), rms(eth), len(ep)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.extrinsics.evaluate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--duration-s", type=float, default=15.0, help="bench motion per multirotor (default 15 s)")
    ap.add_argument("--bootstrap", type=int, default=100)
    args = ap.parse_args(argv)
    params = load_robot(resolve("config/robot.yaml"))
    cam0, mk0 = CameraConfig(), MarkerConfig()
    X0, Y0 = cam0.body_T_camera.matrix(), mk0.platform_T_marker.matrix()
    worst = {"X_rot": 0.0, "X_pos": 0.0, "Y_rot": 0.0, "Y_pos": 0.0}
    inside = total = refused = 0
    for seed in range(args.seeds):
        t0 = time.perf_counter()
        rng = np.random.default_rng(100 + seed)
        X = {a: perturb(X0, rng, 3.0, 0.01) for a in range(params.n)}
        Y = perturb(Y0, rng, 3.0, 0.01)
        samples = {}
        for a in range(params.n):
            s = bench_sequence(params, a, X[a], Y, cam0, mk0, duration_s=args.duration_s, seed=10 * seed + a)
            samples[a] = (attitude_at(s.t_att, s.q_att, s.t_cam), s.T_cm)
        try:
            cal = calibrate(samples, lambda a, th: joint_position(params, a, th), np.radians(45.0),
                            n_boot=args.bootstrap, seed=seed)
        except ExcitationError as exc:
            refused += 1
            print(f"seed {seed}: refused: {exc}", flush=True)
            continue
        line = [f"seed {seed}:"]
        for a in range(params.n):
            r, p = _err(cal.body_T_cam[a], X[a])
            worst["X_rot"], worst["X_pos"] = max(worst["X_rot"], r), max(worst["X_pos"], p)
            ok = _inside(cal.body_T_cam_ci[a], cal.body_T_cam[a], X[a])
            inside, total = inside + ok, total + 1
            line.append(f"bT_C{a} {r:.3f} deg {p:.2f} mm (CI +-{cal.body_T_cam_ci[a].rot_half_deg:.3f} deg "
                        f"+-{cal.body_T_cam_ci[a].pos_half_mm:.2f} mm{'' if ok else ', truth outside'})")
        r, p = _err(cal.platform_T_marker, Y)
        worst["Y_rot"], worst["Y_pos"] = max(worst["Y_rot"], r), max(worst["Y_pos"], p)
        ok = _inside(cal.platform_T_marker_ci, cal.platform_T_marker, Y)
        inside, total = inside + ok, total + 1
        line.append(f"pT_M {r:.3f} deg {p:.2f} mm (CI +-{cal.platform_T_marker_ci.rot_half_deg:.3f} deg "
                    f"+-{cal.platform_T_marker_ci.pos_half_mm:.2f} mm{'' if ok else ', truth outside'})")
        line.append(f"[{time.perf_counter() - t0:.1f} s]")
        print("  ".join(line), flush=True)
        if seed == 0:
            nominal = [cam0] * params.n
            calibd = [msgspec.structs.replace(cam0, body_T_camera=_fixed(cal.body_T_cam[a])) for a in range(params.n)]
            mk_cal = msgspec.structs.replace(mk0, platform_T_marker=_fixed(cal.platform_T_marker))
            true_c = [msgspec.structs.replace(cam0, body_T_camera=_fixed(X[a])) for a in range(params.n)]
            mk_true = msgspec.structs.replace(mk0, platform_T_marker=_fixed(Y))
            for name, cams, mk in (("nominal Table D.1", nominal, mk0), ("calibrated", calibd, mk_cal),
                                   ("the true transforms", true_c, mk_true)):
                ep, er, eth, n = measurement_errors(params, X, Y, cams, mk)
                print(f"  measurement p_T_b with {name}: position RMS {ep:.1f} mm, attitude RMS {er:.2f} deg, "
                      f"leg angle RMS {eth:.2f} deg ({n} detections)", flush=True)
    print(f"worst over {args.seeds} seeds: bT_C {worst['X_rot']:.3f} deg {worst['X_pos']:.2f} mm, "
          f"pT_M {worst['Y_rot']:.3f} deg {worst['Y_pos']:.2f} mm; truth inside the 95% CI in {inside}/{total}; "
          f"{refused} seed(s) refused for too little motion")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
