"""Topic names relative to the node's namespace: the contract's names and their resolution, the
parameter file of a namespaced graph, a namespaced recording read back, and two graphs under two
namespaces in one ROS domain at once, each giving the result of its run alone."""
from __future__ import annotations

import json
import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

import timeouts
from antislip_ros import graph
from antislip_ros.analysis import bag_reader, report
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate
from graph_helpers import short_scenario, wait_graph_within
from msg_defs import contract
from test_report import record_in_process_run

COMPARED = ("x", "v", "omega", "creepage", "ang_acc", "p_cyl", "locked", "p_cmd", "p_h")
SYSTEM = {"/rosout", "/parameter_events"}
NAMES = [n for t in contract.TOPICS for n in t.names()]


def _cli(*args, env, timeout=timeouts.COMMAND):
    return subprocess.run([sys.executable, "-m", "antislip_ros.cli", *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=timeout)


def _full_names(namespace: str) -> set[str]:
    return {contract.resolve(n, namespace) for n in NAMES}


def test_every_topic_but_clock_and_diagnostics_is_created_relative_and_resolves_in_the_ns():
    absolute = {t.name for t in contract.TOPICS if t.absolute}
    assert absolute == {contract.CLOCK.name, contract.ROS_DIAGNOSTICS.name}
    for topic in contract.TOPICS:
        for axle in contract.AXLES if topic.per_axle else (None,):
            name = topic.for_axle(axle) if topic.per_axle else topic.name
            endpoint = topic.endpoint(axle)
            assert endpoint == (name if name in absolute else name[1:]), name
            assert topic.resolved("/", axle) == name
            full = topic.resolved("/rig1/left", axle)
            assert full == (name if name in absolute else "/rig1/left" + name)
            assert contract.default_name(full, "/rig1/left") == name
            assert contract.default_name(full, "/") == full
    assert contract.resolve("/rosout", "/rig1") == "/rosout"
    assert contract.default_name("/rig1/not_in_the_contract", "/rig1") == \
        "/rig1/not_in_the_contract"
    with pytest.raises(ValueError):
        contract.COMMAND.endpoint()  # a per-axle topic needs its axle


def test_the_namespace_of_a_recording_is_found_from_its_topic_names():
    assert contract.namespace_of(_full_names("/") | SYSTEM) == "/"
    assert contract.namespace_of(_full_names("/rig1") | SYSTEM) == "/rig1"
    assert contract.namespace_of(_full_names("/a/b")) == "/a/b"
    assert contract.namespace_of(SYSTEM | {"/clock"}) == "/"
    assert contract.namespace_of({"/a/plant/diagnostics", "/a/run/end", "/b/run/end"}) == "/a"
    with pytest.raises(ValueError, match="several namespaces"):
        contract.namespace_of(_full_names("/a") | _full_names("/b"))


@pytest.mark.parametrize("namespace", [
    "/", "/rig1", "/a/b_2", "/_hidden", "/Rig", "rig1", "", "/rig1/", "//rig1", "/1rig",
    "/rig-1", "/rig 1", "/~rig", "/" + "a" * 214, "/" + "a" * 215, "/" + "a" * 250])
def test_namespace_check_agrees_with_ros(namespace):
    """A namespace the graph accepts is one rclpy accepts and in which every topic name is
    valid; a refused one is refused in one line."""
    from rclpy.exceptions import InvalidNamespaceException, InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_namespace import validate_namespace

    try:
        validate_namespace(namespace)
        for name in _full_names(namespace):
            validate_full_topic_name(name)
        ros_ok = True
    except (InvalidNamespaceException, InvalidTopicNameException):
        ros_ok = False
    try:
        assert contract.check_namespace(namespace) == namespace
        ours_ok = True
    except ValueError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 200
        ours_ok = False
    assert ours_ok == ros_ok


def test_the_generated_parameters_reach_the_namespaced_plant_and_controller(ros_env, tmp_path):
    """A namespaced plant gets its run settings, a namespaced controller keeps ``use_sim_time``
    (both from antislip run's command line); every node gets the scenario file."""
    import rclpy
    from rclpy.node import Node

    params = graph.write_params(tmp_path, load_scenario(None), executor="single")
    nodes = {n.name: n for n in graph.graph_nodes(mode="realtime", record_dir=str(tmp_path),
                                                  namespace="/rig1", command_timeout=2.5)}
    for node_name, expected in (
            ("plant", {"timing_mode": "realtime", "command_timeout": 2.5, "recorder": True,
                       "use_sim_time": False, "executor": "single"}),
            ("axle_controller_1", {"use_sim_time": True, "executor": "single"})):
        context = rclpy.Context()
        rclpy.init(args=["--ros-args", "--params-file", str(params),
                         *nodes[node_name].ros_arguments()], context=context)
        try:
            node = Node(node_name, context=context,
                        automatically_declare_parameters_from_overrides=True)
            assert node.get_fully_qualified_name() == f"/rig1/{node_name}"
            for name, value in expected.items():
                assert node.get_parameter(name).value == value, (node_name, name)
            assert node.has_parameter("scenario_file")
            if node_name != "plant":
                assert not node.has_parameter("timing_mode")
            node.destroy_node()
        finally:
            rclpy.shutdown(context=context)


def test_an_invalid_namespace_is_refused_in_one_line_before_anything_starts(ros_env, tmp_path):
    done = _cli("run", "--no-record", "--namespace", "rig1", env=ros_env)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "--namespace" in lines[0] and "absolute" in lines[0], lines
    with pytest.raises(ValueError, match="namespace"):
        graph.start_graph(load_scenario(None), tmp_path, namespace="/rig-1")
    assert list(tmp_path.iterdir()) == []  # nothing written, nothing started


def test_a_recording_under_a_namespace_reads_back_under_the_contract_names(tmp_path,
                                                                           monkeypatch):
    scenario = load_scenario(short_scenario(tmp_path))
    bag = tmp_path / "bag"
    kpis = record_in_process_run(bag, scenario, monkeypatch, namespace="/rig1")
    with AnyReader([bag]) as reader:
        assert {c.topic for c in reader.connections} == _full_names("/rig1")
    rec = bag_reader.read(bag)
    assert rec.namespace == "/rig1"
    assert set(rec.types) == set(NAMES)
    assert len(rec.topic(contract.SLIP.name)) == len(rec.topic("/rig1/wheelsets/slip")) > 0
    from_bag = report.load_run(bag).kpis
    assert from_bag["stopping_distance_m"] == pytest.approx(kpis["stopping_distance_m"],
                                                            rel=1e-12)
    assert bag_reader.read(bag, topics=[contract.DIAGNOSTICS.name]).topic(
        contract.DIAGNOSTICS.name)


def _plant_params(path, section: str, trace):
    path.write_text(yaml.safe_dump({section: {"ros__parameters": {"trace_file": str(trace)}}}))
    return path


def _assert_equal_run(trace, kpi, core, where):
    """The graph run's KPIs and trace are the in-process run's, bit for bit."""
    assert kpi == json.loads(json.dumps(core.kpis[0])), where
    np.testing.assert_array_equal(trace["t"], core.t, err_msg=where)
    for field in COMPARED:
        np.testing.assert_array_equal(trace[field], core.trace[field], err_msg=f"{where} {field}")


def test_two_graphs_under_two_namespaces_in_one_domain_each_give_their_own_run(ros_env,
                                                                               tmp_path):
    """/a through ``graph.start_graph``, recorded, and /b through ``antislip run --namespace``
    at the same time, on different seeds: a message crossing over would change a result. Only
    /a is recorded: on two loaded cores a second recorder, and the plots antislip run draws after
    its recording, made a recorder lag more than the 200 samples a step publisher keeps (the
    recorder then fails the run, as it must)."""
    dirs = {ns: tmp_path / ns.strip("/") for ns in ("/a", "/b")}
    for d in dirs.values():
        (d / "work").mkdir(parents=True)
    scenario_files = {"/a": short_scenario(dirs["/a"]), "/b": short_scenario(dirs["/b"], seed=4)}
    scenarios = {ns: load_scenario(path) for ns, path in scenario_files.items()}
    traces = {ns: d / "trace.npz" for ns, d in dirs.items()}
    logs = {ns: d / "graph.log" for ns, d in dirs.items()}
    # the plant's section by its full name for /a, by a wildcard for /b
    extra_a = _plant_params(dirs["/a"] / "extra.yaml", "/a/plant", traces["/a"])
    extra_b = _plant_params(dirs["/b"] / "extra.yaml", "/**/plant", traces["/b"])
    report_file_b = dirs["/b"] / "report.json"
    with open(logs["/b"], "w") as log_b:
        cli_b = subprocess.Popen(
            [sys.executable, "-m", "antislip_ros.cli", "run", str(scenario_files["/b"]),
             "--namespace", "/b", "--no-record", "--params-file", str(extra_b), "--json",
             "--report", str(report_file_b), "--discovery-timeout", str(timeouts.MATCH),
             "--command-timeout", str(timeouts.SILENCE)],
            env=ros_env, stdout=subprocess.PIPE, stderr=log_b, text=True)
        try:
            with open(logs["/a"], "w") as log_a:
                run_a = graph.start_graph(
                    scenarios["/a"], dirs["/a"] / "work", namespace="/a",
                    record_dir=str(dirs["/a"] / "runs"), bag_name="a", params_files=[extra_a],
                    output=log_a, discovery_timeout=timeouts.MATCH,
                    command_timeout=timeouts.SILENCE)
                report_a = wait_graph_within(run_a, timeouts.RUN, logs["/a"])
            out_b, _ = cli_b.communicate(timeout=timeouts.RUN)
        finally:
            if cli_b.poll() is None:  # antislip run stops its nodes on SIGINT
                cli_b.send_signal(signal.SIGINT)
                cli_b.communicate(timeout=timeouts.EXIT)
    assert report_a is not None, logs["/a"].read_text()[-3000:]
    assert cli_b.returncode == 0, logs["/b"].read_text()[-3000:]
    reports = {"/a": report_a, "/b": json.loads(report_file_b.read_text())}
    assert reports["/b"]["kpi"] == json.loads(out_b.strip().splitlines()[-1])
    assert reports["/a"]["kpi"]["stopping_distance_m"] != \
        reports["/b"]["kpi"]["stopping_distance_m"]
    for ns, rep in reports.items():
        assert rep["reason"] == "standstill" and rep["failsafe_events"] == [], ns
        assert all(not c for c in rep["rejected"].values()), ns
        core = simulate(scenarios[ns], record=True)
        _assert_equal_run(dict(np.load(traces[ns])), rep["kpi"], core, ns)
        # the plant counts by full name in its namespace
        assert set(rep["published"]) <= _full_names(ns), ns
        assert contract.SLIP.resolved(ns) in rep["published"]
        assert set(rep["received"]) == {contract.DISTRIBUTOR_PRESSURE.resolved(ns),
                                        *(contract.COMMAND.resolved(ns, a)
                                          for a in contract.AXLES)}, ns

    # the recording of /a: full names, only its own graph's topics, read back by the contract's
    bag = dirs["/a"] / "runs" / "a"
    with AnyReader([bag]) as reader:
        recorded = {c.topic for c in reader.connections}
        ready_topic = [c for c in reader.connections
                       if c.topic == contract.RECORDER_READY.resolved("/a")]
        (ready,) = [reader.deserialize(raw, c.msgtype).data
                    for c, _, raw in reader.messages(ready_topic)]
    assert recorded == _full_names("/a") | SYSTEM
    assert set(json.loads(ready)) == _full_names("/a")  # every contract topic, its own too
    from_bag = report.load_run(bag).kpis
    for key in ("stopping_distance_m", "braking_time_s"):
        assert from_bag[key] == pytest.approx(report_a["kpi"][key], rel=1e-9), key
    done = _cli("report", bag, "--json", "--no-plots", "-o", tmp_path / "report", env=ros_env)
    assert done.returncode == 0, done.stderr
    (reported,) = json.loads(done.stdout)
    assert reported == from_bag
