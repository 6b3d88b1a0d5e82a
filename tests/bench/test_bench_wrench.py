"""Benchmarks of the wrench-capability analysis (run with --benchmark-enable).

Targets (issue 3, n = 3): three margins of one configuration <= 0.5 ms, a 1°
sweep (89 configurations) <= 50 ms, the 5° roll/pitch map with 1° leg steps
<= 30 s on 2 cores. n = 4 and n = 6 are reported. With benchmarks disabled
(the default run) each body runs once, on a small grid for the map.
"""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest

from onboard.model import RobotParams, load_robot, load_robot_config, make_q
from onboard.model.rotations import euler_zyx_to_quat
from onboard.wrench import capacity_margin, default_thrust_set, leg_sweep

ROOT = Path(__file__).resolve().parents[2]
CFG = ROOT / "config" / "robot.yaml"
INCLINED = euler_zyx_to_quat(math.radians(10), math.radians(25), 0.0)


def params_n(n: int) -> RobotParams:
    if n == 3:
        return load_robot(CFG)
    cfg = load_robot_config(CFG)
    qc = msgspec.structs.replace(cfg.quadrotors, masses=[1.02] * n)
    return RobotParams.from_config(msgspec.structs.replace(cfg, n_legs=n, quadrotors=qc))


@pytest.mark.parametrize("n", [3, 4, 6, 8])
def test_bench_capacity_margin(benchmark, n: int) -> None:
    """ζ, ζ_f, ζ_τ of one configuration (issue 21 targets: n = 4 ≤ 1 ms, 6 ≤ 5 ms, 8 ≤ 20 ms;
    printed, not asserted). n = 8 (seconds) only with --benchmark-enable or FPR_BENCH_WRENCH_N8=1."""
    import os

    if n == 8 and benchmark.disabled and os.environ.get("FPR_BENCH_WRENCH_N8") != "1":
        pytest.skip("n = 8 takes seconds: --benchmark-enable or FPR_BENCH_WRENCH_N8=1")
    p = params_n(n)
    default_thrust_set(p)  # build the ATS once (cached)
    q = make_q([0, 0, 0], INCLINED, np.radians(np.linspace(35, 50, n)))
    if n >= 6:
        m = benchmark.pedantic(capacity_margin, args=(p, q), rounds={6: 3, 8: 1}[n], iterations=1)
    else:
        m = benchmark(capacity_margin, p, q)
    assert m.feasible


@pytest.mark.parametrize("n", [3, 4])
def test_bench_leg_sweep(benchmark, n: int) -> None:
    p = params_n(n)
    default_thrust_set(p)
    if n == 3:
        sw = benchmark(leg_sweep, p, INCLINED)
    else:
        sw = benchmark.pedantic(leg_sweep, args=(p, INCLINED), rounds=3, iterations=1)
    assert sw.theta_deg.shape == (89,) and sw.feasible.any()


def test_bench_orientation_map_2_workers(benchmark, tmp_path: Path) -> None:
    from tools.wrench.cli import main

    out = tmp_path / "map.csv"
    full = not benchmark.disabled
    args = ["map", "--config", str(CFG), "--workers", "2", "--no-progress", "--format", "csv", "--output", str(out)]
    args += ["--step", "5", "--max", "90"] if full else ["--step", "45", "--max", "90", "--leg-step", "5"]
    rc = benchmark.pedantic(main, args=(args,), rounds=1, iterations=1)
    assert rc == 0
    assert len(out.read_text().splitlines()) == 1 + (19 * 19 if full else 9)


