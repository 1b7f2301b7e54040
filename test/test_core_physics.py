"""Physics of the core: analytic stop, energy balance, locked wheels, reproducibility, batches."""
import math

import numpy as np
import pytest

from antislip_ros.core.params import BAR, G
from antislip_ros.core.scenario import DEFAULT_SCENARIO, load_scenario
from antislip_ros.core.simulate import simulate
from antislip_ros.core.tribology import realise
from antislip_ros.core.vehicle import Coach
from physics_helpers import full_pressure_stop

DETERMINISTIC_TRACK = {f"sigma_{k}": 0.0 for k in ("mu_0", "k_A", "k_S", "A", "B")}


def clean_scenario(**run):
    """Dry rail without randomness, resistance or wheel-load fluctuation: the analytic case."""
    return load_scenario().replace(
        patches=[], track=DETERMINISTIC_TRACK, run={"v0": 15.0, **run},
        vehicle={"resistance_c0": 0.0, "resistance_c2": 0.0, "load_sigma": 0.0},
        cylinder={"time_constant": 1e-3}, control={"strategy": "none", "q": {}})


def analytic_stop(s):
    """Stopping distance and time with the distributor's ramp and a constant full deceleration."""
    v, b, run = s.vehicle, s.brake, s.run
    mass = (v["m_body"] + 2 * v["m_bogie"] + 4 * v["m_wheelset"]
            + 4 * v["J_wheelset"] / v["wheel_radius"] ** 2)
    p_max = s.distributor["p_max"]
    moment = 2 * b["discs_per_axle"] * b["pad_friction"] * b["friction_radius"] * b["clamp_gain"]
    a_max = 4 * moment * (p_max - b["return_pressure"]) / v["wheel_radius"] / mass
    rate = 0.95 * p_max / s.distributor["filling_time"]
    # p_h is held over each control period at its value at the period's start (half a period late
    # on average), and the cylinder lags it by its time constant
    delay = 0.5 * run["dt"] + s.cylinder["time_constant"]
    t0 = delay + b["return_pressure"] / rate
    t1 = (p_max - b["return_pressure"]) / rate
    v0 = run["v0"]
    v1 = v0 - 0.5 * a_max * t1
    assert v1 > 0
    distance = v0 * (t0 + t1) - a_max * t1 ** 2 / 6 + v1 ** 2 / (2 * a_max)
    return distance, t0 + t1 + v1 / a_max, a_max


def test_clean_rail_stop_matches_the_analytic_stop():
    s = clean_scenario()
    distance, duration, a_max = analytic_stop(s)
    kpi = simulate(s, clean_rail=False).kpis[0]
    assert kpi["stopped"]
    assert kpi["stopping_distance_m"] == pytest.approx(distance, rel=2e-3)
    assert kpi["braking_time_s"] == pytest.approx(duration, rel=2e-3)
    assert 1.0 <= a_max <= 1.2  # the rigging is derived for 1.1 m/s^2 (typical target 1.0 to 1.2)
    assert all(a["locked_time_s"] == 0.0 and a["max_abs_creepage"] < 0.01 for a in kpi["axles"])


def test_constant_deceleration_stop_is_v0_squared_over_2a():
    """With the cylinders already at full pressure the stop is v0^2 / (2 a)."""
    s = clean_scenario(v0=12.0)
    distance, _, a_max = analytic_stop(s)
    coach = full_pressure_stop(s)
    assert coach.stop_x[0] == pytest.approx(12.0 ** 2 / (2 * a_max), rel=2e-3)
    assert coach.stop_time[0] == pytest.approx(12.0 / a_max, rel=2e-3)


def _kinetic_energy_from_parameters(s):
    v = s.vehicle
    v0 = s.run["v0"]
    mass = v["m_body"] + 2 * v["m_bogie"] + 4 * v["m_wheelset"]
    return 0.5 * mass * v0 ** 2 + 0.5 * 4 * v["J_wheelset"] * (v0 / v["wheel_radius"]) ** 2


