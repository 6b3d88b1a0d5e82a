"""Start and stop real PX4 SITL instances for the simulator (one per quadrotor).

API (stable: the PX4 conformance suite imports it)::

    from sitl.hil.px4_sitl import Px4Build, Px4Sitl, Px4Error, default_build_spec

    with Px4Build.resolve("../shared/px4/px4_sitl.tar.gz") as build:   # or a dir, or None → $FPR_PX4
        with Px4Sitl(build, 3, params=[{"COM_OBL_RC_ACT": 4}] * 3) as px4:   # start()ed
            ...                          # the simulator accepts TCP tcp_port_base + i
            px4.wait_ready(60.0, step=lambda: sim.run(0.05))   # while the simulator runs
            ...
        # stop(): SIGTERM, then SIGKILL of each process group; no PX4 left

:class:`Px4Build` — ``resolve(spec)``: ``spec`` is a directory (an unpacked
``px4_sitl/`` of the shared tarball, a PX4 checkout's
``build/px4_sitl_default`` from ``make px4_sitl_default``, or a folder
holding either: ``bin/px4`` + ``etc/``), a ``.tar.gz`` (unpacked into a
temporary folder that :meth:`Px4Build.close` removes) or ``None`` (env
``FPR_PX4``). A missing or invalid build is a one-line :class:`Px4Error`.
:func:`default_build_spec` is what tests use: ``FPR_PX4``, else
``<repo>/../shared/px4/px4_sitl.tar.gz`` if it exists, else ``None``.

:class:`Px4Sitl` — quadrotor ``i`` (0-based) is one ``bin/px4 -d -i N``
process in ``workdir/inst{i}`` (its console in ``px4.log``), started
exactly as PX4's ``Tools/simulation/sitl_multiple_run.sh`` does
(``PX4_SIM_MODEL=none_iris``), with

* ``MAV_SYS_ID = 1 + i`` and ``params[i]`` applied at boot as
  ``PX4_PARAM_<NAME>=<value>`` (``ROMFS/px4fmu_common/init.d-posix/rcS``
  sets them after the airframe defaults);
* the simulator link on TCP ``tcp_port_base + i`` (PX4 is the client) and
  the offboard link bound to UDP ``mavlink_local_base + i`` sending to
  ``mavlink_remote_base + i`` (defaults 4560 / 14580 / 14540 + i: PX4's
  own). PX4 derives those ports from ``N`` in ``px4-rc.mavlinksim`` and
  ``px4-rc.mavlink``; rcS sources both through ``PATH`` ("user defined
  mavlink streams for instances can be in PATH"), so the launcher puts
  copies of the build's own two scripts, with ``$((4560+px4_instance))``
  etc. turned into overridable variables, first in ``PATH``;
* ``N`` (``px4_instance``), which also names PX4's machine-wide lock
  ``/tmp/px4_lock-N`` (an fcntl lock) and socket ``/tmp/px4-sock-N``: by
  default the lowest free numbers (taken again if another launcher won the
  race), so several launchers on one machine do not collide
  (``first_instance`` forces ``first_instance + i``); PX4's other links
  (GCS 18570 + N, payload 14280 + N: :attr:`Px4Instance.payload_port`) stay
  on N;
* the flight log off (``SDLOG_BACKEND=0``; ``SDLOG_MODE=-1`` does not stop
  the logger in this build) unless ``ulog=True``;
* ``PX4_SIM_SPEED_FACTOR`` if ``speed_factor`` is given (rcS then scales
  its loss timeouts; an explicit ``COM_OF_LOSS_T`` in ``params`` wins).

* ``after_boot`` shell commands, run on each instance once its startup
  script returned (e.g. :func:`origin_command` for motion capture only).

:meth:`Px4Sitl.wait_ready` returns once every instance is ready: commander
printed ``Ready for takeoff!`` (``Commander::checkAndInformReadyForTakeoff``:
it could arm for a takeoff — sensors, EKF2 aligned) *and* ``commander
check`` says ``Preflight check: OK`` (``vehicle_status.pre_flight_checks_pass``:
it can arm in its current mode — Hold, which also needs a global position).
PX4 needs the simulator's sensors for that, so the simulator must run
meanwhile: pass ``step``, or run it in another thread (:meth:`ready` is the
non-blocking poll). It raises a one-line :class:`Px4Error` on timeout
(naming the instance and why: never connected to the simulator, PX4's last
``Preflight Fail``, or cannot arm in its mode) and when an instance exits
(with the tail of its ``px4.log``). :meth:`alive` / :meth:`check` detect a
crash at any time; :meth:`command` runs a ``pxh>`` console command
(``px4-<module> --instance N ...``) and returns its output.

**Stop PX4 before (or together with) closing the simulator's TCP sockets**:
when the simulator closes first, PX4's ``sim_rcv`` threads spin at ~97 %
CPU (issue 15). :meth:`stop` sends SIGTERM to each process group, waits
``term_timeout_s``, then SIGKILLs what is left. An instance that never
connected to the simulator is SIGKILLed at once: PX4 blocked in
``simulator_mavlink``'s connect loop prints "PX4 Exiting..." on SIGTERM but
never exits (seen on this build). Each PX4 also gets ``PR_SET_PDEATHSIG``
= SIGKILL, so it dies with the Python process that started it (start it
from the main thread, or from a thread that outlives it).
"""

