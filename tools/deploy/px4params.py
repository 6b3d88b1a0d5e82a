"""PX4 parameters for real flight, per quadrotor (``fpr-deploy px4-params``).

    fpr-deploy px4-params --agents config/agents/ --out px4-params/
    fpr-deploy px4-params --agents pi/uav1.yaml pi/uav2.yaml --out px4-params/ --kill-channel 7

For each agent config ``uav<k>.yaml`` it writes two QGroundControl parameter
files (``sysid compid name value type``; QGC → Vehicle Setup → Parameters →
Tools → Load from file) and one ``checklist.md`` for all of them:

- ``uav<k>-1-ports.params``: ``MAV_SYS_ID`` and the MAVLink port of the Pi
  link, for a PX4 that still has its factory system id (``--current-sysid``,
  default 1). QGC refuses a file saved for another system id, and PX4 shows
  a port's ``MAV_<n>_*`` / ``SER_*`` parameters only after that port was
  enabled and PX4 rebooted: load it, reboot.
- ``uav<k>.params``: every parameter, for the rebooted PX4 (system id k).

The table starts from the HIL one (:func:`sitl.hil.params.px4_params`: the
offboard-loss failsafe, the battery scaling, the attitude time constants,
which must be the same in simulation and in flight) and adds what only a real
quadrotor has: the serial or Ethernet port of the Raspberry Pi, an RC
transmitter with a kill switch, a geofence, the battery. Each value carries
its reason; the checklist prints them. See docs/bringup.md.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

__all__ = [
    "SERIAL_PORT_PARAMS",
    "FlightOptions",
    "Param",
    "checklist",
    "flight_params",
    "format_qgc",
    "main",
    "parse_qgc",
    "stream_budget",
]

#: parameters PX4 generates per board from its serial ports (``MAV_<n>_CONFIG`` from
#: the mavlink module's ``serial_config``, ``SER_<port>_BAUD`` from the board's ports):
#: a SITL build has neither, so they are checked by name here, not in its metadata
SERIAL_PORT_PARAMS = {"MAV_1_CONFIG", "SER_TEL2_BAUD", "MAV_2_CONFIG"}
#: PX4's port numbers (Tools/serial/generate_config.py): TELEM 2, Ethernet
_TELEM2, _ETHERNET = 102, 1000
#: QGC .params types: MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
_INT32, _REAL32 = 6, 9
#: the values of the HIL table (sitl.hil.params) that real flight uses unchanged
_SHARED = ("COM_OF_LOSS_T", "COM_OBL_RC_ACT", "COM_RCL_EXCEPT", "NAV_DLL_ACT", "MC_BAT_SCALE_EN",
           "MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P", "MPC_XY_P", "MPC_XY_VEL_P_ACC")
#: MAVLink 2 framing around a payload: 10-byte header + 2-byte checksum; signature 13
_MAV2_FRAME, _MAV2_SIGNATURE = 12, 13


@dataclass(frozen=True)
class Param:
    name: str
    value: int | float
    why: str

    @property
    def mav_type(self) -> int:
        return _INT32 if isinstance(self.value, int) else _REAL32

    def text(self) -> str:
        return str(self.value) if isinstance(self.value, int) else f"{self.value:g}"


@dataclass(frozen=True)
class FlightOptions:
    """Choices the agent configs do not hold (flags of ``fpr-deploy px4-params``)."""

    #: the Pi link: from the agent's ``link.url`` (``serial://`` → TELEM2, ``udp://`` → Ethernet)
    link: Literal["auto", "telem2", "ethernet"] = "auto"
    kill_channel: int = 5              # RC channel of the kill switch (RC_MAP_KILL_SW)
    fence_horizontal_m: float = 30.0   # GF_MAX_HOR_DIST from home
    fence_vertical_m: float = 10.0     # GF_MAX_VER_DIST from home
    land_speed_mps: float = 0.6        # MPC_LAND_SPEED (PX4's minimum in this version: 0.6)
    battery_cells: int = 3             # BAT1_N_CELLS (the thesis' quadrotors: 3-cell LiPo, Appendix B)
    #: the cell voltage MPC_THR_HOVER is computed at: a LiPo under hover load mid-flight
    hover_cell_v: float = 3.8
    #: the TELEM2 MAVLink rate, as a fraction of the line rate (baud / 10 bytes/s on 8N1)
    line_fraction: float = 0.8

    def __post_init__(self) -> None:
        if not 5 <= self.kill_channel <= 18:
            raise ValueError(f"--kill-channel {self.kill_channel}: must be 5..18 (1-4 are the sticks)")
        for flag, v in (("--fence-horizontal", self.fence_horizontal_m), ("--fence-vertical", self.fence_vertical_m)):
            if not (math.isfinite(v) and 0 < v <= 10000):
                raise ValueError(f"{flag} {v:g}: must be in (0, 10000] m (0 would turn the geofence off)")
        if not (math.isfinite(self.land_speed_mps) and 0.6 <= self.land_speed_mps <= 2.0):
            raise ValueError(f"--land-speed {self.land_speed_mps:g}: must be in [0.6, 2] m/s (PX4's minimum is 0.6)")
        if not (math.isfinite(self.hover_cell_v) and 3.0 <= self.hover_cell_v <= 4.35):
            raise ValueError(f"--hover-cell-v {self.hover_cell_v:g}: must be in [3.0, 4.35] V")
        if not 1 <= self.battery_cells <= 14:
            raise ValueError(f"--cells {self.battery_cells}: must be 1..14")
        if not 0.1 <= self.line_fraction <= 0.95:
            raise ValueError(f"line_fraction {self.line_fraction:g}: must be in [0.1, 0.95]")


def stream_budget(streams_hz: dict[str, float], signed: bool) -> float:
    """Bytes/s of the telemetry the agent asks its PX4 for (``link.streams_hz``), MAVLink 2
    frames at full payload length (an upper bound: PX4 trims trailing zeros)."""
    from pymavlink.dialects.v20 import common as mav

    total = 0.0
    for name, hz in streams_hz.items():
        cls = getattr(mav, f"MAVLink_{name.lower()}_message")
        total += hz * (cls.unpacker.size + _MAV2_FRAME + (_MAV2_SIGNATURE if signed else 0))
    return total


def _link_kind(url: str, opts: FlightOptions) -> tuple[str, object]:
    from onboard.link.url import SerialUrl, parse_url

    u = parse_url(url)
    if opts.link == "telem2" or (opts.link == "auto" and isinstance(u, SerialUrl)):
        return "telem2", u
    if isinstance(u, SerialUrl):
        raise ValueError(f"--link ethernet, but the agent's link.url is a serial port ({url})")
    if opts.link == "ethernet" or not u.host.startswith("127."):
        return "ethernet", u
    return "telem2-default", u   # a loopback SITL url: the field link is not configured yet


def _check_failsafe_design(fs, base: dict[str, float], source: str) -> None:
    """The agents' failsafe design against PX4's parameters (``failsafe_design_problems``,
    the rules the agent alerts on): ``ValueError`` naming the field of the first breach."""
    from onboard.runtime.config import failsafe_design_problems

    for field, why in failsafe_design_problems(fs, base)[:1]:
        value = getattr(fs, field.split(".", 1)[1])
        shown = f"{value:g}" if isinstance(value, float) else value
        raise ValueError(f"{source}: field '{field}' = {shown}: {why} (PX4's values: config/sitl.yaml autopilot)")


def flight_params(agent, base: dict[str, float], opts: FlightOptions, source: str = "agent config", *,
                  hover_thrust_n: float = math.nan) -> list[Param]:
    """The parameter table of one quadrotor for real flight.

    ``agent``: its :class:`onboard.runtime.config.AgentConfig`; ``base``: the HIL
    table :func:`sitl.hil.params.px4_params` of the same quadrotor (its shared
    values are taken as they are); ``hover_thrust_n``: its vertical share of the robot's
    weight [N] (:func:`sitl.hil.params.vertical_hover_thrust`), for ``MPC_THR_HOVER``
    (not set when NaN). Raise ``ValueError`` (one line naming the
    file and field) when the agent's own settings contradict PX4's.
    """
    from onboard.control.config import BatteryThrust
    from onboard.link.url import SerialUrl

    fs, link = agent.failsafe, agent.link
    if not 1 <= link.sysid <= 250:
        raise ValueError(f"{source}: field 'link.sysid' = {link.sysid}: PX4's MAV_SYS_ID must be 1..250")
    _check_failsafe_design(fs, base, source)
    p: list[Param] = [Param("MAV_SYS_ID", link.sysid,
                            "the system id the agent talks to (its `link.sysid`); one per quadrotor, so that "
                            "QGroundControl and the MAVLink routing tell them apart")]
    kind, url = _link_kind(link.url, opts)
    if kind.startswith("telem2"):
        baud = url.baud if isinstance(url, SerialUrl) else 921600
        rate = int(opts.line_fraction * baud / 10)
        need = stream_budget(link.streams_hz, link.signing_key is not None)
        if need > 0.5 * rate:
            raise ValueError(f"{source}: field 'link.streams_hz': the agent's streams need {need:.0f} B/s, more than "
                             f"half of what TELEM2 carries at {baud} baud ({rate} B/s): raise the baud or lower the rates")
        p += [
            Param("MAV_1_CONFIG", _TELEM2, "MAVLink instance 1 on TELEM 2, the Raspberry Pi's UART (PX4's companion port)"),
            Param("SER_TEL2_BAUD", baud, f"the baud of the agent's `link.url` ({link.url})"
                  if isinstance(url, SerialUrl) else "921600 baud; set the agent's `link.url` to "
                  "serial:///dev/ttyAMA0:921600 (it is a SITL address now)"),
            Param("MAV_1_MODE", 2, "Onboard: the stream set PX4 gives a companion computer (as PX4 SITL's offboard "
                  "link, where the agent is tested); the agent sets its own rates on top (`link.streams_hz`)"),
            Param("MAV_1_RATE", rate, f"{opts.line_fraction:.0%} of the line ({baud} / 10 B/s): the agent's streams need "
                  f"{need:.0f} B/s; 0 (PX4's default) would be baud / 20 and PX4 would slow every stream to fit"),
            Param("MAV_1_FORWARD", 0, "no forwarding onto the Pi link: QGroundControl's traffic stays on its own "
                  "link and does not eat the agent's bandwidth"),
        ]
    else:
        p += [
            Param("MAV_2_CONFIG", _ETHERNET, "MAVLink instance 2 on Ethernet (Pixhawk 5X/6X; the thesis found "
                  "Ethernet more robust than the serial port)"),
            Param("MAV_2_MODE", 2, "Onboard, as PX4 SITL's offboard link"),
            Param("MAV_2_RATE", 4000000, "4 MB/s, what PX4 SITL's offboard link uses: Ethernet is never the limit"),
            Param("MAV_2_UDP_PRT", 14580, "PX4 listens on UDP 14580 (the agent's `link.autopilot_address` port)"),
            Param("MAV_2_REMOTE_PRT", url.port, f"PX4 sends to the agent's port (`link.url` {link.url})"),
            Param("MAV_2_FORWARD", 0, "no forwarding onto the Pi link"),
        ]
    for name in _SHARED:
        v = base[name]
        shared = int(v) if name in ("COM_OBL_RC_ACT", "COM_RCL_EXCEPT", "NAV_DLL_ACT", "MC_BAT_SCALE_EN") else float(v)
        p.append(Param(name, shared, _SHARED_WHY[name].format(v=v, peer=fs.peer_lost_s, gcs=fs.gcs_lost_s)))
    p += [
        Param("COM_FAIL_ACT_T", 0.0, "no Hold before a failsafe action: with an RC transmitter PX4 otherwise holds "
              "5 s in Hold first (\"for the user to realize\"), one corner of the robot hovering while the others "
              "land (docs/failsafes.md: Hold keeps one corner up)"),
        Param("MPC_LAND_SPEED", float(opts.land_speed_mps), "AUTO.LAND's descent; every agent reads it from its own "
              "PX4 and descends at it in a failsafe landing, so all quadrotors go down together: the same on every "
              "quadrotor (0.6 m/s is PX4's minimum here; SITL flies 0.5)"),
        Param("COM_RC_IN_MODE", 0, "RC only: the safety pilot's transmitter (kill switch); a MAVLink joystick "
              "(QGroundControl's) cannot fly one quadrotor away from the others"),
        Param("RC_MAP_KILL_SW", opts.kill_channel, f"the kill switch on channel {opts.kill_channel}: motors off at "
              "once. Bind every quadrotor's receiver to the same transmitter model, so one switch stops the robot"),
        Param("COM_RC_OVERRIDE", 0, "sticks never take a quadrotor out of OFFBOARD (PX4's default does in auto "
              "modes): one quadrotor in Position mode tips the platform"),
        Param("RC_MAP_FLTMODE", 0, "no flight-mode switch: the agents choose the modes, together"),
        Param("NAV_RCL_ACT", 3, "RC lost outside OFFBOARD (on the ground, before take-off): Land"),
        Param("GF_ACTION", 5, "geofence breach: Land. The quadrotors cross the fence within a fraction of a second "
              "of each other; each agent sees its PX4 leave OFFBOARD in flight and lands the robot with it"),
        Param("GF_MAX_HOR_DIST", float(opts.fence_horizontal_m), "horizontal fence from home [m] (needs a global "
              "position: GPS; without one PX4 does not enforce it)"),
        Param("GF_MAX_VER_DIST", float(opts.fence_vertical_m), "vertical fence from home [m]"),
        Param("COM_LOW_BAT_ACT", 0, "critical battery: warn only. A battery failsafe lands one quadrotor alone; "
              "the batteries of the robot drain together: the operator lands it (`fpr-gcs`)"),
        Param("BAT1_N_CELLS", opts.battery_cells, "cells of the flight battery (PX4's charge estimate and warnings)"),
    ]
    if math.isfinite(hover_thrust_n):
        v = opts.battery_cells * opts.hover_cell_v
        f_max = BatteryThrust(agent.battery.a_f, agent.battery.b_f).f_max(v)
        if not 0 < hover_thrust_n < f_max:
            raise ValueError(f"{source}: field 'battery': f_max = {f_max:.1f} N at {v:.1f} V (a_f V + b_f, C.2) does "
                             f"not lift this quadrotor's share of the robot ({hover_thrust_n:.1f} N)")
        u = round(hover_thrust_n / f_max, 3)
        p.append(Param("MPC_THR_HOVER", u, f"this quadrotor's share of the robot's weight ({hover_thrust_n:.2f} N "
                       f"vertical at theta 45 deg) over f_max at {v:.1f} V ({f_max:.1f} N, C.2): a failsafe AUTO.LAND "
                       "starts from it (PX4 learns the hover thrust only above 1 m); at PX4's 0.5 it first climbed "
                       "0.2-0.4 m, the corners apart (docs/failsafes.md)"))
    names = [x.name for x in p]
    dup = sorted({n for n in names if names.count(n) > 1})
    assert not dup, dup
    return p


_SHARED_WHY = {
    "COM_OF_LOSS_T": "{v:g} s: with the agents' `failsafe.landing: autopilot` (the default) short, so a "
                     "quadrotor whose agent is gone is in AUTO.LAND before its leg swings and the others follow "
                     "after `failsafe.peer_lost_s` ({peer:g} s); with `offboard` longer than peer_lost_s "
                     "(docs/failsafes.md); as in SITL/HIL",
    "MPC_XY_P": "{v:g}, the top of PX4's range (default 0.95): in a failsafe AUTO.LAND every quadrotor holds its "
                "corner against the pull of its leg (docs/failsafes.md); unused in OFFBOARD flight; as in SITL/HIL",
    "MPC_XY_VEL_P_ACC": "{v:g}, the top of PX4's range (default 1.8), for the same reason as MPC_XY_P",
    "COM_OBL_RC_ACT": "offboard lost: Land (4), not Hold: a quadrotor whose agent is gone must not keep one corner up",
    "COM_RCL_EXCEPT": "RC loss ignored in OFFBOARD (4): one receiver out of range must not land one quadrotor "
                      "alone; the kill switch works while the RC link does",
    "NAV_DLL_ACT": "no GCS-loss action in PX4: the agents land the robot themselves after "
                   "`failsafe.gcs_lost_s` ({gcs:g} s) without teleop",
    "MC_BAT_SCALE_EN": "off: the agent already compensates the battery sag in the thrust it sends, "
                       "f_max = a_f V + b_f (thesis Appendix C, eq. (C.2), Table C.1, `fpr-calibrate-thrust`); "
                       "PX4 scaling it again would over-thrust as the battery drains (the agent alerts if it is 1)",
    "MC_ROLL_P": "1/tau of the thesis' attitude loop (3.39), as in SITL; tune PX4's rate gains on the real quadrotor",
    "MC_PITCH_P": "1/tau (3.39)",
    "MC_YAW_P": "1/tau (3.39)",
}


def format_qgc(params: list[Param], vehicle_id: int, title: str) -> str:
    """A QGroundControl parameter file: ``vehicle-id component-id name value type``,
    tab-separated, ``#`` comments (what QGC writes and reads)."""
    lines = [f"# {title}", "# Onboard parameters (fpr-deploy px4-params)", "#",
             "# Vehicle-Id Component-Id Name Value Type"]
    lines += [f"{vehicle_id}\t1\t{x.name}\t{x.text()}\t{x.mav_type}" for x in params]
    return "\n".join(lines) + "\n"


