"""``fpr-gcs``: the ground station command line.

::

    fpr-gcs run [--input auto|gamepad|keyboard|script] [--script FILE] [--headless] [--duration S] [--log-file F]
    fpr-gcs command arm|offboard|land|disarm|kill [--agents 0,2]
    fpr-gcs record [--duration S]
    fpr-gcs recover FILE.mcap [-o REPAIRED.mcap]

With the terminal UI, logging goes to a file (``--log-file``, default next to
the recordings) and to the UI's log pane, never to the terminal (:mod:`gcs.uilog`).

Exit codes: 0 success, 1 a command was not accepted by every agent (or the
recording failed), 2 bad input (config, arguments, unknown agent, no gamepad).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from onboard.configfile import ConfigError

__all__ = ["main"]

_log = logging.getLogger("gcs")
DEFAULT_CONFIG = "config/gcs.yaml"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fpr-gcs", description="FPR ground station: teleop, fleet commands, health, MCAP recorder")
    p.add_argument("--config", default=DEFAULT_CONFIG,
                   help="ground-station config (default: %(default)s, found as docs/architecture.md says: "
                        "$FPR_CONFIG_DIR, the checkout, the packaged defaults)")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="fly: teleop at 50 Hz, health, recorder, operator UI")
    r.add_argument("--input", choices=["auto", "gamepad", "keyboard", "script"], default="auto")
    r.add_argument("--script", type=Path, help="scripted operator (YAML of timed commands)")
    r.add_argument("--headless", action="store_true", help="no terminal UI (gamepad or script input)")
    r.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    r.add_argument("--rt-priority", type=int, default=0, metavar="N",
                   help="run under SCHED_FIFO priority N (a simulation sharing its machine with the agents and "
                        "PX4, as if the ground station had its own computer; refused without the right: normal)")
    r.add_argument("--log-file", type=Path, default=None,
                   help="with the terminal UI, the log goes here and to the UI's log pane, never to the terminal "
                        "(default: next to the recordings, <recorder.directory>/<recorder.prefix>_gcs_<UTC stamp>.log)")
    c = sub.add_parser("command", help="send one fleet command and wait for every ack")
    c.add_argument("action", choices=["arm", "offboard", "land", "disarm", "kill"])
    c.add_argument("--agents", default=None, help="comma-separated agent indices (default: all)")
    c.add_argument("--wait", type=float, default=1.0, help="seconds to discover agents first")
    rec = sub.add_parser("record", help="record every bus message to MCAP")
    rec.add_argument("--duration", type=float, default=None)
    rv = sub.add_parser("recover", help="read a damaged MCAP (no footer) and optionally repair it")
    rv.add_argument("file", type=Path)
    rv.add_argument("-o", "--output", type=Path, default=None, help="write the intact part as a complete MCAP")
    return p


def _config(path: str):
    from .config import load_gcs_config

    return load_gcs_config(path)


def _session(cfg):
    from onboard.bus.session import Bus

    return Bus(cfg.bus).open().session


def _margin_fn(cfg):
    if not cfg.envelope.enabled:
        return None
    try:
        from onboard.model import load_robot

        from .envelope import wrench_margin_fn

        return wrench_margin_fn(load_robot(cfg.robot_config), cfg.envelope.margin)
    except (ImportError, ConfigError, OSError) as exc:
        _log.warning("envelope protection unavailable: %s", exc)
        return None


def _source(args, cfg):
    from .teleop import GamepadSource, KeyboardSource, NoGamepadError, ScriptSource, load_script

    if args.script is not None or args.input == "script":
        if args.script is None:
            raise ConfigError("--input script needs --script FILE")
        return ScriptSource(load_script(args.script))
    if args.input in ("auto", "gamepad"):
        try:
            return GamepadSource(cfg.gamepad)
        except NoGamepadError as exc:
            if args.input == "gamepad" or args.headless:
                raise
            _log.warning("%s; using the keyboard", exc)
    if args.headless:
        raise ConfigError("the keyboard needs the UI: use --script FILE or a gamepad with --headless")
    return KeyboardSource(cfg.keyboard)


def _run(args, cfg) -> int:
    from onboard.runtime.realtime import set_realtime

    set_realtime(args.rt_priority)  # before the bus, the recorder and the UI start: their threads inherit it
    if args.headless:
        return _run_station(args, cfg)
    import contextlib

    from .uilog import default_log_path, tui_logging

    path = args.log_file or default_log_path(cfg.recorder.directory, cfg.recorder.prefix)
    with contextlib.ExitStack() as stack:
        try:
            pane = stack.enter_context(tui_logging(path))
        except OSError as exc:
            raise ConfigError(f"--log-file {path}: {exc.strerror or exc}") from None
        rc = _run_station(args, cfg, pane)
    print(f"log: {path}")
    return rc


def _run_station(args, cfg, pane=None) -> int:
    from .station import GroundStation
    from .teleop import ScriptSource

    source = _source(args, cfg)
    session = _session(cfg)
    station = GroundStation(cfg, session, source, margin_fn=_margin_fn(cfg)).start()
    try:
        if args.headless:
            t_end = None if args.duration is None else time.monotonic() + args.duration
            while True:
                time.sleep(0.1)
                if t_end is not None and time.monotonic() >= t_end:
                    break
                if isinstance(source, ScriptSource) and source.finished and station._jobs.empty():
                    time.sleep(1.0)
                    break
        else:
            from .ui import OperatorApp

            app = OperatorApp(station, quit_after_s=args.duration, log_pane=pane)
            app.run()
    finally:
        snap = station.snapshot()
        station.stop()
        session.close()
    failed = [r for r in station.fleet.history if not r.ok]
    for r in station.fleet.history:
        print(r.summary())
    if snap.recorder is not None:
        print(f"recorded {snap.recorder.written} messages to {', '.join(map(str, snap.recorder.files))}"
              f" ({snap.recorder.dropped} dropped){'; ' + snap.recorder.error if snap.recorder.error else ''}")
    return 1 if failed or (snap.recorder is not None and snap.recorder.state == "failed") else 0


def _command(args, cfg) -> int:
    from .bus import GcsLink
    from .fleet import FleetCommander, UnknownAgentError
    from .health import HealthModel

    targets = None
    if args.agents:
        try:
            targets = [int(x) for x in args.agents.split(",")]
        except ValueError:
            raise ConfigError(f"--agents {args.agents!r}: must be comma-separated integers") from None
    session = _session(cfg)
    try:
        link = GcsLink(session, cfg.robot, wire=cfg.bus.wire, command_key=cfg.command_key)
        health = HealthModel(cfg.health, expected=cfg.agents)
        link.on_alive = health.set_alive
        fleet = FleetCommander(link.send_command, lambda: sorted(set(cfg.agents) | set(health.alive_agents())),
                               timeout_s=cfg.fleet.timeout_s, resend_s=cfg.fleet.resend_s)
        link.on_ack = fleet.on_ack
        time.sleep(args.wait)
        try:
            rep = fleet.command(args.action, targets)
        except UnknownAgentError as exc:
            print(f"fpr-gcs: {exc}", file=sys.stderr)
            return 2
        print(rep.summary())
        link.close()
        return 0 if rep.ok else 1
    finally:
        session.close()


def _record(args, cfg) -> int:
    from .bus import GcsLink
    from .recorder import Recorder

    session = _session(cfg)
    rec = Recorder(cfg.recorder, effective={"gcs": cfg}).start()
    link = GcsLink(session, cfg.robot, recorder=rec, wire=cfg.bus.wire)
    try:
        t_end = None if args.duration is None else time.monotonic() + args.duration
        while (t_end is None or time.monotonic() < t_end) and rec.recording:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        link.close()
        stats = rec.stop()
        session.close()
    print(f"recorded {stats.written} messages to {', '.join(map(str, stats.files))} ({stats.dropped} dropped)"
          + (f"; {stats.error}" if stats.error else ""))
    return 1 if stats.state == "failed" else 0


def _recover(args) -> int:
    from .recorder import RecoveryReader, repair

    if not args.file.exists():
        raise ConfigError(f"{args.file}: no such file")
    if args.output is not None:
        if args.output.exists():
            raise ConfigError(f"{args.output}: already exists (not overwritten)")
        rep = repair(args.file, args.output)
        print(rep.summary())
        print(f"wrote {rep.messages} messages to {args.output}")
    else:
        r = RecoveryReader(args.file)
        for _ in r.messages():
            pass
        rep = r.report
        print(rep.summary())
    return 0 if rep.complete or rep.messages else 1


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from .uilog import LOG_FORMAT

    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format=LOG_FORMAT)
    try:
        if args.cmd == "recover":
            return _recover(args)
        cfg = _config(args.config)
        if args.cmd == "run":
            return _run(args, cfg)
        if args.cmd == "command":
            return _command(args, cfg)
        return _record(args, cfg)
    except ConfigError as exc:
        print(f"fpr-gcs: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        from onboard.bus.session import BusError

        if isinstance(exc, BusError):
            print(f"fpr-gcs: {exc}", file=sys.stderr)
            return 2
        from .teleop import NoGamepadError

        if isinstance(exc, NoGamepadError):
            print(f"fpr-gcs: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
