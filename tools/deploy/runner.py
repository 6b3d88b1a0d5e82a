"""The two-phase deployment: stage on every Pi, then activate (with rollback)."""

from __future__ import annotations

import asyncio
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Awaitable, Callable

import yaml

from .config import CredentialOptions, DeployConfig, HostSpec
from .liveliness import LivelinessChecker, make_checker
from .remote import ConnectError, DryRunRemote, Remote, connect_ssh
from .unit import render_unit

__all__ = ["AgentBundle", "HostResult", "DeployReport", "deploy", "preflight", "PreflightError"]

RemoteFactory = Callable[[DeployConfig, HostSpec], Awaitable[Remote]]
_CMD_KEYS = ("unit", "unit_path", "remote_dir", "name", "index", "robot", "host")


class PreflightError(ValueError):
    """Bad local input found before touching any Pi (one line)."""


class StepFailed(RuntimeError):
    def __init__(self, step: str, reason: str) -> None:
        self.step, self.reason = step, reason
        super().__init__(f"{step}: {reason}")


@dataclass
class HostResult:
    name: str
    release: str = ""
    staged: bool = False
    activated: bool = False
    alive: bool = False
    failed_step: str | None = None
    error: str | None = None
    previous: str | None = None
    rolled_back: bool | None = None      # None: not attempted
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.staged and self.activated and self.alive and self.error is None

    def line(self, dry_run: bool = False) -> str:
        if dry_run:
            return f"{self.name}: would be updated to release {self.release}"
        if self.ok:
            return f"{self.name}: OK, running release {self.release} ({'; '.join(self.notes) or 'alive'})"
        where = f"failed at '{self.failed_step}': {self.error}" if self.error else ""
        if not self.staged:
            state = "NOT updated (staging failed; its current release is unchanged)"
        elif not self.activated and self.failed_step is None:
            state = f"NOT updated: release {self.release} staged but not activated (its current release is unchanged)"
        elif self.rolled_back:
            state = f"ROLLED BACK to {self.previous}"
        elif self.rolled_back is False:
            state = f"HALF-UPDATED: on release {self.release}, not confirmed alive, rollback impossible"
        else:
            state = f"on release {self.release}, not confirmed alive"
        return f"{self.name}: {state}{' - ' + where if where else ''}"


@dataclass
class DeployReport:
    release: str
    hosts: list[HostResult]
    dry_run: bool = False

    @property
    def ok(self) -> bool:
        return all(h.ok for h in self.hosts)

    def summary(self) -> str:
        head = "DRY RUN - nothing was changed" if self.dry_run else (
            f"deployment of {self.release}: " + ("OK on every host" if self.ok else "INCOMPLETE"))
        return "\n".join([head] + [f"  {h.line(self.dry_run)}" for h in self.hosts])


def _q(path: str) -> str:
    """Shell-quote a path, keeping a leading $HOME expandable (dry run)."""
    if path.startswith("$HOME/"):
        return '"$HOME"/' + shlex.quote(path[6:])
    return shlex.quote(path)


def _expand(path: str, home: str) -> str:
    if path == "~" or path.startswith("~/"):
        return home + path[1:]
    return path


@dataclass
class _Paths:
    remote_dir: str
    release: str
    rel: str
    venv: str
    config: str
    current: str
    unit_dir: str
    unit_path: str
    wheel: str


def _paths(cfg: DeployConfig, host: HostSpec, home: str, release: str, wheel_name: str) -> _Paths:
    rd = _expand(host.remote_dir or cfg.remote_dir, home).rstrip("/")
    rel = f"{rd}/releases/{release}"
    ud = _expand(cfg.service.unit_directory.format(remote_dir=rd, name=host.name, index=host.index,
                                                   home=home), home).rstrip("/")
    return _Paths(rd, release, rel, f"{rel}/venv", f"{rel}/agent.yaml", f"{rd}/current", ud,
                  f"{ud}/{cfg.service.unit_name}", f"{rel}/{wheel_name}")


@dataclass
class AgentBundle:
    """What one Pi gets besides the wheel: its agent config and the files it names."""

    text: str
    files: list[tuple[Path, str]] = field(default_factory=list)   # (local path, path in the release)
    #: bus / MAVLink credentials: (local path, absolute remote path, mode)
    creds: list[tuple[Path, str, int]] = field(default_factory=list)
    agent: object | None = None          # the validated AgentConfig, if the runtime is importable