def parse_qgc(text: str, source: str = "params") -> tuple[int, dict[str, tuple[float, int]]]:
    """Read a parameter file as QGroundControl does (``ParameterManager::
    readParametersFromStream``): skip ``#`` lines, 5 tab-separated fields; QGC refuses
    a file whose vehicle id is not the vehicle's. Returns (vehicle id, name → (value, type))."""
    vid: int | None = None
    out: dict[str, tuple[float, int]] = {}
    for n, line in enumerate(text.splitlines(), 1):
        if not line or line.startswith("#"):
            continue
        f = line.split("\t")
        if len(f) != 5:
            raise ValueError(f"{source}:{n}: {len(f)} tab-separated fields, QGC expects 5")
        v, comp, name, value, typ = int(f[0]), int(f[1]), f[2], f[3], int(f[4])
        if vid is not None and v != vid:
            raise ValueError(f"{source}:{n}: vehicle id {v}, earlier lines {vid}")
        vid = v
        if comp != 1 or typ not in (_INT32, _REAL32) or not name or len(name) > 16:
            raise ValueError(f"{source}:{n}: component {comp}, type {typ}, name {name!r}")
        out[name] = (int(value) if typ == _INT32 else float(value), typ)
    if vid is None:
        raise ValueError(f"{source}: no parameter lines")
    return vid, out


