"""Faults the plant injects (core/faults.py): each one's reaction in process, against what it
must be exactly, and the scenario section that gives them."""
from __future__ import annotations

import numpy as np
import pytest

from antislip_ros.core import whole_stop
from antislip_ros.core.params import ParameterError
from antislip_ros.core.scenario import Scenario, load_scenario
from antislip_ros.core.simulate import clean_rail_distance, make_controller, simulate

STOP = {"run": {"v0": 13.89}, "patches": [{"name": "oil spot", "start_m": 30.0,
                                           "length_m": 4.7}]}


def _scenario(*faults, **changes) -> Scenario:
    return load_scenario("oil_spot").replace(**STOP, faults=list(faults), **changes)


def _onset(t, t_s) -> int:
    return int(np.searchsorted(t, t_s - 1e-9))


@pytest.mark.parametrize("model", ["linear", "solenoid"])
def test_a_stuck_valve_holds_exactly_the_pressure_at_its_onset(model):
    scenario = _scenario({"kind": "stuck_valve", "axle": 1, "t_s": 1.5},
                         cylinder={"model": model})
    result = simulate(scenario, record=True, clean_rail=False)
    k = _onset(result.t, 1.5)
    p = result.trace["p_cyl"][0]
    assert result.t[k] == pytest.approx(1.5)
    assert 0.0 < p[k, 0] < p[:, 1].max()  # caught filling
    assert np.all(p[k:, 0] == p[k, 0])
    healthy = simulate(scenario.replace(faults=[]), record=True, clean_rail=False)
    assert np.array_equal(healthy.trace["p_cyl"][0, :k], p[:k])  # the same stop until then
    assert healthy.trace["p_cyl"][0, k + 1, 0] != p[k, 0]


def test_a_stuck_valve_from_a_position_sticks_where_the_body_passes_it():
    scenario = _scenario({"kind": "stuck_valve", "axle": 2, "x_m": 20.0})
    result = simulate(scenario, record=True, clean_rail=False)
    x, p = result.trace["x"][0], result.trace["p_cyl"][0, :, 1]
    k = int(np.argmax(x >= 20.0))
    assert x[k - 1] < 20.0 <= x[k]
    assert np.all(p[k:] == p[k]) and p[k - 1] != p[k]


@pytest.mark.parametrize(("strategy", "measurement"),
                         [("root", "true"), ("root", "estimated"), ("ideal", "true")])
def test_a_lost_speed_sensor_gives_its_axle_no_wsp_command_after_the_onset(strategy,
                                                                           measurement):
    """The unit reads NaN for that axle: it brakes it at p_h from the onset on, and only it (the
    ideal bound's preview of the track ahead too)."""
    scenario = _scenario({"kind": "speed_sensor_loss", "axle": 4, "t_s": 1.0},
                         control={"strategy": strategy, "q": {}, "measurement": measurement})
    if strategy == "ideal":  # it vents only at 80 km/h: the shipped stop
        scenario = scenario.replace(run={"v0": 22.22},
                                    patches=list(load_scenario("oil_spot").patches))
    result = simulate(scenario, record=True, clean_rail=False)
    k = _onset(result.t, 1.0)
    command, p_h = result.trace["p_cmd"][0], result.trace["p_h"][0]
    assert np.all(command[k:, 3] == p_h[k:])
    assert np.any(command[k:, :3] < p_h[k:, None] - 1.0)  # the others keep their WSP
    healthy = simulate(scenario.replace(faults=[]), record=True, clean_rail=False)
    vented = healthy.trace["p_cmd"][0, k:, 3] < healthy.trace["p_h"][0, k:] - 1.0
    assert np.any(vented)  # it would have vented
    # the coach and its trace keep the true readings
    assert np.all(np.isfinite(result.trace["omega"][0]))
    assert np.array_equal(healthy.trace["p_cmd"][0, :k], command[:k])


def _replay(scenario, result, axle, inputs_of):
    """The commands of a fresh unit of ``axle`` (1..4) fed at each step k the recorded state of
    step ``inputs_of(k)`` (None: it gets no state and its previous command holds)."""
    controller = make_controller(scenario, (1,))
    trace, i, out = result.trace, axle - 1, []
    for k in range(result.t.size):
        j = inputs_of(k)
        if j is None:
            out.append(out[-1] if out else trace["p_h"][0, k])
            continue
        out.append(controller.step(trace["creepage"][0, j, i:i + 1],
                                   trace["ang_acc"][0, j, i:i + 1], trace["p_h"][0, j:j + 1],
                                   p_cyl=trace["p_cyl"][0, j, i:i + 1])[0])
    return np.array(out)


