"""``fpr-calibrate-camera``: ChArUco intrinsics of an agent's camera into its config.

Examples::

    fpr-calibrate-camera photos/ --config config/agents/uav1.yaml --dry-run
    fpr-calibrate-camera --live --config config/agents/uav1.yaml --views 25 --save photos/
    fpr-calibrate-camera --print-board board.png          # the board to print
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import cv2

from onboard.configfile import ConfigError, convert
from onboard.estimation.config import CameraConfig

from .charuco import BoardError, BoardSpec, Detector, View, board_image
from .config_edit import ConfigWriteError, camera_prefix, read_mapping, write_keys
from .intrinsics import (
    DISTORTION_MODELS,
    Calibration,
    CalibrationError,
    CalibrationOptions,
    calibrate,
)

log = logging.getLogger("fpr-calibrate-camera")

IMAGE_EXT = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".pgm")


DESCRIPTION = """\
Calibrate a camera's intrinsics (fx, fy, cx, cy and OpenCV's distortion [k1, k2, p1, p2, k3]) from
views of a printed ChArUco board (OpenCV CharucoDetector + calibrateCamera), from a folder of images
or live from the agent's camera (--live: picamera2 or V4L2, as the camera: section of --config says).

It prints the reprojection RMS of every view, names and drops the outlier views (RMS above
--outlier-factor x the median), prints a coverage guide (how much of the image and of the tilt range
the views span, and what to add), and writes width_px, height_px, fx_px, fy_px, cx_px, cy_px and
distortion into the agent config's camera: section (or a standalone camera file such as
config/agents/camera-example.yaml), atomically, keeping comments; --dry-run prints the diff instead.

Good views: 15-30 images at the resolution the agent uses, the board filling 1/4..1/2 of the image,
in every part of it (corners too), tilted up to about +-30..40 deg about both axes, sharp. Print the
board with --print-board, glue it flat, and give the measured square and marker sides (--square-m,
--marker-m). One calibration per camera: the Pi cameras differ. Then calibrate the camera's mounting
with fpr-calibrate-extrinsics.

Examples:
  fpr-calibrate-camera --print-board board.png
  fpr-calibrate-camera photos/ --config config/agents/uav1.yaml --dry-run
  fpr-calibrate-camera --live --config /etc/fpr/uav1.yaml --views 25 --save photos/"""


class InputError(ValueError):
    """Bad input (one line)."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="fpr-calibrate-camera", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Exit status: 0 calibrated, 1 refused (too few views, outliers), 2 bad input.")
    ap.add_argument("images", nargs="?", type=Path, help="folder of board images (jpg/png/...), or one image")
    ap.add_argument("--live", action="store_true", help="take the views from the camera source of --config "
                    "(picamera2 or v4l2) instead of a folder")
    ap.add_argument("--config", type=Path, help="agent config (camera: section) or standalone camera YAML to "
                    "update; for --live also the camera to open")
    ap.add_argument("--dry-run", action="store_true", help="print the config change, do not write")
    ap.add_argument("--json", type=Path, help="also write the result (intrinsics, per-view RMS, coverage) as JSON")
    b = ap.add_argument_group("board")
    b.add_argument("--board", default="5x7", help="squares across x down (default 5x7)")
    b.add_argument("--square-m", type=float, default=0.04, help="printed square side in m (default 0.04)")
    b.add_argument("--marker-m", type=float, default=0.02, help="printed marker side in m (default 0.02)")
    b.add_argument("--dictionary", default="DICT_6X6_250", help="ArUco dictionary (default DICT_6X6_250)")
    b.add_argument("--legacy", action="store_true", help="board made by OpenCV < 4.6 (even number of rows)")
    b.add_argument("--print-board", type=Path, metavar="PNG", help="write the board image to print and exit")
    m = ap.add_argument_group("model")
    m.add_argument("--distortion", choices=DISTORTION_MODELS, default="k1k2p",
                   help="distortion terms to estimate (default k1k2p: k1, k2, p1, p2 with k3 = 0, right for the Pi "
                        "camera's mild lens; k1k2pk3 for wide-angle lenses, with views reaching the image corners; "
                        "'none' writes distortion: [])")
    m.add_argument("--principal-point", metavar="CX,CY", help="fix the principal point here (px) instead of "
                   "estimating it ('centre' for the image centre); for few views")
    m.add_argument("--fix-aspect", action="store_true", help="estimate one focal length (fx = fy)")
    m.add_argument("--min-views", type=int, default=10, help="fewest views kept after outlier rejection (default 10)")
    m.add_argument("--outlier-factor", type=float, default=3.0,
                   help="drop views whose RMS exceeds this x the median RMS (and 0.5 px); default 3")
    live = ap.add_argument_group("live")
    live.add_argument("--views", type=int, default=20, help="views to collect live (default 20)")
    live.add_argument("--timeout-s", type=float, default=300.0, help="give up collecting after this (default 300 s)")
    live.add_argument("--save", type=Path, metavar="DIR", help="save the kept live frames as PNG here")
    ap.add_argument("-v", "--verbose", action="store_true")
    return ap


