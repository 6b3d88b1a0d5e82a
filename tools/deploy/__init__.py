"""Deployment of the onboard agent to the Raspberry Pis (``fpr-deploy``).

Two phases so that a failure on one Pi never leaves the fleet silently mixed:
*stage* (upload the wheel, install it into a fresh per-release venv, write the
agent config) on every Pi, then — only if every Pi staged — *activate* (switch
the ``current`` symlink, install/enable the service unit, restart, confirm
liveliness over zenoh, roll back that Pi on failure).  The summary says which
Pi runs what.
"""

from .config import DeployConfig, HostSpec, load_deploy_config
from .runner import DeployReport, HostResult, deploy

__all__ = ["DeployConfig", "HostSpec", "load_deploy_config", "DeployReport", "HostResult", "deploy"]
