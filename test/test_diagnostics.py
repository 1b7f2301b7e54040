"""/diagnostics: the statuses every node reports (diagnostic_updater's conventions), their
levels, and what a recorded graph run holds of them, read back with the rosbags library."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import timeouts
from antislip_ros import graph
from antislip_ros.analysis import bag_reader
from antislip_ros.core.scenario import load_scenario
from graph_helpers import outside_controller, short_scenario, wait_graph_within
from msg_defs import contract, convert

TOPIC = contract.ROS_DIAGNOSTICS.name
AXLE_TASKS = tuple(f"plant: {a} control" for a in contract.AXLE_NAMES)
CONTROLLER_TASKS = tuple(f"{contract.CONTROLLER.format(axle=a)}: control" for a in contract.AXLES)
OTHER_TASKS = ("plant: run", f"{contract.DISTRIBUTOR}: valve",
               f"{contract.TRACK}: tribology field", f"{contract.RECORDER}: recording")


class _Node:
    def get_name(self):
        return "plant"

    def get_fully_qualified_name(self):
        return "/plant"


class _Log:
    def warning(self, *args, **kwargs):
        pass

    info = warning


def _reporter():
    """A :class:`Diagnostics` without a ROS node, for the status builders."""
    from antislip_ros.nodes.diagnostics import Diagnostics
    diag = Diagnostics.__new__(Diagnostics)
    diag.node, diag.hardware_id, diag._seen = _Node(), "plant", {}
    return diag


def _values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _level(status) -> int:
    """The level as a number: rclpy gives bytes, rosbags an integer."""
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


# --- the status builders, without DDS ---------------------------------------------------------
def test_axle_statuses_tell_controlled_failsafe_and_rejects_by_level():
    from antislip_ros.nodes import diagnostics as d
    from antislip_ros.nodes.plant.command_gate import CommandGate

    gate = CommandGate(np.array([True, True, True, False]), hold=False, dt_ns=10_000_000,
                       steps=10, p_max=4.0e5, command_timeout=1.0, log=_Log())
    diag = _reporter()
    before = d.axle_statuses(diag, gate, started=False)
    assert [s.message for s in before[:3]] == ["waiting for step 0"] * 3
    gate.open(0)
    gate.state_sent(0, 10.0)
    gate.receive(1, (0, "axle1", 1.0e5), 10.004)
    gate.receive(3, (0, "axle3", 2.0e5), 10.002)
    gate.receive(3, (0, "axle3", -5.0), 10.003)  # rejected: negative
    gate.resolve(3.0e5, 11.0)  # axle 2 never answered: fail-safe
    statuses = d.axle_statuses(diag, gate, started=True)
    assert [s.name for s in statuses] == list(AXLE_TASKS)
    assert [s.hardware_id for s in statuses] == list(contract.AXLE_NAMES)
    assert [s.level for s in statuses] == [d.OK, d.ERROR, d.WARN, d.WARN]
    one, two, three, four = (_values(s) for s in statuses)
    assert one["state"] == "controlled" and one["rejected"] == "0"
    assert float(one["latency last (ms)"]) == pytest.approx(4.0)
    assert float(one["latency median (ms)"]) == pytest.approx(4.0)
    assert two["state"] == "fail-safe" and two["fail-safe events"] == "1"
    assert "no valid command" in statuses[1].message
    assert three["rejected"] == "1" and three["rejected negative"] == "1"
    assert "1 commands rejected" in statuses[2].message
    assert four["controller expected"] == "false" and four["state"] == "fail-safe"
    assert set(contract.REJECT_REASONS) <= {k.removeprefix("rejected ") for k in three}
    # the level covers the window since the previous report; the counts stay
    again = d.axle_statuses(diag, gate, started=True)
    assert again[2].level == d.OK and _values(again[2])["rejected"] == "1"
    assert _values(again[0])["latency median (ms)"] == ""  # no new command timed
    assert again[1].level == d.ERROR


def test_plant_status_and_value_texts():
    from antislip_ros.nodes import diagnostics as d

    status = d.plant_status(_reporter(), phase="running", step=200, dt=0.01, mode="lockstep",
                            executor="events", wall_s=0.5, figures={"speed (m/s)": 5.25})
    assert status.name == "plant: run" and status.hardware_id == "plant"
    assert status.level == d.OK and status.message == "running"
    values = _values(status)
    assert values["real-time factor"] == "4" and values["ms per step"] == "2.5"
    assert values["speed (m/s)"] == "5.25" and values["timing mode"] == "lockstep"
    assert d.plant_status(_reporter(), phase="aborted", step=-1, dt=0.01, mode="lockstep",
                          executor="events", wall_s=0.0, figures={}).level == d.ERROR
    assert [d.text(v) for v in (True, np.float64(1 / 3), 7, None, float("nan"))] == [
        "true", "0.333333", "7", "", "nan"]
    assert (d.OK, d.WARN, d.ERROR, d.STALE) == (b"\x00", b"\x01", b"\x02", b"\x03")
    assert len(contract.DIAGNOSTIC_LEVELS) == 4


def test_fault_statuses_give_each_fault_its_axle_and_onset():
    from antislip_ros.nodes import diagnostics as d

    waiting, acting = d.fault_statuses(_reporter(), [
        {"kind": "stuck_valve", "axle": 2, "from": "x = 40 m", "active": False,
         "onset_t_s": None, "onset_x_m": None},
        {"kind": "speed_sensor_loss", "axle": 4, "from": "t = 1 s", "active": True,
         "onset_t_s": 1.0, "onset_x_m": 12.5, "reaction_s": 0.0}])
    assert (waiting.name, waiting.level, waiting.hardware_id) == ("plant: fault 1", d.OK, "axle2")
    assert waiting.message == "stuck_valve on axle2 from x = 40 m, not yet"
    assert acting.level == d.WARN and acting.hardware_id == "axle4"
    assert acting.message == "speed_sensor_loss on axle4 since t = 1.000 s (x = 12.50 m)"
    assert _values(acting) == {"kind": "speed_sensor_loss", "axle": "4", "from": "t = 1 s",
                               "active": "true", "onset (s)": "1", "onset position (m)": "12.5",
                               "reaction (s)": "0"}
    (dropped,) = d.fault_statuses(_reporter(), [
        {"kind": "state_drop", "axle": 3, "from": "t = 2 s", "active": True, "onset_t_s": 2.0,
         "onset_x_m": 20.0, "every": 2, "duration_s": 0.5, "dropped": 25}])
    assert dropped.message == "state_drop on axle3 since t = 2.000 s (x = 20.00 m)"
    assert {k: _values(dropped)[k] for k in ("dropped: every", "drop lasts (s)",
                                              "states dropped")} == {
        "dropped: every": "2", "drop lasts (s)": "0.5", "states dropped": "25"}


# --- graph runs, recorded --------------------------------------------------------------------
def _recorded_run(tmp_path, scenario, **options):
    """A recorded graph run: (the plant's report, the /diagnostics arrays of the bag)."""
    record, work = tmp_path / "rec", tmp_path / "work"
    work.mkdir()
    log = tmp_path / "graph.log"
    options.setdefault("command_timeout", timeouts.SILENCE)
    with open(log, "w") as out:
        run = graph.start_graph(scenario, work, record_dir=str(record), output=out,
                                discovery_timeout=timeouts.MATCH, **options)
        report = wait_graph_within(run, timeouts.RUN, log)
    assert report is not None, log.read_text()[-3000:]
    (bag,) = [p for p in record.iterdir() if p.is_dir()]
    rec = bag_reader.read(bag, [TOPIC])
    assert rec.types[TOPIC] == contract.ROS_DIAGNOSTICS.type
    return report, rec.topic(TOPIC)


def _by_name(arrays) -> dict[str, list]:
    """Every status of every array, per name, in order, with the stamp of its array [ns]."""
    out: dict[str, list] = {}
    for array in arrays:
        for status in array.status:
            out.setdefault(status.name, []).append((convert.stamp_to_ns(array.header.stamp),
                                                    status))
    return out


def test_a_recorded_run_holds_every_nodes_diagnostics(ros_env, tmp_path):
    scenario = load_scenario(short_scenario(tmp_path))
    report, arrays = _recorded_run(tmp_path, scenario)
    assert report["reason"] == "standstill"
    steps, dt = report["steps"], scenario.run["dt"]
    statuses = _by_name(arrays)
    assert set(AXLE_TASKS + CONTROLLER_TASKS + OTHER_TASKS) <= set(statuses), sorted(statuses)
    last = {name: entries[-1][1] for name, entries in statuses.items()}
    for name, status in last.items():
        assert _level(status) == 0, (name, status.message, _values(status))
        assert status.hardware_id, name

    for axle, name in zip(contract.AXLE_NAMES, AXLE_TASKS, strict=True):
        values = _values(last[name])
        assert last[name].hardware_id == axle
        assert values["state"] == "controlled" and values["rejected"] == "0"
        assert values["fail-safe events"] == "0" and values["missed deadlines"] == "0"
        assert int(values["commands timed"]) == steps
        assert float(values["latency last (ms)"]) > 0.0
    run = _values(last["plant: run"])
    assert run["phase"] == "ended: standstill" and run["timing mode"] == "lockstep"
    assert int(run["step"]) == steps - 1 and float(run["real-time factor"]) > 0.0
    assert abs(float(run["speed (m/s)"])) < 0.1 and run["fail-safe axles"] == "0"
    # the plant runs on system time: its reports come once per second of wall time until the run
    # ends (then it waits, without reporting, until the recorder has every message). The timer
    # keeps its grid: a report served late is followed by one on time, so two may be closer
    # than a second, but over the span there is at most one per second and one more.
    periodic = [t for t, status in statuses["plant: run"]
                if not _values(status)["phase"].startswith("ended")]
    if len(periodic) >= 2:
        assert len(periodic) - 1 <= (periodic[-1] - periodic[0]) / 1e9 + 1, np.diff(periodic)

    for axle, name in zip(contract.AXLES, CONTROLLER_TASKS, strict=True):
        values = _values(last[name])
        assert last[name].hardware_id == f"axle{axle}" and values["strategy"] == "root"
        assert int(values["last step answered"]) == steps - 1
        assert int(values["states answered"]) == steps
        assert values["invalid inputs"] == "0" and values["measurement"] == "true"
        # on simulated time: stamped with the node's clock, never past the run's end
        assert statuses[name][-1][0] <= steps * dt * 1e9
    valve = _values(last[f"{contract.DISTRIBUTOR}: valve"])
    assert int(valve["last step published"]) == steps and valve["rejected demands"] == "0"
    assert int(valve["published"]) == steps + 1
    field = _values(last[f"{contract.TRACK}: tribology field"])
    assert field["seed"] == str(scenario.run["seed"]) and field["patches"] == "1"
    recorder = statuses[f"{contract.RECORDER}: recording"]
    assert len(recorder) >= 2  # reports while it records, and a last one written at its end
    values = _values(recorder[-1][1])
    assert values["ready"] == "true" and values["end of run received"] == "true"
    assert int(values["messages written"]) > 10 * steps and int(values["bytes written"]) > 0
    assert values["write errors"] == "0" and values["topics incomplete"] == "0"
    assert 0.0 <= float(values["lag (s)"]) < 10.0


@pytest.mark.realtime
def test_an_axle_gone_failsafe_reports_an_error(ros_env, tmp_path):
    """Real time, axle 2 served from here: it answers the first 50 states, then falls silent; the
    plant's reports carry that axle at ERROR once its command timeout (1 s) has passed."""
    from sensor_msgs.msg import FluidPressure

    answered_steps, dt_ns = 50, 10_000_000
    scenario = load_scenario(short_scenario(tmp_path, max_time=3.0))

    def answer(state, pub):
        # only once the plant's and the recorder's subscriptions have matched this publisher:
        # a command sent before would reach the plant but not the recording, which fails the run
        if pub.get_subscription_count() < 2:
            return
        if convert.stamp_to_ns(state.header.stamp) // dt_ns < answered_steps:
            command = FluidPressure(header=state.header, fluid_pressure=0.5 * state.effort[1])
            command.header.frame_id = "axle2"
            pub.publish(command)

    with outside_controller("falls_silent", 2, answer):
        report, arrays = _recorded_run(tmp_path, scenario, mode="realtime", external=(2,),
                                       command_timeout=1.0)
    assert report["reason"] == "max_time"
    assert [e["event"] for e in report["failsafe_events"] if e["axle"] == 2][-1] == "failsafe"
    statuses = _by_name(arrays)
    axle2 = statuses["plant: axle2 control"][-1][1]
    values = _values(axle2)
    assert _level(axle2) == 2 and axle2.hardware_id == "axle2", axle2.message
    assert values["state"] == "fail-safe" and int(values["fail-safe events"]) >= 1
    assert "fail-safe" in axle2.message
    assert int(values["missed deadlines"]) >= 100  # every step after it fell silent
    assert int(values["commands timed"]) <= answered_steps
    run = _values(statuses["plant: run"][-1][1])
    assert run["timing mode"] == "realtime" and run["phase"] == "ended: max_time"
    assert 0.0 < float(run["real-time factor"]) <= 1.05
    assert int(run["fail-safe axles"]) >= 1
    axle1 = _values(statuses["plant: axle1 control"][-1][1])
    assert float(axle1["latency last (ms)"]) > 0.0


def test_diagnostics_are_outside_the_recorders_completeness_check():
    from antislip_ros.nodes.mcap_recorder import contract_topics

    assert contract.ROS_DIAGNOSTICS in contract.SHARED_TOPICS
    assert TOPIC in {t.name for t in contract_topics()}  # recorded as every contract topic
    assert contract.ROS_DIAGNOSTICS.qos.as_dict() == {
        "reliability": "reliable", "durability": "volatile", "history": "keep_last",
        "depth": 10}
    assert Path(TOPIC).is_absolute()