def test_a_late_state_gives_the_unit_exactly_the_state_of_step_k_minus_periods():
    d = 5
    scenario = _scenario({"kind": "state_delay", "axle": 4, "t_s": 1.0, "periods": d})
    result = simulate(scenario, record=True, clean_rail=False)
    k0 = _onset(result.t, 1.0)
    command = result.trace["p_cmd"][0]
    late = _replay(scenario, result, 4, lambda k: k if k < k0 else max(k - d, 0))
    assert np.array_equal(late, command[:, 3])
    assert np.any(command[k0:, 3] < result.trace["p_h"][0, k0:] - 1.0)  # it still vents
    # the state of step k instead gives other commands: the test can fail
    assert not np.array_equal(_replay(scenario, result, 4, lambda k: k), command[:, 3])
    for axle in (1, 2, 3):  # the other units read the state of their step
        assert np.array_equal(_replay(scenario, result, axle, lambda k: k), command[:, axle - 1])
    healthy = simulate(scenario.replace(faults=[]), record=True, clean_rail=False)
    assert np.array_equal(healthy.trace["p_cmd"][0, :k0], command[:k0])
    assert result.faults[0][0]["periods"] == d and result.faults[0][0]["active"]


def test_a_dropped_state_is_not_answered_and_the_previous_command_holds():
    """Every 3rd state of axle 2 from t = 1 s, for 1 s: the unit does not step on those, and the
    plant keeps its previous command."""
    scenario = _scenario({"kind": "state_drop", "axle": 2, "t_s": 1.0, "every": 3,
                          "duration_s": 1.0})
    result = simulate(scenario, record=True, clean_rail=False)
    k0, k1 = _onset(result.t, 1.0), _onset(result.t, 2.0)
    dropped = set(range(k0 + 2, k1, 3))
    command = result.trace["p_cmd"][0]
    replay = _replay(scenario, result, 2, lambda k: None if k in dropped else k)
    assert np.array_equal(replay, command[:, 1])
    assert any(command[k, 1] != command[k - 1, 1] for k in range(k0, k1) if k not in dropped)
    assert not np.array_equal(_replay(scenario, result, 2, lambda k: k), command[:, 1])
    assert result.faults[0][0]["dropped"] == len(dropped) == 33


@pytest.mark.parametrize("measurement", ["true", "estimated"])
def test_state_faults_in_a_batch_equal_single_runs(measurement):
    """Onsets by position differ per run; each run's units get what a single run's do (with
    estimated creepage the unit of the dropped axle keeps an estimator of its own)."""
    scenario = _scenario({"kind": "state_delay", "axle": 1, "x_m": 12.0, "periods": 3},
                         {"kind": "state_drop", "axle": 4, "x_m": 8.0, "every": 2},
                         control={"measurement": measurement},
                         contamination={"rate_per_km": 60.0})
    batch = simulate(scenario, seeds=[1, 2], clean_rail=False)
    for i, seed in enumerate((1, 2)):
        one = simulate(scenario, seeds=[seed], clean_rail=False)
        assert batch.kpis[i]["stopping_distance_m"] == one.kpis[0]["stopping_distance_m"]
        assert batch.faults[i] == one.faults[0]
    assert batch.faults[0][0]["onset_t_s"] != batch.faults[1][0]["onset_t_s"] or \
        batch.kpis[0]["stopping_distance_m"] != batch.kpis[1]["stopping_distance_m"]


def test_the_report_gives_each_fault_its_onset_and_a_lost_sensor_its_reaction():
    from antislip_ros.core.lockstep import run_lockstep
    from antislip_ros.core.simulate import InProcess, kpi_accumulator
    from antislip_ros.core.tribology import realise
    from antislip_ros.core.vehicle import Coach

    scenario = _scenario({"kind": "speed_sensor_loss", "axle": 4, "t_s": 0.5},
                         {"kind": "stuck_valve", "axle": 1, "x_m": 15.0},
                         {"kind": "stuck_valve", "axle": 2, "t_s": 100.0})
    seeds = [1]
    coach = Coach(scenario, realise(scenario.track, scenario.patches, seeds,
                                    scenario.contamination), seeds)
    run_lockstep(coach, InProcess(scenario, seeds, False), scenario.run,
                 kpi_accumulator(scenario, 1))
    lost, stuck, late = coach.faults.report()
    assert lost == {"kind": "speed_sensor_loss", "axle": 4, "from": "t = 0.5 s", "active": True,
                    "onset_t_s": pytest.approx(0.5), "onset_x_m": pytest.approx(6.9, abs=0.1),
                    "reaction_s": 0.0}
    assert stuck["active"] and stuck["onset_x_m"] >= 15.0 and stuck["from"] == "x = 15 m"
    assert late == {"kind": "stuck_valve", "axle": 2, "from": "t = 100 s", "active": False,
                    "onset_t_s": None, "onset_x_m": None}


