"""Where deployment commands go: a real SSH connection, or a printer (dry run)."""

from __future__ import annotations

import asyncio
import shlex
from pathlib import Path
from typing import Callable, Protocol

from .config import DeployConfig, HostSpec

__all__ = ["Remote", "SSHRemote", "DryRunRemote", "ConnectError", "connect_ssh"]


class ConnectError(RuntimeError):
    """The host could not be reached or refused us (one line)."""


class Remote(Protocol):
    home: str

    async def run(self, cmd: str) -> tuple[int, str, str]: ...
    async def put(self, local: Path, remote: str) -> None: ...
    async def write_text(self, remote: str, text: str) -> None: ...
    async def close(self) -> None: ...


class SSHRemote:
    """One asyncssh connection (commands run by the login shell)."""

    def __init__(self, conn, home: str, timeout_s: float) -> None:
        self._conn, self.home, self._timeout = conn, home, timeout_s

    async def run(self, cmd: str) -> tuple[int, str, str]:
        import asyncssh
        try:
            r = await self._conn.run(cmd, check=False, timeout=self._timeout)
        except asyncssh.TimeoutError:
            return 124, "", f"timed out after {self._timeout:g} s"
        except (OSError, asyncssh.Error) as exc:
            return 255, "", f"ssh: {exc}"
        code = r.exit_status if r.exit_status is not None else 255
        return code, str(r.stdout or ""), str(r.stderr or "")

    async def put(self, local: Path, remote: str) -> None:
        async with self._conn.start_sftp_client() as sftp:
            await sftp.put(str(local), remote)

    async def write_text(self, remote: str, text: str) -> None:
        async with self._conn.start_sftp_client() as sftp:
            async with sftp.open(remote, "w") as fh:
                await fh.write(text)

    async def close(self) -> None:
        self._conn.close()
        await self._conn.wait_closed()


async def connect_ssh(cfg: DeployConfig, host: HostSpec) -> SSHRemote:
    import asyncssh

    user = host.user or cfg.ssh.user
    port = host.port or cfg.ssh.port
    where = f"{user + '@' if user else ''}{host.host}:{port}"
    kh = cfg.ssh.known_hosts
    kwargs: dict = {"port": port, "connect_timeout": cfg.ssh.connect_timeout_s}
    if user:
        kwargs["username"] = user
    if cfg.ssh.client_keys:
        kwargs["client_keys"] = [str(Path(k).expanduser()) for k in cfg.ssh.client_keys]
    kwargs["known_hosts"] = None if kh is None or kh.lower() == "none" else str(Path(kh).expanduser())
    try:
        conn = await asyncssh.connect(host.host, **kwargs)
    except asyncssh.HostKeyNotVerifiable as exc:
        raise ConnectError(f"cannot connect to {where}: host key not verified ({exc.reason})") from None
    except asyncssh.PermissionDenied:
        raise ConnectError(f"cannot connect to {where}: permission denied (check ssh.client_keys)") from None
    except (asyncio.TimeoutError, TimeoutError):
        raise ConnectError(f"cannot connect to {where}: timed out after {cfg.ssh.connect_timeout_s:g} s") from None
    except (OSError, asyncssh.Error) as exc:
        reason = getattr(exc, "strerror", None) or getattr(exc, "reason", None) or str(exc) or type(exc).__name__
        raise ConnectError(f"cannot connect to {where}: {reason}") from None
    r = await conn.run('printf %s "$HOME"', check=False)
    home = str(r.stdout or "").strip()
    if r.exit_status != 0 or not home.startswith("/"):
        conn.close()
        raise ConnectError(f"{where}: cannot determine the remote home directory")
    return SSHRemote(conn, home, cfg.ssh.command_timeout_s)


class DryRunRemote:
    """Prints what would be done; pretends everything succeeds."""

    home = "$HOME"

    def __init__(self, emit: Callable[[str], None]) -> None:
        self._emit = emit

    async def run(self, cmd: str) -> tuple[int, str, str]:
        return 0, "", ""  # the caller has printed the step

    async def put(self, local: Path, remote: str) -> None:
        self._emit(f"    sftp put {shlex.quote(str(local))} -> {remote}")

    async def write_text(self, remote: str, text: str) -> None:
        self._emit(f"    sftp write {remote} ({len(text.encode())} bytes):")
        for line in text.splitlines():
            self._emit(f"      | {line}")

    async def close(self) -> None:
        return None
