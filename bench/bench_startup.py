"""Healthy runs under load: how many exit 0, lock-step beside busy loops and real time under
SCHED_FIFO.

    python bench/bench_startup.py [--lockstep 20] [--realtime 5] [--busy 2] [--rt-priority 50]

Runs the default stop ``--lockstep`` times as ``antislip run --no-record`` (lock-step, the default
command timeout) and ``--realtime`` times as ``antislip run --mode realtime --rt-priority N
--no-record``, each while ``--busy`` busy loops (``python -c 'while 1: pass'``) hold the CPUs.
One JSON line per run (exit code, degraded reasons, steps without p_h, the plant's stalls,
fail-safe events; for lock-step whether the stop equals ``antislip simulate``'s bit for bit),
then the exit codes counted per mode and the machine's load average. Goal: every run exits 0,
every lock-step stop equals the core's. Every process runs on loopback in a free ROS domain,
held under the tests' file lock (test/ros_domain.py) for the bench's time.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))
from ros_domain import ros_environment  # noqa: E402

BUSY = "while 1: pass"
CLI = [sys.executable, "-m", "antislip_ros.cli"]


def core_stop(env: dict) -> float:
    """The default stop's distance by the core (``antislip simulate``)."""
    done = subprocess.run([*CLI, "simulate", "--json"], env=env, cwd=ROOT, capture_output=True,
                          text=True, timeout=600, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])["stopping_distance_m"]


def one_run(env: dict, report: Path, mode: str, busy: int, priority: int) -> dict:
    report.unlink(missing_ok=True)
    extra = ["--rt-priority", str(priority)] if mode == "realtime" else []
    loops = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(busy)]
    try:
        done = subprocess.run([*CLI, "run", "--mode", mode, "--no-record", "--json",
                               "--report", str(report), *extra],
                              env=env, cwd=ROOT, capture_output=True, text=True, timeout=1200)
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()
    row = {"mode": mode, "exit": done.returncode}
    if not report.is_file():
        return {**row, "error": done.stderr.strip().splitlines()[-1:]}
    r = json.loads(report.read_text())
    t = r["timing"]
    return {**row, "degraded": [x for x in done.stderr.splitlines() if "degraded" in x][-1:],
            "p_h_missing": r["distributor_pressure_missing"],
            "stalls": r["plant_stalls"]["count"], "stalled_s": r["plant_stalls"]["total_s"],
            "failsafe_events": sum(e["event"] == "failsafe" for e in r["failsafe_events"]),
            "start_barrier_s": t.get("start_barrier_s"),
            "tick_lateness_p99_ms": t.get("tick_lateness_p99_ms"),
            "missed_deadlines": sum(t.get("missed_deadlines", {}).values()),
            "ms_per_step": t["ms_per_step"],
            "stopping_distance_m": (r["kpi"] or {}).get("stopping_distance_m"),
            "scheduling": r["realtime"].get("policy")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep", type=int, default=20, help="lock-step runs")
    parser.add_argument("--realtime", type=int, default=5, help="real-time runs")
    parser.add_argument("--busy", type=int, default=2, help="busy loops during each run")
    parser.add_argument("--rt-priority", type=int, default=50,
                        help="SCHED_FIFO priority of the real-time runs")
    args = parser.parse_args()
    print(json.dumps({"load_average": os.getloadavg()}), flush=True)
    codes = {"lockstep": collections.Counter(), "realtime": collections.Counter()}
    unequal = 0
    with ros_environment() as env, tempfile.TemporaryDirectory() as tmp:
        core = core_stop(env) if args.lockstep else None
        report = Path(tmp) / "report.json"
        for mode, n in (("lockstep", args.lockstep), ("realtime", args.realtime)):
            for _ in range(n):
                row = one_run(env, report, mode, args.busy, args.rt_priority)
                if mode == "lockstep":
                    row["equals_core"] = row.get("stopping_distance_m") == core
                    unequal += not row["equals_core"]
                codes[mode][row["exit"]] += 1
                print(json.dumps(row), flush=True)
    print(json.dumps({"exit_codes": {m: dict(sorted(c.items())) for m, c in codes.items()},
                      "lockstep_stops_unequal_to_core": unequal, "core_stop_m": core,
                      "busy_loops": args.busy, "rt_priority": args.rt_priority,
                      "load_average": os.getloadavg()}), flush=True)


if __name__ == "__main__":
    main()
