"""MCAP recorder: round trip of every bus message type, crash safety with a
real SIGKILL, rotation, full disk, queue overflow, recovery of damaged files."""

from __future__ import annotations

import errno
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from onboard import messages as bm
from onboard.configfile import ConfigError, convert

from gcs.alerts import AlertLog, Severity
from gcs.recorder import Recorder, RecorderConfig, recover, repair

HERE = Path(__file__).parent


def sample_messages() -> list[tuple[str, bm.BusMessage]]:
    """One realistic instance of every bus message type, with its key."""
    return [
        ("fpr/t/agent/0/info", bm.AgentInfo(agent=0, theta_rad=0.9, v_fp_mps=(0.1, 0.0, -0.2), seq=1, stamp_s=1.0)),
        ("fpr/t/agent/1/telemetry", bm.AgentTelemetry(agent=1, state="armed", battery_v=15.8, px4_mode="OFFBOARD",
                                                      peers_fresh=[0, 2], alerts=["x"])),
        ("fpr/t/teleop", bm.Teleop(v_p_mps=(0.2, 0, 0), theta_rad=[0.8, 0.8, 0.8], theta_rate_rps=[0.0, 0.1, 0.0])),
        ("fpr/t/command", bm.Command(id=7, action="arm", targets=[0, 1])),
        ("fpr/t/agent/2/ack", bm.CommandAck(id=7, agent=2, action="arm", result="accepted", state="armed")),
        ("fpr/t/sim/truth", bm.SimTruth(t_s=0.5, q=[0, 0, 1, 1, 0, 0, 0, 0.8, 0.8, 0.8], nu=[0.0] * 9)),
    ]


def test_every_message_type_is_sampled() -> None:
    assert {type(m) for _, m in sample_messages()} == set(bm.MESSAGE_TYPES)


def test_round_trip_every_message_type_official_reader(tmp_path: Path) -> None:
    rec = Recorder(RecorderConfig(directory=str(tmp_path))).start()
    samples = sample_messages()
    for k in range(3):
        for topic, msg in samples:
            assert rec.record_struct(topic, msg)
    stats = rec.stop()
    assert stats.written == 3 * len(samples) and stats.dropped == 0
    (path,) = stats.files
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 3 * len(samples)
        got = [(ch.topic, sc, m) for sc, ch, m in reader.iter_messages()]
    by_topic = {t: m for t, m in samples}
    for topic, schema, m in got:
        typ = type(by_topic[topic])
        assert schema.encoding == "jsonschema"
        sch = json.loads(schema.data)
        assert sch["type"] == "object" and "$ref" not in json.dumps(sch)
        assert set(sch["properties"]) >= set(typ.__struct_fields__)
        decoded = msgspec.json.decode(m.data, type=typ)  # typed decode validates
        assert decoded == by_topic[topic]
    # compressed chunks
    with open(path, "rb") as f:
        chunks = [ci for ci in make_reader(f).get_summary().chunk_indexes]
    assert chunks and all(ci.compression == "zstd" for ci in chunks)


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_other_compressions_round_trip(tmp_path: Path, compression: str) -> None:
    rec = Recorder(RecorderConfig(directory=str(tmp_path), compression=compression)).start()
    for topic, msg in sample_messages():
        rec.record_struct(topic, msg)
    (path,) = rec.stop().files
    msgs, rep = recover(path)
    assert rep.complete and len(msgs) == len(sample_messages())


