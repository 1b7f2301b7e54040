"""Where a process's CPU goes, by the library its samples fall in: ``perf record`` of a set of
processes (every thread) for a few seconds, summed per process over :data:`GROUPS`.

The groups separate what a node's own code costs from what the message exchange costs:

- ``python``: the interpreter and its extension modules (the node's Python);
- ``numpy, numba``: numpy, numba's runtime and the code numba compiled (executable memory
  without a file, which perf names ``perf-PID.map``);
- ``ROS, DDS``: rclpy, rcl, rmw, Fast DDS, Fast CDR, the type supports, libstdc++;
- ``libc``: malloc, locks, memcpy, of either side;
- ``kernel``: system calls (futex wake-ups, the shared-memory transport's semaphores), the
  scheduler and interrupts;
- ``other``: any other library.

``perf`` samples the CPU clock (``-e cpu-clock``, which virtual machines without a hardware
PMU also have) at :data:`FREQUENCY_HZ`; the shares are of the samples each process got.
"""
from __future__ import annotations

import collections
import shutil
import subprocess
import tempfile
from pathlib import Path

FREQUENCY_HZ = 2000
GROUPS = ("python", "numpy, numba", "ROS, DDS", "libc", "kernel", "other")
_PREFIXES = (("libpython", "python"), ("python3", "python"), ("_multiarray", "numpy, numba"),
             ("_dispatcher", "numpy, numba"), ("_nrt_python", "numpy, numba"),
             ("_helperlib", "numpy, numba"), ("perf-", "numpy, numba"),
             ("libm.so", "numpy, numba"), ("_rclpy", "ROS, DDS"), ("librcl", "ROS, DDS"),
             ("librmw", "ROS, DDS"), ("libfast", "ROS, DDS"), ("libtracetools", "ROS, DDS"),
             ("libstdc++", "ROS, DDS"), ("libspdlog", "ROS, DDS"), ("libc.so", "libc"),
             ("ld-linux", "libc"), ("[kernel", "kernel"), ("[vdso", "kernel"))


def group_of(dso: str) -> str:
    """The group of a sample in ``dso`` (a path, or perf's ``[kernel.kallsyms]``)."""
    name = Path(dso).name if not dso.startswith("[") else dso
    for prefix, group in _PREFIXES:
        if name.startswith(prefix):
            return group
    if "rosidl" in name or "_msgs" in name:
        return "ROS, DDS"
    return "python" if ".cpython-" in name else "other"


def available() -> str | None:
    """None when perf can record here, else why not (one line)."""
    if shutil.which("perf") is None:
        return "perf is not installed (Debian: apt install linux-perf)"
    probe = subprocess.run(["perf", "record", "-e", "cpu-clock", "-o", "/dev/null", "--",
                            "true"], capture_output=True, text=True)
    if probe.returncode:
        lines = probe.stderr.strip().splitlines()
        return f"perf cannot record here: {lines[-1] if lines else probe.returncode}"
    return None


class Recording:
    """``perf record`` of ``pids`` for ``seconds``, started at once; :meth:`shares` waits for
    it and gives each pid's fraction of samples per group."""

    def __init__(self, pids, seconds: float):
        self.tmp = tempfile.TemporaryDirectory()
        self.data = Path(self.tmp.name) / "perf.data"
        self.proc = subprocess.Popen(
            ["perf", "record", "-q", "-e", "cpu-clock", "-F", str(FREQUENCY_HZ), "-o",
             str(self.data), "-p", ",".join(map(str, pids)), "--", "sleep", str(seconds)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def shares(self) -> dict[int, dict[str, float]]:
        """{pid: {group: share of its samples}} (empty when perf failed)."""
        try:
            self.proc.wait(timeout=60)
            script = subprocess.run(["perf", "script", "-i", str(self.data), "-F", "pid,ip,dso"],
                                    capture_output=True, text=True, timeout=120)
        finally:
            self.tmp.cleanup()
        counts: dict[int, collections.Counter] = collections.defaultdict(collections.Counter)
        for line in script.stdout.splitlines():
            fields = line.split()
            if len(fields) >= 3 and fields[0].isdigit():
                counts[int(fields[0])][group_of(fields[-1].strip("()"))] += 1
        return {pid: {g: c[g] / sum(c.values()) for g in GROUPS} for pid, c in counts.items()}


def split(shares: dict[str, float] | None, cpu_ms: float) -> dict[str, float]:
    """A process's CPU per step [ms] split by ``shares`` (None, no sample of it: NaN each)."""
    return {g: cpu_ms * shares.get(g, 0.0) if shares else float("nan") for g in GROUPS}
