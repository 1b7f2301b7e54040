"""The whole-stop kernel gives the Python loop's figures bit for bit, for every shipped scenario,
every strategy it covers and both measurements; what it does not cover runs the loop."""
from __future__ import annotations

import numpy as np
import pytest

from antislip_ros.core import simulate as sim
from antislip_ros.core import whole_stop
from antislip_ros.core.scenario import SCENARIO_DIR, load_scenario
from antislip_ros.core.strategies import STRATEGIES

SCENARIOS = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
COVERED = [s for s in STRATEGIES if s in whole_stop.LAW_CODES]
SEEDS = [1, 2]


def _flat(rows):
    """Every number of the KPI rows, per-axle figures included, in one list."""
    out = []
    for row in rows:
        for key, value in row.items():
            if key == "axles":
                out += [v for axle in value for v in axle.values()]
            elif not isinstance(value, str):
                out.append(value)
    return np.array([np.nan if v is None else float(v) for v in out])


def _same(scenario, seeds=SEEDS):
    """The batch in the kernel and in the Python loop: the same KPIs, energies and progress
    calls, exactly; returns the kernel's accumulator and its progress calls."""
    assert whole_stop.covered(scenario, False)
    calls = {True: [], False: []}
    runs = {compiled: sim._run(scenario, seeds, False,
                               lambda k, steps, c=compiled: calls[c].append((k, steps)),
                               compiled=compiled) for compiled in (False, True)}
    (ref, ref_acc), (new, new_acc) = runs[False], runs[True]
    np.testing.assert_array_equal(_flat(new_acc.result()), _flat(ref_acc.result()))
    for key, value in ref.energy.items():
        np.testing.assert_array_equal(new.energy[key], value, err_msg=key)
    assert calls[True] == calls[False]
    return new_acc, calls[True]


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_covered_strategy_and_measurement(name):
    base = load_scenario(name).replace(run={"max_time": 4.0})
    for strategy in COVERED:
        for measurement in ("true", "estimated"):
            _same(base.with_strategy(strategy).replace(control={"measurement": measurement}))


@pytest.mark.parametrize("model", ["linear", "solenoid"])
def test_whole_stops_to_standstill(model):
    scenario = load_scenario("random_contamination").replace(
        cylinder={"model": model}, control={"measurement": "estimated"})
    acc, calls = _same(scenario, seeds=[1, 2, 3])
    assert np.isfinite(acc.stop_time).all()  # every run came to rest before max_time
    assert len(calls) > 2


def test_sensor_noise_gives_the_loops_figures_and_is_fixed_by_the_seed():
    """The estimator's read noise (``control.estimator.speed_noise``) is the same in the kernel
    and the loop; it moves the stop, the same seed gives the same stop again, batched or alone."""
    def stops(scenario, seeds):
        return [k["stopping_distance_m"] for k in sim.simulate(scenario, seeds,
                                                               clean_rail=False).kpis]

    base = load_scenario("random_contamination").replace(control={"measurement": "estimated"})
    noisy = base.replace(control={"estimator": {"speed_noise": 0.02}})
    _same(noisy)
    with_noise = stops(noisy, SEEDS)
    assert with_noise == stops(noisy, SEEDS[::-1])[::-1]
    assert with_noise[1] == stops(noisy, SEEDS[1:])[0]
    assert all(a != b for a, b in zip(with_noise, stops(base, SEEDS), strict=True))


def test_a_supply_that_runs_short_gives_the_loops_figures():
    """A small reservoir (supply.model: reservoir) that runs short on uniform oil: the kernel's
    KPIs, the supply's among them, equal the loop's."""
    scenario = load_scenario("uniform_oil").replace(
        supply={"model": "reservoir", "volume": 0.015}, run={"max_time": 6.0})
    acc, _ = _same(scenario)
    assert acc.supply["supply_short"].all()
    assert np.isfinite(acc.supply["supply_min_bar"]).all()


def test_what_the_kernel_does_not_cover_runs_the_loop():
    scenario = load_scenario(None)
    assert whole_stop.covered(scenario, False)
    assert not whole_stop.covered(scenario, True)  # a trace
    assert not whole_stop.covered(scenario.with_strategy("ideal"), False)  # its preview
    coupled = scenario.replace(coupler={"time_s": [0.0, 1.0], "force_N": [0.0, 1e4]})
    assert not whole_stop.covered(coupled, False)
    assert not whole_stop.covered(scenario, False, shadows=[object()])