from __future__ import annotations

import ctypes
import fcntl
import logging
import math
import os
import re
import shutil
import signal
import subprocess
import tarfile
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

from sitl.demo_ports import port_free
from sitl.hil.link import HilError

log = logging.getLogger(__name__)

__all__ = ["REPO_ROOT", "SHARED_BUILD", "Px4Build", "Px4Error", "Px4Instance", "Px4Sitl", "default_build_spec"]

REPO_ROOT = Path(__file__).resolve().parents[2]
#: the prebuilt PX4 every developer and CI have (../shared/px4/README.md)
SHARED_BUILD = REPO_ROOT.parent / "shared" / "px4" / "px4_sitl.tar.gz"
ENV_BUILD = "FPR_PX4"
READY_MARK = "Ready for takeoff"  #: commander (SITL): once it could arm for AUTO.TAKEOFF
CONNECTED_MARK = "Simulator connected"  #: simulator_mavlink accepted by the simulator
BOOTED_MARK = "Startup script returned successfully"  #: rcS done: modules and MAVLink up
CHECK_OK = "Preflight check: OK"  #: `commander check`: it can arm in its current mode now
STARTED_MARK = "px4 starting."  #: printed after PX4 took its instance lock
BUSY_MARK = "PX4 server already running for instance"
_LOCK = "/tmp/px4_lock-{}"  #: PX4 posix main: one fcntl lock per instance number
_PARAM_NAME = re.compile(r"[A-Z][A-Z0-9_]{0,15}")  #: PX4 names: 16 characters at most
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_PORT_EXPR = re.compile(r"\$\(\((\d+)\+px4_instance\)\)")
#: port bases in PX4's scripts that the launcher sets per instance
SIM_TCP, MAV_LOCAL, MAV_REMOTE = 4560, 14580, 14540
PAYLOAD_LOCAL = 14280  #: px4-rc.mavlink's payload link (left at 14280 + N)


class Px4Error(HilError):
    """A PX4 build or SITL instance problem, with a one-line message."""


def default_build_spec() -> str | None:
    """``$FPR_PX4``, else the shared build ``<repo>/../shared/px4/px4_sitl.tar.gz`` if it exists."""
    env = os.environ.get(ENV_BUILD, "").strip()
    if env:
        return env
    return str(SHARED_BUILD) if SHARED_BUILD.is_file() else None


def _build_root(d: Path) -> Path | None:
    """``d`` itself, ``d/px4_sitl`` or ``d/build/px4_sitl_default`` if it holds ``bin/px4`` + ``etc/``."""
    for c in (d, d / "px4_sitl", d / "build" / "px4_sitl_default"):
        if (c / "bin" / "px4").is_file() and (c / "etc").is_dir():
            return c
    return None