def test_a_fault_without_an_onset_acts_from_the_start():
    scenario = _scenario({"kind": "stuck_valve", "axle": 2})
    result = simulate(scenario, record=True, clean_rail=False)
    assert np.all(result.trace["p_cyl"][0, :, 1] == 0.0)  # never filled
    assert result.faults[0][0]["onset_t_s"] == 0.0 and result.faults[0][0]["from"] == "t = 0 s"


def test_faults_run_the_python_loop_and_batches_equal_single_runs():
    scenario = _scenario({"kind": "stuck_valve", "axle": 3, "t_s": 2.0})
    assert not whole_stop.covered(scenario, False)
    assert whole_stop.covered(scenario.replace(faults=[]), False) == whole_stop.COMPILED
    batch = simulate(scenario, seeds=[1, 2], clean_rail=False).kpis
    one = simulate(scenario, seeds=[2], clean_rail=False).kpis
    recorded = simulate(scenario, seeds=[2], record=True, clean_rail=False).kpis
    assert batch[1]["stopping_distance_m"] == one[0]["stopping_distance_m"] \
        == recorded[0]["stopping_distance_m"]


def test_the_clean_rail_reference_is_the_healthy_coach():
    scenario = _scenario({"kind": "stuck_valve", "axle": 1, "t_s": 0.0})
    row = simulate(scenario).kpis[0]
    healthy = clean_rail_distance(scenario.replace(faults=[]), [1])[0]
    assert clean_rail_distance(scenario, [1])[0] == healthy
    assert row["stopping_distance_extension_m"] == pytest.approx(
        row["stopping_distance_m"] - healthy)
    assert row["stopping_distance_extension_pct"] > 20  # one axle unbraked: about a third more


def test_the_section_round_trips_and_refuses_bad_faults():
    scenario = _scenario({"kind": "speed_sensor_loss", "axle": 2},
                         {"kind": "stuck_valve", "axle": 3, "x_m": 12.5},
                         {"kind": "state_delay", "axle": 1},
                         {"kind": "state_drop", "axle": 4, "t_s": 2, "every": 4})
    assert scenario.faults == ({"kind": "speed_sensor_loss", "axle": 2},
                               {"kind": "stuck_valve", "axle": 3, "x_m": 12.5},
                               {"kind": "state_delay", "axle": 1, "periods": 1},
                               {"kind": "state_drop", "axle": 4, "t_s": 2.0, "every": 4,
                                "duration_s": 1200.0})
    assert Scenario.from_flat(scenario.flat()) == scenario
    assert Scenario.from_dict(scenario.to_dict()) == scenario
    assert scenario.flat()["faults.1.x_m"] == 12.5
    for bad, words in (
            ([{"kind": "stuck_valve"}], "no axle"),
            ([{"kind": "stuck_valve", "axle": 1, "when": 2}], "unknown key(s) when"),
            ([{"kind": "stuck_valve", "axle": True}], "faults[0].axle"),
            ([{"kind": "stuck_valve", "axle": 1, "x_m": float("nan")}], "not finite"),
            ({"kind": "stuck_valve", "axle": 1}, "expected a list"),
            (["stuck_valve"], "expected {kind"),
            ([{"kind": "stuck_valve", "axle": 1, "periods": 2}],
             "unknown key(s) periods for stuck_valve"),
            ([{"kind": "state_delay", "axle": 1, "periods": 0}],
             "faults[0].periods: 0 is outside the allowed range [1, 100]"),
            ([{"kind": "state_delay", "axle": 1, "periods": 1.5}], "expected an integer"),
            ([{"kind": "state_drop", "axle": 1, "every": 2, "duration_s": 0}],
             "faults[0].duration_s: 0 is outside"),
            ([{"kind": "state_drop", "axle": 3}, {"kind": "state_delay", "axle": 3}],
             "faults[1]: axle 3 has a state fault already (faults[0])")):
        with pytest.raises(ParameterError) as info:
            _scenario().replace(faults=bad)
        assert words in str(info.value) and "\n" not in str(info.value)
