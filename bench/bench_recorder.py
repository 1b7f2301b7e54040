"""Recorder throughput: messages per second the mcap_recorder sustains with nothing lost.

A publisher process sends stamped sensor_msgs/FluidPressure messages round-robin over eight
topics (the size of the graph's per-axle messages) at a paced rate for a few seconds; the recorder
(a separate process, as in a run) records them; the recorded count is compared with the published
count. The rate doubles until messages are lost. Printed beside it: the graph's message rate at
a 1 ms control period (messages per control step from the wire contract, times 1000).

    python bench/bench_recorder.py [--seconds 3] [--max-rate 64000]

Every process runs on loopback in a free ROS domain, held under the tests' file lock
(test/ros_domain.py) for the bench's time.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "test"))
from ros_domain import ros_environment  # noqa: E402
from timeouts import EXIT  # noqa: E402

TOPICS = [f"/bench/axle{i}/pressure" for i in range(8)]

RECORDER = textwrap.dedent("""
    import sys
    from rclpy.qos import QoSProfile
    from antislip_ros.nodes.mcap_recorder import RecordedTopic, run
    topics = [RecordedTopic(t, "sensor_msgs/msg/FluidPressure", QoSProfile(depth=1000))
              for t in {topics!r}]
    sys.exit(run(sys.argv[1:], topics=topics))
""")

PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import FluidPressure
    rate, seconds, topics = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3:]
    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    pubs = [node.create_publisher(FluidPressure, t, QoSProfile(depth=1000)) for t in topics]
    while any(p.get_subscription_count() < 1 for p in pubs):
        time.sleep(0.01)
    time.sleep(1.0)  # the recorder's side of the match
    n_total = int(rate * seconds)
    msg = FluidPressure(fluid_pressure=3.8e5, variance=0.0)
    msg.header.frame_id = "axle"
    print("start", flush=True)
    start = time.monotonic()
    sent = 0
    while sent < n_total:
        due = min(n_total, int((time.monotonic() - start) * rate) + 1)
        while sent < due:
            msg.header.stamp.sec, msg.header.stamp.nanosec = sent // 1000, (sent % 1000) * 1000
            pubs[sent % len(pubs)].publish(msg)
            sent += 1
        time.sleep(0.0005)
    elapsed = time.monotonic() - start
    for p in pubs:
        p.wait_for_all_acked()
    print(sent, elapsed, flush=True)
""")


def _env() -> dict:
    """The environment of the bench's processes: main() holds their ROS domain (ros_domain)."""
    return dict(os.environ)


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def trial(rate: float, seconds: float, out_dir: Path) -> dict:
    """Record ``rate`` messages/s for ``seconds``; published and recorded counts."""
    env = _env()
    name = f"rate_{int(rate)}"
    rec = subprocess.Popen(
        [sys.executable, "-c", RECORDER.format(topics=TOPICS), "--ros-args",
         "-p", f"output_dir:={out_dir}", "-p", f"bag_name:={name}"],
        env=env, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER, str(rate), str(seconds), *TOPICS],
                           env=env, cwd=REPO, stdout=subprocess.PIPE, text=True)
    assert pub.stdout.readline().strip() == "start"
    cpu0 = _cpu_seconds(rec.pid)
    sent, elapsed = pub.stdout.readline().split()
    time.sleep(0.2)
    cpu = _cpu_seconds(rec.pid) - cpu0
    pub.wait(timeout=EXIT)
    rec.send_signal(signal.SIGINT)
    rec.wait(timeout=EXIT)
    info = yaml.safe_load((out_dir / name / "metadata.yaml").read_text())
    recorded = info["rosbag2_bagfile_information"]["message_count"]
    return {"rate": rate, "sent": int(sent), "achieved": int(sent) / float(elapsed),
            "recorded": recorded, "recorder_cpu_s": cpu, "seconds": float(elapsed)}


def graph_rate_at_1ms() -> str:
    """Messages per second of the graph at a 1 ms control period: one message per step on every
    topic of the contract that is not latched (/clock counted on every step, its upper bound)."""
    sys.path.insert(0, str(REPO))
    from msg_defs import contract

    per_step = sum(len(t.names()) for t in contract.TOPICS
                   if t.qos != contract.LATCHED_QOS and t not in contract.SHARED_TOPICS)
    return f"{per_step * 1000} messages/s ({per_step} per control step)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--start-rate", type=float, default=2000.0)
    parser.add_argument("--max-rate", type=float, default=64000.0)
    args = parser.parse_args()
    best = None
    with tempfile.TemporaryDirectory() as tmp:
        rate = args.start_rate
        while rate <= args.max_rate:
            r = trial(rate, args.seconds, Path(tmp))
            lost = r["sent"] - r["recorded"]
            print(f"target {r['rate']:8.0f}/s  achieved {r['achieved']:8.0f}/s  "
                  f"sent {r['sent']:7d}  recorded {r['recorded']:7d}  lost {lost:6d}  "
                  f"recorder CPU {100 * r['recorder_cpu_s'] / r['seconds']:4.0f} % "
                  f"({1e6 * r['recorder_cpu_s'] / max(r['sent'], 1):4.1f} us/message)", flush=True)
            if lost:
                break
            best = r
            if r["achieved"] < 0.9 * rate:  # the publisher is the limit
                break
            rate *= 2
    if best:
        print(f"recorder sustained {best['achieved']:.0f} messages/s with nothing lost")
    print(f"graph at a 1 ms control period: {graph_rate_at_1ms()}")


if __name__ == "__main__":
    with ros_environment():
        main()