def test_sigkill_loses_at_most_last_second_and_file_still_reads(tmp_path: Path) -> None:
    """A real recorder process killed with SIGKILL: everything enqueued more
    than 1 s before the kill is in the file, which reads without a footer."""
    proc = subprocess.Popen(
        [sys.executable, str(HERE / "crash_child.py"), str(tmp_path), "0.5"],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        first = proc.stdout.readline().split()
        assert first[0] == "file", first
        path = Path(first[1])
        last_sent = None
        for line in proc.stdout:  # let it record for ~2 s of its own clock
            _, seq, stamp = line.split()
            if last_sent is None:
                t0 = float(stamp)
            last_sent = (int(seq), float(stamp))
            if float(stamp) - t0 > 2.0:
                break
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    kill_time = time.time()
    assert proc.returncode == -signal.SIGKILL
    # the official seeking reader cannot use it (no footer / summary)
    with open(path, "rb") as f, pytest.raises(Exception):
        list(make_reader(f).iter_messages())
    msgs, rep = recover(path)
    assert not rep.complete and rep.reason
    assert rep.messages == len(msgs) > 0
    seqs = [msgspec.json.decode(m.message.data, type=bm.AgentInfo).seq for m in msgs]
    assert seqs == list(range(len(seqs)))  # an unbroken prefix
    last_stamp = msgspec.json.decode(msgs[-1].message.data, type=bm.AgentInfo).stamp_s
    assert last_stamp >= kill_time - 1.0, (last_stamp, kill_time)
    # and a repaired copy opens in the official reader
    fixed = tmp_path / "fixed.mcap"
    repair(path, fixed)
    with open(fixed, "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == len(msgs)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0))
def test_recovery_of_any_truncation_is_a_prefix(tmp_path: Path, small_file: Path, cut: float) -> None:
    path = small_file
    data = path.read_bytes()
    broken = tmp_path / f"cut_{cut!r}.mcap"
    n = int(len(data) * cut)
    broken.write_bytes(data[:n])
    msgs, rep = recover(broken)
    full, _ = recover(path)
    assert [m.message.data for m in msgs] == [m.message.data for m in full[: len(msgs)]]
    assert rep.bytes_ok <= rep.file_size
    footer_and_magic = 9 + 20 + 8
    if n < len(data) - footer_and_magic:
        assert not rep.complete and rep.reason


@pytest.fixture(scope="module")
def small_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("small")
    rec = Recorder(RecorderConfig(directory=str(d), chunk_size_bytes=2048)).start()
    for i in range(300):
        rec.record_struct("fpr/t/agent/0/info", bm.AgentInfo(agent=0, theta_rad=0.001 * i, v_fp_mps=(0, 0, 0), seq=i))
    (p,) = rec.stop().files
    return p


def test_corrupted_chunk_is_detected_and_reported(tmp_path: Path, small_file: Path) -> None:
    path = small_file
    data = bytearray(path.read_bytes())
    full, _ = recover(path)
    # a byte in the middle of the middle chunk's compressed records (the middle of the file
    # may fall in a message index, which carries no CRC: the test failed when it did)
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    c = chunks[len(chunks) // 2]
    mid = c.chunk_start_offset + c.chunk_length - c.compressed_size // 2
    data[mid] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    msgs, rep = recover(bad)
    assert not rep.complete
    assert len(msgs) < len(full)
    assert rep.bytes_ok <= mid
    assert "byte" in rep.reason


def test_not_mcap_reports_clearly(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    p.write_bytes(b"hello world, not an mcap")
    msgs, rep = recover(p)
    assert msgs == [] and "magic" in rep.reason


def test_rotation_by_size(tmp_path: Path) -> None:
    cfg = RecorderConfig(directory=str(tmp_path), rotate_size_bytes=20_000, chunk_size_bytes=4096)
    rec = Recorder(cfg).start()
    n = 3000
    for i in range(n):
        rec.record_struct("fpr/t/agent/0/info", bm.AgentInfo(agent=0, theta_rad=0.1, v_fp_mps=(0, 0, 0), seq=i))
    stats = rec.stop()
    assert len(stats.files) >= 2
    seqs = []
    for p in stats.files:
        msgs, rep = recover(p)
        assert rep.complete, rep.summary()
        assert rep.schemas and rep.channels  # every file self-describing
        seqs += [msgspec.json.decode(m.message.data, type=bm.AgentInfo).seq for m in msgs]
    assert seqs == list(range(n))


def test_rotation_by_time_with_injected_clock(tmp_path: Path) -> None:
    now = [1_000_000_000_000_000_000]
    cfg = RecorderConfig(directory=str(tmp_path), rotate_interval_s=10.0, flush_interval_s=0.01)
    rec = Recorder(cfg, clock_ns=lambda: now[0]).start()
    rec.record_struct("fpr/t/command", bm.Command(id=1, action="arm"))
    _wait(lambda: rec.stats.written == 1)
    now[0] += 11 * 10**9
    rec.record_struct("fpr/t/command", bm.Command(id=2, action="land"))
    _wait(lambda: len(rec.stats.files) == 2)
    stats = rec.stop()
    ids = [[m.json()["id"] for m in recover(p)[0]] for p in stats.files]
    assert ids[0] == [1] and sum(ids, []) == [1, 2]


def test_explicit_rotate(tmp_path: Path) -> None:
    rec = Recorder(RecorderConfig(directory=str(tmp_path))).start()
    rec.record("fpr/t/raw", b'{"a": 1}')
    rec.rotate()
    rec.record("fpr/t/raw", b'{"a": 2}')
    stats = rec.stop()
    assert len(stats.files) == 2
    assert [recover(p)[0][0].json() for p in stats.files] == [{"a": 1}, {"a": 2}]
    assert recover(stats.files[0])[0][0].schema is None  # schemaless JSON channel


class _FullDisk(io.RawIOBase):
    """A file that accepts ``capacity`` bytes, then fails with ENOSPC like a full disk."""

    def __init__(self, capacity: int) -> None:
        self.capacity, self.size = capacity, 0

    def writable(self) -> bool:
        return True

    def write(self, b) -> int:  # type: ignore[override]
        if self.size + len(b) > self.capacity:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.size += len(b)
        return len(b)

    def tell(self) -> int:
        return self.size


def test_full_disk_stops_recording_with_alert_simulated(tmp_path: Path) -> None:
    alerts = AlertLog()
    rec = Recorder(
        RecorderConfig(directory=str(tmp_path), flush_interval_s=0.01),
        alerts=alerts,
        opener=lambda p: io.BufferedWriter(_FullDisk(4000), buffer_size=512),
    ).start()
    accepted = 0
    for i in range(2000):
        accepted += rec.record_struct("fpr/t/agent/0/info", bm.AgentInfo(agent=0, theta_rad=0.1, v_fp_mps=(0, 0, 0), seq=i))
        if i % 100 == 0:
            time.sleep(0.005)
    _wait(lambda: rec.stats.state == "failed")
    st_ = rec.stats
    assert "disk full" in st_.error
    assert rec.record("fpr/t/x", b"{}") is False  # later messages refused, no exception
    assert rec.stats.dropped_after_failure >= 1
    (alert,) = alerts.active()
    assert alert.severity == Severity.CRITICAL and "recording stopped" in alert.text
    rec.stop()


def test_full_disk_on_real_tiny_tmpfs() -> None:
    """A real 64 KiB tmpfs (needs mount privileges; skipped otherwise)."""
    mnt = Path(f"/tmp/fpr-gcs-tmpfs-{os.getpid()}")
    mnt.mkdir(exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != 0:
        mnt.rmdir()
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        alerts = AlertLog()
        rec = Recorder(RecorderConfig(directory=str(mnt), flush_interval_s=0.01, compression="none",
                                      chunk_size_bytes=4096), alerts=alerts).start()
        i = 0
        while rec.stats.state != "failed" and i < 200_000:
            rec.record("fpr/t/blob", json.dumps({"i": i, "pad": "x" * 200}).encode())
            i += 1
            if i % 10 == 0:
                time.sleep(0.001)
        _wait(lambda: rec.stats.state == "failed")
        assert "disk full" in rec.stats.error
        assert any("recording stopped" in a.text for a in alerts.active())
        rec.stop()
        # what was written before the disk filled still reads
        msgs, rep = recover(rec.stats.files[0])
        assert len(msgs) > 0 and not rep.complete, rep.summary()
        assert [m.json()["i"] for m in msgs] == list(range(len(msgs)))
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)
        mnt.rmdir()


def test_queue_overflow_counts_drops_and_never_blocks(tmp_path: Path) -> None:
    gate = threading.Event()

    class Slow(io.RawIOBase):
        def writable(self) -> bool:
            return True

        def write(self, b) -> int:  # type: ignore[override]
            gate.wait(10)
            return len(b)

    rec = Recorder(RecorderConfig(directory=str(tmp_path), queue_size=50, flush_interval_s=0.01),
                   opener=lambda p: Slow()).start()
    results = [rec.record("fpr/t/x", b"{}") for _ in range(500)]
    assert results.count(False) >= 400
    assert rec.stats.dropped_queue_full == results.count(False)
    gate.set()
    rec.stop()


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match="flush_interval_s"):
        convert({"flush_interval_s": 5.0}, RecorderConfig, "gcs.yaml")
    with pytest.raises(ConfigError, match="compression"):
        convert({"compression": "gzip"}, RecorderConfig, "gcs.yaml")


def _wait(cond, timeout: float = 20.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError("condition not reached")
        time.sleep(0.005)
