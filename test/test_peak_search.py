"""The adhesion-peak search: its bound holds the creep force from above, and the search that
evaluates the force only where the bound allows the peak gives the grid search's result bit for
bit, on random inputs and over whole stops of every shipped scenario."""
from __future__ import annotations

import numpy as np
import pytest

from antislip_ros.core import adhesion
from antislip_ros.core.adhesion import (
    P_SPECS,
    PEAK_CREEPAGES,
    _mu_bound,
    adhesion_peak,
    creep_force,
)
from antislip_ros.core.lockstep import run_lockstep
from antislip_ros.core.scenario import load_scenario, shipped_scenarios
from antislip_ros.core.simulate import InProcess, kpi_accumulator, make_preview
from antislip_ros.core.tribology import realise
from antislip_ros.core.vehicle import Coach

C = adhesion.CONTACT_SPECS["contact_stiffness_N"].default
V_MIN = adhesion.CONTACT_SPECS["v_min"].default


def _inputs(n: int, seed: int):
    """``n`` speeds [m/s], axle loads [N] and tribology vectors drawn over the specs' ranges."""
    rng = np.random.default_rng(seed)
    low = np.array([s.lo for s in P_SPECS.values()])
    high = np.array([s.hi for s in P_SPECS.values()])
    p = low + (high - low) * rng.random((n, 5))
    v = np.where(rng.random(n) < 0.2, rng.uniform(0.0, 0.2, n), rng.uniform(0.0, 50.0, n))
    return v, rng.uniform(20e3, 200e3, n), p


@pytest.mark.parametrize("floor", [0.0, 0.08])
def test_the_bound_holds_the_creep_force_from_above(floor):
    v, load, p = _inputs(4000, 1)
    v_ref = np.maximum(v, V_MIN)[:, None]
    slip = PEAK_CREEPAGES * v_ref
    mu = creep_force(slip, v_ref, load[:, None], p[:, None, :], C, derivative=False,
                     floor=floor) / load[:, None]
    bound = np.array([[_mu_bound(s, C / (r[0] * 0.5 * w), *q[:3], 1.0 / q[2], *q[3:],
                                 min(floor, q[0]))[0]
                       for s in row] for row, r, w, q in zip(slip, v_ref, load, p, strict=True)])
    assert (bound >= mu).all()
    assert np.median(bound / mu) < 1.05, "the bound is far too loose to save evaluations"


@pytest.mark.parametrize("floor", [0.0, 0.08])
def test_the_search_equals_the_grid_on_random_and_odd_inputs(floor):
    v, load, p = _inputs(5000, 2)
    p[:50, 4] = 0.0  # no falling friction: the peak at the grid's end
    p[50:100, 3] = 1.0
    p[100:110, 1] = 0.0
    p[110:113] = [[0.55, 1.0, 0.4, 1.2, 0.6], [0.55, 1.0, 0.4, 0.4, -0.5],
                  [np.nan, 1.0, 0.4, 0.4, 0.6]]  # outside the bound's domain: the grid
    v[113] = np.nan
    cheap = adhesion_peak(v, load, p, C, V_MIN, floor=floor)
    grid = adhesion_peak(v, load, p, C, V_MIN, grid=True, floor=floor)
    np.testing.assert_array_equal(cheap[0], grid[0])
    np.testing.assert_array_equal(cheap[1], grid[1])


class _Checked(InProcess):
    """The in-process transport that holds each observed peak to the grid search's at the same
    instant (speeds, loads and tribology of the wheelsets as observed)."""

    def __init__(self, coach, scenario, seeds):
        super().__init__(scenario, seeds, record=False)
        self.coach = coach
        self.periods = 0

    def commands(self, k, obs, p_h):
        coach = self.coach
        mu_peak, nu_peak = adhesion_peak(coach.v_wheelset, obs.wheel_load,
                                         coach.tribology_at(obs.axle_x), coach.contact_stiffness,
                                         coach.v_min, grid=True, floor=coach.sliding_floor)
        np.testing.assert_array_equal(obs.mu_peak, mu_peak, err_msg=f"period {k}")
        np.testing.assert_array_equal(obs.nu_peak, nu_peak, err_msg=f"period {k}")
        self.periods += 1
        return super().commands(k, obs, p_h)


STOPS = [pytest.param(name, strategy, marks=() if name == "oil_spot" else pytest.mark.slow)
         for name in sorted(shipped_scenarios())
         for strategy in ("none", "adaptive_oracle", "ideal")]
"""Every shipped scenario (the oil spot's in ``--fast``): ``none`` locks wheels (the peak at low
speed, at the grid's end), ``adaptive_oracle`` and ``ideal`` read the peak (and ``ideal``
previews the track's, :mod:`.preview`)."""


@pytest.mark.parametrize(("name", "strategy"), STOPS)
def test_whole_stops_see_the_grid_searchs_peak(name, strategy):
    scenario = load_scenario(name).with_strategy(strategy)
    seeds = [1, 2]
    coach = Coach(scenario, realise(scenario.track, scenario.patches, seeds,
                                    scenario.contamination), seeds)
    checked = _Checked(coach, scenario, seeds)
    if checked.controller.record.previews:
        checked.preview = make_preview(coach, len(seeds))
    run_lockstep(coach, checked, scenario.run, kpi_accumulator(scenario, len(seeds)))
    assert checked.periods > 100
