"""Benchmark of ``fpr-log``'s report (run with --benchmark-enable).

On a demo-sized synthetic recording (3 agents, 55 s; the demo's is 13.6 k
messages) written by the real recorder: reading, tables and the 9 figures
with the HTML. ``FPR_BENCH_RECORDING=path.mcap`` benchmarks a real recording
(e.g. an ``fpr-sitl demo`` one) instead.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tools.logs.cli import main


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    env = os.environ.get("FPR_BENCH_RECORDING")
    if env:
        return Path(env)
    from tests.tools.test_logs import record_flight
    return record_flight(tmp_path_factory.mktemp("bench"), duration=55.0)


def test_bench_report_generation(benchmark, recording, tmp_path, capsys) -> None:
    out = tmp_path / "r"
    rc = benchmark.pedantic(lambda: main([str(recording), "--out", str(out), "--progress", "off"]),
                            rounds=3, iterations=1)
    capsys.readouterr()
    assert rc == 0 and len(list(out.glob("*.png"))) >= 8
