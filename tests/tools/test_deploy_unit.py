"""The agent's systemd unit supervises it for flight (docs/failsafes.md, "Process supervision")."""

from __future__ import annotations

import configparser
import shutil
import subprocess

import pytest

from tools.deploy.unit import render_unit


def _sections(text: str) -> configparser.ConfigParser:
    cp = configparser.ConfigParser(strict=True, interpolation=None)
    cp.optionxform = str  # systemd keys are case-sensitive
    cp.read_string("\n".join(ln for ln in text.splitlines() if not ln.startswith("#")))
    return cp


@pytest.mark.parametrize("user_unit", [False, True])
def test_a_gone_agent_is_started_again_at_once_and_never_given_up_on(user_unit: bool) -> None:
    u = _sections(render_unit("FPR agent", "/opt/fpr/current/venv/bin/fpr-agent --config a.yaml", "/opt/fpr/current",
                              user_unit))
    assert u["Service"]["Restart"] == "always"          # a kill, a crash or a clean exit alike
    assert u["Service"]["RestartSec"] == "100ms"        # a crashed agent back as soon as it can (a warm standby is sooner)
    assert u["Unit"]["StartLimitIntervalSec"] == "0"    # [Unit]: no "5 starts in 10 s, then failed for good"
    assert "StartLimitIntervalSec" not in u["Service"] and "StartLimitInterval" not in u["Service"]


def test_systemd_accepts_the_unit(tmp_path) -> None:
    exe = shutil.which("systemd-analyze")
    if exe is None:
        pytest.skip("no systemd-analyze on this machine")
    unit = tmp_path / "fpr-agent.service"
    unit.write_text(render_unit("FPR agent", "/bin/true", str(tmp_path), False))
    p = subprocess.run([exe, "verify", str(unit)], capture_output=True, text=True, check=False)
    assert "Unknown" not in p.stderr and "unknown" not in p.stderr, p.stderr
