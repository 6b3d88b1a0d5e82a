"""tools/deploy/deploy.example.yaml names agent configs that exist (no sshd needed)."""

from __future__ import annotations

from pathlib import Path

from onboard.runtime.config import load_agent_config
from tools.deploy.config import load_deploy_config

EXAMPLE = Path(__file__).resolve().parents[2] / "tools" / "deploy" / "deploy.example.yaml"


def test_each_host_names_its_own_agent_config() -> None:
    cfg = load_deploy_config(EXAMPLE)
    assert [h.index for h in cfg.hosts] == [0, 1, 2]
    for h in cfg.hosts:
        assert load_agent_config(h.agent_config).agent == h.index, h
