"""The systemd unit that runs ``fpr-agent`` from the ``current`` release."""

from __future__ import annotations

__all__ = ["RESTART_SEC", "render_unit"]


#: how soon systemd starts the agent again once it is gone (systemd's own default, 100 ms)
RESTART_SEC = "100ms"


def render_unit(description: str, exec_start: str, working_dir: str, user_unit: bool) -> str:
    """The unit text. A system unit also lifts the limits the agent's loop set-up
    needs (``onboard/runtime/realtime.py``): unlimited locked memory and
    realtime priorities; a user unit cannot raise them past its manager's.

    Supervision (docs/failsafes.md, "Process supervision"): an agent that is
    gone in flight — killed, crashed, exited — is started again at once
    (``Restart=always``, ``RestartSec=100ms``) and resumes OFFBOARD flight if
    its PX4 still flies it; systemd never gives up on it
    (``StartLimitIntervalSec=0`` in [Unit]: by default 5 starts within 10 s
    leave the unit failed for good). ``systemctl stop`` still stops it."""
    wanted = "default.target" if user_unit else "multi-user.target"
    limits = "" if user_unit else "LimitMEMLOCK=infinity\nLimitRTPRIO=99\n"
    return (
        "# Installed by fpr-deploy; edits are overwritten on the next deployment.\n"
        "[Unit]\n"
        f"Description={description}\n"
        "After=network-online.target\n"
        "Wants=network-online.target\n"
        "StartLimitIntervalSec=0\n"
        "\n"
        "[Service]\n"
        "Type=simple\n"
        f"WorkingDirectory={working_dir}\n"
        f"ExecStart={exec_start}\n"
        "Restart=always\n"
        f"RestartSec={RESTART_SEC}\n"
        "Environment=PYTHONUNBUFFERED=1\n"
        f"{limits}"
        "\n"
        "[Install]\n"
        f"WantedBy={wanted}\n"
    )
