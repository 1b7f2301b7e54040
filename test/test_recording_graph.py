"""A lock-step run of the node graph, recorded: nothing lost, and the report from the recording
gives the KPIs of the same run computed in process."""
from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

import timeouts
from antislip_ros.analysis import bag_reader, report
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate
from antislip_ros.graph import start_graph
from graph_helpers import wait_graph_within
from msg_defs import contract
from ros_domain import ros_environment

pytestmark = pytest.mark.dds

SCENARIO = load_scenario(None).replace(run={"max_time": 18.0})  # all four axles over the oil spot


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("graph")
    with ros_environment(), tempfile.TemporaryDirectory() as work, \
            open(out / "graph.log", "w") as log:
        run = start_graph(SCENARIO, Path(work), record_dir=str(out), output=log,
                          discovery_timeout=timeouts.MATCH)
        plant_report = wait_graph_within(run, timeouts.RUN, out / "graph.log")
    assert plant_report is not None, (out / "graph.log").read_text()[-3000:]
    bags = [p for p in out.iterdir() if p.is_dir()]
    assert len(bags) == 1, (out / "graph.log").read_text()[-3000:]
    return bags[0], plant_report


def _stamp_ns(msg) -> int:
    stamp = msg.clock if hasattr(msg, "clock") else msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_recorded_count_equals_published_count(recorded_run):
    """Every step's message of every topic is in the recording, once."""
    bag, plant_report = recorded_run
    steps = plant_report["steps"]
    dt_ns = round(SCENARIO.run["dt"] * 1e9)
    rec = bag_reader.read(bag)
    clock = [_stamp_ns(m) for m in rec.topic(contract.CLOCK.name)]
    clock_every = (clock[1] - clock[0]) // dt_ns  # the plant may publish /clock less often
    for topic in contract.TOPICS:
        if topic in contract.SHARED_TOPICS:  # every node's reports, not counted per step
            continue
        for name in topic.names():
            got = rec.topic(name)
            if topic.qos == contract.LATCHED_QOS:
                assert len(got) == 1, name
                continue
            if topic is contract.CLOCK:
                expected = [k * dt_ns for k in range(0, steps, clock_every)]
            elif topic is contract.DISTRIBUTOR_PRESSURE:  # p_h(t_0), then p_h(t_k+1) per demand
                expected = [k * dt_ns for k in range(steps + 1)]
            else:
                expected = [k * dt_ns for k in range(steps)]
            assert [_stamp_ns(m) for m in got] == expected, name


def test_report_from_the_recording_equals_the_run_in_process(recorded_run):
    bag, plant_report = recorded_run
    from_bag = report.load_run(bag).kpis
    in_process = simulate(SCENARIO).kpis[0]
    for kpis in (plant_report["kpi"], in_process):
        assert from_bag["stopping_distance_m"] == pytest.approx(
            kpis["stopping_distance_m"], rel=1e-9)
        assert from_bag["braking_time_s"] == pytest.approx(kpis["braking_time_s"], rel=1e-9)
        for mine, theirs in zip(from_bag["axles"], kpis["axles"], strict=True):
            assert mine == pytest.approx(theirs, rel=1e-9, abs=1e-12)
