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

A holder that hangs without dying (stopped, deadlocked, stuck in a tick) keeps
its lock; so the holder's loop *beats* — writes its monotonic time into the
lock file at each tick — and a standby that sees the beat older than its
watchdog time kills the holder (SIGKILL: it works on a stopped process too)
and takes over.
"""

from __future__ import annotations

import errno
import fcntl
import logging
import os
import re
import signal
import tempfile
import threading
import time
from pathlib import Path

log = logging.getLogger("fpr.agent")

#: the lock file's one line, rewritten in place: "<pid> <monotonic time of the last beat>"
_LINE = 40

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

    def _read(self) -> tuple[str, float | None]:
        try:
            parts = self.path.read_text().split()
        except OSError:
            return "?", None
        try:
            beat = float(parts[1]) if len(parts) > 1 else None
        except ValueError:
            beat = None
        return (parts[0] if parts else "?"), beat

    def holder(self) -> str:
        """The pid written by the holder ("?" when it cannot be read)."""
        return self._read()[0]

    def last_beat(self) -> float | None:
        """The holder's last beat (``time.monotonic()``), None before its first."""
        return self._read()[1]

    def acquire(self, wait: bool = False, watchdog_s: float = 0.0, watch_every_s: float = 0.05) -> None:
        """Take the lock; without ``wait``, raise :class:`LockHeld` if another process
        holds it; with ``wait``, block until the holder is gone (the kernel wakes us) —
        and, with ``watchdog_s`` > 0, every ``watch_every_s`` read the holder's beat:
        once it is that old, kill the holder (SIGKILL) and take over."""
        if self._fd is not None:
            return
        try:
            return self._lock(blocking=False)
        except LockHeld:
            if not wait:
                raise
        if watchdog_s <= 0:
            return self._lock(blocking=True)
        got = threading.Event()
        failed: list[BaseException] = []

        def take() -> None:
            try:
                self._lock(blocking=True)
            except BaseException as exc:  # noqa: BLE001 - handed to the waiting thread
                failed.append(exc)
            got.set()

        threading.Thread(target=take, name="fpr-standby-lock", daemon=True).start()
        while not got.wait(watch_every_s):
            self._watch(watchdog_s)
        if failed:
            raise failed[0]

    def _lock(self, blocking: bool) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise LockHeld(f"{self.path} is held by pid {self.holder()}") from None
            raise
        self._fd = fd
        os.ftruncate(fd, 0)
        self.beat(None)

    def _watch(self, watchdog_s: float) -> None:
        pid, beat = self._read()
        if beat is None or not pid.isdigit() or int(pid) == os.getpid():
            return
        age = time.monotonic() - beat
        if age > watchdog_s:
            log.warning("standby: the agent holding %s (pid %s) has not ticked for %.2f s: killing it",
                        self.path, pid, age)
            try:
                os.kill(int(pid), signal.SIGKILL)
            except ProcessLookupError:
                pass

    def beat(self, now: float | None) -> None:
        """Write our pid and ``now`` (``time.monotonic()``; None: not ticking yet) into the file."""
        if self._fd is None:
            return
        line = f"{os.getpid()}" + ("" if now is None else f" {now:.3f}")
        os.pwrite(self._fd, line.ljust(_LINE - 1).encode() + b"\n", 0)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None
