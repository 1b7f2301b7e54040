"""Stochastic contamination and adhesion recovery: the drawn patches against their process, the
realisation by seed on any batch size, the wire, and the rail cleaning by dissipated energy."""
from __future__ import annotations

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest

from antislip_ros.core.adhesion import P_NAMES
from antislip_ros.core.lockstep import run_lockstep
from antislip_ros.core.scenario import Scenario, load_scenario
from antislip_ros.core.simulate import InProcess, clean_rail_distance, kpi_accumulator, simulate
from antislip_ros.core.tribology import (
    CLASSES,
    PATCH_COLUMNS,
    TribologyGrid,
    draw_patches,
    realise,
)
from antislip_ros.core.vehicle import Coach
from msg_defs import convert

SEEDS = [3, 7, 9, 12]


def _random():
    return load_scenario("random_contamination")


def _positions(n_runs, n=4000, lo=-40.0, hi=800.0):
    """Positions shaped (runs, n) that hit patch edges and interiors alike."""
    return np.broadcast_to(np.linspace(lo, hi, n), (n_runs, n)).copy()


def _through_the_wire(patches):
    """The patches as the plant gets them: encoded for /track/patches and decoded again."""
    dims, offset, data = convert.patches_layout(patches, P_NAMES)
    msg = NS(layout=NS(dim=[NS(label=label, size=s, stride=st) for label, s, st in dims],
                       data_offset=offset), data=list(data))
    return convert.patches_from_msg(msg)


def test_same_seed_same_realisation_on_any_batch_size():
    s = _random()
    batch = realise(s.track, s.patches, SEEDS, s.contamination)
    x = _positions(len(SEEDS))
    sampled = batch.sample(x)
    remaining = np.linspace(0.2, 1.0, x.size).reshape(x.shape)
    cleaned = batch.sample(x, remaining)
    for k, seed in enumerate(SEEDS):
        alone = realise(s.track, s.patches, [seed], s.contamination)
        assert alone.run_patches(0) == batch.run_patches(k)
        np.testing.assert_array_equal(alone.values[0], batch.values[k])
        np.testing.assert_array_equal(alone.sample(x[:1])[0], sampled[k])
        np.testing.assert_array_equal(alone.sample(x[:1], remaining[k:k + 1])[0], cleaned[k])
    counts = [len(batch.run_patches(k)) for k in range(len(SEEDS))]
    assert len(set(map(str, (batch.run_patches(k) for k in range(len(SEEDS)))))) == len(SEEDS)
    assert batch.drawn.shape[1] == max(counts)  # padded to the longest run


def test_a_stop_on_drawn_patches_with_recovery_is_the_same_alone_and_in_a_batch():
    s = _random().replace(run={"v0": 8.0}, control={"strategy": "none", "q": {}},
                          contamination={"rate_per_km": 50.0, "share_leaves": 1.0})
    batch = simulate(s, SEEDS, record=True, clean_rail=False)
    for k, seed in enumerate(SEEDS):
        alone = simulate(s, [seed], record=True, clean_rail=False)
        assert alone.kpis[0] == batch.kpis[k]
        steps = alone.t.size
        for field in ("x", "omega", "mu_used", "mu_peak", "locked"):
            np.testing.assert_array_equal(alone.trace[field][0], batch.trace[field][k, :steps])
    assert len({r["stopping_distance_m"] for r in batch.kpis}) == len(SEEDS)


def test_the_field_and_wheel_load_streams_are_unchanged_by_the_contamination():
    s = _random()
    plain = s.replace(contamination={"rate_per_km": 0.0})
    drawn = realise(s.track, s.patches, SEEDS, s.contamination)
    bare = realise(plain.track, plain.patches, SEEDS, plain.contamination)
    assert bare.drawn.shape[1] == 0 and drawn.drawn.shape[1] > 0
    np.testing.assert_array_equal(drawn.values, bare.values)
    loads = [Coach(x, realise(x.track, x.patches, SEEDS, x.contamination), SEEDS).load_field
             for x in (s, plain)]
    np.testing.assert_array_equal(loads[0].values, loads[1].values)


