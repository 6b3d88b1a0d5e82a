"""``fpr-certs``: create the robot's CA and node certificates, check them.

    fpr-certs init --out pki/                        # CA + gcs, uav1..n (n from config/robot.yaml), sim
    fpr-certs init --out pki/ --agents 4 --no-sim --san gcs=192.168.1.10
    fpr-certs issue --pki pki/ --name uav5           # one more node, same CA
    fpr-certs check --pki pki/                       # every node: signed by the CA, key matches, valid
    fpr-certs acl --agents 4                         # the zenoh access_control block for 4 agents
    fpr-certs mavlink-key --pki pki/                 # a MAVLink signing key per agent (uav<k>.mavkey)
    fpr-certs command-key --pki pki/ [--force]       # the robot's command key (command.key; init makes one)
    fpr-certs provision-px4 --key pki/uav1.mavkey --url serial:///dev/ttyACM0:57600   # PX4 over USB

Writes ``ca.pem`` / ``ca.key``, ``<name>.pem`` / ``<name>.key`` and the robot's
command key ``command.key`` (keys 0600, folder 0700). Keep ``ca.key`` off the robot: ``fpr-deploy`` copies only
``ca.pem`` and the Pi's own certificate and key (docs/security.md).
Exit 0 on success, 1 if a check fails, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .pki import CA_CERT, PkiError, cert_cn, check_node, init_pki, issue_node, node_names


def _sans(items: list[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for item in items:
        name, sep, addrs = item.partition("=")
        if not sep or not name or not addrs:
            raise PkiError(f"--san {item!r}: expected NAME=ADDR[,ADDR...]")
        out.setdefault(name, []).extend(a for a in addrs.split(",") if a)
    return out


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} must be >= 1")
    return v


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fpr-certs", description="create the robot's CA and node certificates, check them",
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="See docs/security.md for the deployment.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    i = sub.add_parser("init", help="create a CA and the node certificates")
    i.add_argument("--out", required=True, type=Path, help="folder to write (created 0700)")
    g = i.add_mutually_exclusive_group()
    g.add_argument("--robot-config", default="config/robot.yaml", help="n agents = its n_legs (default %(default)s)")
    g.add_argument("--agents", type=_positive_int, help="number of agents (uav1..N) instead of the robot's n_legs")
    i.add_argument("--no-sim", action="store_true", help="no 'sim' certificate (a field robot)")
    i.add_argument("--extra", action="append", default=[], metavar="NAME", help="one more node name (repeatable)")
    i.add_argument("--san", action="append", default=[], metavar="NAME=ADDR[,ADDR]",
                   help="addresses (IP or DNS) a node is reached at, for verify_name_on_connect")
    i.add_argument("--days", type=_positive_int, default=825, help="node validity (default %(default)s days)")
    i.add_argument("--ca-days", type=_positive_int, default=3650, help="CA validity (default %(default)s days)")
    i.add_argument("--force", action="store_true", help="overwrite existing files (a new CA: redeploy every node)")
    s = sub.add_parser("issue", help="one more node certificate signed by an existing CA")
    s.add_argument("--pki", required=True, type=Path)
    s.add_argument("--name", required=True, help="the node's common name (e.g. uav4)")
    s.add_argument("--san", action="append", default=[], metavar="ADDR")
    s.add_argument("--days", type=_positive_int, default=825)
    s.add_argument("--force", action="store_true")
    c = sub.add_parser("check", help="verify node certificates against the CA")
    c.add_argument("--pki", required=True, type=Path)
    c.add_argument("--name", action="append", help="only these nodes (default: every *.pem but the CA)")
    c.add_argument("--min-days", type=float, default=30.0, help="fail if a certificate expires sooner")
    a = sub.add_parser("acl", help="print the zenoh access_control block (the role table) as JSON")
    ga = a.add_mutually_exclusive_group()
    ga.add_argument("--robot-config", default="config/robot.yaml")
    ga.add_argument("--agents", type=_positive_int)
    k = sub.add_parser("mavlink-key", help="a new MAVLink 2 signing key per agent (<name>.mavkey, 0600)")
    k.add_argument("--pki", required=True, type=Path)
    k.add_argument("--name", action="append", help="for these nodes (default: every uav<k>.pem in --pki)")
    k.add_argument("--force", action="store_true")
    ck = sub.add_parser("command-key", help="a new command key for the robot (command.key, 0600): the ground "
                        "station signs commands and teleop with it, the agents obey only those")
    ck.add_argument("--pki", required=True, type=Path)
    ck.add_argument("--force", action="store_true", help="replace the key (redeploy the GCS and every agent)")
    p = sub.add_parser("provision-px4", help="send a signing key to a PX4 (SETUP_SIGNING) and confirm it signs")
    p.add_argument("--key", required=True, type=Path)
    p.add_argument("--url", required=True, help="MAVLink URL of the PX4 (USB: serial:///dev/ttyACM0:57600)")
    p.add_argument("--sysid", type=_positive_int, default=1)
    p.add_argument("--timeout", type=float, default=10.0)
    return ap


def _n_agents(args: argparse.Namespace) -> int:
    if args.agents is not None:
        return args.agents
    from onboard.configfile import ConfigError
    from onboard.model.params import load_robot_config

    try:
        return load_robot_config(args.robot_config).n_legs
    except ConfigError as exc:
        raise PkiError(str(exc)) from None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.cmd == "init":
            names = node_names(_n_agents(args), sim=not args.no_sim) + list(args.extra)
            files = init_pki(args.out, names, days=args.days, ca_days=args.ca_days,
                             addresses=_sans(args.san), force=args.force)
            from .cmdkey import COMMAND_KEY, write_command_key

            key = write_command_key(args.out / COMMAND_KEY, args.force)
            print(f"fpr-certs: CA {args.out / CA_CERT} (key {args.out / 'ca.key'}: keep it off the robot)")
            for f in files:
                print(f"  {f.cn:8s} {f.cert}  {f.key}")
            print(f"  command key {key} (the ground station's and every agent's command_key)")
            return 0
        if args.cmd == "command-key":
            from .cmdkey import COMMAND_KEY, write_command_key

            if not args.pki.is_dir():
                raise PkiError(f"{args.pki}: no such folder (fpr-certs init --out {args.pki})")
            print(f"fpr-certs: command key {write_command_key(args.pki / COMMAND_KEY, args.force)}")
            return 0
        if args.cmd == "issue":
            f = issue_node(args.pki, args.name, days=args.days, addresses=args.san, force=args.force)
            print(f"fpr-certs: {f.cn} {f.cert} {f.key}")
            return 0
        if args.cmd == "acl":
            import json

            from .acl import access_control

            print(json.dumps(access_control(_n_agents(args)), indent=2))
            return 0
        if args.cmd == "mavlink-key":
            from .mavkey import write_mavlink_key

            names = args.name or sorted(p.stem for p in args.pki.glob("uav*.pem"))
            if not names:
                raise PkiError(f"{args.pki}: no uav<k>.pem (give --name)")
            for cn in names:
                print(f"  {cn:8s} {write_mavlink_key(args.pki / f'{cn}.mavkey', args.force)}")
            return 0
        if args.cmd == "provision-px4":
            from .mavkey import ProvisionError, provision_px4

            try:
                print(f"fpr-certs: {provision_px4(args.url, args.key, args.sysid, args.timeout)}")
            except (ProvisionError, OSError) as exc:
                print(f"fpr-certs: {exc}", file=sys.stderr)
                return 1
            return 0
        names = args.name or sorted(p.stem for p in args.pki.glob("*.pem") if p.name != CA_CERT)
        if not names:
            print(f"fpr-certs: {args.pki}: no node certificates", file=sys.stderr)
            return 1
        bad = 0
        for cn in names:
            try:
                cert = check_node(args.pki / CA_CERT, args.pki / f"{cn}.pem", args.pki / f"{cn}.key", cn=cn,
                                  min_days_left=args.min_days)
                print(f"  {cert_cn(cert):8s} OK, valid until {cert.not_valid_after_utc:%Y-%m-%d}")
            except PkiError as exc:
                bad += 1
                print(f"  {cn:8s} FAILED: {exc}")
        return 1 if bad else 0
    except PkiError as exc:
        print(f"fpr-certs: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
