"""The recorder's /recorder/ready: published once, only when every awaited topic's subscription
has matched its publishers."""
from __future__ import annotations

import json
import signal

from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import FluidPressure
from std_msgs.msg import Float64, String

from msg_defs import contract
from test_nodes import peer  # noqa: F401  (fixture)
from test_recording_helpers import start_recorder, wait_for_line


def test_recorder_is_ready_only_when_every_topic_has_matched_its_publisher(peer, ros_env, tmp_path):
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
