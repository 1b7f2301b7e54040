"""``bench/machine_floor.py``: a SCHED_FIFO 99 sleeper per CPU, its lateness figures in order,
and the SCHED_FIFO it claims, seen from /proc while it runs."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

import timeouts
from ros_domain import REPO

pytestmark = [pytest.mark.realtime,
              pytest.mark.skipif(os.geteuid() != 0, reason="needs root (SCHED_FIFO permitted)")]
TOOL = REPO / "bench" / "machine_floor.py"


def test_each_cpu_gets_a_priority_99_sleeper_and_its_figures():
    cpus = sorted(os.sched_getaffinity(0))
    proc = subprocess.Popen([sys.executable, str(TOOL), "--seconds", "2", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = {}
    deadline = time.monotonic() + timeouts.COMMAND
    # each probe is seen until it runs SCHED_FIFO (it starts at normal scheduling)
    while proc.poll() is None and time.monotonic() < deadline and not (
            len(seen) == len(cpus) and set(seen.values()) == {(os.SCHED_FIFO, 99)}):
        with open(f"/proc/{proc.pid}/task/{proc.pid}/children") as f:
            children = [int(c) for c in f.read().split()]
        for pid in children:
            try:
                seen[pid] = (os.sched_getscheduler(pid), os.sched_getparam(pid).sched_priority)
            except OSError:
                pass
        time.sleep(0.05)
    out, err = proc.communicate(timeout=timeouts.COMMAND)
    assert proc.returncode == 0, err
    assert len(seen) == len(cpus) and set(seen.values()) == {(os.SCHED_FIFO, 99)}, seen
    rows = json.loads(out)
    assert [r["cpu"] for r in rows] == cpus
    for r in rows:
        assert 1000 < r["wakeups"] <= 2000  # 1 ms sleeps for 2 s
        assert 0 <= r["p50_ms"] <= r["p99_ms"] <= r["p9999_ms"] <= r["max_ms"]
        assert r["over_3ms"] <= r["over_1ms"] <= r["wakeups"] and r["steal_ms"] >= 0
