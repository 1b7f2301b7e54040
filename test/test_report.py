"""``antislip report`` computes a recorded run's KPIs from the recording alone, equal to the
in-process run's, and writes JSON and plots; several bags side by side."""
from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
import yaml
from rosbags.typesys import Stores, get_typestore

from antislip_ros.analysis import report
from antislip_ros.analysis.bag_reader import BagError
from antislip_ros.analysis.bag_trace import TraceError
from antislip_ros.core import lockstep
from antislip_ros.core import simulate as simulate_module
from antislip_ros.core.scenario import load_scenario
from antislip_ros.recording import BagWriter, run_info
from msg_defs import contract, convert

STORE = get_typestore(Stores.ROS2_KILTED)
T = STORE.types
QOS = contract.STEP_QOS.as_dict()


def _stamp(t_ns):
    sec, nsec = divmod(t_ns, convert.NS_PER_S)
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def _vector(t_ns, names, position=(), velocity=()):
    return T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=_stamp(t_ns), frame_id=""), name=list(names),
        position=np.asarray(position, float), velocity=np.asarray(velocity, float),
        effort=np.zeros(0))


def _pressure(t_ns, value, frame=""):
    return T["sensor_msgs/msg/FluidPressure"](
        header=T["std_msgs/msg/Header"](stamp=_stamp(t_ns), frame_id=frame),
        fluid_pressure=float(value), variance=0.0)


def _string(text):
    return T["std_msgs/msg/String"](data=text)


def record_in_process_run(bag, scenario, monkeypatch, *, with_run_info=True, drop=None,
                          namespace=contract.ROOT_NAMESPACE):
    """Simulate ``scenario`` in process and write what the graph's plant would publish, as the
    contract encodes it (``drop``: a (topic, step) left out), under the full names of a graph in
    ``namespace``; returns the in-process KPIs."""
    fields = lockstep.TRACE_FIELDS + ("wheel_load", "stopped", "stop_time", "stop_x")
    monkeypatch.setattr(lockstep, "TRACE_FIELDS", fields)
    result = simulate_module.simulate(scenario, record=True)
    tr = {k: v[0] for k, v in result.trace.items()}
    dt_ns = convert.dt_to_ns(scenario.run["dt"])
    info = run_info(scenario.flat(), strategy=scenario.strategy, seed=scenario.run["seed"],
                    mode="lockstep") if with_run_info else None
    with BagWriter(bag, run_info=info) as w:
        ch = {name: w.add_topic(contract.resolve(name, namespace), t.type, [t.qos.as_dict()])
              for t in contract.TOPICS for name in t.names()}

        def put(topic, k, msg):
            if (topic, k) == drop:
                return
            w.write(ch[topic], 1_000_000 * k + 17,
                    bytes(STORE.serialize_cdr(msg, msg.__msgtype__)))

        put(contract.SCENARIO.name, 0, _string(yaml.safe_dump(scenario.to_dict())))
        for k in range(len(result.t)):
            t_ns = k * dt_ns
            axles = contract.AXLE_NAMES
            put(contract.SLIP.name, k, _vector(t_ns, axles, tr["creepage"][k], tr["ang_acc"][k]))
            put(contract.JOINT_STATES.name, k, _vector(t_ns, axles, (), tr["omega"][k]))
            put(contract.ADHESION_PEAK.name, k,
                _vector(t_ns, axles, tr["nu_peak"][k], tr["mu_peak"][k]))
            for i, axle in enumerate(contract.AXLES):
                put(contract.CYLINDER.for_axle(axle), k,
                    _pressure(t_ns, tr["p_cyl"][k][i], axles[i]))
            values = convert.diagnostics_values(
                {"x": tr["x"][k], "v": tr["v"][k], "p_h": tr["p_h"][k],
                 "stopped": float(tr["stopped"][k]), "stop_time": tr["stop_time"][k],
                 "stop_x": tr["stop_x"][k]},
                {"axle_x": tr["axle_x"][k], "mu_used": tr["mu_used"][k],
                 "wheel_load": tr["wheel_load"][k], "locked": tr["locked"][k].astype(float),
                 "p_cmd": tr["p_cmd"][k], "failsafe": np.zeros(4)})
            put(contract.DIAGNOSTICS.name, k,
                _vector(t_ns, contract.diagnostic_channels(), values))
        put(contract.END_OF_RUN.name, len(result.t),
            _string(json.dumps({"reason": "standstill", "kpi": result.kpis[0]})))
    return result.kpis[0]


def _args(*argv):
    parser = argparse.ArgumentParser()
    report.add_report_arguments(parser)
    return parser.parse_args([str(a) for a in argv])


