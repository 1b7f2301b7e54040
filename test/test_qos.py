"""Liberal in what the graph accepts (contract.COMMAND_READER_QOS, contract.HANDSHAKE item 1),
across real processes and DDS: an outside controller whose command publisher offers volatile or
transient_local, at any depth, gives the core's stop bit for bit with the recorder on and
``antislip run`` exits 0; one whose publisher cannot match (best effort) is named in one line
with the policy and what to set, and its axle's fail-safe says why."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import timeouts
from antislip_ros import graph
from antislip_ros.analysis import bag_reader
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate
from graph_helpers import short_scenario, wait_graph_within
from msg_defs import contract

QOS_CONTROLLER = Path(__file__).resolve().parent / "qos_controller.py"
TOPIC = contract.COMMAND.for_axle(2)


def _outside(env, *qos: str):
    return subprocess.Popen([sys.executable, str(QOS_CONTROLLER), *qos, "--ros-args",
                             "-p", "axle:=2"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("durability, depth", [("volatile", 10), ("volatile", 200),
                                               ("transient_local", 1000)])
def test_outside_controller_of_either_durability_gives_the_cores_stop(ros_env, tmp_path,
                                                                       durability, depth):
    path = short_scenario(tmp_path)
    outside = _outside(ros_env, "reliable", durability, str(depth))
    report_file, record = tmp_path / "report.json", tmp_path / "rec"
    try:
        done = subprocess.run(
            [sys.executable, "-m", "antislip_ros.cli", "run", str(path), "--json",
             "--external-controller", "2", "--report", str(report_file), "--output", str(record),
             "--discovery-timeout", str(timeouts.MATCH), "--command-timeout",
             str(timeouts.SILENCE)], env=ros_env, timeout=timeouts.RUN, capture_output=True,
            text=True)
        assert done.returncode == 0, done.stderr[-3000:]
        assert outside.wait(timeout=timeouts.EXIT) == 0  # it exits on /run/end
    finally:
        outside.kill()
    report = json.loads(report_file.read_text())
    core = simulate(load_scenario(path))
    assert report["reason"] == "standstill" and report["kpi"] == core.kpis[0]  # bit for bit
    assert json.loads(done.stdout.strip().splitlines()[-1]) == core.kpis[0]
    assert report["failsafe_events"] == [] and not any(report["rejected"].values())
    # the outside controller cannot confirm its match with the recorder: the report says so
    assert list(report["recorder_match"]) == [TOPIC]
    assert "/external_controller" in report["recorder_match"][TOPIC]
    assert f"recording of {TOPIC}: /external_controller: not one of" in graph.graph_summary(report)
    (bag,) = [d for d in record.iterdir() if d.is_dir()]
    recorded = bag_reader.read(bag, [TOPIC]).topic(TOPIC)
    assert len(recorded) == report["received"][TOPIC] == report["steps"]  # none lost


def test_an_incompatible_command_publisher_is_named_with_its_policy(ros_env, tmp_path):
    """A best-effort command publisher never matches the plant's reliable subscription: the plant
    and the recorder each name the topic, the policy and what to set, in one line, and axle 2
    starts fail-safe for that cause; the others are controlled. A transient_local subscription
    of the volatile /brake_demand is named by the plant's publisher."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import FluidPressure

    scenario = load_scenario(short_scenario(tmp_path))
    outside = _outside(ros_env, "best_effort", "volatile", "10")
    log_path = tmp_path / "graph.log"
    rclpy.init()
    listener = rclpy.create_node("late_listener")
    listener.create_subscription(FluidPressure, contract.BRAKE_DEMAND.name, lambda _: None,
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    try:
        with open(log_path, "w") as log:
            run = graph.start_graph(scenario, tmp_path, output=log, external=(2,),
                                    record_dir=str(tmp_path / "rec"), discovery_timeout=20.0,
                                    controller_timeout=8.0, command_timeout=timeouts.SILENCE)
            report = wait_graph_within(run, timeouts.RUN, log_path)
    finally:
        outside.kill()
        listener.destroy_node()
        rclpy.shutdown()
    text = log_path.read_text()
    assert report is not None, text[-3000:]
    demand = (f"[plant]: {contract.BRAKE_DEMAND.name}: a subscription with incompatible QoS "
              "(DURABILITY) is not matched, no message passes between them: the subscription "
              "must request volatile")
    assert demand in text, text[-3000:]
    line = (f"{TOPIC}: a publisher with incompatible QoS (RELIABILITY) is not matched, no "
            "message passes between them: the publisher must offer reliable")
    named = [s for s in text.splitlines() if line in s]
    assert any("[plant]" in s for s in named) and any("[mcap_recorder]" in s for s in named), \
        text[-3000:]
    events = report["failsafe_events"]
    assert [(e["axle"], e["event"], e["t_s"]) for e in events] == [(2, "failsafe", 0.0)]
    cause = f"{TOPIC}: incompatible QoS (RELIABILITY), the publisher must offer reliable"
    assert events[0]["reason"] == f"controller not found before step 0 ({cause})"
    assert cause in graph.degraded_reasons(report)[0]
    assert report["reason"] == "standstill" and not any(report["rejected"].values())


def test_what_the_other_side_must_set():
    reader, writer = contract.COMMAND_READER_QOS, contract.STEP_QOS
    assert contract.qos_remedy("RELIABILITY", reader, "subscription") == \
        "the publisher must offer reliable"
    assert contract.qos_remedy("DURABILITY", contract.STATE_READER_QOS, "subscription") == \
        "the publisher must offer transient_local"
    assert contract.qos_remedy("DURABILITY", writer, "publisher") == \
        "the subscription must request volatile"
    assert contract.qos_remedy("DEADLINE", writer, "publisher") == \
        "the subscription must keep the default deadline (this graph sets none)"
    cause, line = contract.qos_incompatible("/t", "DURABILITY", writer, "publisher")
    assert cause == "/t: incompatible QoS (DURABILITY), the subscription must request volatile"
    assert line.startswith("/t: a subscription with incompatible QoS (DURABILITY)")
    assert "\n" not in line and writer.text() in line


def test_every_reader_of_an_outside_publishers_topic_matches_either_durability():
    """The command topics, which outside controllers publish, are read volatile; transient_local
    readers only on topics whose publisher is always one of the graph's nodes."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from antislip_ros.nodes.common import can_match

    volatile = QoSProfile(depth=200, durability=DurabilityPolicy.VOLATILE)
    kept = QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    command = contract.COMMAND.reader_qos.profile()
    assert can_match(volatile, command) and can_match(kept, command)
    assert not can_match(best_effort, command)
    ours = {contract.PLANT, contract.TRACK, contract.DISTRIBUTOR, contract.RECORDER}
    for topic in contract.TOPICS:
        if topic.reader_qos.durability == "transient_local":
            assert topic.publisher in ours, topic.name