@pytest.mark.parametrize("strategy", ["none", "root"])
def test_energy_balance_over_the_oil_spot_stop(strategy):
    s = load_scenario().replace(control={"strategy": strategy, "q": {}})
    r = simulate(s, record=True, clean_rail=False)
    e = {k: float(np.asarray(v)[0]) for k, v in r.energy.items()}
    initial = _kinetic_energy_from_parameters(s)
    assert e["initial_kinetic"] == pytest.approx(initial, rel=1e-12)
    dissipated = e["disc"] + e["creep"] + e["resistance"] + e["damping"] - e["coupler"]
    assert dissipated + e["kinetic"] + e["spring"] == pytest.approx(initial, rel=1e-2)
    # the disc work integrated independently from the recorded cylinder pressures and wheel speeds
    b = s.brake
    moment = 2 * b["discs_per_axle"] * b["pad_friction"] * b["friction_radius"] * b["clamp_gain"]
    m_f = moment * np.maximum(r.trace["p_cyl"][0] - b["return_pressure"], 0.0)
    power = (m_f * r.trace["omega"][0]).sum(-1)
    disc = float(np.sum(0.5 * (power[1:] + power[:-1])) * s.run["dt"])
    assert disc == pytest.approx(e["disc"], rel=1e-2)
    assert e["disc"] > 0.9 * initial
    if strategy == "none":  # locked wheels slide on the oil: the contact takes a measurable share
        assert e["creep"] > 1e-3 * initial


def _oil_everywhere():
    oil = {"base_mu_0": 0.06, "base_k_A": 0.3, "base_k_S": 0.1, "base_A": 0.4, "base_B": 0.2}
    return clean_scenario(v0=5.0).replace(track={**DETERMINISTIC_TRACK, **oil})


def test_a_locked_wheel_stays_locked_under_a_holding_brake_and_spins_up_when_released():
    s = _oil_everywhere()
    coach = Coach(s, realise(s.track, s.patches, [3]), [3])
    p_max = s.distributor["p_max"]
    coach.cylinders.p[:] = p_max
    coach.omega[0, 0] = 0.0
    coach.locked[0, 0] = True
    command, p_h = np.full((1, 4), p_max), np.full(1, p_max)
    steps = 0
    while not coach.stopped.all():
        coach.advance(command, p_h, 0.01)
        steps += 1
        assert coach.omega[0, 0] == 0.0 and coach.locked[0, 0]
        assert np.all(coach.omega >= 0.0)
        obs = coach.observe()
        if obs.v[0] > 0.2:
            assert obs.creepage[0, 0] == -1.0
    assert steps > 50
    # released, the creep moment turns the same locked wheel up again
    s = _oil_everywhere()
    coach = Coach(s, realise(s.track, s.patches, [3]), [3])
    coach.omega[0, 0] = 0.0
    coach.locked[0, 0] = True
    for _ in range(150):  # the creep moment on oil turns it up at about 20 rad/s^2
        coach.advance(np.zeros((1, 4)), np.full(1, p_max), 0.01)
    assert not coach.locked[0, 0]
    rolling_speed = coach.omega[0, 0] * s.vehicle["wheel_radius"]
    assert rolling_speed == pytest.approx(coach.v_wheelset[0, 0], rel=0.02)


def test_braked_wheel_on_oil_locks_cleanly_without_reverse_rotation():
    s = _oil_everywhere()
    r = simulate(s, record=True, clean_rail=False)
    omega = r.trace["omega"][0]
    assert np.all(omega >= 0.0)
    locked = r.trace["locked"][0]
    assert locked.any()
    first = np.argmax(locked.any(axis=1))
    assert np.all(omega[locked] == 0.0)
    # once locked under full braking, no axle leaves the lock again (no chatter)
    after = locked[first:]
    assert np.all(after.sum(axis=0) == (after.shape[0] - np.argmax(after, axis=0)) * locked[-1])
    assert r.kpis[0]["stopped"]


def test_same_seed_same_run_bit_for_bit_and_other_seeds_differ():
    s = load_scenario()
    a = simulate(s, record=True, clean_rail=False)
    b = simulate(s, record=True, clean_rail=False)
    for k in a.trace:
        assert np.array_equal(a.trace[k], b.trace[k]), k
    assert a.kpis == b.kpis
    c = simulate(s.replace(run={"seed": s.run["seed"] + 1}), clean_rail=False)
    assert c.kpis[0]["stopping_distance_m"] != a.kpis[0]["stopping_distance_m"]


