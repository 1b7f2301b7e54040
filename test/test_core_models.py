"""Adhesion, tribology field and pneumatics against their formulas."""
import math

import numpy as np
import pytest

from antislip_ros.core.adhesion import P_NAMES, adhesion_peak, creep_force
from antislip_ros.core.params import BAR
from antislip_ros.core.pneumatics import P_ATM, AxleCylinders, DistributorValve
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.tribology import realise

DRY = (0.55, 1.0, 0.4, 0.4, 0.6)
WET = (0.30, 0.3, 0.1, 0.4, 0.2)
C = 9.7e6


def polach(slip, v, axle_load, p):
    """Polach (2005) for two wheels, written out with ``math`` from the published formula."""
    mu_0, k_a, k_s, a, b = p
    q = axle_load / 2
    mu = mu_0 * ((1 - a) * math.exp(-b * abs(slip)) + a)
    eps = C * (abs(slip) / v) / (q * mu)
    return 2 * 2 * q * mu / math.pi * (k_a * eps / (1 + (k_a * eps) ** 2) + math.atan(k_s * eps))


@pytest.mark.parametrize("p", [DRY, WET])
def test_creep_force_is_polachs_formula_and_its_derivative(p):
    for v in (0.5, 5.0, 30.0):
        for nu in (1e-4, 1e-3, 0.01, 0.1, 0.5, 1.0):
            slip = nu * v
            f, df = creep_force(np.array(slip), np.array(v), np.array(117e3), np.array(p), C)
            assert float(f) == pytest.approx(polach(slip, v, 117e3, p), rel=1e-12)
            h = 1e-6 * slip
            numeric = (polach(slip + h, v, 117e3, p) - polach(slip - h, v, 117e3, p)) / (2 * h)
            assert float(df) == pytest.approx(numeric, rel=1e-5, abs=1e-3)
    f, _ = creep_force(np.array(-0.1), np.array(10.0), np.array(117e3), np.array(p), C)
    # traction: the force changes sign
    assert float(f) == pytest.approx(-polach(0.1, 10.0, 117e3, p))


@pytest.mark.parametrize("p", [DRY, WET, (0.06, 0.3, 0.1, 0.4, 0.2)])
def test_adhesion_peak_and_falling_branch(p):
    for v in (2.0, 10.0, 30.0):
        nus = np.geomspace(1e-4, 1.0, 4000)
        mu = np.array([polach(n * v, v, 117e3, p) for n in nus]) / 117e3
        mu_peak, nu_peak = adhesion_peak(np.array(v), np.array(117e3), np.array(p), C, 0.1)
        assert float(mu_peak) == pytest.approx(mu.max(), rel=3e-3)
        assert float(nu_peak) == pytest.approx(-nus[mu.argmax()], rel=0.05)
        assert mu[-1] < 0.9 * mu.max()  # the falling branch: a locked wheel transmits less


def test_dry_rail_carries_service_braking_and_oil_does_not():
    demand = 0.11  # typical (not verified): 1.0 to 1.2 m/s^2 needs 0.11 to 0.12
    s = load_scenario()
    dry = np.array([s.track[f"base_{k}"] for k in P_NAMES])
    oil = np.array([s.patches[0][k] for k in P_NAMES])
    for v in (3.0, 10.0, 22.0):
        assert float(adhesion_peak(np.array(v), np.array(117e3), dry, C, 0.1)[0]) > 2 * demand
        oil_peak = float(adhesion_peak(np.array(v), np.array(117e3), oil, C, 0.1)[0])
        assert 0.02 < oil_peak < 0.08 < demand  # "a few hundredths" (typical, not verified)


def test_field_is_reproducible_by_seed_and_independent_of_the_batch():
    s = load_scenario()
    a = realise(s.track, s.patches, [7])
    b = realise(s.track, s.patches, [7])
    batch = realise(s.track, s.patches, [3, 7, 9])
    assert np.array_equal(a.values, b.values)
    assert np.array_equal(a.values[0], batch.values[1])
    assert not np.array_equal(batch.values[0], batch.values[1])
    x = np.array([[10.0, 120.5], [10.0, 120.5], [10.0, 120.5]])
    assert np.array_equal(batch.sample(x)[1], a.sample(x[:1])[0])


def test_field_has_the_configured_spread_and_correlation_length():
    s = load_scenario().replace(
        track={"end_m": 20000.0, "grid_step_m": 1.0, "correlation_length_m": 10.0})
    g = realise(s.track, [], [11])
    log_mu = np.log(g.values[0, :, 0] / s.track["base_mu_0"])
    assert log_mu.std() == pytest.approx(s.track["sigma_mu_0"], rel=0.15)
    z = (log_mu - log_mu.mean()) / log_mu.std()
    lag = 10  # one correlation length at 1 m spacing: correlation 1/e
    assert np.mean(z[:-lag] * z[lag:]) == pytest.approx(math.exp(-1), abs=0.08)
    assert np.all(g.values[0, :, 3] == s.track["base_A"])  # sigma 0 holds a parameter


