"""Speed of the node graph: lock-step real-time factor and cost per control step on the default
stop, beside a bare rclpy ping-pong round trip measured in the same run; the CPU time each process
spends per lock-step step; real-time mode's p99 period jitter at 100 Hz.

    python bench/bench_graph.py [--executor events|single] [--record] [--realtime-s 10]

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
    """(median, mean) round trip [ms] of a FluidPressure between two rclpy processes."""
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
        times = []
        start = time.perf_counter()
        for _ in range(n):
            t0 = time.perf_counter()
            got.clear()
            pub.publish(msg)
            while not got:
                ex.spin_once(timeout_sec=1.0)
            times.append(time.perf_counter() - t0)
        total = time.perf_counter() - start
    finally:
        node.destroy_node()
        rclpy.shutdown()
        pong.terminate()
        pong.wait()
    return 1e3 * statistics.median(times), 1e3 * total / n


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--executor", choices=("events", "single"), default="events")
    parser.add_argument("--record", action="store_true", help="also record (mcap_recorder)")
    parser.add_argument("--realtime-s", type=float, default=10.0,
                        help="simulated seconds in real time")
    args = parser.parse_args()
    from antislip_ros.core.scenario import load_scenario

    median, mean = ping_pong()
    print(f"rclpy ping-pong round trip (FluidPressure, events executor): median {median:.3f} ms, "
          f"mean {mean:.3f} ms")

    scenario = load_scenario(None)
    with tempfile.TemporaryDirectory() as rec:
        report, cpu = graph_run(scenario, executor=args.executor,
                                record_dir=rec if args.record else None)
    t = report["timing"]
    kpi = report["kpi"]
    dt_ms = 1e3 * scenario.run["dt"]
    print(f"lock-step graph, default stop ({kpi['stopping_distance_m']:.2f} m, {t['steps']} "
          f"steps of {dt_ms:g} ms, executor {t['executor']}"
          f"{', recording' if args.record else ''}): {t['ms_per_step']:.3f} ms per step = "
          f"{t['ms_per_step'] / mean:.1f} ping-pong round trips, real-time factor "
          f"{t['real_time_factor']:.2f} (goal >= 10)")
    if cpu:
        total = sum(cpu.values())
        cores = os.cpu_count() or 1
        print(f"CPU time per lock-step step [us]: total {total:.0f} (= {1e-3 * total / cores:.3f} "
              f"ms on {cores} cores); " + ", ".join(f"{n} {v:.0f}" for n, v in cpu.items()))

    rt = graph_run(scenario.replace(run={"max_time": args.realtime_s}), mode="realtime",
                   executor=args.executor)[0]["timing"]
    lat = ", ".join(f"{a} {v['median']:.2f}/{v['p99']:.2f}"
                    for a, v in rt["latency_ms"].items() if v["n"])
    print(f"real-time graph at {1e3 / dt_ms:g} Hz for {args.realtime_s:g} s: period jitter p99 "
          f"{rt['period_jitter_p99_ms']:.3f} ms (the state's publication; the tick itself: "
          f"lateness p99 {rt['tick_lateness_p99_ms']:.3f} ms), state published p99 "
          f"{rt['start_lateness_p99_ms']:.3f} ms after its tick, missed deadlines "
          f"{sum(rt['missed_deadlines'].values())}, command latency median/p99 [ms]: {lat}")

    ext = external_realtime(scenario.replace(run={"max_time": args.realtime_s}), args.executor)
    a2 = ext["latency_ms"]["axle2"]
    print(f"real-time graph, axle 2 served by {EXAMPLE.relative_to(ROOT)} for "
          f"{args.realtime_s:g} s: commands received for {a2['n']} of {ext['steps']} steps "
          f"({100 * a2['n'] / ext['steps']:.0f} %), real-time factor "
          f"{ext['real_time_factor']:.3f}, command latency median/p99 "
          f"{a2['median']:.2f}/{a2['p99']:.2f} ms")


if __name__ == "__main__":
    with ros_environment():
        main()
