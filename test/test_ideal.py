"""The ``ideal`` strategy, a bound no device reaches: it never locks a wheel above 1 m/s, its
creepage comes back to the local peak's, and it stops at least as short as every device
strategy on every shipped scenario (the core, a few seeds)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from antislip_ros.core import control
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate

SCENARIOS = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "antislip_ros"
                                    / "scenarios").glob("*.yaml"))
SEEDS = [1, 2, 3]
DEVICES = [s for s in control.STRATEGIES if s not in ("none", "ideal")]
MOVING = 1.0
"""Locks and creepage are judged above this speed [m/s]; below it creepage is referred to the
regularised speed and every strategy's wheels stop together with the coach."""
TOLERANCE = 0.03
"""Creepage [1] beyond the target that the tracker's feedback may leave while it tracks."""
SETTLE_S = 1.0
"""Time [s] the wheel may take back to the target after it enters lower adhesion at full
pressure: no bound without preview avoids that dive (the cylinder vents at a finite rate)."""


def stops(scenario: str, strategy: str, record: bool = False):
    base = load_scenario(scenario)
    return simulate(base.replace(control={"strategy": strategy, "q": {}, "measurement": "true"}),
                    SEEDS, record=record, clean_rail=False)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_ideal_keeps_the_wheels_at_the_peak_and_never_locks_them(scenario):
    result = stops(scenario, "ideal", record=True)
    trace, moving = result.trace, result.trace["v"][..., None] > MOVING
    assert not (trace["locked"] & moving).any()
    k_target = control.default_q("ideal")["k_target"]
    beyond = moving & (np.abs(trace["creepage"]) > k_target * np.abs(trace["nu_peak"])
                       + TOLERANCE)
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
    """Seed by seed on the scenarios of fixed patches; on random_contamination, whose drawn
    patches a peak tracker without preview enters at full pressure, in the mean."""
    ideal = np.array([k["stopping_distance_m"] for k in stops(scenario, "ideal").kpis])
    for strategy in DEVICES:
        other = np.array([k["stopping_distance_m"] for k in stops(scenario, strategy).kpis])
        if scenario == "random_contamination":
            assert ideal.mean() <= other.mean(), (strategy, ideal, other)
        else:
            assert (ideal <= other + 1e-6).all(), (strategy, ideal, other)
