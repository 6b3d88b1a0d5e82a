"""``fpr-deploy``: put the current agent on the Raspberry Pis.

    fpr-deploy --config deploy.yaml --dry-run      # print every step
    fpr-deploy --config deploy.yaml --hosts pi1,pi3
    fpr-deploy px4-params --agents config/agents/ --out DIR   # PX4 parameters for real flight

Builds the wheel, then per Pi over SSH: upload, install into a fresh
per-release venv, write the agent config (stage, on every Pi); then switch
``current``, install/enable the ``fpr-agent`` unit, restart, confirm
liveliness over zenoh (activate, only when every Pi staged; a Pi whose
activation fails is rolled back).  Exit 0 if every Pi is updated and alive,
1 if not (the summary says which Pi runs what), 2 on bad input.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import tempfile
import tomllib
from datetime import datetime, timezone
from pathlib import Path

import msgspec

from onboard.configfile import ConfigError

from .build import BuildError, build_command, build_wheel, git_revision, project_root
from .config import load_deploy_config
from .runner import PreflightError, deploy, preflight


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fpr-deploy", description=__doc__.split("\n\n")[0].strip("`: \n"),
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="See tools/deploy/deploy.example.yaml for the configuration. "
                                        "fpr-deploy px4-params --help: PX4 parameters for real flight (docs/bringup.md).")
    ap.add_argument("--config", required=True, type=Path, help="deployment YAML (hosts, ssh, service)")
    ap.add_argument("--hosts", help="comma-separated subset of host names (default: all)")
    ap.add_argument("--wheel", type=Path, help="deploy this wheel instead of building one")
    ap.add_argument("--release", help="release id (default: <version>-<UTC time>-<git rev>)")
    ap.add_argument("--dry-run", action="store_true", help="print every step, change nothing")
    ap.add_argument("--partial", action="store_true",
                    help="activate the hosts that staged even if others failed")
    ap.add_argument("-v", "--verbose", action="store_true")
    return ap


def _version(root: Path) -> str:
    try:
        return tomllib.loads((root / "pyproject.toml").read_text())["project"]["version"]
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return "0"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["px4-params"]:
        from .px4params import main as px4_params_main

        return px4_params_main(argv[1:])
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(name)s: %(message)s")

    def fail(msg: str) -> int:
        print(f"fpr-deploy: {msg}", file=sys.stderr)
        return 2

    try:
        cfg = load_deploy_config(args.config)
    except ConfigError as exc:
        return fail(str(exc))
    if args.hosts:
        want = [h.strip() for h in args.hosts.split(",") if h.strip()]
        unknown = [h for h in want if h not in {x.name for x in cfg.hosts}]
        if unknown:
            return fail(f"--hosts: unknown host {unknown[0]!r} (known: {', '.join(h.name for h in cfg.hosts)})")
        cfg = msgspec.structs.replace(cfg, hosts=[h for h in cfg.hosts if h.name in want])
    try:
        texts = preflight(cfg, args.wheel)
    except PreflightError as exc:
        return fail(str(exc))

    root = project_root()
    version = _version(root)
    release = args.release or (f"{version}-{datetime.now(timezone.utc):%Y%m%dT%H%M%SZ}-"
                               f"{git_revision(root)}").replace("+", "_")
    with tempfile.TemporaryDirectory(prefix="fpr-wheel-") as tmp:
        if args.wheel:
            wheel = args.wheel.resolve()
        elif args.dry_run:
            wheel = Path(tmp) / f"fpr_ground_station-{version}-py3-none-any.whl"
            print(f"[local] build wheel: {' '.join(build_command(root, Path(tmp)))} (from a copy of {root})")
        else:
            print(f"[local] build wheel from {root}")
            try:
                wheel = build_wheel(Path(tmp), root)
            except BuildError as exc:
                return fail(str(exc))
            print(f"[local] built {wheel.name}")
        report = asyncio.run(deploy(cfg, wheel, release, dry_run=args.dry_run, partial=args.partial,
                                    agent_texts=texts))
    print(report.summary())
    return 0 if report.ok or report.dry_run else 1


if __name__ == "__main__":
    sys.exit(main())
