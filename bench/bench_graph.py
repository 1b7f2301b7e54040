"""Speed of the node graph against the goals: the lock-step step's wall time, in bare rclpy
ping-pong round trips measured in the same run, the real-time factor and the CPU time per step
summed over the processes and per process; then real-time mode's p99 period jitter at 100 Hz.
Beside them, the floor from the same run: the same step's messages exchanged alone, between six
bare rclpy processes that do nothing else (:func:`bare_rclpy.skeleton`), with its wall time,
round trips and CPU against the same goals.

    python bench/bench_graph.py [--executor events|single] [--record] [--runs 3]
                                [--realtime-s 10] [--rt-priority N] [--perf S] [--json]

The table has one row per figure: measured | goal | met?. With ``--runs N`` the lock-step stop
(and the skeleton before it) runs N times and each figure is the median over the runs. The load
average (``os.getloadavg``) before and after the lock-step runs stands beside the figures: the
machine has 2 cores and other work may run on it. ``--json`` prints the figures as one JSON
object instead; ``--realtime-s 0`` leaves out the real-time runs. ``--rt-priority N`` runs every
process, the baselines' too, under SCHED_FIFO as the graph's option of that name does.

CPU time is the scheduler's account of every thread of a process (/proc/PID/task/*/schedstat),
sampled every 0.05 s from 0.2 s after step 0 (the plant's ``started`` file) to 0.2 s before the
run's end, so start-up and shutdown are left out.

``--perf S`` records one stop more and one skeleton more with ``perf`` (:mod:`cpu_split`) and
prints where each process's CPU per step goes, by library (the interpreter, numpy and numba,
ROS and DDS, libc, the kernel), beside the floor's processes in the same roles: what the nodes
add, split into their own code and the message exchange. These runs do not enter the timed
figures (perf's sampling costs a few per cent). It is refused with ``--rt-priority``: processes
under SCHED_FIFO keep perf from reading its buffers, and perf under SCHED_FIFO spins.

Last, real time with the outside controller of examples/ serving axle 2: the share of steps
whose command reached the plant, the real-time factor and the command latency.

Every process runs on loopback in a free ROS domain, held under the tests' file lock
(test/ros_domain.py) for the bench's time.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))
import cpu_split  # noqa: E402
import warm_controller  # noqa: E402
from bare_rclpy import cpu_seconds, ping_pong, skeleton  # noqa: E402

from ros_domain import ros_environment  # noqa: E402
from timeouts import EXIT  # noqa: E402

EXAMPLE = ROOT / "examples" / "external_controller.py"

class CpuSampler(threading.Thread):
    """Samples :func:`cpu_seconds` of the graph's children every ``period`` s and notes when
    the plant's ``started`` file (written at step 0) appears."""

    def __init__(self, children, started: Path, period: float = 0.05, perf_s: float = 0.0):
        super().__init__(daemon=True)
        self.children, self.started, self.period = children, started, period
        self.samples: list[tuple[float, dict]] = []
        self.step0: float | None = None
        self.done = threading.Event()
        self.perf_s = perf_s
        self.perf: cpu_split.Recording | None = None
        """With ``perf_s`` > 0: the children recorded for ``perf_s`` s from 0.2 s after step 0."""

    def run(self) -> None:
        while not self.done.wait(self.period):
            cpu = {c.name: cpu_seconds(c.proc.pid) for c in self.children}
            now = time.monotonic()
            self.samples.append((now, cpu))
            if self.step0 is None and self.started.exists():
                self.step0 = now
            if self.perf_s and self.perf is None and self.step0 and now > self.step0 + 0.2:
                self.perf = cpu_split.Recording([c.proc.pid for c in self.children],
                                                self.perf_s)

    def split(self, cpu_us: dict) -> dict:
        """Each child's CPU per step [ms] (from ``cpu_us``) split by library."""
        if self.perf is None:
            sys.exit("--perf: the stop ended before perf could start 0.2 s after step 0")
        shares = self.perf.shares()
        return {c.name: cpu_split.split(shares.get(c.proc.pid), 1e-3 * cpu_us[c.name])
                for c in self.children if c.name in cpu_us}

    def per_step(self, wall_s: float, ms_per_step: float, margin: float = 0.2) -> dict:
        """CPU time [us] per step of each process between ``margin`` s after step 0 and
        ``margin`` s before the run's end (step 0 + ``wall_s``): start-up and shutdown left
        out."""
        if self.step0 is None:
            return {}
        inside = [s for s in self.samples
                  if self.step0 + margin <= s[0] <= self.step0 + wall_s - margin]
        if len(inside) < 2:
            return {}
        (ta, a), (tb, b) = inside[0], inside[-1]
        steps = (tb - ta) / (1e-3 * ms_per_step)
        return {name: 1e6 * (end - a[name]) / steps for name, end in b.items()
                if end is not None and a[name] is not None}


