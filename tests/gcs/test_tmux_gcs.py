"""The real ``fpr-gcs run`` in a real terminal (tmux, 160x50) against TEST PEERS
(tests/gcs/peers.py) publishing on a real zenoh bus: the captured pane shows the
agent rows (state, placeholder estimator), the operator keys in the footer, the
log in its pane, and no log line drawn over the screen; a key sent to the
terminal (ctrl+a) reaches the agents as a fleet command."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest

from .peers import FakeAgent, free_port

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")

#: a record in the format of logging.basicConfig in fpr-gcs (full date, milliseconds): on
#: the screen only if a handler wrote to the terminal (the log pane shows HH:MM:SS)
_RAW_LOG = re.compile(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3} (DEBUG|INFO|WARNING|ERROR|CRITICAL) ")


class Tmux:
    """A private tmux server (its own socket, no user config) with one session."""

    def __init__(self, width: int = 160, height: int = 50) -> None:
        self.sock = f"fpr-test-{uuid.uuid4().hex[:8]}"
        self.width, self.height = width, height

    def _tmux(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        return subprocess.run(["tmux", "-L", self.sock, "-f", "/dev/null", *args], capture_output=True, text=True,
                              check=check, timeout=10)

    def start(self, command: str, cwd: Path) -> None:
        self._tmux("new-session", "-d", "-s", "gcs", "-x", str(self.width), "-y", str(self.height), "-c", str(cwd),
                   command)

    def capture(self) -> str:
        return self._tmux("capture-pane", "-p", "-t", "gcs").stdout

    def keys(self, *keys: str) -> None:
        self._tmux("send-keys", "-t", "gcs", *keys)

    def close(self) -> None:
        self._tmux("kill-server", check=False)


def _wait_screen(tmux: Tmux, cond, timeout: float = 30.0) -> str:
    end = time.monotonic() + timeout
    while True:
        screen = tmux.capture()
        if cond(screen):
            return screen
        if time.monotonic() > end:
            raise AssertionError("screen never showed it; last capture:\n" + screen)
        time.sleep(0.2)


def test_fpr_gcs_in_a_real_terminal(tmp_path: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    logs = tmp_path / "logs"
    cfg = tmp_path / "gcs.yaml"
    cfg.write_text(f"bus: {{robot: t, listen: ['{ep}']}}\nrecorder: {{directory: '{logs}'}}\n"
                   "live: {enabled: false}\n")
    rc_file = tmp_path / "rc"
    cmd = (f"{sys.executable} -m gcs.cli --config {cfg} run --input keyboard --duration 40; "
           f"echo $? > {rc_file}; sleep 30")
    tmux = Tmux()
    agents: list[FakeAgent] = []
    stop = threading.Event()
    th = None
    try:
        tmux.start(f"env -u COLUMNS -u LINES PYTHONPATH={ROOT} {cmd}", tmp_path)  # textual obeys COLUMNS/LINES
        for i in range(3):  # the ground station listens; the test peers dial it once it is up
            for _ in range(200):
                try:
                    agents.append(FakeAgent("t", i, ep))
                    break
                except Exception:
                    time.sleep(0.1)
        assert len(agents) == 3, "test peers could not reach fpr-gcs"
        agents[1].state = "offboard"

        def publish() -> None:
            while not stop.wait(0.1):
                agents[0].publish_telemetry(link_ok=True, battery_v=15.9, detection_rate_hz=20.0, ekf_stale=False,
                                            marker_age_s=0.03, loop_rate_hz=50.0, px4_mode="OFFBOARD", comm_mode="C")
                agents[1].publish_telemetry(link_ok=True, battery_v=15.1, detection_rate_hz=20.0, ekf_stale=False,
                                            marker_age_s=0.03, loop_rate_hz=49.0, px4_mode="OFFBOARD",
                                            alerts=["placeholder estimator"], loop_overruns=2)

        th = threading.Thread(target=publish, daemon=True)
        th.start()
        want = {1: r"\bOFFBOARD\b.*\boffboard\b.*\bPLACEHOLDER\b.*\bNC\b.*\b49\.0\b",
                0: r"\bready\b.*\bEKF ok\b.*\b50\.0\b", 2: r"."}

        def rows_of(s: str) -> dict[int, str]:
            return {int(m.group(1)): m.group(0) for m in re.finditer(r"^\s*(\d)\s+(up|stale|down|absent)\s.*$", s, re.M)}

        def complete(s: str) -> bool:  # a capture can catch the terminal mid-update: wait for a whole frame
            rows = rows_of(s)
            return (set(rows) == {0, 1, 2} and all(re.search(w, rows[i]) for i, w in want.items())
                    and "^p palette" in s and "says: placeholder estimator" in s)

        screen = _wait_screen(tmux, complete)
        assert "agent 1: PLACEHOLDER estimator" in screen  # the banner
        assert "says: placeholder estimator" in screen
        footer = screen.rstrip("\n").splitlines()[-1]
        for k in ("^a arm", "^o offboard", "^l land", "^d disarm", "^k KILL", "^q quit", "^p palette"):
            assert k in footer, footer
        # a key through the real terminal reaches the agents as a fleet command
        tmux.keys("C-a")
        end = time.monotonic() + 10
        while not all(a.state in ("armed", "offboard") and a.handled for a in agents):
            assert time.monotonic() < end, [a.handled for a in agents]
            time.sleep(0.1)
        screen = _wait_screen(tmux, lambda s: "arm (id" in s)
        # the log is in its pane; no record was written over the screen
        screen = _wait_screen(tmux, lambda s: "INFO gcs.ui: operator: arm" in s)
        assert not _RAW_LOG.search(screen), screen
        assert "│" in screen and "╭─ log" in screen
        tmux.keys("C-q")
        end = time.monotonic() + 20
        while not rc_file.exists():
            assert time.monotonic() < end, tmux.capture()
            time.sleep(0.1)
        assert rc_file.read_text().strip() == "0", tmux.capture()
        after = tmux.capture()
        assert "arm (id" in after and "3/3 accepted" in after and "log: " in after
    finally:
        stop.set()
        if th is not None:
            th.join()
        for a in agents:
            a.close()
        tmux.close()
    (log,) = logs.glob("fpr_gcs_*.log")  # next to the recording
    text = log.read_text()
    assert _RAW_LOG.search(text) and "placeholder estimator" in text and "operator: arm" in text
    assert list(logs.glob("fpr_*.mcap"))
