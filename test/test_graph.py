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
from antislip_ros.analysis import bag_reader
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate
from antislip_ros.core.tribology import realise
from graph_helpers import (
    BAD_COMMANDS,
    EXAMPLE,
    EXPECTED_REJECTS,
    HELPERS,
    alive,
    descendants,
    held_sources,
    outside_controller,
    short_scenario,
    simulate_without_preview,
    wait_graph_within,
)
from msg_defs import contract, convert

# the plant's wall-time limits where they are not what a test checks
RUN_OPTIONS = ("--discovery-timeout", str(timeouts.MATCH),
               "--command-timeout", str(timeouts.SILENCE))
COMPARED = ("x", "v", "omega", "creepage", "ang_acc", "p_cyl", "locked", "p_cmd", "p_h")


def _plant_params(tmp_path, **values):
    path = tmp_path / "plant_extra.yaml"
    path.write_text(yaml.safe_dump({"/plant": {"ros__parameters": values}}))
    return path


def _run(tmp_path, scenario, log_name="graph.log", **options):
    """One graph run with a trace; (report, trace arrays, log text). The plant's command_timeout
    is generous unless given."""
    trace = tmp_path / f"{log_name}.npz"
    extra = [_plant_params(tmp_path, trace_file=str(trace))]
    work = tmp_path / f"{log_name}.d"
    work.mkdir()
    options.setdefault("command_timeout", timeouts.SILENCE)
    with open(tmp_path / log_name, "w") as log:
        run = graph.start_graph(scenario, work, params_files=extra, output=log,
                                discovery_timeout=timeouts.MATCH, **options)
        report = wait_graph_within(run, timeouts.RUN, tmp_path / log_name)
    text = (tmp_path / log_name).read_text()
    assert report is not None, text[-3000:]
    return report, dict(np.load(trace)), text


def _assert_trace_close(trace, core):
    """Every field of :data:`COMPARED` of the graph's trace equal to the core's to 1e-9."""
    for field in COMPARED:
        np.testing.assert_allclose(trace[field], core.trace[field], rtol=1e-9, atol=1e-12,
                                   err_msg=field)


def _assert_close(a, b, where="kpi"):
    """Equal structure; numbers equal to 1e-9 relative."""
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for k in a:
            _assert_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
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
    done = _cli("run", str(path), "--json", "--no-record", *RUN_OPTIONS, env=ros_env)
    assert done.returncode == 0, done.stderr[-3000:]
    graph_kpi = json.loads(done.stdout.strip().splitlines()[-1])
    core = _cli("simulate", str(path), "--json", env=ros_env)
    core_kpi = json.loads(core.stdout.strip().splitlines()[-1])
    assert graph_kpi["stopping_distance_m"] == pytest.approx(core_kpi["stopping_distance_m"],
                                                             rel=1e-9)
    _assert_close(graph_kpi, core_kpi)
    assert core_kpi["air_consumption_l"] > 0.0  # the device acted on the spot

    scenario = load_scenario(path)
    report, trace, _ = _run(tmp_path, scenario)
    assert report["reason"] == "standstill"
    assert report["kpi"] == graph_kpi  # a second run with the same seed is identical
    assert report["failsafe_events"] == [] and all(not c for c in report["rejected"].values())
    # nobody records or reads them here: the plant does not send them
    sent = report["published"]
    assert sent[contract.SLIP.name] == trace["t"].size
    assert [sent[t.name] for t in (contract.JOINT_STATES, contract.ADHESION_PEAK,
                                   contract.DIAGNOSTICS)] == [0, 0, 0]
    core = simulate(scenario, record=True, clean_rail=False)
    np.testing.assert_allclose(trace["t"], core.t, rtol=1e-12)
    _assert_trace_close(trace, core)


def test_lockstep_adaptive_on_estimated_speeds_equals_the_core(ros_env, tmp_path):
    """Controllers fed /wheelsets/joint_states (own reference speed) and
    /wheelsets/adhesion_peak."""
    scenario = load_scenario(short_scenario(tmp_path)).replace(
        control={"strategy": "adaptive", "q": {}, "measurement": "estimated"})
    report, trace, _ = _run(tmp_path, scenario)
    core = simulate(scenario, record=True)
    _assert_close(report["kpi"], core.kpis[0])
    assert core.kpis[0]["air_consumption_l"] > 0.0
    _assert_trace_close(trace, core)