def _best_s(fn, repeat: int) -> float:
    import time

    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def test_margins_per_configuration_before_after_same_run(capsys) -> None:
    """Issue 21: ζ, ζ_f, ζ_τ of one configuration for n = 3, 4, 6 (8 with
    FPR_BENCH_WRENCH_N8=1: the old enumeration takes ~10 s there), before (the old
    enumeration, tests/wrench/enumeration_oracle.py, + margins_from_hrep) and after
    (capacity_margin), in this run, best of a few; prints, asserts only equal margins."""
    import os

    from onboard.wrench import wrench_problem, wrench_set
    from onboard.wrench.margins import margins_from_hrep
    from tests.wrench.enumeration_oracle import minkowski_hrep_oracle

    ns = [3, 4, 6] + ([8] if os.environ.get("FPR_BENCH_WRENCH_N8") == "1" else [])
    lines = []
    for n in ns:
        p = params_n(n)
        ats = default_thrust_set(p)
        q = make_q([0, 0, 0], INCLINED, np.radians(np.linspace(35, 50, n)))
        pb = wrench_problem(p, q)

        def old():  # today's path before issue 21 (n = 3: the same W^-1 fast path)
            if n == 3:
                return capacity_margin(p, q)
            ws = wrench_set(pb, ats)
            parts = ([P.points @ pb.A[i].T for i, P in enumerate(ws.polygons)],
                     [pb.A[i] @ P.basis for i, P in enumerate(ws.polygons)],
                     [P.dim for P in ws.polygons], [P.z for P in ws.polygons])
            return margins_from_hrep(minkowski_hrep_oracle(*parts), pb.p, pb.r_p)

        rep = {3: 20, 4: 10, 6: 3, 8: 2}[n]
        t_new = t_old = float("inf")
        for _ in range(rep):  # interleaved, so that the other jobs' load hits both alike
            t_new = min(t_new, _best_s(lambda: capacity_margin(p, q), 1))
            t_old = min(t_old, _best_s(old, 1))
        m = capacity_margin(p, q)
        o = old()
        ref = (o.zeta, o.zeta_f, o.zeta_tau) if n == 3 else o
        assert np.allclose((m.zeta, m.zeta_f, m.zeta_tau), ref, atol=1e-9)
        lines.append(f"n={n}: before {1e3 * t_old:.2f} ms, after {1e3 * t_new:.2f} ms (x{t_old / t_new:.1f})")
    with capsys.disabled():
        print("\n[wrench margins per configuration] " + "; ".join(lines))


def test_margins_per_configuration_n_3_4_6_8(capsys, pytestconfig) -> None:
    """Issue 21: ms per configuration of ``capacity_margin`` for n = 3, 4, 6, 8 (best of a few;
    n = 8 with --benchmark-enable or FPR_BENCH_WRENCH_N8=1), printed with the load average; no
    timed assertion. Compare with a git revision: ``against_a_revision`` below."""
    import os

    n8 = bool(pytestconfig.getoption("benchmark_enable", False)) or os.environ.get("FPR_BENCH_WRENCH_N8") == "1"
    lines = []
    for n in [3, 4, 6] + ([8] if n8 else []):
        p = params_n(n)
        default_thrust_set(p)
        q = make_q([0, 0, 0], INCLINED, np.radians(np.linspace(35, 50, n)))
        best = _best_s(lambda p=p, q=q: capacity_margin(p, q), {3: 50, 4: 50, 6: 5, 8: 2}[n])
        lines.append(f"n={n}: {1e3 * best:.2f} ms")
    load = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    with capsys.disabled():
        print(f"\n[wrench capacity_margin per configuration, load {load}] " + "; ".join(lines))


def _wrench_at_revision(rev: str, dest: Path):
    """onboard/wrench as it was at git revision ``rev``, importable as package ``wrench_<rev>``
    (its imports of onboard.wrench rewritten); None without git or the revision."""
    import importlib
    import subprocess
    import sys

    name = f"wrench_{rev}"
    try:
        files = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "--name-only", rev, "onboard/wrench/"],
                               capture_output=True, text=True, check=True).stdout.split()
        pkg = dest / name
        pkg.mkdir(parents=True, exist_ok=True)
        for f in files:
            src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{f}"], capture_output=True, text=True,
                                 check=True).stdout
            (pkg / Path(f).name).write_text(src.replace("onboard.wrench", name))
    except (OSError, subprocess.CalledProcessError):
        return None
    sys.path.insert(0, str(dest))
    return importlib.import_module(f"{name}.margins")


