"""One clean-rail stop for the strategies of a scenario: the same KPIs as each strategy's own."""
from __future__ import annotations

from antislip_ros.core import simulate as sim
from antislip_ros.core.scenario import load_scenario

STRATEGIES = ("none", "root", "adaptive_oracle", "ideal", "two_tact")
SEEDS = [1, 2]


def _shadows(scenarios):
    """Whether each of the later scenarios' controllers answered the clean-rail stop of the
    first as it did."""
    clean = [s.replace(patches=[], contamination={"rate_per_km": 0.0}) for s in scenarios]
    shadows = [sim.InProcess(s, SEEDS, False) for s in clean[1:]]
    sim._run(clean[0], SEEDS, False, None, shadows)
    return [s.same for s in shadows]


def test_strategies_share_the_clean_rail_stop_and_keep_their_kpis():
    base = load_scenario("oil_spot")
    scenarios = [base.with_strategy(s) for s in STRATEGIES]
    assert _shadows(scenarios) == [True] * (len(STRATEGIES) - 1)
    together = sim.simulate_strategies(scenarios, SEEDS)
    for scenario, result in zip(scenarios, together, strict=True):
        assert result.kpis == sim.simulate(scenario, SEEDS).kpis


def test_a_strategy_that_acts_on_clean_rail_gets_its_own_stop():
    """On a slippery 'clean' rail (the track's own mu_0 low) the strategies act, each differently:
    each clean-rail distance is then that strategy's own."""
    base = load_scenario("oil_spot").replace(track={"base_mu_0": 0.07})
    scenarios = [base.with_strategy(s) for s in STRATEGIES]
    assert not any(_shadows(scenarios))
    together = sim.clean_rail_distances(scenarios, SEEDS)
    own = [sim.clean_rail_distance(s, SEEDS) for s in scenarios]
    assert together == own
    assert len({tuple(d) for d in own}) > 1
