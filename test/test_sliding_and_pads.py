"""A sliding wheel's friction floor (``adhesion.sliding_model``) and the pads' friction over speed
(``brake.pad_model``) against their formulas and analytic stops; the defaults leave every result
as it was."""
from __future__ import annotations

import math

import numpy as np
import pytest

from antislip_ros.core import coach_kernel
from antislip_ros.core.adhesion import CONTACT_SPECS, creep_force, sliding_floor
from antislip_ros.core.params import G, ParameterError
from antislip_ros.core.scenario import Scenario, load_scenario
from antislip_ros.core.simulate import simulate
from antislip_ros.core.tribology import realise
from antislip_ros.core.vehicle import BRAKE_SPECS, Coach
from physics_helpers import full_pressure_stop

C = CONTACT_SPECS["contact_stiffness_N"].default
OIL = (0.06, 0.3, 0.1, 0.4, 0.2)
"""The shipped oil patch's set (scenario.PATCH_SPECS)."""
DRY = (0.55, 1.0, 0.4, 0.4, 0.6)
DETERMINISTIC = {f"sigma_{k}": 0.0 for k in ("mu_0", "k_A", "k_S", "A", "B")}
NO_RESISTANCE = {"resistance_c0": 0.0, "resistance_c2": 0.0, "load_sigma": 0.0}


def polach_floor(slip, v, axle_load, p, floor):
    """Polach (2005) for two wheels, the falling friction held at ``min(floor, mu_0)``, written
    out with ``math``."""
    mu_0, k_a, k_s, a, b = p
    q = axle_load / 2
    mu = max(mu_0 * ((1 - a) * math.exp(-b * abs(slip)) + a), min(floor, mu_0))
    eps = C * (abs(slip) / v) / (q * mu)
    return 4 * q * mu / math.pi * (k_a * eps / (1 + (k_a * eps) ** 2) + math.atan(k_s * eps))


@pytest.mark.parametrize("floor", [0.03, 0.08])
@pytest.mark.parametrize("p", [OIL, DRY])
def test_creep_force_with_the_floor_is_its_formula_and_derivative(p, floor):
    for v in (3.0, 10.0, 22.0):
        for nu in (1e-3, 0.05, 0.5, 1.0):
            slip = nu * v
            f, df = creep_force(np.array(slip), np.array(v), np.array(117e3), np.array(p), C,
                                floor=floor)
            assert float(f) == pytest.approx(polach_floor(slip, v, 117e3, p, floor), rel=1e-12)
            h = 1e-6 * slip
            numeric = (polach_floor(slip + h, v, 117e3, p, floor)
                       - polach_floor(slip - h, v, 117e3, p, floor)) / (2 * h)
            assert float(df) == pytest.approx(numeric, rel=1e-5, abs=1e-3)


def test_a_locked_wheels_friction_polach_against_the_floor():
    """Locked (slip = v), the force over the load is the falling friction (the shape saturates
    within 0.2 %): Polach's 0.044 at 3 m/s to 0.024 at 22 m/s on the oil; the floor holds it at
    0.03, or at the oil's mu_0 0.06 under Open Rails' 0.08; dry rail (A*mu_0 = 0.22) stays."""
    v = np.array([3.0, 10.0, 22.0])

    def locked(p, floor):
        return creep_force(v, v, np.array(117e3), np.array(p), C, derivative=False,
                           floor=floor) / 117e3

    polach = 0.06 * (0.6 * np.exp(-0.2 * v) + 0.4)
    np.testing.assert_allclose(locked(OIL, 0.0), polach, rtol=2e-3)
    assert locked(OIL, 0.0)[[0, -1]].round(3).tolist() == [0.044, 0.024]
    np.testing.assert_allclose(locked(OIL, 0.03), np.maximum(polach, 0.03), rtol=2e-3)
    np.testing.assert_allclose(locked(OIL, 0.08), 0.06, rtol=2e-3)
    np.testing.assert_array_equal(locked(DRY, 0.08), locked(DRY, 0.0))


