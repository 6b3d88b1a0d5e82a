"""Fixtures of the tests that run real PX4 SITL (``../shared/px4/``, or ``FPR_PX4``).

The build is unpacked once per session into a temporary folder
(:class:`sitl.hil.px4_sitl.Px4Build`); without a build every test here skips
and says why. Ports are drawn below the ephemeral range (tests/ports.py), so
runs by several developers on one machine do not collide.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from sitl.hil.px4_sitl import Px4Build, Px4Error, default_build_spec
from tests.ports import port_free, random_base


@pytest.fixture(scope="session")
def px4_build():
    spec = default_build_spec()
    if spec is None:
        pytest.skip("no PX4 SITL build: set FPR_PX4=DIR|TAR.GZ or provide ../shared/px4/px4_sitl.tar.gz")
    try:
        build = Px4Build.resolve(spec)
    except Px4Error as exc:
        pytest.fail(f"the PX4 build exists but is unusable: {exc}")
    yield build
    build.close()


def px4_processes(build: Px4Build) -> list[tuple[int, str]]:
    """Running processes whose command line names this build (only our test's PX4s)."""
    root = str(build.root)
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if root in cmd and "bin/px4" in cmd:
            out.append((int(d.name), cmd.strip()))
    return out


@pytest.fixture
def no_px4_left(px4_build):
    """Asserts, after the test, that no PX4 of this build is left running."""
    yield
    left = px4_processes(px4_build)
    for pid, _ in left:  # do not leave them to the next test either
        try:
            os.kill(pid, 9)
        except OSError:
            pass
    assert not left, f"PX4 processes left running: {left}"


@pytest.fixture
def ports():
    """Free port bases (tcp, mavlink local, mavlink remote) for up to 3 quadrotors."""
    for _ in range(50):
        b = random_base(4, step=4)
        c = random_base(8, step=8)
        if all(port_free(b + i) for i in range(3)) and all(port_free(c + i) for i in range(8)):
            return b, c, c + 4
    pytest.fail("no free ports")
