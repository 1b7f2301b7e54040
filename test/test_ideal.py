"""The ``ideal`` strategy, a bound no device reaches: it never locks a wheel above 1 m/s, its
creepage comes back to its target, and it stops at least as short as every device strategy, on
the true and on the estimated creepage, seed by seed on every shipped scenario (the core, a
few seeds; on random contamination also the seeds where devices were shortest before ideal had
its preview and those where devices were shortest before it predicted a low patch inside a
higher one only to the low patch's end, on low_adhesion_test those where adaptive was before
ideal aimed deeper where it cleans the rail); its preview reads the stretch each axle is in, the
patch ahead and where the axle cleans the rail for the axles behind."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from antislip_ros.core import control
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate
from graph_helpers import simulate_without_preview

SCENARIOS = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "antislip_ros"
                                    / "scenarios").glob("*.yaml"))
SEEDS = [1, 2, 3]
HARD_SEEDS = [10, 60, 88]
"""random_contamination seeds where quadratic, piecewise_linear and three_tact were up to 4 m
shorter than the ideal without preview."""
NESTED_SEEDS = [134, 157]
"""random_contamination seeds with an oil patch inside a wet one where root (0.01 m) and
quadratic (0.23 m) were shorter than the ideal whose preview predicted the slip to the end of
the wet patch at the oil's peak (it refilled only after the wheel had left the oil)."""
CLEANING_SEEDS = [7, 23]
"""low_adhesion_test seeds where adaptive was up to 0.46 m shorter than the ideal that aimed at
``k_target`` times the peak creepage on every axle (``k_clean`` 1.2)."""
EXTRA_SEEDS = {"random_contamination": HARD_SEEDS + NESTED_SEEDS,
               "low_adhesion_test": CLEANING_SEEDS}
DEVICES = [s for s in control.STRATEGIES if s not in ("none", "ideal")]
MOVING = 1.0
"""Locks and creepage are judged above this speed [m/s]; below it creepage is referred to the
regularised speed and every strategy's wheels stop together with the coach."""
TOLERANCE = 0.03
"""Creepage [1] beyond the target that the tracker's feedback may leave while it tracks."""
SETTLE_S = 1.0
"""Time [s] the wheel may take back to the target after it enters lower adhesion at full
pressure: no bound without preview avoids that dive (the cylinder vents at a finite rate)."""


def stops(scenario: str, strategy: str, record: bool = False, seeds=None, measurement="true"):
    base = load_scenario(scenario)
    seeds = seeds or SEEDS + EXTRA_SEEDS.get(scenario, [])
    return simulate(base.replace(control={"strategy": strategy, "q": {},
                                          "measurement": measurement}),
                    seeds, record=record, clean_rail=False)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_ideal_keeps_the_wheels_at_the_peak_and_never_locks_them(scenario):
    result = stops(scenario, "ideal", record=True, seeds=SEEDS)
    trace, moving = result.trace, result.trace["v"][..., None] > MOVING
    assert not (trace["locked"] & moving).any()
    q = control.default_q("ideal")
    # with adhesion recovery the axles with others behind aim deeper in a patch (k_clean)
    k = max(q["k_target"], q["k_clean"]) if load_scenario(scenario).recovery["enabled"] \
        else q["k_target"]
    beyond = moving & (np.abs(trace["creepage"]) > k * np.abs(trace["nu_peak"]) + TOLERANCE)
    dt = load_scenario(scenario).run["dt"]
    for run, axle in np.ndindex(beyond.shape[0], beyond.shape[2]):
        spell = longest_spell(beyond[run, :, axle]) * dt
        assert spell <= SETTLE_S, (scenario, SEEDS[run], axle + 1, spell)


def longest_spell(flags) -> int:
    """The longest run of True in ``flags``."""
    best = count = 0
    for f in flags:
        count = count + 1 if f else 0
        best = max(best, count)
    return best


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_ideal_is_at_least_as_short_as_every_device(scenario):
    ideal = np.array([k["stopping_distance_m"] for k in stops(scenario, "ideal").kpis])
    for strategy in DEVICES:
        for measurement in ("true", "estimated"):
            other = np.array([k["stopping_distance_m"] for k in
                              stops(scenario, strategy, measurement=measurement).kpis])
            assert (ideal <= other + 1e-6).all(), (strategy, measurement, ideal, other)


@pytest.mark.slow
def test_ideal_locks_no_wheel_above_1_m_s_on_100_random_contaminations():
    rows = stops("random_contamination", "ideal", seeds=list(range(1, 101))).kpis
    assert [r["seed"] for r in rows if r["moving_locks"] > 0] == []


def test_without_its_preview_the_ideal_is_longer():
    """The preview is what makes the bound: the same tracker without it (a controller given no
    track ahead) stops longer on the seeds where devices beat it."""
    base = load_scenario("random_contamination").replace(
        control={"strategy": "ideal", "q": {}, "measurement": "true"})
    with_preview = simulate(base, HARD_SEEDS, clean_rail=False).kpis
    tracker = simulate_without_preview(base, HARD_SEEDS, clean_rail=False).kpis
    for seen, blind in zip(with_preview, tracker, strict=True):
        assert seen["stopping_distance_m"] < blind["stopping_distance_m"] - 0.5


