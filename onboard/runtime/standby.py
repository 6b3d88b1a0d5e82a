"""One commanding process per autopilot link, and a warm standby to take over.

Two ``fpr-agent`` processes for one quadrotor would both stream setpoints to the
same PX4. So the process that commands a link holds an exclusive ``flock`` on a
lock file named after that link; a second one is refused with the holder's pid
— or, with ``--standby``, waits on the lock with everything but the link, the
bus and the camera already built (imports, model, estimator, controller: about
1 s of a cold start on a Raspberry Pi class CPU). The kernel releases the lock
the instant the holder dies, however it dies (kill -9, a crash, the OOM
killer), so the standby takes over within ``peer_lost_s`` and the robot flies
through the loss of a process (docs/failsafes.md, "Process supervision").
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import tempfile
from pathlib import Path

__all__ = ["AgentLock", "LockHeld", "default_lock_path"]


class LockHeld(RuntimeError):
    """Another process commands this link."""


def default_lock_path(link_url: str, runtime_dir: str | None = None) -> Path:
    """``<runtime dir>/fpr-agent-<link>.lock``: one name per autopilot link
    (``udp://127.0.0.1:14541`` → ``fpr-agent-udp-127.0.0.1-14541.lock``); the runtime
    dir is ``$XDG_RUNTIME_DIR`` (systemd's per-user tmpfs), else the temp dir."""
    base = runtime_dir or os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir()
    name = re.sub(r"[^A-Za-z0-9.]+", "-", link_url).strip("-")
    return Path(base) / f"fpr-agent-{name}.lock"


class AgentLock:
    """An exclusive ``flock`` on ``path``; the holder's pid is written into the file."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def holder(self) -> str:
        """The pid written by the holder ("?" when it cannot be read)."""
        try:
            return self.path.read_text().strip() or "?"
        except OSError:
            return "?"

    def acquire(self, wait: bool = False) -> None:
        """Take the lock; without ``wait``, raise :class:`LockHeld` if another process
        holds it; with ``wait``, block until the holder is gone."""
        if self._fd is not None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise LockHeld(f"{self.path} is held by pid {self.holder()}") from None
            raise
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None
