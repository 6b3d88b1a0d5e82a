"""Where the programs find their configuration files.

Every default path of the project is written ``config/<name>`` (e.g.
``config/robot.yaml``, the agents' ``robot_config``, a scenario's
``gains``). Such a *config name* is looked up, first hit wins, in:

1. ``$FPR_CONFIG_DIR/<name>`` — your own folder of configs (a Pi's
   ``/etc/fpr``, a lab's robot); it may hold only the files you change;
2. the checkout: ``./config/<name>`` under the working directory, then the
   ``config/`` of the source tree this code runs from (an editable install);
3. the packaged defaults: the repository's ``config/`` folder, installed
   with the package as ``fpr_config`` (``pip install .`` from any folder).

Any other path (absolute, ``./config/...``, ``my/robot.yaml``) is explicit
and taken as given — ``--config FILE`` always wins.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

__all__ = ["ENV_VAR", "PREFIX", "config_name", "search_dirs", "resolve", "where_looked", "packaged_dir"]

#: environment variable naming a folder of configs searched before the defaults
ENV_VAR = "FPR_CONFIG_DIR"
#: the prefix that marks a config name
PREFIX = "config/"
#: the import name under which the repository's ``config/`` folder is installed
PACKAGE = "fpr_config"


def config_name(path: str | Path) -> str | None:
    """``<name>`` of a config name ``config/<name>``; None for an explicit path."""
    s = str(path).replace(os.sep, "/")
    if os.path.isabs(s) or not s.startswith(PREFIX) or len(s) == len(PREFIX):
        return None
    return s[len(PREFIX):]


def packaged_dir() -> Path | None:
    """The installed copy of ``config/`` (package ``fpr_config``), if installed."""
    try:
        spec = importlib.util.find_spec(PACKAGE)
    except (ImportError, ValueError):
        return None
    locs = list(spec.submodule_search_locations or []) if spec is not None else []
    return next((Path(p) for p in locs if Path(p).is_dir()), None)  # an editable install adds a hook entry


def _source_tree_dir() -> Path | None:
    root = Path(__file__).resolve().parents[1]
    return root / "config" if (root / "pyproject.toml").is_file() and (root / "config").is_dir() else None


def search_dirs() -> list[tuple[str, Path]]:
    """The folders a config name is looked up in, in order, each with a label."""
    out: list[tuple[str, Path]] = []
    env = os.environ.get(ENV_VAR, "").strip()
    if env:
        out.append((f"${ENV_VAR}", Path(env).expanduser()))
    out.append(("./config", Path.cwd() / "config"))
    src = _source_tree_dir()
    if src is not None:
        out.append(("the checkout", src))
    pkg = packaged_dir()
    if pkg is not None:
        out.append(("the packaged defaults", pkg))
    seen: set[Path] = set()
    unique = []
    for label, d in out:  # ./config is the checkout when run from it
        key = d.absolute().resolve()
        if key not in seen:
            seen.add(key)
            unique.append((label, d.absolute()))
    return unique


def resolve(path: str | Path) -> Path:
    """The file ``path`` names: an explicit path as given, a config name where first found.

    A config name found nowhere is returned as given (so that the caller's
    "cannot read" error names it); :func:`where_looked` says where it was sought.
    """
    name = config_name(path)
    if name is None:
        return Path(path)
    for _, d in search_dirs():
        p = d / name
        if p.is_file():
            return p
    return Path(path)


def where_looked(path: str | Path) -> str:
    """One phrase: the folders searched for a config name ('' for an explicit path)."""
    name = config_name(path)
    if name is None:
        return ""
    return "looked in " + ", ".join(f"{label} ({d})" for label, d in search_dirs())
