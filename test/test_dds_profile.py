"""The graph's Fast DDS profile (msg_defs/dds_profile.py): a writer of a process that takes it
has its samples acknowledged within a few heartbeats of 0.1 s, where Fast DDS's default
heartbeat (3 s) leaves them unacknowledged for seconds; a user's own profile file is kept.
Two real processes on a ROS domain of the test's own."""
from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from msg_defs import dds_profile

TOPIC = "/antislip_profile_probe"
PUBLISHER = """
import json, sys, time
from msg_defs.dds_profile import use_graph_profile
if sys.argv[1] == "graph":
    assert use_graph_profile()
import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("profile_probe")
pub = node.create_publisher(String, "{topic}", QoSProfile(depth=100,
                            reliability=ReliabilityPolicy.RELIABLE))
deadline = time.monotonic() + 60
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    time.sleep(0.05)
time.sleep(0.5)
waits = []
for _ in range(5):  # a burst as the plant's last steps, then the wait for its acknowledgement
    for _ in range(20):
        pub.publish(String(data="x" * 100))
        time.sleep(0.002)
    start = time.monotonic()
    acked = pub.wait_for_all_acked(Duration(seconds=10))
    waits.append(time.monotonic() - start if acked else None)
    time.sleep(0.37)
print(json.dumps(waits))
"""
READER = """
import time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("profile_reader")
node.create_subscription(String, "{topic}", lambda m: None, QoSProfile(depth=100,
                         reliability=ReliabilityPolicy.RELIABLE))
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.05)
"""


def _waits(profile: str, env) -> list:
    """The publisher's five waits for acknowledgement [s] against a reader process."""
    reader = subprocess.Popen([sys.executable, "-c", READER.format(topic=TOPIC)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        done = subprocess.run([sys.executable, "-c", PUBLISHER.format(topic=TOPIC), profile],
                              env=env, capture_output=True, text=True, timeout=180)
    finally:
        reader.terminate()
        reader.wait(30)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_the_graphs_writers_are_acknowledged_within_a_few_heartbeats(ros_env):
    env = {k: v for k, v in ros_env.items() if k not in dds_profile.VARIABLES}
    graph = _waits("graph", env)
    default = _waits("default", env)
    assert all(w is not None and w < 1.0 for w in graph), graph
    assert max(w for w in default if w is not None) > 1.0, default  # the probe can tell


def test_the_profile_file_sets_the_period_and_a_users_file_is_kept():
    ns = {"dds": "http://www.eprosima.com"}
    period = ET.parse(dds_profile.PROFILE).getroot().find(
        "dds:profiles/dds:data_writer/dds:times/dds:heartbeat_period", ns)
    seconds = int(period.find("dds:sec", ns).text) + int(period.find("dds:nanosec", ns).text) / 1e9
    assert seconds == dds_profile.HEARTBEAT_PERIOD_S
    mine = {"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my_profile.xml"}
    assert dds_profile.use_graph_profile(mine) is False
    assert mine == {"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my_profile.xml"}
    empty: dict = {}
    assert dds_profile.use_graph_profile(empty) is True
    assert empty == {"FASTDDS_DEFAULT_PROFILES_FILE": str(dds_profile.PROFILE)}