def checklist(tables: dict[str, list[Param]], notes: list[str]) -> str:
    """Human-readable: the steps, then every parameter with each quadrotor's value and why."""
    names = list(tables)
    rows: dict[str, tuple[list[str], str]] = {}
    for q, table in tables.items():
        for x in table:
            vals, _ = rows.setdefault(x.name, ([""] * len(names), x.why))
            vals[names.index(q)] = x.text()
    out = ["# PX4 parameters for real flight (generated by `fpr-deploy px4-params`)", ""]
    if notes:
        out += ["**Check first:**", ""] + [f"- {n}" for n in notes] + [""]
    out += ["## Steps, per quadrotor", "",
            "1. QGroundControl, the Pixhawk on USB, **propellers off**. Airframe: Generic Quadcopter (X); "
            "calibrate sensors, radio (every receiver bound to the same transmitter model), ESCs, power module "
            "(the voltage the agent's thrust compensation reads); check the motor order and directions in "
            "Actuators.",
            "2. Parameters → Tools → Load from file → `<quad>-1-ports.params` (written for a PX4 still on system "
            "id 1; otherwise regenerate with `--current-sysid`). Reboot.",
            "3. Load `<quad>.params` (now the vehicle's system id is the quadrotor's). Reboot.",
            "4. Check in Parameters that each value below is set (QGroundControl lists what it skipped).",
            "5. Kill switch: arm on the bench (propellers off), flip the switch: the motors must stop on every "
            "quadrotor at once.",
            "6. Start the agent: it alerts if `MC_BAT_SCALE_EN` = 1, or if `COM_OF_LOSS_T`, `MPC_XY_P` or "
            "`MPC_XY_VEL_P_ACC` break its failsafe design (`fpr-gcs` shows alerts).",
            "", "## Parameters", "",
            "| parameter | " + " | ".join(names) + " | why |",
            "|---|" + "---|" * len(names) + "---|"]
    for name, (vals, why) in rows.items():
        out.append(f"| `{name}` | " + " | ".join(vals) + f" | {why} |")
    return "\n".join(out) + "\n"


