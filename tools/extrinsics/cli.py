"""``fpr-calibrate-extrinsics``: Table D.1 (camera↔body, marker↔platform) without motion capture.

Examples::

    fpr-calibrate-extrinsics record --config /etc/fpr/uav1.yaml --duration-s 40 --out logs/   # on each Pi
    fpr-calibrate-extrinsics bench.mcap --config config/agents/uav1.yaml --config config/agents/uav2.yaml \\
        --config config/agents/uav3.yaml --dry-run
    fpr-calibrate-extrinsics bench.mcap --agents 0 --json cal.json      # one agent, print only
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np
import yaml

from onboard.configfile import ConfigError, convert
from onboard.configpaths import resolve
from onboard.estimation.config import CameraConfig, FixedTransform, MarkerConfig
from onboard.model.params import load_robot
from onboard.model.rotations import rot_to_euler_zxz
from tools.camera_calibration.config_edit import (
    ConfigWriteError,
    read_mapping,
    write_keys,
)

from .handeye import Calibration, HandEyeError, Interval, calibrate, still_samples
from .recording import LogReadError, SamplesError, read_samples

log = logging.getLogger("fpr-calibrate-extrinsics")

DESCRIPTION = """\
Estimate each camera's mounting on its multirotor (bi_T_Ci) and the marker's pose on the platform
(p_T_M) — the fixed transforms of the thesis' Appendix D, Table D.1 — without motion capture, from a
short recording of PX4 attitudes and marker poses, and write them into the agent configs
(camera.body_T_camera, marker.platform_T_marker; atomic; --dry-run prints the change).

