"""Faults the plant injects (core/faults.py): each one's reaction in process, against what it
must be exactly, and the scenario section that gives them."""
from __future__ import annotations

import numpy as np
import pytest

from antislip_ros.core import whole_stop
from antislip_ros.core.params import ParameterError
from antislip_ros.core.scenario import Scenario, load_scenario
from antislip_ros.core.simulate import clean_rail_distance, simulate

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
                         {"kind": "stuck_valve", "axle": 3, "x_m": 12.5})
    assert scenario.faults == ({"kind": "speed_sensor_loss", "axle": 2},
                               {"kind": "stuck_valve", "axle": 3, "x_m": 12.5})
    assert Scenario.from_flat(scenario.flat()) == scenario
    assert Scenario.from_dict(scenario.to_dict()) == scenario
    assert scenario.flat()["faults.1.x_m"] == 12.5
    for bad, words in (
            ([{"kind": "stuck_valve"}], "no axle"),
            ([{"kind": "stuck_valve", "axle": 1, "when": 2}], "unknown key(s) when"),
            ([{"kind": "stuck_valve", "axle": True}], "faults[0].axle"),
            ([{"kind": "stuck_valve", "axle": 1, "x_m": float("nan")}], "not finite"),
            ({"kind": "stuck_valve", "axle": 1}, "expected a list"),
            (["stuck_valve"], "expected {kind")):
        with pytest.raises(ParameterError) as info:
            _scenario().replace(faults=bad)
        assert words in str(info.value) and "\n" not in str(info.value)