def test_drawn_patches_sample_like_the_same_patches_received_on_the_wire():
    """The plant lays /track/patches as one list of fixed patches: bit for bit the same field."""
    s = _random().replace(patches=[{"start_m": 30.0, "length_m": 40.0, "mu_0": 0.1}])
    for seed in SEEDS:
        core = realise(s.track, s.patches, [seed], s.contamination)
        wire = _through_the_wire(core.run_patches(0))
        assert len(wire) == len(core.run_patches(0)) > 1
        plant = TribologyGrid(core.x0, core.dx, core.names, core.values, wire)
        x = _positions(1)
        np.testing.assert_array_equal(plant.sample(x), core.sample(x))
        remaining = np.linspace(0.3, 1.0, x.size).reshape(x.shape)
        np.testing.assert_array_equal(plant.sample(x, remaining), core.sample(x, remaining))


def test_patches_follow_their_poisson_lognormal_and_class_process():
    c = dict(_random().contamination, from_m=0.0)
    end = 20000.0
    draws = [draw_patches(c, end, seed) for seed in range(300)]
    counts = np.array([len(rows) for rows, _ in draws])
    mean = c["rate_per_km"] * end / 1000.0
    assert counts.mean() == pytest.approx(mean, abs=4 * math.sqrt(mean / counts.size))
    assert counts.var() == pytest.approx(mean, rel=0.25)  # Poisson: variance = mean
    rows = np.concatenate([r for r, _ in draws])
    kinds = np.concatenate([k for _, k in draws])
    assert np.all(np.diff(draws[0][0][:, 0]) >= 0) and np.all(rows[:, 0] >= 0.0)
    assert np.all(rows[:, 0] + rows[:, 1] <= end) and np.all(rows[:, 2] <= 0.5 * rows[:, 1])
    whole = rows[:, 0] + rows[:, 1] < end - 1000.0  # not cut at the track end
    log_length = np.log(rows[whole, 1])
    assert np.median(log_length) == pytest.approx(math.log(c["length_median_m"]), abs=0.03)
    assert log_length.std() == pytest.approx(c["length_log_sigma"], rel=0.03)
    shares = np.array([c[f"share_{k}"] for k in CLASSES])
    frequency = np.bincount(kinds, minlength=len(CLASSES)) / kinds.size
    np.testing.assert_allclose(frequency, shares / shares.sum(), atol=0.01)
    mu_0 = rows[:, 3]
    for i, name in enumerate(CLASSES):
        if shares[i] > 0:
            mine = mu_0[kinds == i]
            sigma = c[f"{name}_mu_0_log_sigma"]
            assert mine.mean() == pytest.approx(c[f"{name}_mu_0"], rel=0.05)  # mean-preserving
            assert np.log(mine).std() == pytest.approx(sigma, rel=0.05)
            k_a = rows[kinds == i, PATCH_COLUMNS.index("k_A")]
            assert np.log(k_a).std() == pytest.approx(c["shape_log_sigma"], rel=0.05)


def test_the_clean_rail_reference_drops_the_drawn_patches():
    s = _random().replace(run={"v0": 8.0}, control={"strategy": "none", "q": {}},
                          contamination={"rate_per_km": 50.0, "share_leaves": 1.0})
    bare = s.replace(patches=[], contamination={"rate_per_km": 0.0})
    seeds = [1, 2, 3]
    reference = clean_rail_distance(s, seeds)
    assert reference == [k["stopping_distance_m"] for k in simulate(bare, seeds,
                                                                     clean_rail=False).kpis]
    contaminated = [k["stopping_distance_m"] for k in simulate(s, seeds, clean_rail=False).kpis]
    assert contaminated != reference


# ---- adhesion recovery --------------------------------------------------------------------------

class _Seen(InProcess):
    """The in-process transport, noting at each step the positions of the axles and the mu_0
    the coach's contact sees there."""

    def __init__(self, coach, scenario):
        super().__init__(scenario, [1], record=False)
        self.coach = coach
        self.x, self.mu_0, self.mu_peak, self.locked = [], [], [], []

    def outputs(self, k, obs, command, p_h):
        super().outputs(k, obs, command, p_h)
        self.x.append(obs.axle_x[0])
        self.mu_0.append(self.coach.tribology_at(obs.axle_x)[0, :, 0])
        self.mu_peak.append(obs.mu_peak[0])
        self.locked.append(obs.locked[0])


