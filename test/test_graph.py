"""The node graph across real processes and DDS: agreement with the core, fail-safe, bad commands,
an outside controller, and a clean shutdown. Each test runs a short stop in a domain of its own."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import yaml

import timeouts
from antislip_ros import graph
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate
from test_graph_helpers import (BAD_COMMANDS, EXAMPLE, EXPECTED_REJECTS, alive, descendants,
                                short_scenario, wait_graph_within)

DISCOVERY = ("--discovery-timeout", str(timeouts.MATCH))
COMPARED = ("x", "v", "omega", "creepage", "ang_acc", "p_cyl", "locked", "p_cmd", "p_h")


def _plant_params(tmp_path, **values):
    path = tmp_path / "plant_extra.yaml"
    path.write_text(yaml.safe_dump({"/plant": {"ros__parameters": values}}))
    return path


def _run(tmp_path, scenario, log_name="graph.log", **options):
    """One graph run with a trace; (report, trace arrays, log text)."""
    trace = tmp_path / f"{log_name}.npz"
    extra = [_plant_params(tmp_path, trace_file=str(trace))]
    work = tmp_path / f"{log_name}.d"
    work.mkdir()
    with open(tmp_path / log_name, "w") as log:
        run = graph.start_graph(scenario, work, params_files=extra, output=log,
                                discovery_timeout=timeouts.MATCH, **options)
        report = wait_graph_within(run, timeouts.RUN, tmp_path / log_name)
    text = (tmp_path / log_name).read_text()
    assert report is not None, text[-3000:]
    return report, dict(np.load(trace)), text


def _assert_close(a, b, where="kpi"):
    """Equal structure; numbers equal to 1e-9 relative."""
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for k in a:
            _assert_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(b, bool):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12), where
    else:
        assert a == b, where


def _cli(*args, env, timeout=timeouts.RUN):
    return subprocess.run([sys.executable, "-m", "antislip_ros.cli", *args], env=env,
                          timeout=timeout, capture_output=True, text=True)


def test_lockstep_equals_the_core_and_repeats(ros_env, tmp_path):
    path = short_scenario(tmp_path)
    done = _cli("run", str(path), "--json", "--no-record", *DISCOVERY, env=ros_env)
    assert done.returncode == 0, done.stderr[-3000:]
    graph_kpi = json.loads(done.stdout.strip().splitlines()[-1])
    core_kpi = json.loads(_cli("simulate", str(path), "--json", env=ros_env).stdout.strip().splitlines()[-1])
    assert graph_kpi["stopping_distance_m"] == pytest.approx(core_kpi["stopping_distance_m"], rel=1e-9)
    _assert_close(graph_kpi, core_kpi)
    assert core_kpi["air_consumption_l"] > 0.0  # the device acted on the spot

    scenario = load_scenario(path)
    report, trace, _ = _run(tmp_path, scenario)
    assert report["reason"] == "standstill"
    assert report["kpi"] == graph_kpi  # a second run with the same seed is identical
    assert report["failsafe_events"] == [] and all(not c for c in report["rejected"].values())
    core = simulate(scenario, record=True, clean_rail=False)
    np.testing.assert_allclose(trace["t"], core.t, rtol=1e-12)
    for field in COMPARED:
        np.testing.assert_allclose(trace[field], core.trace[field], rtol=1e-9, atol=1e-12, err_msg=field)


def test_lockstep_adaptive_on_estimated_speeds_equals_the_core(ros_env, tmp_path):
    """Controllers fed /wheelsets/joint_states (own reference speed) and /wheelsets/adhesion_peak."""
    scenario = load_scenario(short_scenario(tmp_path)).replace(
        control={"strategy": "adaptive", "q": {}, "measurement": "estimated"})
    report, trace, _ = _run(tmp_path, scenario)
    core = simulate(scenario, record=True)
    _assert_close(report["kpi"], core.kpis[0])
    assert core.kpis[0]["air_consumption_l"] > 0.0
    for field in COMPARED:
        np.testing.assert_allclose(trace[field], core.trace[field], rtol=1e-9, atol=1e-12, err_msg=field)


def test_killed_controller_goes_failsafe_and_the_run_completes(ros_env, tmp_path):
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import FluidPressure

    from msg_defs import contract, convert

    scenario = load_scenario(short_scenario(tmp_path))
    trace_file = tmp_path / "kill.npz"
    work = tmp_path / "w"
    work.mkdir()
    rclpy.init()
    node = rclpy.create_node("kill_watch")
    latest = [0]  # newest stamp [ns] of a command of axle 3
    node.create_subscription(FluidPressure, contract.COMMAND.for_axle(3),
                             lambda m: latest.__setitem__(0, convert.stamp_to_ns(m.header.stamp)),
                             contract.COMMAND.qos.profile())
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        with open(tmp_path / "graph.log", "w") as log:
            run = graph.start_graph(scenario, work, output=log, command_timeout=0.3,
                                    params_files=[_plant_params(tmp_path, trace_file=str(trace_file),
                                                                settle_time=2.0)])
            victim = next(c for c in run.children if c.name == "axle_controller_3")
            deadline = time.monotonic() + timeouts.RUN
            while latest[0] < 1.5e9 and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            assert latest[0] >= 1.5e9, (latest, node.count_publishers(contract.COMMAND.for_axle(3)),
                                        (tmp_path / "graph.log").read_text()[-3000:])
            victim.proc.kill()
            report = wait_graph_within(run, timeouts.RUN, tmp_path / "graph.log")
    finally:
        node.destroy_node()
        rclpy.shutdown()
    assert report is not None and report["reason"] == "standstill"
    events = report["failsafe_events"]
    assert [e["axle"] for e in events] == [3] and events[0]["event"] == "failsafe"
    t_fail = events[0]["t_s"]
    assert t_fail >= 1.5
    trace = np.load(trace_file)
    after = trace["t"] >= t_fail - 1e-9
    np.testing.assert_array_equal(trace["p_cmd"][0, after, 2], trace["p_h"][0, after])
    assert "failsafe" in (tmp_path / "graph.log").read_text()


def test_silent_controller_goes_failsafe_and_is_controlled_again(ros_env, tmp_path):
    """Axle 2's controller skips step 30: after the timeout that step brakes at p_h, the next
    answer restores the axle. The plant's command_timeout (1 s) is what is tested here."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import FluidPressure, JointState
    from std_msgs.msg import String

    from msg_defs import contract, convert

    skipped, dt_ns = 30, 10_000_000
    scenario = load_scenario(short_scenario(tmp_path, max_time=1.0))
    rclpy.init()
    node = rclpy.create_node("silent_controller")
    pub = node.create_publisher(FluidPressure, contract.COMMAND.for_axle(2),
                                contract.COMMAND.qos.profile())
    saw_skipped = threading.Event()  # the helper holds the state it leaves unanswered
    ended = threading.Event()  # /run/end has reached the helper
    stop = threading.Event()  # the test is over, whatever happened
    sent = {}  # step -> the command the helper sent for it

    def answer(state):
        step = convert.stamp_to_ns(state.header.stamp) // dt_ns
        if step == skipped:
            saw_skipped.set()
        elif step not in sent:
            command = FluidPressure(header=state.header, fluid_pressure=0.5 * state.effort[1])
            command.header.frame_id = "axle2"
            pub.publish(command)
            sent[step] = command.fluid_pressure

    node.create_subscription(JointState, contract.SLIP.name, answer, contract.SLIP.qos.profile())
    node.create_subscription(String, contract.END_OF_RUN.name, lambda _: ended.set(),
                             contract.END_OF_RUN.qos.profile())
    executor = EventsExecutor()
    executor.add_node(node)

    def spin():
        while not (ended.is_set() or stop.is_set()):
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        report, trace, log = _run(tmp_path, scenario, external=(2,), command_timeout=1.0)
        assert ended.wait(timeouts.EXIT), "the helper never got /run/end"
    finally:
        stop.set()
        spinner.join(timeouts.EXIT)
        node.destroy_node()
        rclpy.shutdown()
    assert saw_skipped.is_set(), "the state of the skipped step never reached the helper"
    assert report["reason"] == "max_time"
    events = report["failsafe_events"]
    assert [(e["axle"], e["event"]) for e in events] == [(2, "failsafe"), (2, "controlled")], events
    assert events[0]["t_s"] == pytest.approx(0.30)
    # a fail-safe axle is not waited for: an answer that comes after the other axles' is stale,
    # brakes its step at p_h and restores the axle for the next step; one in time is applied
    back = round(events[1]["t_s"] / 0.01)
    assert skipped < back <= skipped + 5
    stale = report["rejected"]["axle2"].get("stale", 0)
    assert report["rejected"] == {"axle1": {}, "axle2": {"stale": stale} if stale else {},
                                  "axle3": {}, "axle4": {}}
    p_cmd, p_h = trace["p_cmd"][0, :, 1], trace["p_h"][0]
    assert p_cmd[skipped] == p_h[skipped]
    np.testing.assert_array_equal(p_cmd[:skipped], 0.5 * p_h[:skipped])
    np.testing.assert_array_equal(p_cmd[back + 1:], 0.5 * p_h[back + 1:])
    between = slice(skipped + 1, back + 1)
    late = p_cmd[between] == p_h[between]
    assert np.all(late | (p_cmd[between] == 0.5 * p_h[between]))
    assert np.count_nonzero(late) == stale
    assert f"axle 2: controlled at t = {events[1]['t_s']:.3f} s" in log
    # the helper answered every other state of the run, with half the p_h the plant applied
    answered = sorted(sent)
    assert answered == [k for k in range(p_h.size) if k != skipped]
    np.testing.assert_array_equal([sent[k] for k in answered], 0.5 * p_h[answered])