@dataclass
class Px4Build:
    """A PX4 SITL build: ``root/bin/px4`` and ``root/etc`` (``make px4_sitl_default`` output)."""

    root: Path
    source: str  #: what was given to :meth:`resolve`
    _tmp: Path | None = field(default=None, repr=False)  #: unpacked tarball, removed by close()

    @property
    def px4(self) -> Path:
        return self.root / "bin" / "px4"

    @property
    def etc(self) -> Path:
        return self.root / "etc"

    @classmethod
    def resolve(cls, spec: str | os.PathLike[str] | None = None) -> Px4Build:
        """The build named by ``spec`` (dir, ``.tar.gz``, or None → ``$FPR_PX4``); one-line error otherwise."""
        if spec is None or not str(spec).strip():
            spec = os.environ.get(ENV_BUILD, "").strip()
            if not spec:
                raise Px4Error(f"no PX4 build given (--px4 DIR|TAR.GZ or {ENV_BUILD}; the shared one is {SHARED_BUILD})")
        text = str(spec)
        p = Path(text).expanduser()
        if not p.exists():
            raise Px4Error(f"PX4 build {text}: no such file or directory")
        if p.is_dir():
            root = _build_root(p)
            if root is None:
                raise Px4Error(f"PX4 build {text}: no bin/px4 and etc/ in it (nor in px4_sitl/ or "
                               f"build/px4_sitl_default/); give an unpacked px4_sitl/ or `make px4_sitl_default` output")
            return cls(root.resolve(), text)._checked()
        if not (p.name.endswith((".tar.gz", ".tgz"))):
            raise Px4Error(f"PX4 build {text}: not a directory or a .tar.gz")
        tmp = Path(tempfile.mkdtemp(prefix="fpr-px4-build-"))
        try:
            with tarfile.open(p, "r:gz") as tf:
                tf.extractall(tmp, filter="data")
            root = _build_root(tmp) or next((r for c in sorted(tmp.iterdir()) if c.is_dir()
                                             for r in [_build_root(c)] if r is not None), None)
            if root is None:
                raise Px4Error(f"PX4 build {text}: the archive holds no bin/px4 and etc/")
            return cls(root, text, tmp)._checked()
        except (tarfile.TarError, EOFError, OSError) as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            if isinstance(exc, Px4Error):
                raise
            raise Px4Error(f"PX4 build {text}: cannot unpack ({exc})") from None
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def _checked(self) -> Px4Build:
        if not os.access(self.px4, os.X_OK):
            self.close()
            raise Px4Error(f"PX4 build {self.source}: {self.px4} is not executable")
        if not (self.etc / "init.d-posix" / "rcS").is_file():
            self.close()
            raise Px4Error(f"PX4 build {self.source}: no etc/init.d-posix/rcS (not a posix SITL build)")
        return self

    def airframe(self, model: str) -> Path:
        """The airframe file of ``PX4_SIM_MODEL=model`` (e.g. ``10016_none_iris``)."""
        found = sorted((self.etc / "init.d-posix" / "airframes").glob(f"*_{model}"))
        found = [f for f in found if re.fullmatch(rf"\d+_{re.escape(model)}", f.name)]
        if not found:
            raise Px4Error(f"PX4 build {self.source}: no airframe '{model}' in etc/init.d-posix/airframes")
        return found[0]

    def close(self) -> None:
        """Remove the unpacked tarball (a directory build is left alone)."""
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class Px4Instance:
    """One PX4 SITL process: quadrotor ``index`` as PX4 instance ``px4_instance``."""

    index: int
    px4_instance: int
    sysid: int
    tcp_port: int  #: the simulator listens, PX4 connects
    mavlink_local_port: int  #: PX4's offboard link binds this UDP port
    mavlink_remote_port: int  #: ... and sends to this one (the agent's)
    workdir: Path
    proc: subprocess.Popen | None = None
    started_at: float = 0.0  #: monotonic
    connected_at: float | None = None
    booted_at: float | None = None
    takeoff_ready_at: float | None = None  #: "Ready for takeoff!" seen
    ready_at: float | None = None  #: ... and `commander check` OK
    last_fail: str = ""  #: PX4's last "Preflight Fail: ..." line
    unknown_params: list[str] = field(default_factory=list)
    _offset: int = 0
    _partial: bytes = b""
    _tail: list[str] = field(default_factory=list)
    _todo: list[tuple[str, ...]] = field(default_factory=list)  #: after-boot shell commands still to run
    _job: subprocess.Popen | None = None  #: the px4-<module> client running now
    _job_args: tuple[str, ...] = ()
    _job_t: float = 0.0
    _job_end: float = 0.0

    @property
    def log_path(self) -> Path:
        return self.workdir / "px4.log"

    @property
    def payload_port(self) -> int:
        """UDP port of PX4's payload MAVLink link (``px4-rc.mavlink``: 14280 + N): where the
        simulator sends the plant's battery (``sitl.hil.client.Px4Client.battery_port``)."""
        return PAYLOAD_LOCAL + self.px4_instance

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    @property
    def boot_to_ready_s(self) -> float | None:
        """Wall time from process start to ready (``Ready for takeoff!`` and ``commander check`` OK)."""
        return None if self.ready_at is None else self.ready_at - self.started_at

    def scan(self) -> list[str]:
        """Read the new lines of ``px4.log`` and update the state marks; returns them."""
        try:
            with open(self.log_path, "rb") as f:
                f.seek(self._offset)
                data = f.read()
        except OSError:
            return []
        self._offset += len(data)
        data = self._partial + data
        *lines, self._partial = data.split(b"\n")
        out = [_ANSI.sub("", ln.decode("utf-8", "replace")).rstrip() for ln in lines]
        now = time.monotonic()
        for ln in out:
            if not ln.strip():
                continue
            self._tail = (self._tail + [ln.strip()])[-6:]
            if self.connected_at is None and CONNECTED_MARK in ln:
                self.connected_at = now
            elif self.booted_at is None and BOOTED_MARK in ln:
                self.booted_at = now
            elif self.takeoff_ready_at is None and READY_MARK in ln:
                self.takeoff_ready_at = now
            elif "Preflight Fail" in ln:
                self.last_fail = ln.split("]", 1)[-1].strip()
            m = re.search(r"Parameter (\w+) not found", ln)
            if m:
                self.unknown_params.append(m.group(1))
        return out

    def tail(self, n: int = 3) -> str:
        self.scan()
        return " | ".join(self._tail[-n:]) or "(px4.log empty)"


