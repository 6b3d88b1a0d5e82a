"""Reading a secret from a file: the one place that refuses a key others can read."""

from __future__ import annotations

from pathlib import Path

__all__ = ["read_secret"]


def read_secret(path: str | Path, what: str, error: type[Exception]) -> tuple[Path, bytes]:
    """``(path, bytes)`` of a secret file; ``error`` (one line naming the file) if it cannot be
    read or if group/others may read it (a key must be mode 0600 or stricter)."""
    p = Path(path).expanduser()
    try:
        st = p.stat()
        data = p.read_bytes()
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from None
    if st.st_mode & 0o077:
        raise error(f"{p}: mode {st.st_mode & 0o777:04o}: {what} must not be readable by group/others (chmod 600)")
    return p, data