def _agent_bundle(h: HostSpec, p: Path, text: str, data: dict, root: Path) -> AgentBundle:
    """Validate as the agent's own AgentConfig; collect relative robot/gains configs."""
    try:
        from onboard.configfile import ConfigError, convert
        from onboard.runtime.config import AgentConfig
    except ImportError:  # agent runtime not available: YAML check only
        return AgentBundle(text)
    try:
        acfg = convert(data, AgentConfig, str(p))
    except ConfigError as exc:
        raise PreflightError(f"{h.name}: agent config {exc}") from None
    if acfg.agent != h.index:
        raise PreflightError(f"{h.name}: agent config {p} is for agent {acfg.agent}, "
                             f"but the host's index is {h.index}")
    files = []
    for name in ("robot_config", "gains_config"):
        ref = getattr(acfg, name)
        if ref is None or Path(ref).is_absolute():
            continue   # absolute paths must already exist on the Pi
        local = next((c for c in (p.parent / ref, root / ref, Path.cwd() / ref) if c.is_file()), None)
        if local is None:
            raise PreflightError(f"{h.name}: agent config {p}: field '{name}' = {ref!r}: file not "
                                 f"found next to it or in {root}")
        if ".." in Path(ref).parts:
            raise PreflightError(f"{h.name}: agent config {p}: field '{name}' = {ref!r}: must not contain '..'")
        files.append((local, ref))
    return AgentBundle(text, files, agent=acfg)


def _credentials(c: CredentialOptions, h: HostSpec, bundle: AgentBundle) -> list[tuple[Path, str, int]]:
    """The Pi's credential files, checked here first (signed by the CA, key matches,
    not expiring, names the agent config uses)."""
    from tools.certs.pki import CA_CERT, PkiError, agent_cn, check_node

    pki = Path(c.pki)
    cn = h.cn                      # the file name in the PKI folder
    role = agent_cn(h.index)       # the common name the role table grants agent h.index's keys
    try:
        check_node(pki / CA_CERT, pki / f"{cn}.pem", pki / f"{cn}.key", cn=role, min_days_left=c.min_days)
    except PkiError as exc:
        hint = (f" (the role table, config/zenoh/field-tls.json5, lets only {role!r} publish agent "
                f"{h.index}'s keys)") if "common name" in str(exc) else ""
        raise PreflightError(f"{h.name}: credentials: {exc}{hint}") from None
    out = [(pki / CA_CERT, c.remote("ca.pem"), 0o644), (pki / f"{cn}.pem", c.remote("node.pem"), 0o644),
           (pki / f"{cn}.key", c.remote("node.key"), 0o600)]
    if c.mavlink_keys:
        from onboard.link.signing import SigningKeyError, load_key

        try:
            load_key(pki / f"{cn}.mavkey")
        except SigningKeyError as exc:
            raise PreflightError(f"{h.name}: credentials: {exc} (fpr-certs mavlink-key --pki {pki} --name {cn})") from None
        out.append((pki / f"{cn}.mavkey", c.remote("mavlink.key"), 0o600))
    if c.command_key:
        from onboard.auth import CommandKeyError
        from onboard.auth import load_key as load_command_key

        try:
            load_command_key(pki / "command.key")
        except CommandKeyError as exc:
            raise PreflightError(f"{h.name}: credentials: {exc} (fpr-certs command-key --pki {pki})") from None
        out.append((pki / "command.key", c.remote("command.key"), 0o600))
    acfg = bundle.agent
    bus_tls = getattr(getattr(acfg, "bus", None), "tls", None)
    if bus_tls is not None:
        for fld, want in (("root_ca", c.remote("ca.pem")), ("cert", c.remote("node.pem")), ("key", c.remote("node.key"))):
            if getattr(bus_tls, fld) != want:
                raise PreflightError(f"{h.name}: agent config {h.agent_config}: field 'bus.tls.{fld}' = "
                                     f"{getattr(bus_tls, fld)!r}: fpr-deploy installs it as {want!r}")
    link_key = getattr(getattr(acfg, "link", None), "signing_key", None)
    if c.mavlink_keys and link_key is not None and link_key != c.remote("mavlink.key"):
        raise PreflightError(f"{h.name}: agent config {h.agent_config}: field 'link.signing_key' = {link_key!r}: "
                             f"fpr-deploy installs it as {c.remote('mavlink.key')!r}")
    if c.command_key and acfg is not None and getattr(acfg, "command_key", None) != c.remote("command.key"):
        raise PreflightError(f"{h.name}: agent config {h.agent_config}: field 'command_key' = "
                             f"{getattr(acfg, 'command_key', None)!r}: fpr-deploy installs the robot's command key as "
                             f"{c.remote('command.key')!r} (without it the agent refuses every command)")
    return out


