"""Real time under load against its goal and an unloaded baseline from the same run.

The default stop in ``--mode realtime`` at 100 Hz.

    python bench/bench_realtime.py [--busy 2] [--runs 1] [--max-time 10] [--priority 50]
                                   [--cpus LIST] [--no-floor]

Each round runs ``antislip run --mode realtime --no-record --report FILE`` three times: unloaded
at SCHED_FIFO ``--priority`` (the baseline), then beside ``--busy`` busy loops (``python -c
'while 1: pass'``, normal scheduling, each a process of its own, killed after the run) at
priority 0 and at ``--priority``; ``--cpus`` is given to every run. The figures are the plant's
report: p99 period jitter, p99 tick lateness, missed deadlines (all axles), the command latency
(largest of the axles' p99 and max), fail-safe events, the exit code, the scheduling and what was
pinned. Goal, for the loaded run under SCHED_FIFO: period jitter p99 <= 0.5 ms, no missed
deadline, exit 0; the last lines compare each round's with the goal and the baseline. The
machine's load average before and after each round stands beside it, and the machine's own
floor during each run (:mod:`machine_floor`: how late a SCHED_FIFO 99 thread that only sleeps
1 ms woke up on each CPU; ``--no-floor`` leaves the probes out): a deadline missed while that
thread was late too is the machine's. Every process runs on
loopback in a free ROS domain, and the bench holds the tests' real-time slot (test/ros_domain.py)
so that no real-time test runs beside it.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))
import machine_floor  # noqa: E402

from ros_domain import realtime_slot, ros_environment  # noqa: E402

BUSY = "while 1: pass"
GOAL_JITTER_MS = 0.5
GOAL_MISSED = 0


def one_run(env: dict, directory: Path, busy: int, priority: int, max_time: float,
            cpus: str, floor: bool = True) -> dict:
    scenario = directory / "stop.yaml"
    scenario.write_text(yaml.safe_dump({"run": {"max_time": max_time}}))
    report = directory / "report.json"
    report.unlink(missing_ok=True)
    argv = [sys.executable, "-m", "antislip_ros.cli", "run", str(scenario), "--mode", "realtime",
            "--no-record", "--json", "--rt-priority", str(priority), "--report", str(report)]
    loops, probes = [], []
    try:
        for _ in range(busy):
            loops.append(subprocess.Popen([sys.executable, "-c", BUSY]))
        if floor:
            probes = machine_floor.start(sorted(os.sched_getaffinity(0)), 600)
        done = subprocess.run(argv + (["--cpus", cpus] if cpus else []), env=env, cwd=ROOT,
                              capture_output=True, text=True, timeout=600)
    finally:
        floor_rows = machine_floor.finish(probes)
        for loop in loops:
            loop.kill()
            loop.wait()
    if not report.is_file():
        raise SystemExit(f"run failed ({done.returncode}): {done.stderr[-2000:]}")
    r = json.loads(report.read_text())
    t = r["timing"]
    latency = [a for a in t["latency_ms"].values() if a["n"]]
    return {"busy": busy, "rt_priority": priority, "exit": done.returncode,
            "scheduling": r["realtime"].get("policy"),
            "pinned": (r.get("pinning") or {}).get("nodes"),
            "jitter_p99_ms": t["period_jitter_p99_ms"],
            "tick_lateness_p99_ms": t["tick_lateness_p99_ms"],
            "missed_deadlines": sum(t["missed_deadlines"].values()),
            "latency_p99_ms": max((a["p99"] for a in latency), default=None),
            "latency_max_ms": max((a["max"] for a in latency), default=None),
            "failsafe_events": sum(e["event"] == "failsafe" for e in r["failsafe_events"]),
            "steps": r["steps"],
            "degraded": [x for x in done.stderr.splitlines() if "degraded" in x][-1:],
            "floor": floor_rows if floor else None}


def meets_goal(row: dict) -> bool:
    return (row["jitter_p99_ms"] <= GOAL_JITTER_MS and row["missed_deadlines"] == GOAL_MISSED
            and row["exit"] == 0)


def verdict(base: dict, idle: dict, fifo: dict) -> str:
    """One line: the loaded SCHED_FIFO run against the goal, beside the others."""
    def fig(r):
        return f"jitter p99 {r['jitter_p99_ms']:.3f} ms, missed {r['missed_deadlines']}, " \
               f"exit {r['exit']}"
    return (f"loaded, SCHED_FIFO {fifo['rt_priority']}: {fig(fifo)} -> goal (jitter p99 <= "
            f"{GOAL_JITTER_MS} ms, {GOAL_MISSED} missed, exit 0) "
            f"{'met' if meets_goal(fifo) else 'NOT met'}; unloaded baseline: {fig(base)}; "
            f"loaded at priority 0: {fig(idle)}"
            + (f"\n  during the loaded SCHED_FIFO run, {machine_floor.summary(fifo['floor'])}"
               if fifo["floor"] is not None else ""))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy", type=int, default=2, help="busy loops during the loaded runs")
    parser.add_argument("--runs", type=int, default=1, help="rounds (three runs each)")
    parser.add_argument("--max-time", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--priority", type=int, default=50, help="SCHED_FIFO priority")
    parser.add_argument("--cpus", default="", help="antislip run --cpus of every run")
    parser.add_argument("--no-floor", dest="floor", action="store_false",
                        help="no SCHED_FIFO 99 probe of the machine beside the runs")
    args = parser.parse_args()
    print(json.dumps({"cores": os.cpu_count(), "cpus": args.cpus or None,
                      "load_average": os.getloadavg()}), flush=True)
    verdicts = []
    with realtime_slot(), ros_environment() as env, tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.runs):
            load = os.getloadavg()[0]
            rows = [one_run(env, Path(tmp), busy, priority, args.max_time, args.cpus, args.floor)
                    for busy, priority in ((0, args.priority), (args.busy, 0),
                                           (args.busy, args.priority))]
            for row in rows:
                print(json.dumps(row), flush=True)
            verdicts.append(f"{verdict(*rows)} (load average {load:.1f} to "
                            f"{os.getloadavg()[0]:.1f})")
    print("\n".join(verdicts))


if __name__ == "__main__":
    main()
