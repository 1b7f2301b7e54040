"""What ``antislip run`` leaves behind when it dies without cleaning up (SIGKILL): its node
processes, its temporary directory and the Fast DDS shared-memory segments of its nodes.

    python -m antislip_ros.run_cleanup WORKDIR PARENT_PID

``antislip run`` starts this watcher first. While the parent lives, it notes the process groups
listed in ``WORKDIR/children``, the Fast DDS segments in ``/dev/shm`` their processes map, and
those that appear in ``/dev/shm`` while it watches (a segment mapped between two readings of the
maps and unmapped by a node's teardown before the last one is still noted); the parent's death
wakes it at once (``PR_SET_PDEATHSIG``), and it notes them once more while the nodes, sent
SIGTERM by the same death, are still ending. Then: if ``WORKDIR`` is still there (the
parent could not clean up) it stops those groups (SIGTERM, then SIGKILL) and removes the
directory; in any case it removes the noted segments that no living process maps any more (Fast
DDS leaves them behind after a SIGKILL), with their lock file and port mutex, and exits.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import signal
import sys
import time
from pathlib import Path

from .nodes.starter import die_with_parent

POLL_S = 0.5
SAMPLE_S = 2.0
"""Wall time between two readings of the nodes' memory maps (a reading costs CPU time)."""
GRACE_S = 5.0
"""Wall time the nodes get after SIGTERM before SIGKILL."""
SHM = "/dev/shm/"
SEGMENT = SHM + "fastdds_"
WAKE = signal.SIGUSR1
"""The signal the parent's death sends the watcher."""


def mapped(pid: int | str) -> set[str]:
    """The Fast DDS segments in /dev/shm that process ``pid`` maps."""
    try:
        with open(f"/proc/{pid}/maps") as f:
            return {line.split(None, 5)[5].strip() for line in f
                    if SEGMENT in line and len(line.split(None, 5)) == 6}
    except OSError:
        return set()


def remove(segment: str) -> None:
    """Unlink ``segment``, its lock file and (for a port segment) its mutex."""
    name = segment[len(SHM):]
    for path in (segment, f"{segment}_el", f"{SHM}sem.{name}_mutex"):
        with contextlib.suppress(OSError):
            os.unlink(path)


def present() -> set[str]:
    """The Fast DDS segments in /dev/shm (without their lock files)."""
    with contextlib.suppress(OSError):
        return {SHM + f for f in os.listdir(SHM)
                if (SHM + f).startswith(SEGMENT) and not f.endswith("_el")}
    return set()


def in_use() -> set[str]:
    """The Fast DDS segments that some living process maps."""
    return set().union(*(mapped(p) for p in os.listdir("/proc") if p.isdigit()))


def _wake_on_parent_death() -> None:
    """Block ``WAKE`` and have the parent's death send it (Linux): ``sigtimedwait`` returns."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {WAKE})
    die_with_parent(WAKE)


def _living(groups: set[int]) -> set[int]:
    """The process groups of ``groups`` that still have a member."""
    out = set()
    for group in groups:
        with contextlib.suppress(OSError):
            os.killpg(group, 0)
            out.add(group)
    return out


def _groups(workdir: Path) -> set[int]:
    with contextlib.suppress(OSError, ValueError):
        return {int(x) for x in (workdir / "children").read_text().split()}
    return set()


def watch(workdir: Path, parent: int) -> None:
    groups: set[int] = set()
    segments: set[str] = set()
    before = present()
    sampled = 0.0
    _wake_on_parent_death()
    while os.getppid() == parent:
        segments |= present() - before
        if time.monotonic() - sampled >= SAMPLE_S:
            groups |= _groups(workdir)  # the leaders: a node's pid is its group's id
            for pid in groups:
                segments |= mapped(pid)
            sampled = time.monotonic()
        signal.sigtimedwait({WAKE}, POLL_S)
    groups |= _groups(workdir)
    segments |= present() - before
    for pid in groups:  # a node started since the last reading maps segments not noted yet
        segments |= mapped(pid)
    if workdir.exists():
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for group in groups:
                with contextlib.suppress(OSError):
                    os.killpg(group, sig)
            deadline = time.monotonic() + GRACE_S
            while _living(groups) and time.monotonic() < deadline:
                time.sleep(0.1)
        shutil.rmtree(workdir, ignore_errors=True)
    for path in segments - in_use():
        remove(path)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)  # it ends once its work is done
    watch(Path(argv[0]), int(argv[1]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