def origin_command(hil) -> tuple[str, ...]:
    """``commander set_ekf_origin LAT LON 0`` at the simulator's home (``HilConfig``).

    With motion capture only (no GPS), EKF2 then has a global position, which PX4 needs to
    arm in Hold, its mode before OFFBOARD (``Commander::custom_command`` ``set_ekf_origin``
    → ``Ekf::setEkfGlobalOrigin``). The origin altitude is 0, not ``home_alt_m``: once EKF2
    holds an altitude reference of its own (0), a different one *moves* the local frame
    (``resetVerticalPositionTo(alt_ref - current_alt)``) — with 488 m, PX4's local z read
    −488 m in one run of three. PX4's global altitudes are then heights above the origin.
    """
    return ("commander", "set_ekf_origin", f"{hil.home_lat_deg:.9f}", f"{hil.home_lon_deg:.9f}", "0")


def _format_value(v: float) -> str:
    f = float(v)
    if not math.isfinite(f):
        raise Px4Error(f"PX4 parameter value {v!r} is not finite")
    return str(int(f)) if f.is_integer() else repr(f)


def _lock_free(n: int) -> bool:
    """Whether PX4 instance number ``n`` is free (nobody holds the fcntl lock of /tmp/px4_lock-n)."""
    try:
        fd = os.open(_LOCK.format(n), os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        return False
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.lockf(fd, fcntl.LOCK_UN)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


_libc = ctypes.CDLL(None, use_errno=True)
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # runs in the child between fork and exec
    _libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


class Px4Sitl:
    """``n`` PX4 SITL processes, quadrotor ``i`` ↔ sysid ``1 + i``, ports ``base + i`` (module docstring)."""

    def __init__(
        self,
        build: Px4Build,
        instances: int,
        *,
        params: Sequence[Mapping[str, float]] | Mapping[str, float] | None = None,
        workdir: str | os.PathLike[str] | None = None,
        tcp_port_base: int = SIM_TCP,
        mavlink_local_base: int = MAV_LOCAL,
        mavlink_remote_base: int = MAV_REMOTE,
        sysid_base: int = 1,
        first_instance: int | None = None,
        speed_factor: float | None = None,
        ulog: bool = False,
        model: str = "none_iris",
        env: Mapping[str, str] | None = None,
        term_timeout_s: float = 5.0,
        keep_workdir: bool = False,
        after_boot: Sequence[Sequence[str]] = (),
    ) -> None:
        if instances < 1:
            raise Px4Error(f"PX4 SITL: {instances} instances requested (at least 1)")
        self.build = build
        self.n = int(instances)
        if params is None:
            plist: list[Mapping[str, float]] = [{} for _ in range(self.n)]
        elif isinstance(params, Mapping):
            plist = [params] * self.n
        else:
            plist = list(params)
            if len(plist) != self.n:
                raise Px4Error(f"PX4 SITL: {len(plist)} parameter sets for {self.n} instances")
        self.params = [self._checked_params(p) for p in plist]
        for name, base in (("tcp_port_base", tcp_port_base), ("mavlink_local_base", mavlink_local_base),
                           ("mavlink_remote_base", mavlink_remote_base)):
            if not 1 <= base <= 65535 - self.n:
                raise Px4Error(f"PX4 SITL: {name} {base} out of range 1..{65535 - self.n}")
        if speed_factor is not None and not (math.isfinite(speed_factor) and speed_factor > 0):
            raise Px4Error(f"PX4 SITL: speed_factor {speed_factor!r} must be > 0")
        self.tcp_port_base, self.mavlink_local_base, self.mavlink_remote_base = tcp_port_base, mavlink_local_base, mavlink_remote_base
        self.sysid_base = sysid_base
        self.first_instance = first_instance
        self.speed_factor = speed_factor
        self.ulog = ulog
        self.model = model
        self.extra_env = dict(env or {})
        self.term_timeout_s = term_timeout_s
        self.after_boot = [tuple(str(a) for a in c) for c in after_boot]
        for c in self.after_boot:
            if not c or not re.fullmatch(r"[a-z0-9_]+", c[0]):
                raise Px4Error(f"PX4 SITL: after-boot command {' '.join(c)!r}: expected a PX4 module name first")
        self._own_workdir = workdir is None and not keep_workdir
        self.workdir = Path(workdir) if workdir is not None else None
        self.instances: list[Px4Instance] = []
        self._logs: list = []
        self._stopped = False

    @staticmethod
    def _checked_params(p: Mapping[str, float]) -> dict[str, str]:
        out = {}
        for k, v in p.items():
            if not _PARAM_NAME.fullmatch(str(k)):
                raise Px4Error(f"PX4 parameter name {k!r}: expected upper-case letters, digits, '_' (16 at most)")
            try:
                out[str(k)] = _format_value(v)
            except (TypeError, ValueError):
                raise Px4Error(f"PX4 parameter {k}: value {v!r} is not a number") from None
        return out

    # -- start --------------------------------------------------------------------
    def _port_overrides(self, where: Path) -> Path:
        """Copies of the build's px4-rc.mavlinksim / px4-rc.mavlink with overridable port bases."""
        where.mkdir(parents=True, exist_ok=True)
        need = {"px4-rc.mavlinksim": (SIM_TCP,), "px4-rc.mavlink": (MAV_LOCAL, MAV_REMOTE)}
        for name, bases in need.items():
            src = self.build.etc / "init.d-posix" / name
            try:
                text = src.read_text()
            except OSError as exc:
                raise Px4Error(f"PX4 build {self.build.source}: cannot read {src} ({exc.strerror})") from None
            found = {int(b) for b in _PORT_EXPR.findall(text)}
            missing = [b for b in bases if b not in found]
            if missing:
                raise Px4Error(f"PX4 build {self.build.source}: {name} has no $(({missing[0]}+px4_instance)); "
                               f"cannot set its ports")
            text = _PORT_EXPR.sub(lambda m: f"${{FPR_PX4_PORT_{m[1]}:-$(({m[1]}+px4_instance))}}", text)
            # PX4 shares one remote port above instance 9: keep ours
            text = text.replace("udp_offboard_port_remote=14549", f"udp_offboard_port_remote=${{FPR_PX4_PORT_{MAV_REMOTE}:-14549}}")
            (where / name).write_text(text)
        return where

    def _number(self, i: int, taken: set[int]) -> int:
        """PX4 instance number of quadrotor ``i``: ``first_instance + i``, else the lowest free one."""
        if self.first_instance is not None:
            return self.first_instance + i
        for k in range(256):
            if k not in taken and _lock_free(k):
                return k
        raise Px4Error("PX4 SITL: no free PX4 instance number in 0..255 (every /tmp/px4_lock-N is held)")

    def start(self) -> Px4Sitl:
        """Start every instance (returns once each has taken its instance lock); one-line error otherwise."""
        if self.instances:
            return self
        self.build.airframe(self.model)
        for i in range(self.n):
            port = self.mavlink_local_base + i
            if not port_free("udp", port):
                raise Px4Error(f"PX4 SITL quadrotor {i}: udp 127.0.0.1:{port} is in use (another PX4 or "
                               f"autopilot on the offboard port?)")
        if self.workdir is None:
            self.workdir = Path(tempfile.mkdtemp(prefix="fpr-px4-"))
        self.workdir.mkdir(parents=True, exist_ok=True)
        overrides = self._port_overrides(self.workdir / "rc")
        try:
            taken: set[int] = set()
            for i in range(self.n):
                for _attempt in range(10):
                    number = self._number(i, taken)
                    taken.add(number)
                    inst = self._spawn(i, number, overrides)
                    if self._started(inst):
                        self.instances.append(inst)
                        break
                    if self.first_instance is not None:
                        raise Px4Error(f"PX4 SITL quadrotor {i}: PX4 instance {number} is already running "
                                       f"(/tmp/px4_lock-{number} is held by another PX4 on this machine)")
                    # else another launcher took the number between our check and PX4's: next one
                else:
                    raise Px4Error(f"PX4 SITL quadrotor {i}: no free PX4 instance number after 10 tries")
        except BaseException:
            self.stop()
            raise
        log.info("PX4 SITL: %s", ", ".join(f"quadrotor {x.index} = px4 -i {x.px4_instance} (pid {x.pid}, tcp {x.tcp_port}, "
                                          f"udp {x.mavlink_local_port}->{x.mavlink_remote_port})" for x in self.instances))
        return self

    def _spawn(self, i: int, number: int, overrides: Path) -> Px4Instance:
        assert self.workdir is not None
        wd = self.workdir / f"inst{i}"
        shutil.rmtree(wd, ignore_errors=True)
        wd.mkdir(parents=True)
        inst = Px4Instance(i, number, self.sysid_base + i, self.tcp_port_base + i, self.mavlink_local_base + i,
                           self.mavlink_remote_base + i, wd)
        env = dict(os.environ)
        env.update({
            "PX4_SIM_MODEL": self.model,
            "PATH": f"{overrides}{os.pathsep}{self.build.root / 'bin'}{os.pathsep}{env.get('PATH', '/usr/bin:/bin')}",
            f"FPR_PX4_PORT_{SIM_TCP}": str(inst.tcp_port),
            f"FPR_PX4_PORT_{MAV_LOCAL}": str(inst.mavlink_local_port),
            f"FPR_PX4_PORT_{MAV_REMOTE}": str(inst.mavlink_remote_port),
            "PX4_PARAM_MAV_SYS_ID": str(inst.sysid),
        })
        if self.speed_factor is not None:
            env["PX4_SIM_SPEED_FACTOR"] = _format_value(self.speed_factor)
        env.update(self.extra_env)
        env.update({f"PX4_PARAM_{k}": v for k, v in self.params[i].items()})
        env["PX4_PARAM_SDLOG_BACKEND"] = "1" if self.ulog else "0"  # ulog decides, whatever params say
        logf = open(inst.log_path, "wb")  # noqa: SIM115 - PX4 writes it until stop() closes it
        self._logs.append(logf)
        try:
            inst.proc = subprocess.Popen(
                [str(self.build.px4), "-d", "-i", str(number), "-w", str(wd), str(self.build.etc)],
                cwd=wd, env=env, stdin=subprocess.DEVNULL, stdout=logf, stderr=subprocess.STDOUT,
                start_new_session=True, preexec_fn=_die_with_parent,  # noqa: PLW1509 - prctl only
            )
        except OSError as exc:
            raise Px4Error(f"PX4 SITL quadrotor {i}: cannot start {self.build.px4}: {exc.strerror or exc}") from None
        inst.started_at = time.monotonic()
        inst._todo = list(self.after_boot)
        return inst

    def _started(self, inst: Px4Instance, timeout_s: float = 10.0) -> bool:
        """True once PX4 took its instance lock, False if the number is taken; error if it died."""
        assert inst.proc is not None
        deadline = time.monotonic() + timeout_s
        while True:
            inst.scan()
            rc = inst.proc.poll()
            if rc is not None:
                inst.scan()
            if any(BUSY_MARK in t for t in inst._tail):
                self._reap(inst)
                return False
            if any(STARTED_MARK in t for t in inst._tail):
                return True
            if rc is not None:
                raise Px4Error(f"PX4 SITL quadrotor {inst.index}: px4 exited with code {rc} at start: {inst.tail()}")
            if time.monotonic() > deadline:
                raise Px4Error(f"PX4 SITL quadrotor {inst.index}: px4 printed nothing for {timeout_s:g} s: {inst.tail()}")
            time.sleep(0.005)

    # -- state ------------------------------------------------------------------------
    def alive(self) -> bool:
        """Every instance still running."""
        return bool(self.instances) and all(x.proc is not None and x.proc.poll() is None for x in self.instances)

    def check(self) -> None:
        """Raise a one-line :class:`Px4Error` if an instance exited (with the tail of its px4.log)."""
        for x in self.instances:
            rc = None if x.proc is None else x.proc.poll()
            if x.proc is None or rc is not None:
                why = f"killed by {signal.Signals(-rc).name}" if rc is not None and rc < 0 else f"exited with code {rc}"
                raise Px4Error(f"PX4 SITL quadrotor {x.index} (px4 -i {x.px4_instance}, pid {x.pid}) {why}: {x.tail()}")

    def _client(self, module: str) -> Path:
        """``bin/px4-<module>`` (PX4's shell client: PX4 main acts as client when called px4-*)."""
        exe = self.build.root / "bin" / f"px4-{module}"
        if not exe.exists():
            assert self.workdir is not None
            exe = self.workdir / "rc" / f"px4-{module}"
            if not exe.exists():
                exe.symlink_to(self.build.px4)
        return exe

    def command(self, i: int, module: str, *args: str, timeout_s: float = 5.0) -> str:
        """Run ``px4-<module> args`` on quadrotor ``i``'s PX4 shell (like the ``pxh>`` console); its output.

        Only for commands that return at once (``param show``, ``listener``, ``commander check``...):
        PX4 runs in lockstep, so one that waits for PX4 time blocks until the simulator steps.
        """
        x = self.instances[i]
        try:
            r = subprocess.run([str(self._client(module)), "--instance", str(x.px4_instance), *args],
                               check=False, capture_output=True, text=True, timeout=timeout_s, start_new_session=True)
        except subprocess.TimeoutExpired:
            raise Px4Error(f"PX4 SITL quadrotor {i}: `{module} {' '.join(args)}` did not return within "
                           f"{timeout_s:g} s") from None
        return _ANSI.sub("", r.stdout + r.stderr)

    def _service(self, x: Px4Instance) -> None:
        """Advance quadrotor ``x``'s shell jobs: after-boot commands, then `commander check` until OK."""
        now = time.monotonic()
        if x._job is not None:
            if x._job.poll() is None:
                if now - x._job_t > 10.0:
                    self._kill_job(x)
                    raise Px4Error(f"PX4 SITL quadrotor {x.index}: `{' '.join(x._job_args)}` did not return "
                                   f"within 10 s")
                return
            out = _ANSI.sub("", x._job.communicate()[0] or "")
            rc, args = x._job.returncode, x._job_args
            x._job, x._job_end = None, now
            if args[:2] == ("commander", "check"):
                if CHECK_OK in out:
                    x.ready_at = now
            elif rc != 0:
                last = [ln.strip() for ln in out.splitlines() if ln.strip()][-1:] or [f"exit code {rc}"]
                raise Px4Error(f"PX4 SITL quadrotor {x.index}: after-boot command `{' '.join(args)}` failed: {last[0]}")
        if x.booted_at is None or x.proc is None or x.proc.poll() is not None:
            return
        if x._todo:
            self._launch(x, x._todo.pop(0))
        elif x.takeoff_ready_at is not None and x.ready_at is None and now - x._job_end >= 0.2:
            self._launch(x, ("commander", "check"))

    def _launch(self, x: Px4Instance, args: tuple[str, ...]) -> None:
        x._job_args, x._job_t = args, time.monotonic()
        x._job = subprocess.Popen([str(self._client(args[0])), "--instance", str(x.px4_instance), *args[1:]],
                                  stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, start_new_session=True)

    @staticmethod
    def _kill_job(x: Px4Instance) -> None:
        if x._job is not None:
            try:
                os.killpg(x._job.pid, signal.SIGKILL)
            except OSError:
                pass
            x._job.wait()
            x._job = None

    def ready(self) -> list[bool]:
        """Per instance: ready = ``Ready for takeoff!`` printed (EKF2 aligned, sensors and estimator
        checks pass: ``Commander::checkAndInformReadyForTakeoff``) and ``commander check`` OK
        (``vehicle_status.pre_flight_checks_pass``: it can arm in its current mode, e.g. Hold, which
        needs a global position). Non-blocking: call it repeatedly while the simulator runs."""
        for x in self.instances:
            x.scan()
            self._service(x)
        return [x.ready_at is not None for x in self.instances]

    def wait_ready(self, timeout_s: float = 60.0, step: Callable[[], object] | None = None,
                   poll_s: float = 0.05) -> list[float]:
        """Block until every instance is ready (module docstring); returns the boot-to-ready wall times [s].

        ``step()`` is called between polls (e.g. ``lambda: sim.run(0.05)``) when the
        simulator runs in this thread; without it the call sleeps ``poll_s``.
        """
        if not self.instances:
            raise Px4Error("PX4 SITL: wait_ready() before start()")
        deadline = time.monotonic() + timeout_s
        while True:
            self.check()
            if all(self.ready()):
                return [float(x.boot_to_ready_s or 0.0) for x in self.instances]
            if time.monotonic() > deadline:
                break
            if step is not None:
                step()
            else:
                time.sleep(poll_s)
        late = [x for x in self.instances if x.ready_at is None]
        x = late[0]
        if x.connected_at is None:
            why = f"never connected to the simulator on tcp 127.0.0.1:{x.tcp_port} (is the simulator running?)"
        elif x.last_fail:
            why = f"last: {x.last_fail}"
        elif x.takeoff_ready_at is not None:
            why = "'Ready for takeoff' but `commander check` never OK (cannot arm in its current mode)"
        else:
            why = f"no 'Ready for takeoff' yet; px4.log: {x.tail(2)}"
        names = ", ".join(str(y.index) for y in late)
        raise Px4Error(f"PX4 SITL quadrotor{'s' if len(late) > 1 else ''} {names} not ready within {timeout_s:g} s: "
                       f"quadrotor {x.index} {why}")

    # -- stop -------------------------------------------------------------------------
    def _reap(self, inst: Px4Instance, sig: int = signal.SIGKILL) -> None:
        if inst.proc is None:
            return
        try:
            os.killpg(inst.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            inst.proc.wait(5.0)
        except subprocess.TimeoutExpired:  # pragma: no cover - SIGKILL is not ignorable
            log.error("PX4 pid %d did not die on SIGKILL", inst.proc.pid)

    def stop(self) -> None:
        """SIGTERM every process group, SIGKILL what is left after ``term_timeout_s``; idempotent."""
        procs = [x for x in self.instances if x.proc is not None]
        for x in self.instances:
            self._kill_job(x)
        for x in procs:
            x.scan()
            if x.proc.poll() is None:
                sig = signal.SIGTERM if x.connected_at is not None else signal.SIGKILL
                try:
                    os.killpg(x.proc.pid, sig)
                except (ProcessLookupError, PermissionError):
                    pass
        deadline = time.monotonic() + self.term_timeout_s
        for x in procs:
            try:
                x.proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("PX4 quadrotor %d (pid %d) ignored SIGTERM for %.1f s: SIGKILL", x.index, x.proc.pid,
                            self.term_timeout_s)
            self._reap(x)  # the rest of its process group, if any
        for f in self._logs:
            f.close()
        self._logs.clear()
        if self._own_workdir and self.workdir is not None and not self._stopped:
            shutil.rmtree(self.workdir, ignore_errors=True)
        self._stopped = True

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