Procedure (bench, about 30 s per multirotor):
  1. Calibrate the camera intrinsics first (fpr-calibrate-camera).
  2. Put the platform on a stand, still and level (spirit level; --level-sigma-deg says how well).
  3. Each multirotor in turn: leg resting at a fixed angle (about theta0, --theta0-deg), PX4 powered
     (no propellers), camera running. Slowly tilt the multirotor by hand about its spherical joint,
     +-10..20 deg in roll, pitch AND yaw, keeping the marker in view. Pause now and then.
  4. Record the ground station (fpr-gcs records fpr/**) with telemetry_hz: 50 in the agent configs.

Model: the joint (the multirotor's body origin) stays put, so [R_wb,0] bT_C cT_M = wT_M for every
frame: robot-world hand-eye AX = ZB (cv2.calibrateRobotWorldHandEye, then robust least squares).
The joints seen from the marker frame, with the robot geometry (--robot) and the level platform,
give p_T_M (needs two or more multirotors). 95 % intervals: moving-block bootstrap over the views.
Refused (exit 1) when the motion does not rotate a body axis enough (the axis is named).

Recording: on each Pi in turn, with the agent stopped, `fpr-calibrate-extrinsics record --config
AGENT.yaml --duration-s 40 --out DIR` (the agent's MAVLink link, camera and marker detector; prints
the rotation spread reached about each axis); then calibrate from all the files at once. Channels,
per agent I: fpr/<robot>/agent/I/telemetry (AgentTelemetry: stamp_s, quat_enu_flu) and
fpr/<robot>/agent/I/marker (JSON: agent, stamp_s, p_cm_m [m], q_cm [w,x,y,z]: the camera-from-marker
pose at the frame's capture stamp, same clock). The agent itself does not publish the marker channel,
so a plain fpr-gcs recording has only the attitudes.
Exit status: 0 done, 1 refused (motion, fit), 2 bad input."""


class InputError(ValueError):
    """Bad input (one line)."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fpr-calibrate-extrinsics", description=DESCRIPTION,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording", type=Path, nargs="+", help="MCAP recording(s) of the bench motion "
                    "(one per agent from 'record', or one holding all); 'record' to make one (see 'record --help')")
    ap.add_argument("--config", type=Path, action="append", default=[],
                    help="agent config to update (its 'agent:' index is read from it); repeat for every agent")
    ap.add_argument("--agents", help="agent indices to calibrate without writing a config, e.g. 0,1,2")
    ap.add_argument("--robot-name", default="fpr", help="the <robot> of the bus keys (default fpr)")
    ap.add_argument("--robot", type=Path, help="robot geometry (default: robot_config of the first --config, "
                    "else config/robot.yaml)")
    ap.add_argument("--theta0-deg", type=float, default=45.0, help="leg angle at rest during the motion, starting "
                    "value of the fit (default 45)")
    ap.add_argument("--level-sigma-deg", type=float, default=0.2, help="how level the platform is (default 0.2 deg)")
    ap.add_argument("--min-excitation-deg", type=float, default=2.5,
                    help="refuse when the rotation spread (std) about some body axis is below this (default 2.5)")
    ap.add_argument("--max-rate-dps", type=float, default=30.0,
                    help="use only frames where the body turns slower than this (default 30 deg/s)")
    ap.add_argument("--bootstrap", type=int, default=100, help="bootstrap replicates for the intervals (default 100)")
    ap.add_argument("--no-marker", action="store_true", help="do not estimate/write marker.platform_T_marker")
    ap.add_argument("--dry-run", action="store_true", help="print the config changes, do not write")
    ap.add_argument("--json", type=Path, help="write the result (transforms, intervals, residuals) as JSON")
    ap.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    ap.add_argument("-v", "--verbose", action="store_true")
    return ap


def table_d1(T: np.ndarray, axes: str = "static") -> tuple[list[float], list[float]]:
    """``(translation_cm, euler_zxz_rad)`` of a transform, as :class:`FixedTransform` stores it (Table D.1)."""
    R = T[:3, :3]
    e = rot_to_euler_zxz(R)
    ang = list(e[::-1]) if axes == "static" else list(e)
    back = FixedTransform((0.0, 0.0, 0.0), tuple(float(a) for a in ang), axes).rotation()  # type: ignore[arg-type]
    assert np.allclose(back, R, atol=1e-9)
    return [round(float(x) * 100.0, 4) for x in T[:3, 3]], [round(float(a), 6) for a in ang]


def _fmt(name: str, T: np.ndarray, ci: Interval | None, axes: str) -> str:
    tr, ang = table_d1(T, axes)
    s = f"{name}: translation_cm [{', '.join(f'{x:.2f}' for x in tr)}]  euler_zxz_rad [{', '.join(f'{a:.4f}' for a in ang)}]"
    if ci is not None:
        s += (f"  95% CI: rotation +-{ci.rot_half_deg:.3f} deg, translation +-{ci.pos_half_mm:.2f} mm"
              f" (per axis x,y,z: rot {np.array2string((ci.rot_hi_deg - ci.rot_lo_deg) / 2, precision=3)} deg, "
              f"pos {np.array2string((ci.pos_hi_mm - ci.pos_lo_mm) / 2, precision=2)} mm)")
    return s


def run(args) -> int:
    targets: dict[int, Path] = {}
    for p in args.config:
        data = read_mapping(p)
        a = data.get("agent")
        if not isinstance(a, int) or isinstance(a, bool) or a < 0:
            raise InputError(f"{p}: field 'agent' = {a!r}: needs the agent's 0-based index")
        if a in targets:
            raise InputError(f"{p}: agent {a} given twice (also {targets[a]})")
        targets[a] = p
    agents = sorted(targets)
    if args.agents:
        try:
            agents = sorted(set(agents) | {int(x) for x in args.agents.split(",")})
        except ValueError:
            raise InputError(f"--agents {args.agents!r}: expected indices like 0,1,2") from None
    if not agents:
        raise InputError("no agent: give --config AGENT_YAML (repeatable) or --agents 0,1,2")
    robot_path = args.robot
    if robot_path is None:
        first = read_mapping(args.config[0]) if args.config else {}
        robot_path = resolve(first.get("robot_config", "config/robot.yaml"))
    try:
        params = load_robot(robot_path)
    except (ConfigError, OSError) as exc:
        raise InputError(str(exc).splitlines()[0]) from None
    for a in agents:
        if a >= params.n:
            raise InputError(f"agent {a}: the robot of {robot_path} has {params.n} legs")
    samples, damage = read_samples(args.recording, agents, args.robot_name)
    for note in damage:
        log.warning("%s (calibrating from what was read)", note)
    use = {}
    for a, s in samples.items():
        ok = still_samples(s.t, s.R_wb, args.max_rate_dps)
        log.info("agent %d: %d attitude samples, %d marker poses, %d still enough", a, s.attitude_count,
                 s.marker_count, int(ok.sum()))
        use[a] = (s.R_wb[ok], s.T_cm[ok])
    from .synthetic import joint_position

    joint_fn = None if args.no_marker else (lambda a, th: joint_position(params, a, th))
    cal: Calibration = calibrate(use, joint_fn, np.radians(args.theta0_deg), n_boot=args.bootstrap, seed=args.seed,
                                 min_std_deg=args.min_excitation_deg, level_sigma_deg=args.level_sigma_deg)
    for a in agents:
        fit, ex = cal.pivots[a], cal.excitation[a]
        print(f"agent {a}: {int(fit.used.sum())}/{fit.used.size} views; residual median "
              f"{np.median(fit.resid_pos_mm[fit.used]):.2f} mm, {np.median(fit.resid_rot_deg[fit.used]):.3f} deg; "
              f"excitation std roll/pitch/yaw {ex.std_deg[0]:.1f}/{ex.std_deg[1]:.1f}/{ex.std_deg[2]:.1f} deg")
        print("  " + _fmt("body_T_camera", cal.body_T_cam[a], cal.body_T_cam_ci[a], "static"))
    if cal.platform_T_marker is not None:
        mf = cal.marker_fit
        print(_fmt("platform_T_marker", cal.platform_T_marker, cal.platform_T_marker_ci, "static"))
        print(f"  leg angles {', '.join(f'{np.degrees(t):.2f}' for t in mf.theta_rad)} deg; joint residuals "
              f"{', '.join(f'{r:.2f}' for r in mf.resid_mm)} mm")
    for n in cal.notes:
        print(f"note: {n}")
    if args.json is not None:
        out = {"agents": {str(a): {"body_T_camera": cal.body_T_cam[a].tolist(),
                                   "ci_rot_half_deg": cal.body_T_cam_ci[a].rot_half_deg,
                                   "ci_pos_half_mm": cal.body_T_cam_ci[a].pos_half_mm,
                                   "views_used": int(cal.pivots[a].used.sum())} for a in agents}}
        if cal.platform_T_marker is not None:
            out["platform_T_marker"] = cal.platform_T_marker.tolist()
            out["platform_T_marker_ci"] = {"rot_half_deg": cal.platform_T_marker_ci.rot_half_deg,
                                           "pos_half_mm": cal.platform_T_marker_ci.pos_half_mm}
        args.json.write_text(json.dumps(out, indent=1))
    for a, p in targets.items():
        upd: dict[tuple[str, ...], object] = {}
        tr, ang = table_d1(cal.body_T_cam[a])
        upd[("camera", "body_T_camera", "translation_cm")] = tr
        upd[("camera", "body_T_camera", "euler_zxz_rad")] = ang
        upd[("camera", "body_T_camera", "euler_axes")] = "static"
        if cal.platform_T_marker is not None:
            tr, ang = table_d1(cal.platform_T_marker)
            upd[("marker", "platform_T_marker", "translation_cm")] = tr
            upd[("marker", "platform_T_marker", "euler_zxz_rad")] = ang
            upd[("marker", "platform_T_marker", "euler_axes")] = "static"
        data = read_mapping(p)
        if not isinstance(data.get("camera"), dict):
            raise InputError(f"{p}: no camera: section to put body_T_camera in (calibrate the camera first: "
                             "fpr-calibrate-camera)")
        d = write_keys(p, upd, dry_run=args.dry_run, check=_check)
        if args.dry_run:
            print(d if d else f"{p}: unchanged")
        else:
            print(f"wrote {p}" if d else f"{p}: unchanged")
    return 0


def _check(text: str, source: str) -> None:
    data = yaml.safe_load(text)
    try:
        convert(data.get("camera"), CameraConfig, f"{source}:camera")
        convert(data.get("marker") or {}, MarkerConfig, f"{source}:marker")
    except ConfigError as exc:
        raise ConfigWriteError(f"calibrated transforms refused: {exc}") from None


def build_record_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="fpr-calibrate-extrinsics record",
        description="Record the bench motion for fpr-calibrate-extrinsics on the agent's computer (agent stopped): "
                    "PX4 attitude through the agent's MAVLink link (link: of --config) and marker poses from its "
                    "camera (camera:, marker: of --config) and detector, on one clock, into an MCAP file in --out. "
                    "Tilt the multirotor by hand about its spherical joint meanwhile (roll, pitch and yaw, "
                    "+-10..20 deg, marker in view); the rotation spread reached is printed every second.")
    ap.add_argument("--config", type=Path, required=True, help="the agent config (link, camera, marker)")
    ap.add_argument("--duration-s", type=float, default=40.0, help="how long to record (default 40 s)")
    ap.add_argument("--out", type=Path, default=Path("logs"), help="folder for the MCAP file (default logs/)")
    ap.add_argument("--robot-name", default="fpr", help="the <robot> of the channel names (default fpr)")
    ap.add_argument("-v", "--verbose", action="store_true")
    return ap


def record_main(argv: list[str]) -> int:
    args = build_record_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    from gcs.recorder import Recorder, RecorderConfig
    from onboard.estimation.aruco import MarkerDetector
    from onboard.estimation.camera import CameraError, open_camera
    from onboard.link.mavlink_link import MavLink
    from onboard.runtime.config import load_agent_config

    from .record import record_bench
    try:
        cfg = load_agent_config(args.config)
    except ConfigError as exc:
        print(f"fpr-calibrate-extrinsics record: {exc}", file=sys.stderr)
        return 2
    if cfg.camera is None or cfg.camera.source == "sim":
        print(f"fpr-calibrate-extrinsics record: {args.config}: needs a camera: section with source picamera2 or v4l2",
              file=sys.stderr)
        return 2
    try:
        cam = open_camera(cfg.camera)
    except CameraError as exc:
        print(f"fpr-calibrate-extrinsics record: {exc}", file=sys.stderr)
        return 2
    try:
        link = MavLink(cfg.link)
    except (OSError, ValueError) as exc:
        cam.close()
        print(f"fpr-calibrate-extrinsics record: {cfg.link.url}: {exc}", file=sys.stderr)
        return 2
    rec = Recorder(RecorderConfig(directory=str(args.out), prefix=f"extrinsics-agent{cfg.agent}", rotate_interval_s=0.0))
    try:
        with rec:
            st = record_bench(link, cam, MarkerDetector(cfg.camera, cfg.marker), rec, cfg.agent, args.duration_s,
                              args.robot_name)
    finally:
        cam.close()
        link.close()
    files = ", ".join(rec.stats.files)
    print(f"wrote {files}: {st.attitudes} attitudes, {st.detections} marker poses in {st.frames} frames")
    return 0 if st.attitudes and st.detections else 1


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["record"]:
        return record_main(argv[1:])
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    try:
        return run(args)
    except HandEyeError as exc:
        print(f"fpr-calibrate-extrinsics: refused: {exc}", file=sys.stderr)
        return 1
    except (InputError, SamplesError, LogReadError, ConfigWriteError) as exc:
        print(f"fpr-calibrate-extrinsics: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
