"""Test helper (not a test): records messages until killed with SIGKILL.

Usage: python crash_child.py DIR FLUSH_S
Prints "file <path>" once, then "sent <seq> <stamp>" lines every 200 messages.
Each message carries its own enqueue wall-clock stamp.
"""

import sys
import time

from onboard.messages import AgentInfo

from gcs.recorder import Recorder, RecorderConfig

directory, flush_s = sys.argv[1], float(sys.argv[2])
rec = Recorder(RecorderConfig(directory=directory, flush_interval_s=flush_s)).start()
while not rec.stats.files:
    time.sleep(0.01)
print("file", rec.stats.files[0], flush=True)
seq = 0
while True:
    now = time.time()
    rec.record_struct("fpr/t/agent/0/info", AgentInfo(agent=0, theta_rad=0.5, v_fp_mps=(0.0, 0.0, 0.0), stamp_s=now, seq=seq))
    if seq % 200 == 0:
        print("sent", seq, repr(now), flush=True)
    seq += 1
    time.sleep(0.0005)