def test_a_batch_of_runs_equals_the_single_runs():
    s = load_scenario()
    seeds = [4, 5, 6]
    batch = simulate(s, seeds, record=True, clean_rail=False)
    for i, seed in enumerate(seeds):
        single = simulate(s, [seed], record=True, clean_rail=False)
        steps = single.t.size
        for k in single.trace:
            assert np.array_equal(single.trace[k][0], batch.trace[k][i, :steps]), k
        assert single.kpis[0] == batch.kpis[i]
    assert len({k["stopping_distance_m"] for k in batch.kpis}) == 3


def test_a_stopped_run_stays_where_it_stopped():
    s = clean_scenario(v0=3.0)
    coach = Coach(s, realise(s.track, s.patches, [1, 2]), [1, 2])
    p = np.full(2, s.distributor["p_max"])
    coach.cylinders.p[:] = p[0]
    while not coach.stopped.all():
        coach.advance(np.full((2, 4), p[0]), p, 0.01)
    x, t = coach.x_body.copy(), coach.stop_time.copy()
    for _ in range(20):
        coach.advance(np.full((2, 4), p[0]), p, 0.01)
    assert np.array_equal(coach.x_body, x) and np.array_equal(coach.stop_time, t)
    assert np.all(coach.stop_x == coach.x_body)


def test_load_transfer_shifts_load_to_the_leading_axles_while_braking():
    s = clean_scenario(v0=10.0)
    coach = Coach(s, realise(s.track, s.patches, [1]), [1])
    p_max = s.distributor["p_max"]
    coach.cylinders.p[:] = p_max
    for _ in range(100):
        coach.advance(np.full((1, 4), p_max), np.full(1, p_max), 0.01)
    load = coach.wheel_load[0]
    assert load[0] > load[1] and load[2] > load[3] and load[0] > load[3]
    assert load.sum() == pytest.approx(4 * coach.q_static, rel=1e-6)
    assert (load[0] - load[3]) / coach.q_static == pytest.approx(0.1, abs=0.07)  # several per cent
    assert load.sum() / G == pytest.approx(coach.mass, rel=1e-6)


def test_coupler_force_pushing_from_behind_lengthens_the_stop():
    s = clean_scenario(v0=10.0)
    pushed = s.replace(coupler={"time_s": [0.0, 100.0], "force_N": [20e3, 20e3]})
    free, push = simulate(s, clean_rail=False).kpis[0], simulate(pushed, clean_rail=False).kpis[0]
    assert push["stopping_distance_m"] > free["stopping_distance_m"] * 1.1
    r = simulate(pushed, clean_rail=False)
    e = {k: float(np.asarray(v)[0]) for k, v in r.energy.items()}
    total = e["disc"] + e["creep"] + e["resistance"] + e["damping"] + e["kinetic"] + e["spring"]
    assert total == pytest.approx(e["initial_kinetic"] + e["coupler"], rel=1e-2)
    assert e["coupler"] == pytest.approx(20e3 * push["stopping_distance_m"], rel=1e-2)


def test_full_service_pressure_is_the_paper_figure():
    assert load_scenario().distributor["p_max"] == 3.8 * BAR
    assert math.isclose(load_scenario().patches[0]["length_m"], 4.7)


def test_on_a_long_oily_section_the_device_shortens_the_stop_and_keeps_wheels_rolling():
    path = DEFAULT_SCENARIO.parent / "oily_section.yaml"
    none = simulate(load_scenario(path).replace(control={"strategy": "none", "q": {}})).kpis[0]
    root = simulate(load_scenario(path)).kpis[0]
    assert min(a["locked_distance_m"] for a in none["axles"]) > 30.0  # every wheel slides locked
    assert max(a["locked_time_s"] for a in root["axles"]) == 0.0
    assert root["stopping_distance_m"] < none["stopping_distance_m"] - 3.0
    assert none["stopping_distance_extension_m"] > 0.1 * none["clean_rail_stopping_distance_m"]
