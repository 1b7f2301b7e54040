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
    (bag,) = [d for d in record.iterdir() if d.is_dir()]
    recorded = bag_reader.read(bag, [TOPIC]).topic(TOPIC)
    assert len(recorded) == report["received"][TOPIC] == report["steps"]  # none lost


def test_an_incompatible_command_publisher_is_named_with_its_policy(ros_env, tmp_path):
    """A best-effort command publisher never matches the plant's reliable subscription: the plant
    and the recorder each name the topic, the policy and what to set, in one line, and axle 2
    starts fail-safe for that cause; the others are controlled."""
    scenario = load_scenario(short_scenario(tmp_path))
    outside = _outside(ros_env, "best_effort", "volatile", "10")
    log_path = tmp_path / "graph.log"
    try:
        with open(log_path, "w") as log:
            run = graph.start_graph(scenario, tmp_path, output=log, external=(2,),
                                    record_dir=str(tmp_path / "rec"), discovery_timeout=20.0,
                                    command_timeout=timeouts.SILENCE)
            report = wait_graph_within(run, timeouts.RUN, log_path)
    finally:
        outside.kill()
    text = log_path.read_text()
    assert report is not None, text[-3000:]
    line = (f"{TOPIC}: a publisher with incompatible QoS (RELIABILITY) is not matched, no "
            "message passes between them: the publisher must offer reliable")
    named = [s for s in text.splitlines() if line in s]
    assert any("[plant]" in s for s in named) and any("[mcap_recorder]" in s for s in named), \
        text[-3000:]
    events = report["failsafe_events"]
    assert [(e["axle"], e["event"], e["t_s"]) for e in events] == [(2, "failsafe", 0.0)]
    assert events[0]["reason"].startswith("controller not found before step 0") \
        and line in events[0]["reason"]
    assert line in graph.degraded_reasons(report)[0]
    assert report["reason"] == "standstill" and not any(report["rejected"].values())
