"""The demo's child processes: started in their own session, each logging to its own
file, CPU time noted, stopped by pid in order (the ground station first, so its MCAP
is closed)."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import IO

__all__ = ["Children"]

log = logging.getLogger("fpr-sitl.demo")


class Children:
    """Child processes of the demo, each logging to ``<log_dir>/<name>.log``; stopped by pid."""

    def __init__(self, log_dir: Path, cwd: Path) -> None:
        self.log_dir, self.cwd = log_dir, cwd
        self.procs: dict[str, subprocess.Popen] = {}
        self.argv: dict[str, list[str]] = {}
        self.t_start: dict[str, float] = {}
        #: children a fault run kills on purpose: their exit is not a failure
        self.expected_exit: set[str] = set()
        self.cpu: dict[str, float] = {}
        self._files: list[IO[str]] = []

    def start(self, name: str, argv: list[str], *, stdin: int | None = None, append: bool = False) -> subprocess.Popen:
        """Start ``argv`` as ``name`` (its log: ``<log_dir>/<name>.log``, appended to with ``append``)."""
        f = open(self.log_dir / f"{name}.log", "a" if append else "w")
        self._files.append(f)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        # own session: a Ctrl-C reaches the demo only, which then stops the children in order
        p = subprocess.Popen(argv, cwd=self.cwd, stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True,
                             stdin=stdin)
        self.procs[name] = p
        self.argv[name] = list(argv)
        self.t_start[name] = time.monotonic()
        log.info("started %s (pid %d): %s", name, p.pid, " ".join(argv[1:]))
        return p

    def restart(self, name: str) -> subprocess.Popen:
        """Start ``name`` again with the same command line (as a supervisor would), its log appended to."""
        old = self.procs[name]
        if old.poll() is None:
            raise RuntimeError(f"{name} (pid {old.pid}) is still running")
        self.expected_exit.discard(name)
        return self.start(name, self.argv[name], append=True)

    def signal(self, name: str, sig: int) -> int:
        """Send ``sig`` to child ``name``; its pid."""
        p = self.procs[name]
        if sig in (signal.SIGKILL, signal.SIGTERM, signal.SIGINT):
            self.expected_exit.add(name)
        p.send_signal(sig)
        return p.pid

    def dead(self) -> list[tuple[str, int]]:
        """(name, exit code) of every child that has exited (but those a fault run killed)."""
        return [(n, p.returncode) for n, p in self.procs.items() if p.poll() is not None and n not in self.expected_exit]

    def cpu_s(self, name: str) -> float | None:
        """CPU time (user + system) the child used so far, from /proc (None if gone)."""
        p = self.procs.get(name)
        if p is None or p.poll() is not None:
            return None
        try:
            f = Path(f"/proc/{p.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError):
            return None

    def stop(self, names: list[str], timeout_s: float = 10.0) -> None:
        """SIGINT to the ground station (it closes its MCAP on KeyboardInterrupt), SIGTERM to the others."""
        ps = [(n, self.procs[n]) for n in names if n in self.procs]
        for n, p in ps:
            cpu = self.cpu_s(n)
            if cpu is not None:
                self.cpu[n] = cpu
                up = max(1e-9, time.monotonic() - self.t_start[n])
                log.info("%s: %.1f s CPU over %.0f s (%.2f core)", n, cpu, up, cpu / up)
        for n, p in ps:
            if p.poll() is None:
                try:  # a child a fault run stopped (SIGSTOP) must run to see its SIGTERM
                    p.send_signal(signal.SIGCONT)
                except OSError:
                    pass
                p.send_signal(signal.SIGINT if n == "gcs" else signal.SIGTERM)
        end = time.monotonic() + timeout_s
        for n, p in ps:
            try:
                p.wait(max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s (pid %d) ignored SIGTERM: killed", n, p.pid)
                p.kill()
                p.wait()

    def stop_all(self) -> None:
        """Every child, the ground station first, then the agents, then the rest."""
        order = [n for n in ("gcs",) if n in self.procs] + [n for n in self.procs if n.startswith("agent")]
        order += [n for n in self.procs if n not in order]
        self.stop(order)
        for f in self._files:
            f.close()
        self._files = []

    def tail(self, name: str, lines: int = 3) -> str:
        """The last lines of a child's log, on one line."""
        try:
            txt = (self.log_dir / f"{name}.log").read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(t.strip() for t in txt[-lines:])