def preflight(cfg: DeployConfig, wheel: Path | None, root: Path | None = None) -> dict[str, AgentBundle]:
    """Check every local input first; returns each host's agent bundle."""
    from .build import project_root

    root = root or project_root()
    texts: dict[str, AgentBundle] = {}
    for h in cfg.hosts:
        p = Path(h.agent_config)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise PreflightError(f"{h.name}: agent config {p}: cannot read: "
                                 f"{getattr(exc, 'strerror', None) or exc}") from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError:
            raise PreflightError(f"{h.name}: agent config {p}: not valid YAML") from None
        if not isinstance(data, dict):
            raise PreflightError(f"{h.name}: agent config {p}: top level is not a mapping")
        texts[h.name] = _agent_bundle(h, p, text, data, root)
        if cfg.credentials is not None:
            texts[h.name].creds = _credentials(cfg.credentials, h, texts[h.name])
    if wheel is not None and not Path(wheel).is_file():
        raise PreflightError(f"wheel {wheel}: no such file")
    svc = cfg.service
    for name in ("daemon_reload", "enable", "restart", "is_active"):
        tpl = svc.command(name)
        if tpl:
            try:
                tpl.format(**{k: "x" for k in _CMD_KEYS})
            except (KeyError, IndexError, ValueError) as exc:
                raise PreflightError(f"service.commands.{name} = {tpl!r}: bad placeholder {exc} "
                                     f"(known: {', '.join(_CMD_KEYS)})") from None
    try:
        svc.exec_start.format(venv="v", config="c", current="c", robot="r", index=0, name="n", host="h")
    except (KeyError, IndexError, ValueError) as exc:
        raise PreflightError(f"service.exec_start = {svc.exec_start!r}: bad placeholder {exc}") from None
    return texts