def test_invalid_commands_are_rejected_counted_and_never_applied(ros_env, tmp_path):
    scenario = load_scenario(short_scenario(tmp_path, max_time=1.0))
    helper = subprocess.Popen([sys.executable, str(EXAMPLE.parent.parent / "test" / "test_graph_helpers.py"),
                               "--ros-args", "-p", "axle:=2"], env=ros_env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        report, trace, log = _run(tmp_path, scenario, external=(2,))
    finally:
        helper.kill()
        helper.wait()
    assert report["reason"] == "max_time"
    assert report["rejected"]["axle2"] == EXPECTED_REJECTS
    assert all(not report["rejected"][a] for a in ("axle1", "axle3", "axle4"))
    assert report["failsafe_events"] == []
    np.testing.assert_array_equal(trace["p_cmd"][0, :, 1], 0.5 * trace["p_h"][0])
    assert max(BAD_COMMANDS) < trace["t"].size
    assert "rejected: not_finite" in log and "rejected: wrong_axle" in log


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_external_example_controller_serves_axle_2(ros_env, tmp_path, mode):
    scenario = load_scenario(short_scenario(tmp_path, max_time=2.5 if mode == "realtime" else 120.0))
    outside = subprocess.Popen([sys.executable, str(EXAMPLE), "--ros-args", "-p", "axle:=2"],
                               env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        report, trace, _ = _run(tmp_path, scenario, mode=mode, external=(2,))
        assert outside.wait(timeout=timeouts.EXIT) == 0  # it exits on /run/end
    finally:
        outside.kill()
    assert report["failsafe_events"] == []
    assert all(not c for c in report["rejected"].values())
    core = simulate(scenario, record=True, clean_rail=False)
    steps = trace["t"].size
    if mode == "lockstep":
        assert report["reason"] == "standstill"
        np.testing.assert_allclose(trace["p_cmd"][0, :, 1], core.trace["p_cmd"][0, :steps, 1],
                                   rtol=1e-9, atol=1e-6)
        assert report["kpi"]["stopping_distance_m"] == pytest.approx(
            simulate(scenario).kpis[0]["stopping_distance_m"], rel=1e-9)
    else:
        timing = report["timing"]
        assert report["reason"] == "max_time" and timing["mode"] == "realtime"
        assert timing["latency_ms"]["axle2"]["n"] > 0.9 * steps
        assert timing["real_time_factor"] == pytest.approx(1.0, rel=0.1)
        # zero-order hold: every applied command is one the outside controller sent
        assert np.all(trace["p_cmd"][0, :, 1] <= trace["p_h"][0].max() + 1e-9)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_stopping_antislip_run_leaves_no_process(ros_env, tmp_path, sig):
    path = short_scenario(tmp_path, max_time=60.0)
    proc = subprocess.Popen([sys.executable, "-m", "antislip_ros.cli", "run", str(path), "--mode", "realtime",
                             "--no-record"], env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + timeouts.MATCH
        kids = set()
        while time.monotonic() < deadline and len(kids) < 7:
            time.sleep(0.5)
            kids = descendants(proc.pid)
        assert len(kids) >= 7, f"only {len(kids)} processes started"
        time.sleep(3.0)
        proc.send_signal(sig)
        proc.wait(timeout=timeouts.EXIT)
        deadline = time.monotonic() + timeouts.EXIT
        while time.monotonic() < deadline and any(alive(p) for p in kids):
            time.sleep(0.2)
        assert not [p for p in kids if alive(p)]
        if sig == signal.SIGINT:
            assert proc.returncode == 130
    finally:
        if proc.poll() is None:
            proc.kill()
