"""Speed of the node graph against the goals: the lock-step step's wall time, in bare rclpy
ping-pong round trips measured in the same run, the real-time factor and the CPU time per step
summed over the processes and per process; then real-time mode's p99 period jitter at 100 Hz.
Beside them, floors from the same run: the CPU an echoing rclpy process spends per message it
takes and publishes again, times the messages each lock-step step takes and publishes over all
processes (half an echo each), and that CPU spread over the cores.

    python bench/bench_graph.py [--executor events|single] [--record] [--runs 3]
                                [--realtime-s 10] [--json]

The table has one row per figure: measured | goal | met?. With ``--runs N`` the lock-step stop
runs N times and each figure is the median over the runs. The load average (``os.getloadavg``)
before and after the lock-step runs stands beside the figures: the machine has 2 cores and other
work may run on it. ``--json`` prints the figures as one JSON object instead; ``--realtime-s 0``
leaves out the real-time runs.

CPU time is the scheduler's account of every thread of a process (/proc/PID/task/*/schedstat),
sampled every 0.1 s; the lock-step stretch is the longest run of samples in which the controller
of axle 1 is busy, so start-up and shutdown are left out.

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
from ros_domain import ros_environment  # noqa: E402
from timeouts import EXIT  # noqa: E402

EXAMPLE = ROOT / "examples" / "external_controller.py"

PONG = """
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import FluidPressure
from msg_defs import contract
rclpy.init()
node = rclpy.create_node("bench_pong")
qos = contract.STEP_QOS.profile()
pub = node.create_publisher(FluidPressure, "/bench/pong", qos)
node.create_subscription(FluidPressure, "/bench/ping", pub.publish, qos)
ex = EventsExecutor()
ex.add_node(node)
try:
    while rclpy.ok():
        ex.spin_once(timeout_sec=0.2)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def ping_pong(n: int = 2000) -> tuple[float, float]:
    """The mean round trip [ms] of a FluidPressure between two rclpy processes, and the CPU time
    [ms] the echoing process spends per message (one taken, one published)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import FluidPressure

    from msg_defs import contract

    pong = subprocess.Popen([sys.executable, "-c", PONG])
    rclpy.init()
    node = rclpy.create_node("bench_ping")
    qos = contract.STEP_QOS.profile()
    pub = node.create_publisher(FluidPressure, "/bench/ping", qos)
    got = []
    node.create_subscription(FluidPressure, "/bench/pong", got.append, qos)
    ex = EventsExecutor()
    ex.add_node(node)
    try:
        while pub.get_subscription_count() < 1 or node.count_publishers("/bench/pong") < 1:
            ex.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        msg = FluidPressure()
        cpu_start = cpu_seconds(pong.pid)
        start = time.perf_counter()
        for _ in range(n):
            got.clear()
            pub.publish(msg)
            while not got:
                ex.spin_once(timeout_sec=1.0)
        total = time.perf_counter() - start
        relay = (cpu_seconds(pong.pid) - cpu_start) / n
    finally:
        node.destroy_node()
        rclpy.shutdown()
        pong.terminate()
        pong.wait()
    return 1e3 * total / n, 1e3 * relay


def cpu_seconds(pid: int) -> float | None:
    """CPU time [s] of every thread of ``pid``, None once it has gone."""
    try:
        return 1e-9 * sum(int(Path(f"/proc/{pid}/task/{t}/schedstat").read_text().split()[0])
                          for t in os.listdir(f"/proc/{pid}/task"))
    except (OSError, ValueError):
        return None


class CpuSampler(threading.Thread):
    """Samples :func:`cpu_seconds` of the graph's children every ``period`` s."""

    def __init__(self, children, period: float = 0.1):
        super().__init__(daemon=True)
        self.children, self.period = children, period
        self.samples: list[tuple[float, dict]] = []
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.wait(self.period):
            cpu = {c.name: cpu_seconds(c.proc.pid) for c in self.children}
            self.samples.append((time.monotonic(), cpu))

    def per_step(self, ms_per_step: float, busy: str = "axle_controller_1") -> dict[str, float]:
        """CPU time [us] per step of each process over the longest busy stretch of ``busy``."""
        t = [s[0] for s in self.samples]
        x = [s[1].get(busy) for s in self.samples]
        stretch, best = [], []
        for i in range(1, len(t)):
            known = x[i] is not None and x[i - 1] is not None
            if known and x[i] - x[i - 1] > 0.02 * (t[i] - t[i - 1]):
                stretch.append(i)
                best = max(best, stretch, key=len)
            else:
                stretch = []
        if len(best) < 4:
            return {}
        a, b = best[1], best[-2]  # whole sampling periods inside the stretch
        steps = (t[b] - t[a]) / (1e-3 * ms_per_step)
        return {name: 1e6 * (end - self.samples[a][1][name]) / steps
                for name, end in self.samples[b][1].items()
                if end is not None and self.samples[a][1][name] is not None}


def graph_run(scenario, **options) -> tuple[dict, dict]:
    """(the plant's report, CPU time [us] per step of each process)."""
    from antislip_ros import graph
    with tempfile.TemporaryDirectory() as tmp:
        with open(Path(tmp) / "graph.log", "w") as log:
            run = graph.start_graph(scenario, Path(tmp), output=log, **options)
            sampler = CpuSampler(run.children)
            sampler.start()
            report = graph.wait_graph(run)
            sampler.done.set()
        if report is None:
            sys.exit("the graph run failed:\n" + (Path(tmp) / "graph.log").read_text()[-3000:])
    return report, sampler.per_step(report["timing"]["ms_per_step"])


