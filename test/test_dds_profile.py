"""The graph's Fast DDS profile (``antislip_ros/fastdds_profile.xml``): the node processes get it
unless a profile file of one's own is named, Fast DDS reads it without a complaint, and with it a
reliable writer's samples are acknowledged within a fraction of a second, not at the next of
Fast DDS's default heartbeats, 3 s apart."""
from __future__ import annotations

import subprocess
import sys

import pytest

from antislip_ros import graph

PROBE = """
import sys, time
import rclpy
from rclpy.duration import Duration
from std_msgs.msg import String

rclpy.init()
node = rclpy.create_node("ack_probe_" + sys.argv[1])
if sys.argv[1] == "reader":
    node.create_subscription(String, "/ack_probe", lambda msg: print(msg.data, flush=True), 10)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
else:
    pub = node.create_publisher(String, "/ack_probe", 10)
    deadline = time.monotonic() + 60.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    for k in range(3):
        pub.publish(String(data=str(k)))
        start = time.monotonic()
        acked = pub.wait_for_all_acked(Duration(seconds=10.0))
        print(acked, time.monotonic() - start, flush=True)
"""
ACK_WITHIN_S = 0.5
"""A sample is acknowledged within this with the profile's heartbeat of 0.1 s; with Fast DDS's
default heartbeat, each of these waits takes 3.0 s."""


def test_the_nodes_get_the_profile_unless_one_names_its_own():
    assert graph.DDS_PROFILE.is_file()
    assert graph.child_env({})["FASTDDS_DEFAULT_PROFILES_FILE"] == str(graph.DDS_PROFILE)
    for name in graph.PROFILE_VARIABLES:
        env = graph.child_env({name: "/etc/mine.xml"})
        assert env[name] == "/etc/mine.xml"
        assert env.get("FASTDDS_DEFAULT_PROFILES_FILE", "/etc/mine.xml") == "/etc/mine.xml"


@pytest.mark.dds
def test_with_the_profile_a_reliable_sample_is_acknowledged_at_once(ros_env, tmp_path):
    env = graph.child_env(ros_env)
    with open(tmp_path / "reader.log", "w+") as log:
        reader = subprocess.Popen([sys.executable, "-c", PROBE, "reader"], env=env, stdout=log,
                                  stderr=subprocess.STDOUT)
        try:
            writer = subprocess.run([sys.executable, "-c", PROBE, "writer"], env=env,
                                    capture_output=True, text=True, timeout=90)
        finally:
            reader.kill()
            reader.wait()
        log.seek(0)
        received = log.read()
    assert writer.returncode == 0, writer.stderr
    waits = [line.split() for line in writer.stdout.splitlines()]
    assert [acked for acked, _ in waits] == ["True"] * 3, writer.stdout
    assert all(float(s) < ACK_WITHIN_S for _, s in waits), writer.stdout
    assert received.split() == ["0", "1", "2"]
    assert "XML" not in writer.stderr + received  # Fast DDS reports a profile it cannot parse
