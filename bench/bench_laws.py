"""The device's cost per control period outside the coach: axle controllers, reference-speed
estimator and KPI accumulator, for N = 1 and 1000 runs.

The inputs are those of real stops: the default oil-spot stop of a few seeds is recorded once
(``simulate(record=True)``) and its observations are fed back period by period, tiled to N runs,
to a fresh controller (strategies of ``--strategies``, on the recorded creepage), estimator and KPI
accumulator, each timed alone. Each figure is the fastest of ``--repeat`` trials, in microseconds
per period.

    python bench/bench_laws.py [--sizes 1 1000] [--strategies root two_tact adaptive]
                               [--repeat 3]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from antislip_ros.core.scenario import load_scenario  # noqa: E402
from antislip_ros.core.simulate import (  # noqa: E402
    kpi_accumulator,
    make_controller,
    make_estimator,
    simulate,
)

RECORDED_SEEDS = [1, 2, 3, 4]


def periods(trace: dict, n: int) -> list[SimpleNamespace]:
    """The recorded periods tiled to ``n`` runs, with the attributes the KPIs read."""
    pick = np.resize(np.arange(len(RECORDED_SEEDS)), n)
    fields = {k: np.ascontiguousarray(v[pick]) for k, v in trace.items()}
    out = []
    for k in range(fields["v"].shape[1]):
        at = {name: np.ascontiguousarray(value[:, k]) for name, value in fields.items()}
        out.append(SimpleNamespace(
            **at, t=0.01 * k, wheel_load=np.full((n, 4), 117e3), stopped=np.abs(at["v"]) < 0.01,
            stop_time=np.full(n, np.nan), stop_x=np.full(n, np.nan)))
    return out


def fastest(step, repeat: int, *args) -> float:
    """The fastest of ``repeat`` trials of ``step(*args)``, in microseconds per period."""
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        calls = step(*args)
        best = min(best, (time.perf_counter() - start) / calls)
    return 1e6 * best


def estimate(scenario, n, obs) -> int:
    est = make_estimator(scenario, range(n))
    for o in obs:
        est.step(o.omega)
    return len(obs)


def accumulate(scenario, n, obs) -> int:
    acc = kpi_accumulator(scenario, n)
    for o in obs:
        acc.update(o, o.p_cmd, o.p_h)
    return len(obs)


def control(scenario, n, obs) -> int:
    ctl = make_controller(scenario, (n, 4))
    for o in obs:
        ctl.step(o.creepage, o.ang_acc, o.p_h, nu_peak=o.nu_peak, mu_peak=o.mu_peak,
                 p_cyl=o.p_cyl)
    return len(obs)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 1000])
    parser.add_argument("--strategies", nargs="+", default=["root", "two_tact", "adaptive"])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    scenario = load_scenario("oil_spot").replace(control={"measurement": "estimated"})
    trace = simulate(scenario, RECORDED_SEEDS, record=True, clean_rail=False).trace
    print("runs  part                       us/period")
    for n in args.sizes:
        obs = periods(trace, n)
        print(f"{n:5d} estimator                  "
              f"{fastest(estimate, args.repeat, scenario, n, obs):9.1f}")
        print(f"{n:5d} KPI accumulator            "
              f"{fastest(accumulate, args.repeat, scenario, n, obs):9.1f}")
        for name in args.strategies:
            one = scenario.with_strategy(name)
            print(f"{n:5d} controller {name:15s} "
                  f"{fastest(control, args.repeat, one, n, obs):9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