def external_realtime(scenario, executor: str) -> dict:
    """The plant's timing report of a real-time run with the example controller on axle 2."""
    outside = subprocess.Popen([sys.executable, str(EXAMPLE), "--ros-args", "-p", "axle:=2"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        report = graph_run(scenario, mode="realtime", external=(2,), executor=executor)[0]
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
    recorder takes (``--record``) is not counted, so the floors are then too low."""
    from msg_defs import contract

    steps = report["timing"]["steps"]
    sent, taken = sum(report["published"].values()), sum(report["received"].values())
    clock = report["published"].get(contract.CLOCK.name, 0)
    others_take = (2 * len(contract.AXLES) + 1) * steps + (len(contract.AXLES) + 2) * clock
    return (sent + 2 * taken + others_take) / steps


GOALS = {"ms_per_step": ("<=", 1.0), "round_trips": ("<=", 4.0),
         "real_time_factor": (">=", 10.0), "cpu_ms_per_step": ("<=", 1.5),
         "cpu_floor_ms": ("<=", 1.5), "wall_floor_ms": ("<=", 1.0)}
"""The lock-step graph's goals: figure -> (comparison, bound)."""
ROWS = (("ms_per_step", "wall time per step [ms]"),
        ("round_trips", "ping-pong round trips per step"),
        ("real_time_factor", "real-time factor"),
        ("cpu_ms_per_step", "CPU per step, summed over the processes [ms]"),
        ("ping_pong_ms", "ping-pong round trip, mean [ms]"),
        ("relay_cpu_ms", "bare rclpy: CPU per message echoed (one taken, one published) [ms]"),
        ("message_ops", "messages taken or published per step, all processes"),
        ("cpu_floor_ms", "floor: CPU of those messages in bare rclpy [ms]"),
        ("wall_floor_ms", "floor: that CPU spread over the cores [ms]"))
"""The figures of the table; the floors are ``message_ops`` times half an echo's CPU."""


def lockstep_figures(scenario, runs: int, executor: str, record: bool) -> dict:
    """The lock-step figures of ``runs`` default stops (medians), the load average around them."""
    mean, relay = ping_pong()
    load = [os.getloadavg()[0]]
    per_run = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as rec:
            report, cpu = graph_run(scenario, executor=executor,
                                    record_dir=rec if record else None)
        ms = report["timing"]["ms_per_step"]
        per_run.append({"ms_per_step": ms, "round_trips": ms / mean,
                        "real_time_factor": report["timing"]["real_time_factor"],
                        "cpu_ms_per_step": 1e-3 * sum(cpu.values()) if cpu else None,
                        "cpu": {n: 1e-3 * v for n, v in cpu.items()},
                        "steps": report["timing"]["steps"],
                        "message_ops": message_ops(report),
                        "stopping_distance_m": report["kpi"]["stopping_distance_m"]})
    load.append(os.getloadavg()[0])
    out = {k: statistics.median(r[k] for r in per_run)
           for k in ("ms_per_step", "round_trips", "real_time_factor")}
    cpu_runs = [r for r in per_run if r["cpu_ms_per_step"] is not None]
    out["cpu_ms_per_step"] = (statistics.median(r["cpu_ms_per_step"] for r in cpu_runs)
                              if cpu_runs else None)
    names = {n for r in cpu_runs for n in r["cpu"]}
    out["cpu_ms_per_step_by_process"] = {
        n: statistics.median(r["cpu"][n] for r in cpu_runs if n in r["cpu"]) for n in sorted(
            names, key=lambda n: (n != "plant", n))}
    ops = statistics.median(r["message_ops"] for r in per_run)
    out.update(relay_cpu_ms=relay, message_ops=ops, cpu_floor_ms=ops * relay / 2,
               wall_floor_ms=ops * relay / 2 / os.cpu_count())
    out.update(ping_pong_ms=mean, load_average=load, runs=per_run, executor=executor,
               recording=record, steps=per_run[0]["steps"],
               stopping_distance_m=per_run[0]["stopping_distance_m"])
    return out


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
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = [" | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
             for r in rows]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    return "\n".join(lines)


def realtime_figures(scenario, seconds: float, executor: str) -> dict:
    run = scenario.replace(run={"max_time": seconds})
    return {"graph": graph_run(run, mode="realtime", executor=executor)[0]["timing"],
            "external": external_realtime(run, executor)}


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
    parser.add_argument("--json", action="store_true", help="the figures as one JSON object")
    args = parser.parse_args()
    if args.runs < 1 or args.realtime_s < 0:
        parser.error("--runs must be at least 1 and --realtime-s not negative")
    from antislip_ros.core.scenario import load_scenario

    scenario = load_scenario(None)
    fig = lockstep_figures(scenario, args.runs, args.executor, args.record)
    rt = realtime_figures(scenario, args.realtime_s, args.executor) if args.realtime_s else None
    if args.json:
        print(json.dumps({"lockstep": fig, "realtime": rt, "goals": GOALS}, indent=1))
        return
    dt_ms = 1e3 * scenario.run["dt"]
    print(f"lock-step graph, default stop ({fig['stopping_distance_m']:.2f} m, {fig['steps']} "
          f"steps of {dt_ms:g} ms), executor {args.executor}"
          f"{', recording' if args.record else ''}, {args.runs} run(s), medians; load average "
          f"{fig['load_average'][0]:.2f} before, {fig['load_average'][1]:.2f} after, "
          f"{os.cpu_count()} cores")
    print(goal_table(fig))
    if rt is not None:
        print_realtime(rt, args.realtime_s, dt_ms)


if __name__ == "__main__":
    with ros_environment():
        main()