def test_lockstep_with_solenoid_valves_equals_the_core(ros_env, tmp_path):
    """The plant runs the valve model (cylinder.model: solenoid) as the core does."""
    scenario = load_scenario(short_scenario(tmp_path)).replace(cylinder={"model": "solenoid"})
    report, trace, _ = _run(tmp_path, scenario)
    core = simulate(scenario, record=True)
    _assert_close(report["kpi"], core.kpis[0])
    assert core.kpis[0]["air_consumption_l"] > 0.0
    _assert_trace_close(trace, core)


def test_lockstep_with_the_air_supply_equals_the_core(ros_env, tmp_path):
    """The plant fills the cylinders from a reservoir too small for them (supply.model:
    reservoir) as the core does, and its report says the supply ran short."""
    scenario = load_scenario(short_scenario(tmp_path)).replace(
        supply={"model": "reservoir", "volume": 0.015})
    report, trace, _ = _run(tmp_path, scenario)
    core = simulate(scenario, record=True)
    _assert_close(report["kpi"], core.kpis[0])
    assert report["kpi"]["supply_short"] is True and report["kpi"]["supply_min_bar"] < 3.8
    _assert_trace_close(trace, core)


def test_lockstep_with_the_sliding_floor_and_pads_over_speed_equals_the_core(ros_env, tmp_path):
    """The plant runs the sliding floor (adhesion.sliding_model: floor) and the pads' friction
    over speed (brake.pad_model: speed) as the core does."""
    scenario = load_scenario(short_scenario(tmp_path)).replace(
        adhesion={"sliding_model": "floor"}, brake={"pad_model": "speed"})
    report, trace, _ = _run(tmp_path, scenario)
    core = simulate(scenario, record=True)
    _assert_close(report["kpi"], core.kpis[0])
    assert core.kpis[0]["stopping_distance_m"] != simulate(
        load_scenario(short_scenario(tmp_path))).kpis[0]["stopping_distance_m"]
    _assert_trace_close(trace, core)


def test_lockstep_ideal_equals_the_core(ros_env, tmp_path):
    """The ideal bound: its controllers take /wheelsets/slip (the true creepage, although the
    scenario estimates it) and /wheelsets/adhesion_peak, and the graph's stop is the core's
    without the preview (the graph's controllers do not read the track ahead)."""
    scenario = load_scenario(short_scenario(tmp_path)).replace(
        control={"strategy": "ideal", "q": {}, "measurement": "estimated"})
    report, trace, _ = _run(tmp_path, scenario)
    core = simulate_without_preview(scenario, record=True)
    _assert_close(report["kpi"], core.kpis[0])
    sent = report["published"]
    assert sent[contract.ADHESION_PEAK.name] == sent[contract.SLIP.name] > 0
    assert sent[contract.JOINT_STATES.name] == 0  # nobody estimates the speed
    _assert_trace_close(trace, core)


def test_lockstep_on_random_contamination_equals_the_core_bit_for_bit(ros_env, tmp_path):
    """The random_contamination scenario, shortened to a stop from 6 m/s with a patch rate that
    puts drawn leaf and oil patches under it, adhesion recovery on: /track/patches carries the
    patches the core draws for the seed, and the graph's trajectory is the core's, bit for bit."""
    scenario = load_scenario("random_contamination").replace(
        run={"v0": 6.0, "seed": 5},
        contamination={"rate_per_km": 60.0, "share_wet": 0.0, "share_leaves": 0.5,
                       "share_oil": 0.5})
    record = tmp_path / "rec"
    report, trace, _ = _run(tmp_path, scenario, record_dir=str(record))
    core = simulate(scenario, record=True)
    drawn = realise(scenario.track, scenario.patches, [5], scenario.contamination).run_patches(0)
    (bag,) = [d for d in record.iterdir() if d.is_dir()]
    (wire,) = bag_reader.read(bag, [contract.PATCHES.name]).topic(contract.PATCHES.name)
    assert convert.patches_from_msg(wire) == drawn and len(drawn) > 2
    assert report["reason"] == "standstill" and report["kpi"] == core.kpis[0]
    sent = report["published"]  # the recorder reads every topic of every step
    assert [sent[t.name] for t in (contract.JOINT_STATES, contract.ADHESION_PEAK,
                                   contract.DIAGNOSTICS)] == [sent[contract.SLIP.name]] * 3
    assert core.kpis[0]["stopping_distance_extension_m"] > 0.1  # the patches matter
    np.testing.assert_array_equal(trace["t"], core.t)
    for field in COMPARED:
        np.testing.assert_array_equal(trace[field], core.trace[field], err_msg=field)


