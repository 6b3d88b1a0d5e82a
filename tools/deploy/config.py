"""``fpr-deploy`` configuration (YAML, validated by :mod:`onboard.configfile`).

Example: ``tools/deploy/deploy.example.yaml``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import msgspec

from onboard.configfile import FieldError, check_nonneg, check_positive, load

__all__ = ["SSHOptions", "ServiceOptions", "LivelinessOptions", "HostSpec", "DeployConfig", "CredentialOptions",
           "load_deploy_config", "SERVICE_PRESETS"]

# Command templates per service manager; placeholders: {unit} (unit name),
# {unit_path} (remote path of the unit file).
SERVICE_PRESETS: dict[str, dict[str, str]] = {
    "systemctl-user": {
        "daemon_reload": "systemctl --user daemon-reload",
        "enable": "systemctl --user enable {unit}",
        "restart": "systemctl --user restart {unit}",
        "is_active": "systemctl --user is-active {unit}",
    },
    "systemctl": {
        "daemon_reload": "sudo -n systemctl daemon-reload",
        "enable": "sudo -n systemctl enable {unit}",
        "restart": "sudo -n systemctl restart {unit}",
        "is_active": "systemctl is-active {unit}",
    },
}
_UNIT_DIRS = {"systemctl-user": "~/.config/systemd/user", "systemctl": "/etc/systemd/system"}


class SSHOptions(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    user: str | None = None
    port: int = 22
    client_keys: list[str] = []
    known_hosts: str | None = "~/.ssh/known_hosts"   # "none": no host key check (not recommended)
    connect_timeout_s: float = 10.0
    command_timeout_s: float = 600.0

    def __post_init__(self) -> None:
        if not 0 < self.port < 65536:
            raise FieldError("port", self.port, "must be 1..65535")
        check_positive("connect_timeout_s", self.connect_timeout_s)
        check_positive("command_timeout_s", self.command_timeout_s)


class ServiceOptions(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    manager: Literal["systemctl-user", "systemctl", "command"] = "systemctl-user"
    unit_name: str = "fpr-agent.service"
    unit_dir: str | None = None          # default per manager
    commands: dict[str, str] = {}         # override / define daemon_reload, enable, restart, is_active
    exec_start: str = "{venv}/bin/fpr-agent --config {config}"
    description: str = "FPR onboard agent"
    #: a warm standby beside the agent (docs/failsafes.md, "A warm standby"): a second
    #: unit ``<unit_name>-standby.service``, both run with ``--standby`` (whichever starts
    #: first commands; the other takes over the moment it dies)
    standby: bool = True

    @property
    def standby_unit_name(self) -> str:
        return self.unit_name.removesuffix(".service") + "-standby.service"

    def __post_init__(self) -> None:
        known = {"daemon_reload", "enable", "restart", "is_active"}
        bad = sorted(set(self.commands) - known)
        if bad:
            raise FieldError(f"commands.{bad[0]}", self.commands[bad[0]],
                             f"unknown command (known: {', '.join(sorted(known))})")
        if self.manager == "command":
            missing = sorted(known - set(self.commands) - {"daemon_reload"})
            if missing:
                raise FieldError("commands", self.commands,
                                 f"manager 'command' needs templates for {', '.join(missing)}")
            if self.unit_dir is None:
                raise FieldError("unit_dir", None, "manager 'command' needs a unit_dir")
        if "/" in self.unit_name or not self.unit_name.endswith(".service"):
            raise FieldError("unit_name", self.unit_name, "must be a file name ending in .service")

    def command(self, name: str) -> str | None:
        if name in self.commands:
            return self.commands[name] or None
        return SERVICE_PRESETS.get(self.manager, {}).get(name)

    @property
    def unit_directory(self) -> str:
        return self.unit_dir or _UNIT_DIRS[self.manager]


class LivelinessOptions(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    kind: Literal["zenoh", "command", "none"] = "zenoh"
    endpoint: str = "tcp/{host}:7447"          # zenoh endpoint of the Pi's agent / router
    key: str | None = None                     # default: onboard.bus.keys.agent_alive(robot, index)
    command: str = ""                          # kind 'command': remote command, exit 0 = alive
    timeout_s: float = 20.0
    poll_s: float = 0.5
    #: on a tls/ endpoint: the identity (a certificate of credentials.pki) the check
    #: connects with; the field ACL lets the ground station's query liveliness
    cert_name: str = "gcs"

    def __post_init__(self) -> None:
        check_positive("timeout_s", self.timeout_s)
        check_positive("poll_s", self.poll_s)
        if self.kind == "command" and not self.command:
            raise FieldError("command", self.command, "kind 'command' needs a command")


class CredentialOptions(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """The bus credentials each Pi gets (docs/security.md): the robot's CA
    certificate, the Pi's own certificate and key, made by ``fpr-certs``."""

    pki: str                            # local folder of fpr-certs init (relative to the deploy file)
    dir: str = "/etc/fpr/tls"           # on each Pi: ca.pem, node.pem, node.key (0600), folder 0700
    #: also install <pki>/<name>.mavkey (fpr-certs mavlink-key) as <dir>/mavlink.key (0600)
    mavlink_keys: bool = False
    #: also install the robot's command key <pki>/command.key (fpr-certs init / command-key)
    #: as <dir>/command.key (0600); each agent config must name it (``command_key``)
    command_key: bool = True
    #: refuse certificates that expire sooner than this [days]
    min_days: float = 30.0

    def __post_init__(self) -> None:
        if not self.dir.startswith("/"):
            raise FieldError("dir", self.dir, "must be an absolute path (the agent configs name these files)")
        check_nonneg("min_days", self.min_days)

    def remote(self, name: str) -> str:
        return f"{self.dir.rstrip('/')}/{name}"