def _locked_coach(floor_model, floor=0.035, v0=15.0):
    """A coach on uniform oil with every wheel locked under full braking (no resistance)."""
    oil = dict(zip(("base_mu_0", "base_k_A", "base_k_S", "base_A", "base_B"), OIL, strict=True))
    s = load_scenario().replace(
        patches=[], track={**DETERMINISTIC, **oil}, run={"v0": v0}, vehicle=NO_RESISTANCE,
        adhesion={"sliding_model": floor_model, "sliding_floor": floor},
        control={"strategy": "none", "q": {}})
    coach = Coach(s, realise(s.track, s.patches, [1]), [1])
    p_max = s.distributor["p_max"]
    coach.cylinders.p[:] = p_max
    coach.omega[:] = 0.0
    coach.locked[:] = True
    return coach, np.full((1, 4), p_max), np.full(1, p_max)


def _deceleration_between(coach, command, p_h, fast, slow):
    """The coach's mean deceleration [m/s^2] from speed ``fast`` to ``slow``."""
    times = {}
    while coach.v_body[0] > slow:
        coach.advance(command, p_h, 0.01)
        assert coach.locked.all()
        for name, v in (("fast", fast), ("slow", slow)):
            if name not in times and coach.v_body[0] <= v:
                times[name] = coach.t
    return (fast - slow) / (times["slow"] - times["fast"])


def test_a_fully_locked_coach_decelerates_at_the_floor_times_g():
    """Every wheel sliding at the floor 0.035 (above Polach's oil from 5.9 m/s up): the wheel
    loads sum to the weight, so the deceleration is 0.035 g; Polach's law gives its falling
    friction over the speeds instead."""
    coach, command, p_h = _locked_coach("floor")
    assert _deceleration_between(coach, command, p_h, 14.0, 7.0) == pytest.approx(
        0.035 * G, rel=3e-3)
    coach, command, p_h = _locked_coach("polach")
    polach = _deceleration_between(coach, command, p_h, 14.0, 7.0)
    # 1/a averaged over the speeds: (14 - 7) / a = integral of dv / (g mu(v)) from 7 to 14
    speeds = np.linspace(7.0, 14.0, 2001)
    inverse = 1.0 / (G * 0.06 * (0.6 * np.exp(-0.2 * speeds) + 0.4))
    analytic = 7.0 / float(np.sum(0.5 * (inverse[1:] + inverse[:-1])) * (speeds[1] - speeds[0]))
    assert polach == pytest.approx(analytic, rel=3e-3)
    assert polach < 0.9 * 0.035 * G


def _pad_scenario(**brake):
    return load_scenario().replace(
        patches=[], track=DETERMINISTIC, run={"v0": 30.0}, vehicle=NO_RESISTANCE,
        brake={"pad_model": "speed", **brake}, control={"strategy": "none", "q": {}})


def test_pad_friction_over_speed_is_its_line_and_the_constant_model_its_value():
    s = _pad_scenario()
    coach = Coach(s, realise(s.track, s.patches, [1]), [1])
    c = coach_kernel.Constants(*coach._constants())
    b = s.brake
    unit = 2 * b["discs_per_axle"] * b["friction_radius"] * b["clamp_gain"]
    clamp = 3e5
    for kmh, mu in ((0.0, 0.38), (50.0, 0.365), (100.0, 0.35), (200.0, 0.32), (250.0, 0.32)):
        omega = kmh / 3.6 / s.vehicle["wheel_radius"]
        moment = coach_kernel.pad_moment(c, omega, clamp)
        assert moment == pytest.approx(unit * mu * clamp, rel=1e-3), kmh
    # a held disc holds with the static coefficient
    assert coach.static_hold * coach_kernel.pad_moment(c, 0.0, clamp) == pytest.approx(
        unit * b["pad_friction_static"] * clamp, rel=1e-12)
    # the constant model: pad_friction at every speed, static_hold times it
    s = load_scenario()
    coach = Coach(s, realise(s.track, s.patches, [1]), [1])
    c = coach_kernel.Constants(*coach._constants())
    for omega in (0.0, 20.0, 60.0):
        assert coach_kernel.pad_moment(c, omega, clamp) == coach.moment_per_pa * clamp
    assert coach.static_hold == s.brake["static_hold"]


