"""The recorder's guards against a silent loss: /recorder/ready only once every awaited
subscription has matched its publishers, and an error exit when the plant's end-of-run report
counts more messages than were recorded."""
from __future__ import annotations

import json
import signal
import subprocess
import sys

from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import FluidPressure
from std_msgs.msg import Float64, String

import test_nodes
from msg_defs import contract
from recording_helpers import start_recorder, wait_for_line

peer = test_nodes.peer  # fixture


def test_recorder_is_ready_only_when_every_topic_has_matched_its_publisher(
        peer, ros_env, tmp_path):
    ready = peer.listen(contract.RECORDER_READY)
    rec = start_recorder(tmp_path, "bag", ros_env)
    try:
        wait_for_line(rec, "recording 3 topics")
        node = peer.node
        node.create_publisher(Float64, "/a", QoSProfile(depth=50))
        node.create_publisher(FluidPressure, "/p", QoSProfile(depth=50))
        peer.spin_for(2.0)
        assert ready == []  # /latched has no publisher yet
        node.create_publisher(String, "/latched",
                              QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        assert peer.spin_until(lambda: ready, timeout=20.0)
        assert json.loads(ready[0].data) == {"/a": 1, "/p": 1, "/latched": 1}
        peer.spin_for(0.5)
        assert len(ready) == 1
    finally:
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=20)


def test_recorder_fails_when_it_holds_fewer_messages_than_the_plant_sent(peer, ros_env, tmp_path):
    end = peer.publisher(contract.END_OF_RUN)
    slip = peer.publisher(contract.SLIP)
    rec = subprocess.Popen([sys.executable, "-m", "antislip_ros.nodes.mcap_recorder", "--ros-args",
                            "-p", f"output_dir:={tmp_path}", "-p", "bag_name:=bag"], env=ros_env,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for_line(rec, "recording")
        assert peer.spin_until(lambda: end.get_subscription_count() > 0
                               and slip.get_subscription_count() > 0)
        end.publish(String(data=json.dumps({"reason": "standstill",
                                            "published": {contract.SLIP.name: 5},
                                            "received": {contract.COMMAND.for_axle(2): 1}})))
        peer.spin_for(2.0)
    finally:
        rec.send_signal(signal.SIGINT)
        out, _ = rec.communicate(timeout=20)
    assert rec.returncode == 1
    assert f"recording incomplete: {contract.SLIP.name}: 0 messages recorded, 5 sent" in out
    assert f"{contract.COMMAND.for_axle(2)}: 0 messages recorded, 1 sent" in out
    assert (tmp_path / "bag" / "metadata.yaml").is_file()  # the file is still finished