class HostSpec(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    name: str
    host: str
    index: int
    agent_config: str                  # local path of this agent's YAML
    port: int | None = None            # overrides ssh.port
    user: str | None = None            # overrides ssh.user
    remote_dir: str | None = None      # overrides remote_dir
    #: its certificate's file name in credentials.pki (default uav<index+1>); whatever the
    #: file, its common name must be uav<index+1>, the role table's name for this agent
    cert_name: str | None = None

    def __post_init__(self) -> None:
        if self.index < 0:
            raise FieldError("index", self.index, "must be >= 0")

    @property
    def cn(self) -> str:
        return self.cert_name or f"uav{self.index + 1}"


class DeployConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    robot: str
    hosts: list[HostSpec]
    remote_dir: str = "~/fpr"
    python: str = "python3"
    venv_args: list[str] = []
    pip_args: list[str] = []
    keep_releases: int = 3
    ssh: SSHOptions = SSHOptions()
    service: ServiceOptions = ServiceOptions()
    liveliness: LivelinessOptions = LivelinessOptions()
    credentials: CredentialOptions | None = None

    def __post_init__(self) -> None:
        if not self.hosts:
            raise FieldError("hosts", self.hosts, "at least one host is needed")
        names = [h.name for h in self.hosts]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise FieldError("hosts", dup[0], "duplicate host name")
        if self.keep_releases < 1:
            raise FieldError("keep_releases", self.keep_releases, "must be >= 1")


def load_deploy_config(path: str | Path) -> DeployConfig:
    """Load and validate; agent config paths are resolved relative to the file."""
    cfg = load(path, DeployConfig)
    base = Path(path).resolve().parent
    hosts = [msgspec.structs.replace(h, agent_config=str((base / Path(h.agent_config).expanduser())))
             for h in cfg.hosts]
    creds = cfg.credentials
    if creds is not None:
        creds = msgspec.structs.replace(creds, pki=str(base / Path(creds.pki).expanduser()))
    return msgspec.structs.replace(cfg, hosts=hosts, credentials=creds)