def _board(args) -> BoardSpec:
    try:
        sx, sy = (int(x) for x in args.board.lower().split("x"))
    except ValueError:
        raise InputError(f"--board {args.board!r}: expected COLSxROWS, e.g. 5x7") from None
    return BoardSpec(sx, sy, args.square_m, args.marker_m, args.dictionary, args.legacy)


def load_views(path: Path, det: Detector) -> tuple[list[View], tuple[int, int], list[str]]:
    """Views of every image in ``path`` (folder or file); names of images without the board."""
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_EXT)
        if not files:
            raise InputError(f"{path}: no images ({', '.join(IMAGE_EXT)})")
    elif path.exists():
        files = [path]
    else:
        raise InputError(f"{path}: no such file or folder")
    views, missed, size = [], [], None
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(f"{f}: cannot read as an image")
        s = (img.shape[1], img.shape[0])
        if size is None:
            size = s
        elif s != size:
            raise InputError(f"{f}: image size {s[0]}x{s[1]} differs from {size[0]}x{size[1]} of the others")
        v = det.detect(img, f.name)
        (views.append(v) if v is not None else missed.append(f.name))
    assert size is not None
    if not views:
        raise InputError(f"{path}: no board found in any of {len(files)} image(s) (board {det.spec.squares_x}x"
                         f"{det.spec.squares_y} {det.spec.dictionary}: check --board/--dictionary/--legacy)")
    return views, size, missed


def _camera_of(cfg_path: Path | None) -> tuple[CameraConfig, dict]:
    if cfg_path is None:
        return CameraConfig(), {}
    data = read_mapping(cfg_path)
    pre = camera_prefix(data)
    raw = data if not pre else (data.get("camera") or {})
    try:
        return convert(raw, CameraConfig, f"{cfg_path}{':camera' if pre else ''}"), data
    except ConfigError as exc:
        raise InputError(str(exc)) from None


def report(cal: Calibration, out=print) -> None:
    out(f"{'view':<28} {'corners':>7} {'RMS px':>7} {'tilt x':>7} {'tilt y':>7}")
    for v in cal.views:
        out(f"{v.name:<28} {v.n_points:>7} {v.rms_px:>7.3f} {v.tilt_x_deg:>+7.1f} {v.tilt_y_deg:>+7.1f}")
    for v in cal.dropped:
        out(f"dropped outlier view {v.name}: RMS {v.rms_px:.3f} px")
    sd = cal.std_px
    out(f"fx {cal.fx:.2f} (+-{sd.get('fx', 0):.2f})  fy {cal.fy:.2f} (+-{sd.get('fy', 0):.2f})  "
        f"cx {cal.cx:.2f} (+-{sd.get('cx', 0):.2f})  cy {cal.cy:.2f} (+-{sd.get('cy', 0):.2f}) px")
    out("distortion " + ("[]" if cal.dist.size == 0 else "[" + ", ".join(f"{d:.5f}" for d in cal.dist) + "]"))
    out(f"RMS {cal.rms_px:.3f} px over {len(cal.views)} view(s)")
    out(cal.coverage.summary())
    for a in cal.coverage.advice():
        out(f"advice: {a}")