OIL = {"name": "oil", "start_m": 30.0, "length_m": 60.0}


def _over_oil(enabled: int):
    """A stop without the device from 12 m/s over 60 m of oil: the axles' view at the same
    points of the oil, (mu_0, mu_peak) shaped (axles, points), and the stopping distance."""
    s = load_scenario().replace(run={"v0": 12.0}, patches=[OIL], recovery={"enabled": enabled},
                                control={"strategy": "none", "q": {}})
    coach = Coach(s, realise(s.track, s.patches, [1], s.contamination), [1])
    seen = _Seen(coach, s)
    run_lockstep(coach, seen, s.run, kpi_accumulator(s, 1))
    x, locked = np.array(seen.x), np.array(seen.locked)
    points = np.linspace(OIL["start_m"] + 10.0, OIL["start_m"] + OIL["length_m"] - 10.0, 25)
    on_oil = (x > OIL["start_m"] + 1.0) & (x < OIL["start_m"] + OIL["length_m"] - 1.0)
    assert np.mean(locked[:, :2][on_oil[:, :2]]) > 0.6  # the leading axles slide locked
    views = [np.array([np.interp(points, x[:, a], np.array(q)[:, a]) for a in range(4)])
             for q in (seen.mu_0, seen.mu_peak)]
    return views, float(coach.stop_x[0])


def test_trailing_axles_find_the_rail_the_leading_ones_cleaned():
    (mu_0, mu_peak), stop = _over_oil(1)
    (mu_0_off, _), stop_off = _over_oil(0)
    oil = load_scenario().patches[0]["mu_0"]
    np.testing.assert_allclose(mu_0_off, oil, rtol=1e-12)  # no recovery: all see the patch
    np.testing.assert_allclose(mu_0[0], oil, rtol=1e-12)  # nobody ahead of the first
    assert np.all(mu_0[1] > mu_0[0]) and np.all(mu_0[3] > mu_0[2]) and np.all(mu_0[2] > mu_0[1])
    assert np.all(mu_peak[1:] > mu_peak[0]) and mu_peak[3].mean() > 1.5 * mu_peak[0].mean()
    assert stop < stop_off  # better adhesion behind: a shorter stop


def test_recovery_leaves_clean_rail_as_it_is():
    s = load_scenario().replace(run={"v0": 12.0}, patches=[], recovery={"enabled": 1})
    on = simulate(s, record=True, clean_rail=False)
    off = simulate(s.replace(recovery={"enabled": 0}), record=True, clean_rail=False)
    for field in ("x", "v", "omega", "mu_used", "mu_peak"):
        np.testing.assert_array_equal(on.trace[field], off.trace[field], err_msg=field)


# ---- the shipped stochastic scenario ------------------------------------------------------------

def test_random_contamination_spreads_the_stop_without_the_device():
    """200 seeds: the p95 - p5 spread of the stopping distance without the device is at least
    2 % of its mean, so the tribology decides the stop."""
    s = _random().replace(control={"strategy": "none", "q": {}})
    rows = simulate(s, list(range(1, 201)), clean_rail=False).kpis
    d = np.array([r["stopping_distance_m"] for r in rows])
    assert all(r["stopped"] for r in rows)
    p5, p95 = np.percentile(d, [5, 95])
    assert (p95 - p5) / d.mean() >= 0.02


def test_contamination_is_validated_with_one_line_errors():
    for data, words in (
            ({"contamination": {"rate_per_km": 5.0, "share_wet": 0.0, "share_leaves": 0.0,
                                "share_oil": 0.0}}, ["share", "rate_per_km"]),
            ({"contamination": {"from_m": 900.0}}, ["contamination.from_m", "track.end_m"]),
            ({"contamination": {"rate_per_km": -1.0}}, ["contamination.rate_per_km", "[0, 100]"]),
            ({"patches": [{"start_m": 790.0, "length_m": 20.0}]}, ["patches[0]", "track.end_m"]),
            ({"recovery": {"enabled": 2}}, ["recovery.enabled", "[0, 1]"])):
        with pytest.raises(Exception) as info:
            Scenario.from_dict(data)
        message = str(info.value)
        assert type(info.value).__name__ == "ParameterError" and "\n" not in message
        for word in words:
            assert word in message, (data, message)
