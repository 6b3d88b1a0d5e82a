"""The systemd unit that runs ``fpr-agent`` from the ``current`` release."""

from __future__ import annotations

__all__ = ["render_unit"]


def render_unit(description: str, exec_start: str, working_dir: str, user_unit: bool) -> str:
    """The unit text. A system unit also lifts the limits the agent's loop set-up
    needs (``onboard/runtime/realtime.py``): unlimited locked memory and
    realtime priorities; a user unit cannot raise them past its manager's."""
    wanted = "default.target" if user_unit else "multi-user.target"
    limits = "" if user_unit else "LimitMEMLOCK=infinity\nLimitRTPRIO=99\n"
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
        f"{limits}"
        "\n"
        "[Install]\n"
        f"WantedBy={wanted}\n"
    )