def test_where_it_cleans_the_rail_for_the_axles_behind_the_ideal_aims_deeper():
    """On low_adhesion_test (adhesion recovery on) the leading axles slide deeper than the last,
    which has no axle behind; the same tracker aiming at ``k_target`` on every axle is longer."""
    trace = stops("low_adhesion_test", "ideal", record=True, seeds=CLEANING_SEEDS[:1]).trace
    ratio = trace["creepage"] / trace["nu_peak"]
    fast = np.broadcast_to((trace["v"] > 5.0)[..., None], ratio.shape)
    q = control.default_q("ideal")
    assert np.median(ratio[..., :3][fast[..., :3]]) == pytest.approx(q["k_clean"], abs=0.05)
    assert np.median(ratio[..., 3][fast[..., 3]]) == pytest.approx(q["k_target"], abs=0.05)
    base = load_scenario("low_adhesion_test").with_strategy("ideal").replace(
        control={"measurement": "true"})
    flat = base.replace(control={"q": {"k_clean": q["k_target"]}})
    deep, shallow = (simulate(s, CLEANING_SEEDS, clean_rail=False).kpis for s in (base, flat))
    for a, b in zip(deep, shallow, strict=True):
        assert a["stopping_distance_m"] < b["stopping_distance_m"] - 0.3


def test_the_preview_gives_the_stretch_an_axle_is_in_and_the_patch_ahead():
    from antislip_ros.core.adhesion import P_NAMES
    from antislip_ros.core.preview import Preview
    from antislip_ros.core.tribology import TribologyGrid

    oil = {"mu_0": 0.08, "k_A": 0.5, "k_S": 0.1, "A": 0.4, "B": 0.6}
    grid = TribologyGrid(0.0, 1.0, P_NAMES, np.ones((2, 5)), patches=(
        {"start_m": 10.0, "length_m": 10.0, "edge_m": 1.0, **oil},
        {"start_m": 22.0, "length_m": 5.0, "edge_m": 1.0, **oil, "mu_0": 0.05},
        {"start_m": 50.0, "length_m": 2.0, "edge_m": 0.5, **oil}))
    x = np.array([[5.0, 15.0, 30.0, 60.0]])
    remaining, to_core, mu, cleaning, to_low_end, mu_after = Preview(
        grid, 1, 1e9, 0.1, 0.0, cleans=True).ahead(x, np.array([20.0]), np.full((1, 4), 6e4))
    # 15 m: in the stretch 9..28 m of the two touching patches, the lower (22 m) governs
    assert remaining.tolist() == [[0.0, 13.0, 0.0, 0.0]]
    assert to_core.tolist() == [[5.0, 7.0, 20.0, np.inf]]
    assert mu[0, 1] < mu[0, 0] < 0.08 and mu[0, 3] == 1.0
    assert cleaning.tolist() == [[0.0, 1.0, 0.0, 0.0]]  # only the axle inside a stretch
    # the lowest patch ends with the stretch: nothing beyond it
    assert to_low_end.tolist() == remaining.tolist() and (mu_after == 1.0).all()
    # a low patch inside a higher one: its peak ends with it, the higher one's after it
    nested = TribologyGrid(0.0, 1.0, P_NAMES, np.ones((2, 5)), patches=(
        {"start_m": 10.0, "length_m": 30.0, "edge_m": 1.0, **oil, "mu_0": 0.2},
        {"start_m": 20.0, "length_m": 5.0, "edge_m": 1.0, **oil, "mu_0": 0.05}))
    remaining, to_core, mu, _, to_low_end, mu_after = Preview(
        nested, 1, 1e9, 0.1, 0.0, True).ahead(np.array([[15.0, 22.0, 30.0, 45.0]]),
                                              np.array([20.0]), np.full((1, 4), 6e4))
    assert remaining.tolist() == [[26.0, 19.0, 11.0, 0.0]]
    assert to_low_end.tolist() == [[11.0, 4.0, 11.0, 0.0]]
    assert to_core.tolist() == [[5.0, -2.0, -20.0, np.inf]]
    assert mu[0, 0] < mu_after[0, 0] == mu[0, 2] < 1.0 and mu_after[0, 2:].tolist() == [1, 1]
    inside = np.array([[15.0, 15.5, 16.0, 16.5]])
    for cleans, flags in ((True, [1.0, 1.0, 1.0, 0.0]), (False, [0.0] * 4)):
        got = Preview(grid, 1, 1e9, 0.1, 0.0, cleans=cleans).ahead(inside, np.array([20.0]),
                                                              np.full((1, 4), 6e4))[3]
        assert got.tolist() == [flags]  # the last axle has none behind it