def updates_for(cal: Calibration, prefix: tuple[str, ...]) -> dict[tuple[str, ...], object]:
    w, h = cal.image_size
    vals = {"width_px": int(w), "height_px": int(h), "fx_px": round(cal.fx, 3), "fy_px": round(cal.fy, 3),
            "cx_px": round(cal.cx, 3), "cy_px": round(cal.cy, 3),
            "distortion": [round(float(d), 6) for d in cal.dist]}
    return {prefix + (k,): v for k, v in vals.items()}


def _check_camera(prefix):
    def check(text: str, source: str) -> None:
        import yaml
        data = yaml.safe_load(text)
        raw = data if not prefix else data.get("camera")
        try:
            convert(raw, CameraConfig, f"{source}{':camera' if prefix else ''}")
        except ConfigError as exc:
            raise ConfigWriteError(f"calibrated camera refused: {exc}") from None
    return check


def run(args) -> int:
    spec = _board(args)
    if args.print_board is not None:
        img = board_image(spec)
        if not cv2.imwrite(str(args.print_board), img):
            raise InputError(f"{args.print_board}: cannot write the image")
        print(f"wrote {args.print_board}: board {spec.squares_x}x{spec.squares_y}, {spec.dictionary}; print it "
              f"so a square is {spec.square_m * 1000:.0f} mm (or pass the measured --square-m/--marker-m)")
        return 0
    det = Detector(spec)
    cam, _data = _camera_of(args.config)
    if args.live:
        if args.config is None:
            raise InputError("--live needs --config (the agent config whose camera: section names the source)")
        from onboard.estimation.camera import CameraError, open_camera

        from .live import LiveOptions, collect_views
        if cam.source == "sim":
            raise InputError(f"{args.config}: camera source 'sim' has no device; --live needs picamera2 or v4l2")
        try:
            src = open_camera(cam)
        except CameraError as exc:
            raise InputError(str(exc)) from None
        try:
            views, size = collect_views(src, det, cam.K, LiveOptions(args.views, args.timeout_s, save_dir=args.save))
        finally:
            src.close()
        if size is None or not views:
            raise InputError(f"camera {cam.source}:{cam.device}: no view with the board in {args.timeout_s:g} s")
    else:
        if args.images is None:
            raise InputError("give a folder of images, or --live, or --print-board")
        views, size, missed = load_views(args.images, det)
        if missed:
            log.warning("no board found in %d image(s): %s", len(missed), ", ".join(missed))
    pp = None
    if args.principal_point:
        if args.principal_point == "centre":
            pp = ((size[0] - 1) / 2, (size[1] - 1) / 2)
        else:
            try:
                pp = tuple(float(x) for x in args.principal_point.split(","))
                assert len(pp) == 2
            except (ValueError, AssertionError):
                raise InputError(f"--principal-point {args.principal_point!r}: expected CX,CY or 'centre'") from None
    opt = CalibrationOptions(args.distortion, pp, args.fix_aspect, args.min_views, outlier_factor=args.outlier_factor)
    cal = calibrate(views, size, opt)
    report(cal)
    if args.json is not None:
        args.json.write_text(json.dumps({
            "K": cal.K.tolist(), "dist": cal.dist.tolist(), "image_size": list(cal.image_size), "rms_px": cal.rms_px,
            "std_px": cal.std_px, "views": [vars(v)
                       for v in cal.views],
            "dropped": [v.name for v in cal.dropped], "coverage": vars(cal.coverage)}, indent=1, default=list))
    if args.config is not None:
        if (cam.width_px, cam.height_px) != tuple(size) and not args.live:
            log.warning("%s: camera is %dx%d, the images are %dx%d: width_px/height_px follow the images",
                        args.config, cam.width_px, cam.height_px, *size)
        prefix = camera_prefix(_data)
        d = write_keys(args.config, updates_for(cal, prefix), dry_run=args.dry_run, check=_check_camera(prefix))
        if args.dry_run:
            print(d if d else f"{args.config}: unchanged")
        else:
            print(f"wrote {args.config}" if d else f"{args.config}: unchanged")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    try:
        return run(args)
    except CalibrationError as exc:
        print(f"fpr-calibrate-camera: refused: {exc}", file=sys.stderr)
        return 1
    except (InputError, BoardError, ConfigWriteError) as exc:
        print(f"fpr-calibrate-camera: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
