"""The machine's own real-time floor: how late a SCHED_FIFO 99 thread that only sleeps wakes up.

One process per CPU, pinned to it at priority 99 (above every node of the graph, which run at
``--rt-priority`` and one below), sleeps 1 ms again and again and measures each wake-up's
lateness. No process at a lower priority can delay it; what does is the kernel (a path that does
not yield, most of all on a kernel booted with ``preempt=none``) or the host of a virtual machine
(steal time). A real-time run cannot miss its deadlines by less than this floor, so a missed
deadline in the same window as a late wake-up is the machine's, not the graph's.

    python bench/machine_floor.py [--seconds 60] [--cpus LIST]

prints, per CPU: wake-ups, lateness p50, p99, p99.99 and max [ms], how many were more than 1 ms
and 3 ms late, and the steal time of the whole machine over the same span. ``--json`` prints the
rows as JSON. Needs SCHED_FIFO (root or CAP_SYS_NICE). :func:`start` and :func:`finish` run the
probes beside other work (``bench_realtime.py``).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time

PRIORITY = 99
SLEEP_S = 0.001


def _steal_jiffies() -> int:
    with open("/proc/stat", encoding="ascii") as f:
        return int(f.readline().split()[8])


def probe(cpu: int, seconds: float) -> dict:
    """This process on ``cpu`` at SCHED_FIFO 99, sleeping 1 ms for ``seconds`` (or until
    SIGTERM); its lateness figures [ms]."""
    os.sched_setaffinity(0, [cpu])
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PRIORITY))
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    late: list[float] = []
    steal = _steal_jiffies()
    end = time.monotonic() + seconds
    while not stop and time.monotonic() < end:
        t = time.monotonic()
        time.sleep(SLEEP_S)
        late.append(time.monotonic() - t - SLEEP_S)
    if not late:  # stopped before its first wake-up
        return {"cpu": cpu, "wakeups": 0}
    late.sort()
    n = len(late)

    def at(q: float) -> float:
        return round(1e3 * late[min(n - 1, int(q * n))], 3)

    return {"cpu": cpu, "wakeups": n, "p50_ms": at(0.5), "p99_ms": at(0.99),
            "p9999_ms": at(0.9999), "max_ms": round(1e3 * late[-1], 3),
            "over_1ms": sum(x > 0.001 for x in late), "over_3ms": sum(x > 0.003 for x in late),
            "steal_ms": 10 * (_steal_jiffies() - steal)}


def start(cpus, seconds: float) -> list[subprocess.Popen]:
    """A probe process per CPU of ``cpus``, each ending after ``seconds`` or at :func:`finish`."""
    return [subprocess.Popen([sys.executable, __file__, "--probe", str(c), str(seconds)],
                             stdout=subprocess.PIPE, text=True) for c in cpus]


def finish(probes: list[subprocess.Popen]) -> list[dict]:
    """Stop the probes of :func:`start`; their rows."""
    for p in probes:
        p.terminate()
    rows = []
    for p in probes:
        out, _ = p.communicate(timeout=30)
        if p.returncode == 0 and out.strip():
            rows.append(json.loads(out))
    return rows


def finish_after(probes: list[subprocess.Popen], seconds: float) -> list[dict]:
    """The rows of ``probes`` once they have run their ``seconds``."""
    for p in probes:
        try:
            p.wait(timeout=seconds + 30)
        except subprocess.TimeoutExpired:
            pass
    return finish(probes)


def summary(rows: list[dict]) -> str:
    """One line for the rows of :func:`probe`."""
    if not rows:
        return "machine floor: no probe (SCHED_FIFO 99 not permitted?)"
    worst = max(rows, key=lambda r: r["max_ms"])
    return (f"machine floor: a SCHED_FIFO 99 sleeper woke up at most {worst['max_ms']:.3f} ms "
            f"late (CPU {worst['cpu']}); "
            + ", ".join(f"CPU {r['cpu']} p99 {r['p99_ms']:.3f} ms, {r['over_3ms']} over 3 ms"
                        for r in rows)
            + f"; steal {max(r['steal_ms'] for r in rows)} ms")


def main() -> None:
    if sys.argv[1:2] == ["--probe"]:
        try:
            row = probe(int(sys.argv[2]), float(sys.argv[3]))
        except PermissionError:
            sys.exit(1)
        if row["wakeups"]:
            print(json.dumps(row))
        return
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--cpus", default="", help="CPUs to probe, e.g. 0-1 (default: all)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    from antislip_ros.nodes.realtime import parse_cpus

    cpus = parse_cpus(args.cpus) if args.cpus else sorted(os.sched_getaffinity(0))
    rows = finish_after(start(cpus, args.seconds), args.seconds)
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    print("cpu  wakeups  p50 ms  p99 ms  p99.99 ms  max ms  >1 ms  >3 ms  steal ms")
    for r in rows:
        print(f"{r['cpu']:>3}  {r['wakeups']:>7}  {r['p50_ms']:>6.3f}  {r['p99_ms']:>6.3f}  "
              f"{r['p9999_ms']:>9.3f}  {r['max_ms']:>6.3f}  {r['over_1ms']:>5}  "
              f"{r['over_3ms']:>5}  {r['steal_ms']:>8}")
    print(summary(rows))


if __name__ == "__main__":
    main()
