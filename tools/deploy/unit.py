"""The systemd unit that runs ``fpr-agent`` from the ``current`` release."""

from __future__ import annotations

__all__ = ["render_unit"]


def render_unit(description: str, exec_start: str, working_dir: str, user_unit: bool) -> str:
    wanted = "default.target" if user_unit else "multi-user.target"
    return (
        "# Installed by fpr-deploy; edits are overwritten on the next deployment.\n"
        "[Unit]\n"
        f"Description={description}\n"
        "After=network-online.target\n"
        "Wants=network-online.target\n"
        "\n"
        "[Service]\n"
        "Type=simple\n"
        f"WorkingDirectory={working_dir}\n"
        f"ExecStart={exec_start}\n"
        "Restart=on-failure\n"
        "RestartSec=2\n"
        "Environment=PYTHONUNBUFFERED=1\n"
        "\n"
        "[Install]\n"
        f"WantedBy={wanted}\n"
    )