def _assert_same_kpis(mine: dict, theirs: dict):
    for key, value in theirs.items():
        if key == "axles":
            for a, b in zip(mine["axles"], value, strict=True):
                assert a == pytest.approx(b, rel=1e-12, abs=1e-12)
        elif isinstance(value, float):
            assert mine[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
        else:
            assert mine[key] == value, key


@pytest.fixture(scope="module")
def two_bags(tmp_path_factory):
    monkeypatch = pytest.MonkeyPatch()
    base = tmp_path_factory.mktemp("report")
    scenario = load_scenario(None)
    bags, kpis = [], []
    for strategy in ("root", "none"):
        s = scenario.replace(control={"strategy": strategy, "q": {}})
        bags.append(base / strategy)
        kpis.append(record_in_process_run(bags[-1], s, monkeypatch))
    monkeypatch.undo()
    return bags, kpis


def test_report_kpis_equal_the_in_process_run(two_bags):
    bags, kpis = two_bags
    for bag, expected in zip(bags, kpis, strict=True):
        run = report.load_run(bag)
        _assert_same_kpis(run.kpis, expected)
        assert run.kpis["bag"] == str(bag) and run.kpis["mode"] == "lockstep"


def test_report_of_several_bags_writes_json_table_and_plots(two_bags, tmp_path, capsys):
    bags, kpis = two_bags
    out = tmp_path / "cmp"
    assert report.run_report(_args(*bags, "--output", out)) == 0
    table = capsys.readouterr().out
    head = table.splitlines()[0].split()
    assert head == ["root", "none"]
    distance = next(line for line in table.splitlines() if line.startswith("stopping distance"))
    assert distance.split()[-2:] == [f"{k['stopping_distance_m']:.3f}" for k in kpis]
    assert any(line.startswith("axle 4 locked [s]") for line in table.splitlines())
    written = json.loads((out / "report.json").read_text())
    assert [w["strategy"] for w in written] == ["root", "none"]
    assert written[1]["stopping_distance_extension_m"] == pytest.approx(
        kpis[1]["stopping_distance_extension_m"], rel=1e-12)
    for name in ("speed_distance", "creepage", "pressures", "adhesion"):
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_report_json_to_stdout_and_default_output_beside_the_bag(two_bags, capsys):
    bags, kpis = two_bags
    assert report.run_report(_args(bags[0], "--json", "--no-plots")) == 0
    printed = json.loads(capsys.readouterr().out)
    _assert_same_kpis(printed[0], kpis[0])
    assert (bags[0] / "report.json").is_file()


def test_scenario_from_the_recorded_topic_when_no_run_description(tmp_path, monkeypatch):
    scenario = load_scenario(None).replace(run={"seed": 5, "max_time": 3.0})
    expected = record_in_process_run(tmp_path / "bare", scenario, monkeypatch,
                                     with_run_info=False)
    run = report.load_run(tmp_path / "bare")
    assert run.scenario == scenario
    _assert_same_kpis(run.kpis, expected)


def test_a_missing_message_is_a_clear_error(tmp_path, monkeypatch, capsys):
    scenario = load_scenario(None).replace(run={"max_time": 1.0})
    bag = tmp_path / "gap"
    record_in_process_run(bag, scenario, monkeypatch, drop=(contract.SLIP.name, 40))
    with pytest.raises(TraceError, match=r"t = 0.400000 s has no /wheelsets/slip"):
        report.load_run(bag)
    assert report.run_report(_args(bag)) == 1
    assert "incomplete" in capsys.readouterr().err
    assert report.run_report(_args(tmp_path / "nothing_here")) == 1
    assert "no such recording" in capsys.readouterr().err


def test_a_recording_without_the_plant_is_refused(tmp_path):
    with BagWriter(tmp_path / "empty") as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock", [QOS])
    with pytest.raises((TraceError, BagError), match="run description|diagnostics"):
        report.load_run(tmp_path / "empty")


def test_a_kpi_the_recording_cannot_give_is_null_in_strict_json(tmp_path):
    """A lost speed sensor's axle has no recorded creepage after its onset: its slide KPIs are
    NaN, which report.json writes as null (JSON has no NaN)."""
    run = argparse.Namespace(kpis={"stopping_distance_m": 90.4, "tread_energy_kj": np.nan,
                                   "locks": np.int64(0)})
    report.write_report([run], tmp_path, plot=False)

    def refuse(constant):
        raise ValueError(f"not strict JSON: {constant}")

    written = json.loads((tmp_path / "report.json").read_text(), parse_constant=refuse)
    assert written == [{"stopping_distance_m": 90.4, "tread_energy_kj": None, "locks": 0}]