def test_patch_replaces_the_field_inside_and_not_outside():
    s = load_scenario()
    patch = s.patches[0]
    g = realise(s.track, s.patches, [1])
    bare = realise(s.track, [], [1])
    start, end = patch["start_m"], patch["start_m"] + patch["length_m"]
    inside = np.array([[start + patch["edge_m"] + 0.01, 0.5 * (start + end),
                        end - patch["edge_m"] - 0.01]])
    outside = np.array([[start - 0.5, end + 0.5, 10.0]])
    assert np.allclose(g.sample(inside)[0], [patch[k] for k in P_NAMES], rtol=0, atol=1e-15)
    assert np.array_equal(g.sample(outside), bare.sample(outside))
    edge = g.sample(np.array([[start + 0.5 * patch["edge_m"]]]))[0, 0, 0]
    bare_edge = bare.sample(np.array([[start + 0.05]]))[0, 0, 0]
    assert edge == pytest.approx(0.5 * (patch["mu_0"] + bare_edge), rel=1e-6)


def test_distributor_fills_in_the_uic_filling_time_and_releases():
    params = load_scenario().distributor
    valve = DistributorValve(params, (1,))
    dt, t = 0.01, 0.0
    while valve.p_h[0] < 0.95 * params["p_max"]:
        valve.step(params["p_max"], dt)
        t += dt
    assert t == pytest.approx(params["filling_time"], abs=dt)
    for _ in range(1000):
        valve.step(params["p_max"], dt)
    assert valve.p_h[0] == params["p_max"]
    valve.step(10 * params["p_max"], dt)  # demands above full service are clipped
    assert valve.p_h[0] == params["p_max"]
    t = 0.0
    while valve.p_h[0] > 0.4 * BAR:
        valve.step(0.0, dt)
        t += dt
    assert t == pytest.approx(params["release_time"], abs=dt)


def test_distributor_step_takes_one_demand_or_one_per_distributor_and_keeps_the_last_p_h():
    params = load_scenario().distributor
    valve = DistributorValve(params, (3,))
    dt = 0.01
    first = valve.step(params["p_max"], dt)
    assert np.all(first == 0.95 * params["p_max"] / params["filling_time"] * dt)
    second = valve.step(np.array([params["p_max"], 0.0, np.nan]), dt)
    assert first[0] == first[1] > 0 and second[0] == 2 * first[0]
    assert second[1] == first[1] - valve.release_rate * dt  # released toward its own 0 Pa
    assert np.all(first == 0.95 * params["p_max"] / params["filling_time"] * dt)  # unchanged
    assert np.isnan(second[2])  # an unreadable demand is no pressure, not a held one
    with pytest.raises(ValueError, match="2 values for 3 distributors"):
        valve.step(np.zeros(2), dt)


def test_cylinder_never_exceeds_p_h_and_counts_the_dumped_air():
    params = load_scenario().cylinder
    rng = np.random.default_rng(0)
    cyl = AxleCylinders(params, (50, 4))
    p_h = np.full((50, 1), 3.8 * BAR)
    cyl.p[:] = 3.8 * BAR
    for _ in range(200):
        command = rng.uniform(-1 * BAR, 6 * BAR, (50, 4))
        p_h = np.clip(p_h + rng.normal(0, 0.1 * BAR, (50, 1)), 0, 3.8 * BAR)
        cyl.advance(command, p_h, 0.0025)
        assert np.all(cyl.p <= p_h) and np.all(cyl.p >= 0.0)
    one = AxleCylinders(params, (1, 1))
    one.p[:] = 3.8 * BAR
    for _ in range(400):
        one.advance(np.zeros((1, 1)), np.full((1, 1), 3.8 * BAR), 0.0025)
    litres = 1e3 * params["volume"] * 3.8 * BAR / P_ATM
    assert one.vented_free_air_l[0, 0] == pytest.approx(litres, rel=1e-6)
    assert one.p[0, 0] < 1.0
    # the dump valve's rate limit: 3.8 bar cannot go faster than vent_rate
    two = AxleCylinders(params, (1, 1))
    two.p[:] = 3.8 * BAR
    two.advance(np.zeros((1, 1)), np.full((1, 1), 3.8 * BAR), 0.01)
    assert 3.8 * BAR - two.p[0, 0] == pytest.approx(params["vent_rate"] * 0.01)