class _HostRun:
    def __init__(self, cfg: DeployConfig, host: HostSpec, remote: Remote, release: str,
                 wheel: Path, bundle: AgentBundle, emit: Callable[[str], None],
                 checker: LivelinessChecker) -> None:
        self.cfg, self.host, self.r, self.wheel = cfg, host, remote, wheel
        self.bundle, self.emit, self.checker = bundle, emit, checker
        self.p = _paths(cfg, host, remote.home, release, wheel.name)
        self.res = HostResult(host.name, release=release)

    def _say(self, step: str, what: str) -> None:
        self.emit(f"[{self.host.name}] {step}: {what}")

    async def _sh(self, step: str, cmd: str, what: str | None = None) -> str:
        self._say(step, what or cmd)
        if what and isinstance(self.r, DryRunRemote):
            self.emit(f"    $ {cmd}")
        code, out, err = await self.r.run(cmd)
        if code != 0:
            tail = (err.strip() or out.strip()).splitlines()[-1:] or ["(no output)"]
            raise StepFailed(step, f"`{cmd}` exited {code}: {tail[0]}")
        return out

    def _units(self) -> list[tuple[str, str]]:
        """(unit name, remote unit path): the agent's, and its standby's when configured."""
        svc, p = self.cfg.service, self.p
        out = [(svc.unit_name, p.unit_path)]
        if svc.standby:
            out.append((svc.standby_unit_name, f"{p.unit_dir}/{svc.standby_unit_name}"))
        return out

    def _svc(self, name: str, unit: tuple[str, str] | None = None) -> str | None:
        tpl = self.cfg.service.command(name)
        if not tpl:
            return None
        unit_name, unit_path = unit or self._units()[0]
        return tpl.format(unit=shlex.quote(unit_name), unit_path=_q(unit_path),
                          remote_dir=_q(self.p.remote_dir), name=self.host.name, index=self.host.index,
                          robot=self.cfg.robot, host=self.host.host)

    async def stage(self) -> None:
        p, c = self.p, self.cfg
        step = "check python"
        try:
            await self._sh(step, f"{c.python} -c 'import sys; sys.exit(sys.version_info < (3, 11))'",
                           f"{c.python} >= 3.11 on the host")
            step = "upload wheel"
            await self._sh("make release dir", f"mkdir -p {_q(p.rel)}")
            self._say(step, f"{self.wheel.name} -> {p.wheel}")
            await self.r.put(self.wheel, p.wheel)
            step = "create venv"
            args = " ".join(shlex.quote(a) for a in c.venv_args)
            await self._sh(step, f"{c.python} -m venv {args + ' ' if args else ''}{_q(p.venv)}")
            step = "install wheel"
            pargs = " ".join(shlex.quote(a) for a in c.pip_args)
            await self._sh(step, f"{_q(p.venv)}/bin/python -m pip install --disable-pip-version-check -q "
                                 f"{pargs + ' ' if pargs else ''}{_q(p.wheel)}")
            step = "verify install"
            await self._sh(step, f"test -x {_q(p.venv)}/bin/fpr-agent && {_q(p.venv)}/bin/python -c "
                                 "'import importlib.metadata as m; print(m.version(\"fpr-ground-station\"))'")
            step = "write agent config"
            self._say(step, f"{self.host.agent_config} -> {p.config}")
            await self.r.write_text(p.config, self.bundle.text)
            for local, rel in self.bundle.files:
                step = "upload configs"
                dest = f"{p.rel}/{rel}"
                await self._sh(step, f"mkdir -p {_q(dest.rsplit('/', 1)[0])}", f"{local} -> {dest}")
                await self.r.put(local, dest)
            if self.bundle.creds:
                step = "install credentials"
                await self._install_credentials(step)
            self.res.staged = True
        except StepFailed as exc:
            self._fail(exc.step, exc.reason)
        except (OSError, Exception) as exc:  # sftp errors (asyncssh.SFTPError, OSError)
            self._fail(step, _one_line(exc))
        if not self.res.staged:
            await self.r.run(f"rm -rf {_q(p.rel)}")   # a broken release is of no use

    async def _install_credentials(self, step: str) -> None:
        """Into a 0700 folder first, each file under a temporary name, its mode set,
        then renamed: a private key is never readable by others, not even briefly."""
        dirs = sorted({remote.rsplit("/", 1)[0] for _, remote, _ in self.bundle.creds})
        for d in dirs:
            await self._sh(step, f"(umask 077 && mkdir -p {_q(d)}) && chmod 700 {_q(d)}", f"{d} (mode 0700)")
        for local, remote, mode in self.bundle.creds:
            tmp = f"{remote.rsplit('/', 1)[0]}/.{remote.rsplit('/', 1)[1]}.new"
            self._say(step, f"{local.name} -> {remote} (mode {mode:04o})")
            await self.r.put(local, tmp)
            await self._sh(step, f"chmod {mode:o} {_q(tmp)} && mv -f {_q(tmp)} {_q(remote)}",
                           f"chmod {mode:04o}, rename into place")

    def _fail(self, step: str, reason: str) -> None:
        self.res.failed_step, self.res.error = step, reason
        self._say(step, f"FAILED: {reason}")

    async def activate(self) -> None:
        p, c = self.p, self.cfg
        step = "record previous release"
        try:
            self._say(step, f"readlink {_q(p.current)}")
            code, out, _ = await self.r.run(f"readlink {_q(p.current)}")
            prev = out.strip() if code == 0 and out.strip() else None
            self.res.previous = prev
            step = "switch current"
            await self._sh(step, f"ln -sfn {_q(p.rel)} {_q(p.current)}.new && mv -Tf {_q(p.current)}.new {_q(p.current)}",
                           f"{p.current} -> {p.rel}")
            self.res.activated = True
            step = "install unit"
            exec_start = c.service.exec_start.format(venv=f"{p.current}/venv", config=f"{p.current}/agent.yaml",
                                                     current=p.current, robot=c.robot, index=self.host.index,
                                                     name=self.host.name, host=self.host.host)
            units = self._units()
            if c.service.standby:
                exec_start += " --standby"
            await self._sh(step, f"mkdir -p {_q(p.unit_dir)}")
            for k, (_name, path) in enumerate(units):
                self._say(step, f"write {path}")
                await self.r.write_text(path, render_unit(c.service.description + (" (standby)" if k else ""),
                                                          exec_start, p.current, c.service.manager != "systemctl"))
            for name in ("daemon_reload", "enable", "restart"):
                step = name.replace("_", "-")
                for unit in units[:1] if name == "daemon_reload" else units:
                    cmd = self._svc(name, unit)
                    if cmd:
                        await self._sh(step, cmd)
            step = "liveliness"
            self._say(step, self.checker.describe(self.host))
            if isinstance(self.r, DryRunRemote):
                ok, detail = True, "not checked (dry run)"
            else:
                ok, detail = await self.checker.check(self.host, self.r.run)
            if not ok:
                raise StepFailed(step, detail)
            for unit in units:
                if (cmd := self._svc("is_active", unit)) and not isinstance(self.r, DryRunRemote):
                    code, out, err = await self.r.run(cmd)
                    if code != 0:
                        raise StepFailed("is-active", f"`{cmd}` exited {code}: {(err or out).strip()}")
            self.res.alive = True
            self.res.notes.append(detail)
            await self._prune()
        except StepFailed as exc:
            self._fail(exc.step, exc.reason)
            await self._rollback()
        except Exception as exc:  # sftp / connection trouble
            self._fail(step, _one_line(exc))
            await self._rollback()

    async def _rollback(self) -> None:
        p = self.p
        if not self.res.activated:
            self.res.rolled_back = None
            return
        if not self.res.previous:
            self.res.rolled_back = False
            self._say("rollback", "no previous release to roll back to")
            return
        self._say("rollback", f"{p.current} -> {self.res.previous}")
        code, _, err = await self.r.run(
            f"ln -sfn {_q(self.res.previous)} {_q(p.current)}.new && mv -Tf {_q(p.current)}.new {_q(p.current)}")
        for unit in self._units():
            cmd = self._svc("restart", unit)
            if code == 0 and cmd:
                code, _, err = await self.r.run(cmd)
        self.res.rolled_back = code == 0
        if code != 0:
            self._say("rollback", f"FAILED: {err.strip()}")

    async def _prune(self) -> None:
        keep = self.cfg.keep_releases
        rels = f"{self.p.remote_dir}/releases"
        cmd = (f"cd {_q(rels)} && cur=$(readlink -f {_q(self.p.current)}) && "
               f"ls -1t | tail -n +{keep + 1} | while read d; do "
               f"[ \"$(readlink -f \"$d\")\" = \"$cur\" ] || rm -rf -- \"$d\"; done")
        try:
            await self._sh("prune", cmd, f"keep the newest {keep} release(s)")
        except StepFailed as exc:   # best effort: the deployment itself succeeded
            self.res.notes.append(f"old releases not pruned ({exc.reason})")


