"""Process set-up for the loop (onboard.runtime.realtime) and the machine stall probe."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from onboard.runtime.realtime import memlock_refusal, set_realtime
from onboard.runtime.stallprobe import during_stalls


def _run(code: str) -> dict:
    """Run ``code`` in a fresh interpreter (locking memory or changing the
    scheduler of the test process itself would outlive the test)."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_blas_pools_limited_to_one_thread():
    got = _run("""
        import json, numpy
        from threadpoolctl import threadpool_info
        from onboard.runtime.realtime import limit_blas_threads
        before = [p["num_threads"] for p in threadpool_info()]
        limit_blas_threads(1)
        numpy.linalg.solve(numpy.eye(300) * 2.0, numpy.ones(300))
        print(json.dumps({"before": before, "after": [p["num_threads"] for p in threadpool_info()]}))
    """)
    assert got["after"] and set(got["after"]) == {1}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mlockall is Linux")
def test_lock_memory_locks_on_fault():
    got = _run("""
        import json
        from onboard.runtime.realtime import lock_memory
        def vmlck():
            for line in open("/proc/self/status"):
                if line.startswith("VmLck:"):
                    return int(line.split()[1])
        ok = lock_memory()
        before = vmlck()
        buf = bytearray(64 << 20)  # touched when zeroed: locked as faulted
        print(json.dumps({"ok": ok, "before": before, "after": vmlck()}))
    """)
    if not got["ok"]:
        pytest.skip("mlockall refused here (no CAP_IPC_LOCK and a low RLIMIT_MEMLOCK)")
    assert got["before"] > 0
    assert got["after"] - got["before"] >= 60 << 10  # kB


def test_set_realtime_off_and_refused(caplog):
    assert set_realtime(0) is False
    assert set_realtime(1000) is False  # not a valid SCHED_FIFO priority: warned, not raised
    assert "refused" in caplog.text
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_stall_probe_runs_and_reports_json():
    out = subprocess.run(
        [sys.executable, "-m", "onboard.runtime.stallprobe", "--duration", "0.3", "--priority", "0", "--threshold-ms", "0.5"],
        capture_output=True, text=True, timeout=60,
    )
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["realtime"] is False
    assert 150 <= got["wakeups"] <= 300  # 1 ms period for 0.3 s (re-anchoring after stalls skips some)
    assert all(late > 5e-4 for _, late in got["stalls"])
    bad = subprocess.run([sys.executable, "-m", "onboard.runtime.stallprobe", "--duration", "0.1", "--cpu", "999"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--cpu 999" in bad.stderr


def test_during_stalls_matches_overlapping_spans():
    stalls = [(10.010, 0.004), (20.0, 0.0006)]  # off the CPU in [10.005, 10.010]; a short one at 20 s
    ticks = [(10.000, 0.004), (10.006, 0.001), (10.0101, 0.004), (19.999, 0.002)]
    assert during_stalls(ticks, stalls, min_stall_s=1e-3) == [False, True, False, False]
    assert during_stalls(ticks, stalls, min_stall_s=5e-4) == [False, True, False, True]


def test_memory_is_locked_only_where_the_limit_cannot_be_hit():
    import resource

    assert memlock_refusal(8 << 20, euid=0) is None  # root: CAP_IPC_LOCK ignores the limit
    assert memlock_refusal(resource.RLIM_INFINITY, euid=1000) is None
    why = memlock_refusal(8 << 20, euid=1000)
    assert why is not None and "RLIMIT_MEMLOCK is 8388608 bytes" in why


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("setpriv"), reason="needs root and setpriv to become another user")
def test_unprivileged_agent_warns_and_does_not_lock():
    nobody = ["setpriv", "--reuid", "65534", "--regid", "65534", "--clear-groups", sys.executable, "-c"]
    if subprocess.run([*nobody, "import onboard.runtime.realtime"], capture_output=True, timeout=60).returncode != 0:
        pytest.skip("this checkout or its venv is not readable by user nobody")
    out = subprocess.run(
        [*nobody,
         "import json, logging; logging.basicConfig();"
         "from onboard.runtime.realtime import lock_memory, set_realtime;"
         "print(json.dumps([lock_memory(), set_realtime(20)]))"],
        capture_output=True, text=True, timeout=60,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout) == [False, False]
    assert "memory lock refused: RLIMIT_MEMLOCK" in out.stderr
    assert "realtime priority 20 refused" in out.stderr