def _last_fault_statuses(record):
    """The last /diagnostics statuses ``plant: fault 1`` and ``plant: fault 2`` of the
    recording in ``record``."""
    (bag,) = [d for d in record.iterdir() if d.is_dir()]
    last = {}
    for array in bag_reader.read(bag, [contract.ROS_DIAGNOSTICS.name]).topic(
            contract.ROS_DIAGNOSTICS.name):
        for status in array.status:
            last[status.name] = status
    return last["plant: fault 1"], last["plant: fault 2"]


def _faulty_run_equals_the_core(tmp_path, scenario, record):
    """The lock-step graph's run of ``scenario``, recorded into ``record``, once its KPIs, trace
    and fault report are checked to be the core's bit for bit: the plant's report, the trace
    and the core's result."""
    report, trace, _ = _run(tmp_path, scenario, record_dir=str(record))
    core = simulate(scenario, record=True)
    assert report["kpi"] == core.kpis[0]
    np.testing.assert_array_equal(trace["t"], core.t)
    for field in COMPARED:
        np.testing.assert_array_equal(trace[field], core.trace[field], err_msg=field)
    assert report["faults"] == core.faults[0]
    return report, trace, core


def test_lockstep_with_faults_equals_the_core_and_reports_them(ros_env, tmp_path):
    """A stuck valve (axle 1, from t = 1 s) and a lost speed sensor (axle 4, from x = 3 m, the
    controllers estimating their creepage from /wheelsets/joint_states): the plant injects them
    at the core's steps, the graph's stop is the core's bit for bit, and the plant's report and
    its /diagnostics name each fault with its axle and onset."""
    scenario = load_scenario(short_scenario(tmp_path)).replace(
        control={"measurement": "estimated"},
        faults=[{"kind": "stuck_valve", "axle": 1, "t_s": 1.0},
                {"kind": "speed_sensor_loss", "axle": 4, "x_m": 3.0}])
    record = tmp_path / "rec"
    report, trace, core = _faulty_run_equals_the_core(tmp_path, scenario, record)
    stuck, lost = report["faults"]
    assert stuck["onset_t_s"] == pytest.approx(1.0) and lost["onset_x_m"] >= 3.0
    assert lost["reaction_s"] == 0.0
    summary = graph.graph_summary(report)
    assert "fault stuck_valve on axle1 from t = 1 s: acting since t = 1.000 s (x = " in summary
    assert "fault speed_sensor_loss on axle4 from x = 3 m: acting since t = " in summary
    k = int(np.searchsorted(core.t, lost["onset_t_s"] - 1e-9))
    p_cmd, p_h, p_cyl = trace["p_cmd"][0], trace["p_h"][0], trace["p_cyl"][0]
    assert np.all(p_cmd[k:, 3] == p_h[k:])  # no WSP on axle 4
    assert np.all(p_cyl[100:, 0] == p_cyl[100, 0])  # held from t = 1 s
    first, second = _last_fault_statuses(record)
    assert first.hardware_id == "axle1" and second.hardware_id == "axle4"
    assert first.message == (f"stuck_valve on axle1 since t = 1.000 s "
                             f"(x = {stuck['onset_x_m']:.2f} m)")
    assert second.message.startswith("speed_sensor_loss on axle4 since t = ")