def _agent_files(items: list[Path]) -> list[Path]:
    files: list[Path] = []
    for it in items:
        if it.is_dir():
            found = sorted(it.glob("uav*.yaml"))
            if not found:
                raise ValueError(f"--agents {it}: no uav*.yaml in this folder")
            files += found
        elif it.is_file():
            files.append(it)
        else:
            raise ValueError(f"--agents {it}: no such file or folder")
    return files


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fpr-deploy px4-params", description="PX4 parameters for real flight, one "
                                 "QGroundControl .params file per quadrotor and a checklist",
                                 epilog="See docs/bringup.md.")
    ap.add_argument("--agents", nargs="+", required=True, type=Path,
                    help="agent configs, or folders of uav*.yaml (e.g. config/agents/)")
    ap.add_argument("--out", required=True, type=Path, help="folder to write (created)")
    ap.add_argument("--sitl", default="config/sitl.yaml",
                    help="the simulator config whose autopilot settings real flight shares (COM_OF_LOSS_T, tau)")
    ap.add_argument("--link", choices=("auto", "telem2", "ethernet"), default="auto",
                    help="the Pi link (default: from each agent's link.url: serial → TELEM2, udp → Ethernet)")
    ap.add_argument("--kill-channel", type=int, default=5, help="RC channel of the kill switch (default %(default)s)")
    ap.add_argument("--fence-horizontal", type=float, default=30.0, help="geofence radius from home [m]")
    ap.add_argument("--fence-vertical", type=float, default=10.0, help="geofence height above home [m]")
    ap.add_argument("--land-speed", type=float, default=0.6, help="MPC_LAND_SPEED [m/s], the same on every quadrotor")
    ap.add_argument("--cells", type=int, default=3, help="battery cells (default %(default)s)")
    ap.add_argument("--hover-cell-v", type=float, default=3.8,
                    help="cell voltage under hover load MPC_THR_HOVER is computed at (default %(default)s V)")
    ap.add_argument("--current-sysid", type=int, default=1,
                    help="the system id the PX4 has before step 1 (its factory 1), for <quad>-1-ports.params")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from onboard.configfile import ConfigError
    from onboard.configpaths import resolve
    from onboard.link.url import UrlError
    from onboard.model import load_robot
    from onboard.runtime.config import load_agent_config
    from sitl.config import load_sitl_config
    from sitl.hil.params import px4_params, vertical_hover_thrust
    from tools.certs.pki import agent_cn

    try:
        opts = FlightOptions(link=args.link, kill_channel=args.kill_channel, fence_horizontal_m=args.fence_horizontal,
                             fence_vertical_m=args.fence_vertical, land_speed_mps=args.land_speed,
                             battery_cells=args.cells, hover_cell_v=args.hover_cell_v)
        if not 1 <= args.current_sysid <= 250:
            raise ValueError(f"--current-sysid {args.current_sysid}: must be 1..250")
        sitl_cfg = load_sitl_config(resolve(args.sitl))
        tables: dict[str, list[Param]] = {}
        notes: list[str] = []
        seen: dict[int, str] = {}
        for f in _agent_files(args.agents):
            agent = load_agent_config(f)
            robot = load_robot(agent.robot_config)
            if not 0 <= agent.agent < robot.n:
                raise ValueError(f"{f}: field 'agent' = {agent.agent}: the robot has agents 0..{robot.n - 1}")
            q = agent_cn(agent.agent)
            if q in tables:
                raise ValueError(f"{f}: field 'agent' = {agent.agent}: given twice")
            if agent.link.sysid in seen:
                raise ValueError(f"{f}: field 'link.sysid' = {agent.link.sysid}: also {seen[agent.link.sysid]}'s; "
                                 "every quadrotor needs its own MAV_SYS_ID")
            seen[agent.link.sysid] = q
            tables[q] = flight_params(agent, px4_params(robot, sitl_cfg, agent.agent, battery_from_sim=False),
                                      opts, str(f), hover_thrust_n=vertical_hover_thrust(robot, agent.agent))
            if _link_kind(agent.link.url, opts)[0] == "telem2-default":
                notes.append(f"{q}: `link.url` in {f} is {agent.link.url} (SITL): set it to "
                             "serial:///dev/ttyAMA0:921600 (TELEM2) or udp://:14540 (Ethernet) before deploying")
    except (ConfigError, UrlError, ValueError, OSError) as exc:
        print(f"fpr-deploy px4-params: {exc}", file=sys.stderr)
        return 2
    out = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
        for q, table in tables.items():
            sysid = next(int(x.value) for x in table if x.name == "MAV_SYS_ID")
            ports = [x for x in table if x.name == "MAV_SYS_ID" or x.name.endswith("_CONFIG")]
            (out / f"{q}-1-ports.params").write_text(format_qgc(
                ports, args.current_sysid, f"{q}: step 1 of 2 (system id and Pi port), for a PX4 on system id "
                f"{args.current_sysid}; reboot after loading"))
            (out / f"{q}.params").write_text(format_qgc(table, sysid, f"{q}: step 2 of 2, PX4 on system id {sysid}"))
        (out / "checklist.md").write_text(checklist(tables, notes))
    except OSError as exc:
        print(f"fpr-deploy px4-params: {out}: cannot write: {exc.strerror or exc}", file=sys.stderr)
        return 2
    for n in notes:
        print(f"fpr-deploy px4-params: note: {n}", file=sys.stderr)
    print(f"fpr-deploy px4-params: {len(tables)} quadrotor(s) -> {out}/ "
          f"({', '.join(f'{q}.params' for q in tables)}, checklist.md)")
    return 0
