"""Real-time scheduling of a node process (parameters ``rt_priority``, ``contract.RT_PRIORITY_*``,
and ``cpus``), in two stages.

:func:`prepare`, when the node starts: with ``cpus`` it pins every thread to those CPUs
(``sched_setaffinity``; threads started later inherit it from their creator), and with a
priority it locks the process's memory (``mlockall``: no page fault in the loop; about 0.1 s for
a node, too long for a step). :func:`schedule`, once the run's first step is under way: every
thread under SCHED_FIFO at the priority, and Python's cyclic garbage collector out of the loop
(``gc.freeze`` of what exists, ``gc.disable``; the step code makes no reference cycles). Start-up
and DDS discovery thus run at normal priority: a SCHED_FIFO thread that does not block keeps
every lower or equal one on its CPU from running, for good where the kernel does not throttle
real-time threads (``sched_rt_runtime_us`` -1, or equal to the period), and with every node
pinned to one CPU under SCHED_FIFO from the start a graph's discovery once never ended.
:func:`apply` does both at once. Where the system refuses one of these (no CAP_SYS_NICE or
RLIMIT_RTPRIO, no CAP_IPC_LOCK or RLIMIT_MEMLOCK, a CPU outside the process's set) the node runs
on without it and :class:`RealtimeStatus` holds a one-line warning, logged and reported on
/diagnostics.
"""
from __future__ import annotations

import ctypes
import gc
import os
from dataclasses import dataclass, field

MCL_CURRENT, MCL_FUTURE = 1, 2
"""``mlockall`` flags of Linux (<sys/mman.h>)."""
PRIORITY_RANGE = (0, 99)
"""0: normal scheduling; 1..99: SCHED_FIFO priority."""


@dataclass
class RealtimeStatus:
    """What :func:`apply` achieved."""

    requested: int = 0
    policy: str = "SCHED_OTHER"
    priority: int = 0
    memory_locked: bool = False
    gc_disabled: bool = False
    cpus_requested: str = ""
    cpus: str = ""
    """The CPUs the process may run on (:func:`cpus_text`) after :func:`apply`."""
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"requested_priority": self.requested, "policy": self.policy,
                "priority": self.priority, "memory_locked": self.memory_locked,
                "gc_disabled": self.gc_disabled, "cpus_requested": self.cpus_requested,
                "cpus": self.cpus, "warnings": list(self.warnings)}

    def warning(self) -> str | None:
        """The one-line warning, None when everything requested was applied."""
        return "; ".join(self.warnings) or None


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def parse_cpus(text: str) -> list[int]:
    """``"0-2,5"`` -> ``[0, 1, 2, 5]`` ('' -> []); a ValueError names what is wrong."""
    cpus: set[int] = set()
    for part in filter(None, (p.strip() for p in text.split(","))):
        lo, _, hi = part.partition("-")
        try:
            first, last = int(lo), int(hi or lo)
        except ValueError:
            raise ValueError(f"{part!r} is not a CPU number or range (e.g. 0-1,3)") from None
        if first < 0 or last < first:
            raise ValueError(f"{part!r} is not a CPU range (e.g. 0-1)")
        cpus.update(range(first, last + 1))
    return sorted(cpus)


def cpus_text(cpus) -> str:
    """``[0, 1, 2, 5]`` -> ``"0-2,5"``, as /proc/PID/status writes ``Cpus_allowed_list``."""
    runs: list[list[int]] = []
    for c in sorted(cpus):
        if runs and c == runs[-1][1] + 1:
            runs[-1][1] = c
        else:
            runs.append([c, c])
    return ",".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs)


def prepare(priority: int, cpus: str = "") -> RealtimeStatus:
    """Every thread pinned to ``cpus`` (:func:`parse_cpus`; '': as it is) and, for a
    ``priority`` above 0, the memory locked; :func:`schedule` raises the priority later."""
    status = RealtimeStatus(requested=priority, cpus_requested=cpus)
    if cpus:
        _pin(parse_cpus(cpus), status)
    status.cpus = cpus_text(os.sched_getaffinity(0))
    if priority > 0:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            status.memory_locked = True
        else:
            status.warnings.append(f"memory not locked ({os.strerror(ctypes.get_errno())})")
    return status


def schedule(status: RealtimeStatus) -> None:
    """SCHED_FIFO at ``status.requested`` for every thread (all or none) and no cyclic garbage
    collection; nothing for a priority of 0."""
    priority = status.requested
    if priority <= 0:
        return
    try:
        param = os.sched_param(priority)
        for tid in _threads():
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        status.policy, status.priority = "SCHED_FIFO", priority
    except (OSError, AttributeError) as exc:
        for tid in _threads():  # all or nothing
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        status.warnings.append(f"SCHED_FIFO priority {priority} not permitted "
                               f"({getattr(exc, 'strerror', None) or exc}): normal scheduling")
    gc.freeze()
    gc.disable()
    status.gc_disabled = True


def apply(priority: int, cpus: str = "") -> RealtimeStatus:
    """:func:`prepare` and :func:`schedule` at once."""
    status = prepare(priority, cpus)
    schedule(status)
    return status


def _pin(cpus: list[int], status: RealtimeStatus) -> None:
    """Every thread of the process on ``cpus``, or none (a warning)."""
    before = os.sched_getaffinity(0)
    try:
        for tid in _threads():
            os.sched_setaffinity(tid, cpus)
    except OSError as exc:
        for tid in _threads():
            try:
                os.sched_setaffinity(tid, before)
            except OSError:
                pass
        status.warnings.append(f"not pinned to CPUs {cpus_text(cpus)} "
                               f"({exc.strerror or exc}): CPUs {cpus_text(before)}")
