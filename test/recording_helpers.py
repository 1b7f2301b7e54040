"""Processes for the recording tests: a small rclpy publisher and the recorder on chosen topics.

Each test gets its own ROS_DOMAIN_ID and stays on localhost: the ``ros_env`` fixture (conftest).
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import timeouts

REPO = Path(__file__).resolve().parents[1]


# Topics of the test publisher: name, type, QoS keyword arguments.
TEST_TOPICS = (
    ("/a", "std_msgs/msg/Float64", dict(depth=50)),
    ("/p", "sensor_msgs/msg/FluidPressure", dict(depth=50)),
    ("/latched", "std_msgs/msg/String", dict(depth=1, durability="TRANSIENT_LOCAL")),
)

RECORDER = textwrap.dedent("""
    import sys
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from antislip_ros.nodes.mcap_recorder import RecordedTopic, run
    topics = []
    for name, type_name, kw in {topics!r}:
        kw = dict(kw)
        if "durability" in kw:
            kw["durability"] = DurabilityPolicy[kw["durability"]]
        topics.append(RecordedTopic(name, type_name, QoSProfile(**kw)))
    sys.exit(run(sys.argv[1:], topics=topics))
""")

PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Float64, String
    from sensor_msgs.msg import FluidPressure
    n, period = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("test_publisher")
    latched = node.create_publisher(
        String, "/latched", QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    latched.publish(String(data="scenario-42"))
    pub_a = node.create_publisher(Float64, "/a", QoSProfile(depth=50))
    pub_p = node.create_publisher(FluidPressure, "/p", QoSProfile(depth=50))
    deadline = time.monotonic() + {match_s}
    while pub_a.get_subscription_count() < 1 or pub_p.get_subscription_count() < 1:
        if time.monotonic() > deadline:
            sys.exit("no subscriber")
        time.sleep(0.02)
    print("matched", flush=True)
    sys.stdin.readline()  # the go-ahead: the recorder has matched this publisher too
    start = time.monotonic()
    for i in range(n):
        pub_a.publish(Float64(data=0.25 * i))
        msg = FluidPressure(fluid_pressure=1.0e5 + i, variance=0.5)
        msg.header.stamp.sec, msg.header.stamp.nanosec = i // 100, (i % 100) * 10_000_000
        msg.header.frame_id = "axle" + str(i % 4 + 1)
        pub_p.publish(msg)
        if period > 0:
            time.sleep(max(0.0, start + (i + 1) * period - time.monotonic()))
        if i % 100 == 99:
            print("published", i + 1, time.time_ns(), flush=True)
    pub_a.wait_for_all_acked()
    pub_p.wait_for_all_acked()
    print("done", n, flush=True)
    node.destroy_node()
    rclpy.shutdown()
""")


def start_recorder(out_dir: Path, bag_name: str, env: dict, *params: str,
                   preexec_fn=None) -> subprocess.Popen:
    ros_args = ["--ros-args", "-p", f"output_dir:={out_dir}", "-p", f"bag_name:={bag_name}"]
    for p in params:
        ros_args += ["-p", p]
    return subprocess.Popen(
        [sys.executable, "-c", RECORDER.format(topics=TEST_TOPICS), *ros_args],
        env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=preexec_fn)


def start_publisher(n: int, period: float, env: dict) -> subprocess.Popen:
    """Publishes ``n`` messages on /a and /p every ``period`` s after a line on its stdin."""
    script = PUBLISHER.replace("{match_s}", repr(timeouts.MATCH))
    return subprocess.Popen([sys.executable, "-c", script, str(n), str(period)],
                            env=env, cwd=REPO, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def wait_for_line(proc: subprocess.Popen, text: str,
                  timeout: float = timeouts.MATCH) -> list[str]:
    """Read ``proc``'s output until a line containing ``text``; the lines read."""
    lines: list[str] = []
    done = threading.Event()

    def read():
        for line in proc.stdout:
            lines.append(line)
            if text in line:
                done.set()
                return
        done.set()

    threading.Thread(target=read, daemon=True).start()
    if not done.wait(timeout) or not lines or text not in lines[-1]:
        proc.kill()
        raise AssertionError(f"no line with {text!r} within {timeout} s: {''.join(lines)}")
    return lines


def go(publisher: subprocess.Popen) -> None:
    publisher.stdin.write("go\n")
    publisher.stdin.flush()
