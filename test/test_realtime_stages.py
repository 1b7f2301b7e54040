"""The two stages of :mod:`antislip_ros.nodes.realtime`, in a process of their own: after
``prepare`` the process is pinned and its memory locked but every thread still runs at normal
priority (start-up and discovery); ``schedule`` puts every thread, one started before it among
them, under SCHED_FIFO."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

import timeouts
from ros_domain import REPO

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="needs root (SCHED_FIFO permitted)")

STAGES = """
import json, os, threading
from antislip_ros.nodes import realtime
event = threading.Event()
worker = threading.Thread(target=event.wait, daemon=True)
worker.start()
def policies():
    return sorted({os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")})
cpu = max(os.sched_getaffinity(0))
status = realtime.prepare(7, str(cpu))
seen = {"prepared": policies(), "status": status.as_dict()}
realtime.schedule(status)
seen["scheduled"] = policies()
seen["status after"] = status.as_dict()
seen["cpus"] = sorted(os.sched_getaffinity(worker.native_id))
seen["cpu"] = cpu
print(json.dumps(seen))
"""


def _stages(*prefix) -> dict:
    done = subprocess.run([*prefix, sys.executable, "-c", STAGES], cwd=REPO, text=True,
                          capture_output=True, timeout=timeouts.COMMAND,
                          env={**os.environ, "PYTHONPATH": str(REPO)})
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_prepare_pins_and_locks_and_schedule_raises_every_thread():
    seen = _stages()
    assert seen["prepared"] == [os.SCHED_OTHER]
    assert seen["status"]["memory_locked"] and seen["status"]["policy"] == "SCHED_OTHER"
    assert seen["status"]["cpus"] == str(seen["cpu"]) and seen["cpus"] == [seen["cpu"]]
    assert seen["scheduled"] == [os.SCHED_FIFO]
    after = seen["status after"]
    assert (after["policy"], after["priority"], after["gc_disabled"]) == ("SCHED_FIFO", 7, True)
    assert after["warnings"] == []


@pytest.mark.skipif(shutil.which("capsh") is None, reason="needs capsh to withdraw the rights")
def test_without_the_rights_each_stage_says_what_it_could_not_do():
    seen = _stages("capsh", "--drop=cap_sys_nice,cap_ipc_lock", "--", "-c", 'exec "$@"', "sh")
    assert seen["prepared"] == seen["scheduled"] == [os.SCHED_OTHER]
    first, second = seen["status after"]["warnings"]
    assert first.startswith("memory not locked (")
    assert second.startswith("SCHED_FIFO priority 7 not permitted (")
    assert second.endswith("): normal scheduling")