def _one_line(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[0]}" if msg else type(exc).__name__


async def deploy(cfg: DeployConfig, wheel: Path, release: str, *, dry_run: bool = False,
                 checker: LivelinessChecker | None = None, emit: Callable[[str], None] = print,
                 remote_factory: RemoteFactory = connect_ssh, partial: bool = False,
                 agent_texts: dict[str, AgentBundle] | None = None) -> DeployReport:
    """Stage on every host concurrently; activate only if all staged (or ``partial``)."""
    texts = agent_texts if agent_texts is not None else preflight(cfg, None if dry_run else wheel)
    checker = checker or make_checker(cfg.robot, cfg.liveliness, cfg.credentials)
    runs: list[_HostRun] = []
    results: dict[str, HostResult] = {}

    async def open_one(h: HostSpec) -> None:
        if dry_run:
            remote: Remote = DryRunRemote(emit)
            user = h.user or cfg.ssh.user
            emit(f"[{h.name}] connect: ssh {user + '@' if user else ''}{h.host}:{h.port or cfg.ssh.port}")
        else:
            emit(f"[{h.name}] connect: {h.host}:{h.port or cfg.ssh.port}")
            try:
                remote = await remote_factory(cfg, h)
            except ConnectError as exc:
                res = HostResult(h.name, release=release, failed_step="connect", error=str(exc))
                emit(f"[{h.name}] connect: FAILED: {exc}")
                results[h.name] = res
                return
        runs.append(_HostRun(cfg, h, remote, release, wheel, texts[h.name], emit, checker))

    # Dry run: sequential so that each host's plan prints as one block.
    if dry_run:
        for h in cfg.hosts:
            await open_one(h)
            await runs[-1].stage()
    else:
        await asyncio.gather(*(open_one(h) for h in cfg.hosts))
        await asyncio.gather(*(r.stage() for r in runs))
    for r in runs:
        results[r.host.name] = r.res
    all_staged = len(runs) == len(cfg.hosts) and all(r.res.staged for r in runs)
    go = [r for r in runs if r.res.staged] if (all_staged or partial) else []
    if not all_staged and not partial:
        emit("not activating any host: staging failed on "
             + ", ".join(h.name for h in cfg.hosts if not results[h.name].staged)
             + " (use --partial to activate the hosts that staged)")
    if dry_run:
        for r in go:
            await r.activate()
    else:
        await asyncio.gather(*(r.activate() for r in go))
    for r in runs:
        await r.r.close()
    return DeployReport(release, [results[h.name] for h in cfg.hosts], dry_run)