def graph_run(scenario, perf_s: float = 0.0, **options) -> tuple[dict, dict]:
    """(the plant's report, CPU time [us] per step of each process); with ``perf_s`` > 0 the
    report also holds ``split``, each process's CPU per step [ms] by library."""
    from antislip_ros import graph
    with tempfile.TemporaryDirectory() as tmp:
        with open(Path(tmp) / "graph.log", "w") as log:
            run = graph.start_graph(scenario, Path(tmp), output=log, **options)
            sampler = CpuSampler(run.children, Path(tmp) / graph.STARTED_FILE, perf_s=perf_s)
            sampler.start()
            report = graph.wait_graph(run)
            sampler.done.set()
            sampler.join()
        if report is None:
            sys.exit("the graph run failed:\n" + (Path(tmp) / "graph.log").read_text()[-3000:])
    timing = report["timing"]
    cpu = sampler.per_step(timing["wall_s"], timing["ms_per_step"])
    if perf_s:
        report["split"] = sampler.split(cpu)
    return report, cpu


def external_realtime(scenario, executor: str, rt_priority: int = 0) -> dict:
    """The plant's timing report of a real-time run with the example controller on axle 2."""
    outside = subprocess.Popen([sys.executable, str(EXAMPLE), "--ros-args", "-p", "axle:=2"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        report = graph_run(scenario, mode="realtime", external=(2,), executor=executor,
                           rt_priority=rt_priority)[0]
        outside.wait(timeout=EXIT)
    finally:
        outside.kill()
        outside.wait()
    return report["timing"]


def message_ops(report: dict) -> float:
    """Messages taken or published per lock-step step, summed over the graph's processes: the
    plant's (from its report's counts) and as many again for the other nodes' answers, plus
    what the other nodes take: each controller its state and its cylinder pressure, the
    distributor the demand (the default strategy takes no peak), every node the clock. What a
    recorder takes (``--record``) is not counted."""
    from msg_defs import contract

    steps = report["timing"]["steps"]
    sent, taken = sum(report["published"].values()), sum(report["received"].values())
    clock = report["published"].get(contract.CLOCK.name, 0)
    others_take = (2 * len(contract.AXLES) + 1) * steps + (len(contract.AXLES) + 2) * clock
    return (sent + 2 * taken + others_take) / steps


GOALS = {"ms_per_step": ("<=", 1.0), "round_trips": ("<=", 4.0),
         "real_time_factor": (">=", 10.0), "cpu_ms_per_step": ("<=", 1.5),
         "floor_ms_per_step": ("<=", 1.0), "floor_round_trips": ("<=", 4.0),
         "floor_cpu_ms_per_step": ("<=", 1.5)}
"""The lock-step graph's goals: figure -> (comparison, bound); the floors face the same."""
SKELETON_PERF_S = 0.8
"""The longest perf recording of the skeleton: its 2000 timed steps take 1.4 s or more."""
ROWS = (("ms_per_step", "wall time per step [ms]"),
        ("round_trips", "ping-pong round trips per step"),
        ("real_time_factor", "real-time factor"),
        ("cpu_ms_per_step", "CPU per step, summed over the processes [ms]"),
        ("ping_pong_ms", "ping-pong round trip, mean [ms]"),
        ("relay_cpu_ms", "bare rclpy: CPU per message echoed (one taken, one published) [ms]"),
        ("message_ops", "messages taken or published per step, all processes"),
        ("floor_ms_per_step", "floor: the step's messages alone in bare rclpy, wall [ms]"),
        ("floor_round_trips", "floor: the same in ping-pong round trips"),
        ("floor_cpu_ms_per_step", "floor: the same, CPU summed over the processes [ms]"),
        ("added_ms_per_step", "the graph's nodes add to the floor: wall [ms]"),
        ("added_cpu_ms_per_step", "the graph's nodes add to the floor: CPU [ms]"),
        ("warm_callbacks_ms", "an axle controller's two callbacks per step, warm, alone [ms]"),
        ("warm_publish_ms", "  of which the command's publication [ms]"),
        ("warm_read_ms", "  of which reading the two messages [ms]"),
        ("warm_law_ms", "  of which the control law [ms]"))
"""The figures of the table; the floors are :func:`bare_rclpy.skeleton`'s, and what the nodes add
is each run's figure less its floor (the medians of those differences). The warm controller is
:func:`warm_controller.per_step_us`: the node's own work, measured without the graph."""


def lockstep_figures(scenario, runs: int, executor: str, record: bool,
                     rt_priority: int = 0, perf_s: float = 0.0) -> dict:
    """The lock-step figures of ``runs`` default stops and as many skeleton steps (medians),
    the load average around them; with ``perf_s`` > 0 then one skeleton and one stop more,
    recorded by perf (``split``: each process's CPU per step by library, see
    :func:`split_table`)."""
    mean, relay = ping_pong(rt_priority)
    load = [os.getloadavg()[0]]
    per_run = []
    for _ in range(runs):
        floor = skeleton(rt_priority)
        with tempfile.TemporaryDirectory() as rec:
            report, cpu = graph_run(scenario, executor=executor,
                                    record_dir=rec if record else None, rt_priority=rt_priority)
        ms = report["timing"]["ms_per_step"]
        per_run.append({"ms_per_step": ms, "round_trips": ms / mean,
                        "real_time_factor": report["timing"]["real_time_factor"],
                        "cpu_ms_per_step": 1e-3 * sum(cpu.values()) if cpu else None,
                        "cpu": {n: 1e-3 * v for n, v in cpu.items()},
                        "steps": report["timing"]["steps"],
                        "message_ops": message_ops(report),
                        "floor_ms_per_step": floor["ms_per_step"],
                        "floor_round_trips": floor["ms_per_step"] / mean,
                        "floor_cpu_ms_per_step": floor["cpu_ms_per_step"],
                        "floor_cpu": floor["cpu"],
                        "added_ms_per_step": ms - floor["ms_per_step"],
                        "added_cpu_ms_per_step": (1e-3 * sum(cpu.values())
                                                  - floor["cpu_ms_per_step"] if cpu else None),
                        "stopping_distance_m": report["kpi"]["stopping_distance_m"]})
    load.append(os.getloadavg()[0])
    split = None
    if perf_s:
        floor = skeleton(rt_priority, perf_s=min(perf_s, SKELETON_PERF_S))
        report, _ = graph_run(scenario, perf_s=perf_s, executor=executor, rt_priority=rt_priority)
        split = {"graph": report["split"], "floor": floor["split"]}
    out = {k: statistics.median(r[k] for r in per_run)
           for k in ("ms_per_step", "round_trips", "real_time_factor", "message_ops",
                     "floor_ms_per_step", "floor_round_trips", "floor_cpu_ms_per_step",
                     "added_ms_per_step")}
    cpu_runs = [r for r in per_run if r["cpu_ms_per_step"] is not None]
    for key in ("cpu_ms_per_step", "added_cpu_ms_per_step"):
        out[key] = statistics.median(r[key] for r in cpu_runs) if cpu_runs else None
    names = {n for r in cpu_runs for n in r["cpu"]}
    out["cpu_ms_per_step_by_process"] = {
        n: statistics.median(r["cpu"][n] for r in cpu_runs if n in r["cpu"]) for n in sorted(
            names, key=lambda n: (n != "plant", n))}
    out.update(relay_cpu_ms=relay, ping_pong_ms=mean, load_average=load, runs=per_run,
               **{f"warm_{k}_ms": 1e-3 * us for k, us in warm_controller.per_step_us().items()},
               executor=executor, recording=record, rt_priority=rt_priority,
               steps=per_run[0]["steps"], stopping_distance_m=per_run[0]["stopping_distance_m"],
               split=split)
    return out


def _sum(rows) -> dict:
    return {g: sum(r[g] for r in rows) for g in cpu_split.GROUPS}


def split_table(split: dict) -> str:
    """CPU per step [ms] by library (columns) of the graph's nodes, of the floor's processes
    in the same roles, and what the nodes add: the graph's figure less the floor's."""
    graph, floor = split["graph"], split["floor"]
    controllers = [v for n, v in graph.items() if n.startswith("axle_controller")]
    floor_controllers = [v for n, v in floor.items() if n.startswith("controller")]
    mean = {g: v / max(1, len(controllers)) for g, v in _sum(controllers).items()}
    floor_mean = {g: v / max(1, len(floor_controllers))
                  for g, v in _sum(floor_controllers).items()}
    pairs = (("plant", graph.get("plant"), floor.get("plant")),
             ("each axle controller (mean)", mean, floor_mean),
             ("distributor", graph.get("distributor_valve"), floor.get("distributor")),
             ("all processes", _sum(graph.values()), _sum(floor.values())))
    rows = [("CPU per step [ms]", *cpu_split.GROUPS, "total")]
    for label, ours, base in pairs:
        if ours is None or base is None:
            continue
        for name, fig in ((label, ours), (f"  floor: {label}", base),
                          (f"  the nodes add: {label}",
                           {g: ours[g] - base[g] for g in cpu_split.GROUPS})):
            rows.append((name, *(f"{fig[g]:.3f}" for g in cpu_split.GROUPS),
                         f"{sum(fig.values()):.3f}"))
    return _render(rows)


def _render(rows) -> str:
    """``rows`` (the first the heading) as a plain table with ``|`` between the columns."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [" | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
             for r in rows]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    return "\n".join(lines)


def goal_table(fig: dict) -> str:
    """The plain table figure | measured | goal | met?."""
    rows = [("figure", "measured", "goal", "met?")]
    for key, text in ROWS:
        value = fig[key]
        goal = GOALS.get(key)
        met = "" if goal is None or value is None else (
            "yes" if (value <= goal[1] if goal[0] == "<=" else value >= goal[1]) else "no")
        rows.append((text, "-" if value is None else f"{value:.3f}",
                     f"{goal[0]} {goal[1]:g}" if goal else "", met))
    for name, value in fig["cpu_ms_per_step_by_process"].items():
        rows.append((f"  CPU per step, {name} [ms]", f"{value:.3f}", "", ""))
    floor_cpu = fig["runs"][0]["floor_cpu"]
    rows.append(("  floor's CPU per step: plant, controllers, distributor [ms]",
                 ", ".join(f"{floor_cpu[n]:.3f}" for n in ("plant", "controller 1",
                                                            "distributor")), "", ""))
    return _render(rows)


def realtime_figures(scenario, seconds: float, executor: str, rt_priority: int = 0) -> dict:
    run = scenario.replace(run={"max_time": seconds})
    return {"graph": graph_run(run, mode="realtime", executor=executor,
                               rt_priority=rt_priority)[0]["timing"],
            "external": external_realtime(run, executor, rt_priority)}


def print_realtime(rt: dict, seconds: float, dt_ms: float) -> None:
    t = rt["graph"]
    lat = ", ".join(f"{a} {v['median']:.2f}/{v['p99']:.2f}"
                    for a, v in t["latency_ms"].items() if v["n"])
    print(f"real-time graph at {1e3 / dt_ms:g} Hz for {seconds:g} s: period jitter p99 "
          f"{t['period_jitter_p99_ms']:.3f} ms (the state's publication; the tick itself: "
          f"lateness p99 {t['tick_lateness_p99_ms']:.3f} ms), state published p99 "
          f"{t['start_lateness_p99_ms']:.3f} ms after its tick, missed deadlines "
          f"{sum(t['missed_deadlines'].values())}, command latency median/p99 [ms]: {lat}")
    ext = rt["external"]
    a2 = ext["latency_ms"]["axle2"]
    print(f"real-time graph, axle 2 served by {EXAMPLE.relative_to(ROOT)} for "
          f"{seconds:g} s: commands received for {a2['n']} of {ext['steps']} steps "
          f"({100 * a2['n'] / ext['steps']:.0f} %), real-time factor "
          f"{ext['real_time_factor']:.3f}, command latency median/p99 "
          f"{a2['median']:.2f}/{a2['p99']:.2f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--executor", choices=("events", "single"), default="events")
    parser.add_argument("--record", action="store_true", help="also record (mcap_recorder)")
    parser.add_argument("--runs", type=int, default=1, help="lock-step stops (medians)")
    parser.add_argument("--realtime-s", type=float, default=10.0,
                        help="simulated seconds in real time (0: no real-time runs)")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="N",
                        help="run every process as the graph's --rt-priority N does: the plant "
                             "(and ping) under SCHED_FIFO N, the others N - 1 (0: normal "
                             "scheduling)")
    parser.add_argument("--perf", type=float, default=0.0, metavar="S",
                        help="after the timed runs, one skeleton and one stop more recorded by "
                             "perf for S s (the skeleton at most 0.8 s): each process's CPU per "
                             "step by library, against the floor's (0: none)")
    parser.add_argument("--json", action="store_true", help="the figures as one JSON object")
    args = parser.parse_args()
    if args.runs < 1 or args.realtime_s < 0 or not 0 <= args.rt_priority <= 99:
        parser.error("--runs must be at least 1, --realtime-s not negative and --rt-priority "
                     "in [0, 99]")
    if not 0 <= args.perf <= 2.0:
        parser.error("--perf must be in [0, 2] s (the default stop lasts about 3 s)")
    if args.perf and args.rt_priority:
        parser.error("--perf samples at normal scheduling only: processes under SCHED_FIFO keep "
                     "perf from reading its buffers and their samples are lost")
    if args.perf and (why := cpu_split.available()):
        parser.error(f"--perf: {why}")
    from antislip_ros.core.scenario import load_scenario

    scenario = load_scenario(None)
    fig = lockstep_figures(scenario, args.runs, args.executor, args.record, args.rt_priority,
                           args.perf)
    rt = (realtime_figures(scenario, args.realtime_s, args.executor, args.rt_priority)
          if args.realtime_s else None)
    if args.json:
        print(json.dumps({"lockstep": fig, "realtime": rt, "goals": GOALS}, indent=1))
        return
    dt_ms = 1e3 * scenario.run["dt"]
    print(f"lock-step graph, default stop ({fig['stopping_distance_m']:.2f} m, {fig['steps']} "
          f"steps of {dt_ms:g} ms), executor {args.executor}"
          f"{', recording' if args.record else ''}, "
          f"{f'SCHED_FIFO {args.rt_priority}' if args.rt_priority else 'normal scheduling'}, "
          f"{args.runs} run(s), medians; load average "
          f"{fig['load_average'][0]:.2f} before, {fig['load_average'][1]:.2f} after, "
          f"{os.cpu_count()} cores")
    print(goal_table(fig))
    if fig["split"]:
        print(f"\nwhere the CPU goes (perf, {cpu_split.FREQUENCY_HZ} Hz, one stop and one "
              "skeleton more; columns as in bench/cpu_split.py)")
        print(split_table(fig["split"]))
    if rt is not None:
        print_realtime(rt, args.realtime_s, dt_ms)


if __name__ == "__main__":
    with ros_environment():
        main()
