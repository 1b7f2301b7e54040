"""Speed of the node graph: lock-step real-time factor and cost per control step on the default
stop, beside a bare rclpy ping-pong round trip measured in the same run; real-time mode's p99
period jitter at 100 Hz.

    python bench/bench_graph.py [--executor events|single] [--record] [--realtime-s 10]

Every process runs in a ROS domain of its own (ROS_DOMAIN_ID, default 97) on loopback.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("ROS_DOMAIN_ID", "97")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))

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


def graph_run(scenario, **options) -> dict:
    from antislip_ros import graph
    with tempfile.TemporaryDirectory() as tmp:
        with open(Path(tmp) / "graph.log", "w") as log:
            run = graph.start_graph(scenario, Path(tmp), output=log, **options)
            report = graph.wait_graph(run)
        if report is None:
            sys.exit("the graph run failed:\n" + (Path(tmp) / "graph.log").read_text()[-3000:])
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--executor", choices=("events", "single"), default="events")
    parser.add_argument("--record", action="store_true", help="also record (mcap_recorder)")
    parser.add_argument("--realtime-s", type=float, default=10.0, help="simulated seconds in real time")
    args = parser.parse_args()
    from antislip_ros.core.scenario import load_scenario

    median, mean = ping_pong()
    print(f"rclpy ping-pong round trip (FluidPressure, events executor): median {median:.3f} ms, "
          f"mean {mean:.3f} ms")

    scenario = load_scenario(None)
    with tempfile.TemporaryDirectory() as rec:
        report = graph_run(scenario, executor=args.executor, record_dir=rec if args.record else None)
    t = report["timing"]
    kpi = report["kpi"]
    dt_ms = 1e3 * scenario.run["dt"]
    print(f"lock-step graph, default stop ({kpi['stopping_distance_m']:.2f} m, {t['steps']} steps of "
          f"{dt_ms:g} ms, executor {t['executor']}{', recording' if args.record else ''}): "
          f"{t['ms_per_step']:.3f} ms per step = {t['ms_per_step'] / mean:.1f} ping-pong round trips, "
          f"real-time factor {t['real_time_factor']:.2f} (goal >= 10)")

    rt = graph_run(scenario.replace(run={"max_time": args.realtime_s}), mode="realtime",
                   executor=args.executor)["timing"]
    lat = ", ".join(f"{a} {v['median']:.2f}/{v['p99']:.2f}" for a, v in rt["latency_ms"].items() if v["n"])
    print(f"real-time graph at {1e3 / dt_ms:g} Hz for {args.realtime_s:g} s: period jitter p99 "
          f"{rt['period_jitter_p99_ms']:.3f} ms (the state's publication; the tick itself: lateness p99 "
          f"{rt['tick_lateness_p99_ms']:.3f} ms), state published p99 {rt['start_lateness_p99_ms']:.3f} ms "
          f"after its tick, "
          f"missed deadlines {sum(rt['missed_deadlines'].values())}, command latency median/p99 [ms]: {lat}")


if __name__ == "__main__":
    main()