def test_a_stop_with_speed_dependent_pads_is_the_linear_odes():
    """Dry rail, cylinders at full pressure, no resistance: dv/dt = -(alpha - beta v) while
    v <= pad_speed, so the stop from v0 is -v0/beta - alpha/beta^2 ln(1 - beta v0/alpha)."""
    s = _pad_scenario()
    b, v = s.brake, s.vehicle
    coach = full_pressure_stop(s)
    p_max = s.distributor["p_max"]
    mass = (v["m_body"] + 2 * v["m_bogie"] + 4 * v["m_wheelset"]
            + 4 * v["J_wheelset"] / v["wheel_radius"] ** 2)
    unit = 2 * b["discs_per_axle"] * b["friction_radius"] * b["clamp_gain"]
    k = 4 * unit * (p_max - b["return_pressure"]) / v["wheel_radius"] / mass
    alpha = k * b["pad_friction_low"]
    beta = k * (b["pad_friction_low"] - b["pad_friction_high"]) / b["pad_speed"]
    v0 = s.run["v0"]
    distance = -v0 / beta - alpha / beta ** 2 * math.log(1 - beta * v0 / alpha)
    assert coach.stop_x[0] == pytest.approx(distance, rel=2e-3)
    assert coach.stop_time[0] == pytest.approx(-math.log(1 - beta * v0 / alpha) / beta, rel=2e-3)


def test_energy_balance_with_both_options_on_the_oil_spot():
    s = load_scenario().replace(adhesion={"sliding_model": "floor"},
                                brake={"pad_model": "speed"},
                                control={"strategy": "none", "q": {}})
    r = simulate(s, record=True, clean_rail=False)
    e = {k: float(np.asarray(v)[0]) for k, v in r.energy.items()}
    dissipated = e["disc"] + e["creep"] + e["resistance"] + e["damping"] - e["coupler"]
    assert dissipated + e["kinetic"] + e["spring"] == pytest.approx(e["initial_kinetic"],
                                                                    rel=1e-2)
    # the disc work from the recorded pressures and wheel speeds with the pads' line
    b, radius = s.brake, s.vehicle["wheel_radius"]
    unit = 2 * b["discs_per_axle"] * b["friction_radius"] * b["clamp_gain"]
    omega = r.trace["omega"][0]
    share = np.minimum(omega * radius / b["pad_speed"], 1.0)
    mu = b["pad_friction_low"] + (b["pad_friction_high"] - b["pad_friction_low"]) * share
    power = (unit * mu * np.maximum(r.trace["p_cyl"][0] - b["return_pressure"], 0.0)
             * omega).sum(-1)
    disc = float(np.sum(0.5 * (power[1:] + power[:-1])) * s.run["dt"])
    assert disc == pytest.approx(e["disc"], rel=1e-2)


def test_the_floor_leaves_a_dry_stop_as_it_was_and_the_defaults_are_off():
    base = load_scenario().replace(patches=[], control={"strategy": "none", "q": {}})
    assert base.adhesion["sliding_model"] == "polach" and sliding_floor(base.adhesion) == 0.0
    assert base.brake["pad_model"] == "constant"
    floored = base.replace(adhesion={"sliding_model": "floor"})
    assert sliding_floor(floored.adhesion) == 0.08
    a = simulate(base, record=True, clean_rail=False)
    b = simulate(floored, record=True, clean_rail=False)
    for key in a.trace:
        np.testing.assert_array_equal(a.trace[key], b.trace[key], err_msg=key)


def test_the_options_round_trip_and_bad_values_are_one_line_errors():
    s = Scenario.from_dict({"adhesion": {"sliding_model": "floor", "sliding_floor": 0.05},
                            "brake": {"pad_model": "speed", "pad_friction_low": 0.4}})
    assert Scenario.from_flat(s.flat()) == s
    assert s.flat()["brake.pad_model"] == "speed"
    with pytest.raises(ParameterError, match=r"^adhesion.sliding_model: 'cap' is not one of "
                                             r"polach, floor$"):
        Scenario.from_dict({"adhesion": {"sliding_model": "cap"}})
    with pytest.raises(ParameterError, match=r"^brake.pad_model: 'sinter' is not one of "
                                             r"constant, speed$"):
        Scenario.from_dict({"brake": {"pad_model": "sinter"}})
    with pytest.raises(ParameterError, match=r"^brake.pad_friction_static: "):
        Scenario.from_dict({"brake": {"pad_friction_static": 1.2}})
    with pytest.raises(ParameterError, match=r"^brake.pad_friction_static: 0.3 is below "
                                             r"brake.pad_friction_low = 0.38: "):
        Scenario.from_dict({"brake": {"pad_model": "speed", "pad_friction_static": 0.3}})
    # the check is the speed model's: the constant model does not read the static coefficient
    Scenario.from_dict({"brake": {"pad_friction_static": 0.3}})
    assert BRAKE_SPECS["pad_friction_low"].default > BRAKE_SPECS["pad_friction_high"].default