def test_lockstep_with_late_and_dropped_states_equals_the_core(ros_env, tmp_path):
    """Axle 2's state 3 periods late from t = 0.5 s, and every 3rd state of axle 4 dropped from
    x = 3 m for 1 s (the controllers estimating their creepage, so axle 4's unit's estimator
    skips those steps): the plant sends the late entries and withholds the dropped cylinder
    pressures, holds axle 4's previous command without waiting for it, and the graph's stop is
    the core's bit for bit; the report and /diagnostics give both faults."""
    scenario = load_scenario(short_scenario(tmp_path)).replace(
        control={"measurement": "estimated"},
        faults=[{"kind": "state_delay", "axle": 2, "t_s": 0.5, "periods": 3},
                {"kind": "state_drop", "axle": 4, "x_m": 3.0, "every": 3, "duration_s": 1.0}])
    record = tmp_path / "rec"
    report, trace, core = _faulty_run_equals_the_core(tmp_path, scenario, record)
    late, dropped = report["faults"]
    assert late["periods"] == 3 and late["onset_t_s"] == pytest.approx(0.5)
    assert dropped["dropped"] == 33 and not report["failsafe_events"]
    assert ", 33 states dropped" in graph.graph_summary(report)
    cylinder = contract.CYLINDER.for_axle(4)
    assert report["published"][cylinder] == report["published"][contract.SLIP.name] - 33
    first, second = _last_fault_statuses(record)
    assert first.message.startswith("state_delay on axle2 since t = 0.500 s")
    assert second.hardware_id == "axle4" and second.message.startswith("state_drop on axle4")
    assert {v.key: v.value for v in first.values}["late by (periods)"] == "3"


