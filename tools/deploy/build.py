"""Build the project wheel (out of tree, so the source tree gets no build/ dir)."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["BuildError", "build_command", "build_wheel", "project_root", "git_revision"]

_IGNORE = shutil.ignore_patterns(".venv", ".git", "build", "dist", "__pycache__", "*.egg-info",
                                 ".pytest_cache", ".hypothesis", ".benchmarks", "out", "*.mcap")


class BuildError(RuntimeError):
    """The wheel could not be built (one line)."""


def project_root() -> Path:
    return Path(__file__).resolve().parents[2]


def _has_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ImportError:  # parent package missing or not a package
        return False


def build_command(src: Path, out: Path) -> list[str]:
    """``python -m build --wheel`` if installed, else ``pip wheel --no-deps``."""
    # find_spec("build.__main__"), not "build": a stray build/ folder in the
    # working directory is found as a namespace package "build" too.
    if _has_module("build.__main__"):
        return [sys.executable, "-m", "build", "--wheel", "--outdir", str(out), str(src)]
    return [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)]


def git_revision(root: Path) -> str:
    """Short commit, '+dirty' if the tree has changes; 'nogit' outside a repository."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                             text=True, timeout=30, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=30).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "nogit"


def build_wheel(out_dir: Path, root: Path | None = None) -> Path:
    """Copy the tree to a temporary dir, build, return the wheel's path in ``out_dir``."""
    root = root or project_root()
    if not (root / "pyproject.toml").is_file():
        raise BuildError(f"{root}: no pyproject.toml, not the project root (installed without -e: "
                         "run from a checkout or give --wheel)")
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fpr-build-") as tmp:
        src = Path(tmp) / "src"
        shutil.copytree(root, src, ignore=_IGNORE, symlinks=True)
        cmd = build_command(src, out_dir)
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise BuildError(f"wheel build failed to run: {exc}") from None
        if r.returncode != 0:
            last = (r.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise BuildError(f"wheel build failed (exit {r.returncode}): {last}")
    wheels = sorted(out_dir.glob("fpr_ground_station-*.whl"), key=lambda p: p.stat().st_mtime)
    if not wheels:
        raise BuildError(f"wheel build produced no wheel in {out_dir}")
    return wheels[-1]