def test_margins_per_configuration_against_a_revision(capsys, tmp_path: Path) -> None:
    """Issue 21, session 4: the margins path (``_margins_any_n``: slices + facets, no model)
    at git revision FPR_BENCH_WRENCH_REV (e.g. 5717fdb, before session 4) against today's, interleaved
    in this run, best of a few, n = 4, 5, 6 (8 with FPR_BENCH_WRENCH_N8=1); prints, asserts equal margins."""
    import os

    from onboard.wrench import wrench_problem
    from onboard.wrench.margins import _margins_any_n

    rev = os.environ.get("FPR_BENCH_WRENCH_REV")
    if not rev:
        pytest.skip("set FPR_BENCH_WRENCH_REV to a git revision to compare with")
    old = _wrench_at_revision(rev, tmp_path)
    if old is None:
        pytest.skip(f"git revision {rev} not available")
    lines = []
    for n in [4, 5, 6] + ([8] if os.environ.get("FPR_BENCH_WRENCH_N8") == "1" else []):
        p = params_n(n)
        ats = default_thrust_set(p)
        pb = wrench_problem(p, make_q([0, 0, 0], INCLINED, np.radians(np.linspace(35, 50, n))))
        t_new = t_old = float("inf")
        for _ in range({4: 30, 5: 10, 6: 5, 8: 2}[n]):
            t_new = min(t_new, _best_s(lambda: _margins_any_n(pb, ats), 1))
            t_old = min(t_old, _best_s(lambda: old._margins_any_n(pb, ats), 1))
        a, b = _margins_any_n(pb, ats), old._margins_any_n(pb, ats)
        assert np.allclose((a.zeta, a.zeta_f, a.zeta_tau), (b.zeta, b.zeta_f, b.zeta_tau), rtol=0, atol=1e-9)
        lines.append(f"n={n}: {rev} {1e3 * t_old:.2f} ms, now {1e3 * t_new:.2f} ms (x{t_old / t_new:.1f})")
    with capsys.disabled():
        print("\n[wrench margins, slices + facets] " + "; ".join(lines))


def test_margins_numpy_vs_kernel_same_run(capsys) -> None:
    """Issue 21: the margins' facet pass of one configuration, the numpy reference
    (``facets.facet_margins``) against the compiled branch and bound (``facets_jit``), n = 4, 5,
    6, 8 (``capacity_margin`` takes the kernel for n >= 6; n = 4: ``four.py``, n = 5: the reference),
    interleaved in this run, best of a few, with the load average; asserts equal margins.
    The kernel is compiled (or loaded from numba's cache) first: ``warm_up``, timed."""
    from onboard.wrench import facets_jit, wrench_problem
    from onboard.wrench.facets import facet_margins
    from onboard.wrench.polytope import slice_thrust_set

    if not facets_jit.AVAILABLE:
        pytest.skip("numba is not installed")
    t_warm = facets_jit.warm_up()
    lines = []
    for n in [4, 5, 6, 8]:
        p = params_n(n)
        ats = default_thrust_set(p)
        pb = wrench_problem(p, make_q([0, 0, 0], INCLINED, np.radians(np.linspace(35, 50, n))))
        polys = [slice_thrust_set(ats, pb.u[i], float(pb.c[i])) for i in range(n)]
        parts = ([P.points @ pb.A[i].T for i, P in enumerate(polys)], [pb.A[i] @ P.basis for i, P in enumerate(polys)],
                 [P.dim for P in polys], [P.z for P in polys], pb.p, pb.r_p)
        stats: dict = {}
        t_np = t_jit = float("inf")
        for _ in range({4: 10, 5: 5, 6: 3, 8: 2}[n]):  # interleaved: the other jobs' load hits both alike
            t_jit = min(t_jit, _best_s(lambda parts=parts, stats=stats: facets_jit.facet_margins_jit(*parts, stats=stats), 1))
            t_np = min(t_np, _best_s(lambda parts=parts: facet_margins(*parts), 1))
        a, b = facets_jit.facet_margins_jit(*parts), facet_margins(*parts)
        assert np.allclose(a, b, rtol=1e-11, atol=1e-9)
        lines.append(f"n={n}: numpy {1e3 * t_np:.2f} ms, kernel {1e3 * t_jit:.2f} ms (x{t_np / t_jit:.1f}; "
                     f"{stats['cells']} cells, {stats['leaves']} enumerated)")
    load = " ".join(Path("/proc/loadavg").read_text().split()[:3]) if Path("/proc/loadavg").exists() else "?"
    with capsys.disabled():
        print(f"\n[wrench margins numpy vs kernel, load {load}, warm_up {t_warm:.2f} s] " + "; ".join(lines))