def test_killed_controller_goes_failsafe_and_the_run_completes(ros_env, tmp_path):
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import FluidPressure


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
            extra = _plant_params(tmp_path, trace_file=str(trace_file), settle_time=2.0)
            run = graph.start_graph(scenario, work, output=log, command_timeout=0.3,
                                    discovery_timeout=timeouts.MATCH, params_files=[extra])
            victim = next(c for c in run.children if c.name == "axle_controller_3")
            deadline = time.monotonic() + timeouts.RUN
            while latest[0] < 1.5e9 and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            assert latest[0] >= 1.5e9, (
                latest, node.count_publishers(contract.COMMAND.for_axle(3)),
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
    from sensor_msgs.msg import FluidPressure

    skipped, dt_ns = 30, 10_000_000
    scenario = load_scenario(short_scenario(tmp_path, max_time=1.0))
    saw_skipped = threading.Event()  # the helper holds the state it leaves unanswered
    sent = {}  # step -> the command the helper sent for it

    def answer(state, pub):
        step = convert.stamp_to_ns(state.header.stamp) // dt_ns
        if step == skipped:
            saw_skipped.set()
        elif step not in sent:
            command = FluidPressure(header=state.header, fluid_pressure=0.5 * state.effort[1])
            command.header.frame_id = "axle2"
            pub.publish(command)
            sent[step] = command.fluid_pressure

    with outside_controller("silent_controller", 2, answer) as ended:
        report, trace, log = _run(tmp_path, scenario, external=(2,), command_timeout=1.0)
        assert ended.wait(timeouts.EXIT), "the helper never got /run/end"
    assert saw_skipped.is_set(), "the state of the skipped step never reached the helper"
    assert report["reason"] == "max_time"
    events = report["failsafe_events"]
    assert [(e["axle"], e["event"]) for e in events] == [(2, "failsafe"), (2, "controlled")], \
        events
    assert events[0]["t_s"] == pytest.approx(0.30)
    # a fail-safe axle is not waited for: an answer that comes after the other axles' is stale,
    # brakes its step at p_h and restores the axle for the next step; one in time is applied
    back = round(events[1]["t_s"] / 0.01)  # the first answer that beat the others' (a race)
    assert skipped < back < round(scenario.run["max_time"] / 0.01)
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
    helper = subprocess.Popen([sys.executable, str(HELPERS), "--ros-args", "-p", "axle:=2"],
                              env=ros_env,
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


@pytest.mark.parametrize("mode", ["lockstep",
                                  pytest.param("realtime", marks=pytest.mark.realtime)])
def test_external_example_controller_serves_axle_2(ros_env, tmp_path, mode):
    """Lock-step: the example's commands are the core's. Real time: the run completes, the
    command latency is reported and each step applies a command the example sent for that step
    or an earlier one (zero-order hold); speed figures are bench/bench_graph.py's."""
    realtime = mode == "realtime"
    scenario = load_scenario(short_scenario(tmp_path, max_time=2.5 if realtime else 120.0))
    # in real time, a law whose every command is below p_h and changes with each step tells the
    # example's commands apart from one another and from the plant's own p_h
    law = ["-p", "nu_0:=0.1", "-p", "lambda_nu:=1.0e5"] if realtime else []
    outside = subprocess.Popen([sys.executable, str(EXAMPLE), "--ros-args", "-p", "axle:=2", *law],
                               env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True)
    record = tmp_path / "rec"
    try:
        report, trace, _ = _run(tmp_path, scenario, mode=mode, external=(2,),
                                **({"record_dir": str(record)} if realtime else {}))
        assert outside.wait(timeout=timeouts.EXIT) == 0  # it exits on /run/end
    finally:
        outside.kill()
    assert report["failsafe_events"] == []
    assert all(not c for c in report["rejected"].values())
    p_cmd, p_h = trace["p_cmd"][0, :, 1], trace["p_h"][0]
    if not realtime:
        core = simulate(scenario, record=True, clean_rail=False)
        assert report["reason"] == "standstill"
        np.testing.assert_allclose(p_cmd, core.trace["p_cmd"][0, :p_cmd.size, 1],
                                   rtol=1e-9, atol=1e-6)
        assert report["kpi"]["stopping_distance_m"] == pytest.approx(
            simulate(scenario).kpis[0]["stopping_distance_m"], rel=1e-9)
        return
    timing = report["timing"]
    assert report["reason"] == "max_time" and timing["mode"] == "realtime"
    assert report["steps"] == p_cmd.size == round(2.5 / 0.01) + 1
    latency = timing["latency_ms"]["axle2"]
    assert latency["n"] > 0 and 0.0 < latency["median"] <= latency["p99"]
    (bag,) = [d for d in record.iterdir() if d.is_dir()]
    sent = {}  # step -> the command the example sent for it, as recorded
    for msg in bag_reader.read(bag, [contract.COMMAND.for_axle(2)]).topic(
            contract.COMMAND.for_axle(2)):
        step, rest = divmod(convert.stamp_to_ns(msg.header.stamp), 10_000_000)
        assert rest == 0 and step not in sent and msg.header.frame_id == "axle2"
        sent[step] = msg.fluid_pressure
    # it answers the newest state it holds (depth 1): a loaded machine may make it skip some
    assert sent and max(sent) < p_cmd.size
    assert sum(sent[k] < p_h[k] for k in sent) > len(sent) // 2  # the law reduced
    source = held_sources(p_cmd, p_h, sent)
    assert source[-1] >= 0  # the example's commands were applied


def test_hold_check_accepts_only_commands_sent_for_that_step_or_earlier_in_order():
    p_h = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    sent = {0: 10.0, 1: 11.0, 2: 12.0, 3: 13.0, 4: 14.0, 5: 15.0}
    assert held_sources([0.0, 10.0, 10.0, 12.0, 14.0, 15.0], p_h, sent) == [-1, 0, 0, 2, 4, 5]
    for wrong in ([0.0, 10.0, 11.0, 10.0, 14.0, 15.0],  # an older command after a newer one
                  [0.0, 10.0, 13.0, 13.0, 14.0, 15.0],  # the command of a later step
                  [0.0, 10.0, 2.0, 3.0, 4.0, 5.0],  # p_h once commands are in
                  [10.0, 11.0, 12.0, 13.0, 14.0, 16.0]):  # a value never sent
        with pytest.raises(AssertionError, match="not a command sent"):
            held_sources(wrong, p_h, sent)
    assert held_sources(p_h, p_h, sent) == [-1] * 6  # never a command: the test's last check


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_stopping_antislip_run_leaves_no_process(ros_env, tmp_path, sig):
    path = short_scenario(tmp_path, max_time=60.0)
    proc = subprocess.Popen([sys.executable, "-m", "antislip_ros.cli", "run", str(path),
                             "--mode", "realtime", "--no-record"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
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
