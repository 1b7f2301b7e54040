"""The in-process simulation: the node graph's lock-step protocol as plain function calls.

One control period k (``/work/shared/DESIGN.md``): the plant's observation at ``t_k``; the
distributor pressure ``p_h(t_k)``; every axle controller's command from its inputs; the plant
advances to ``t_{k+1}`` with the valves driving each cylinder toward its command, never above
``p_h``; the distributor advances toward the brake demand. The plant node, the distributor node and
the controller nodes call exactly these core functions in the same order.
"""
from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .control import AxleController
from .estimator import ReferenceSpeedEstimator
from .kpi import KpiAccumulator
from .pneumatics import DistributorValve, demand_started
from .scenario import Scenario
from .tribology import realise
from .vehicle import Coach

TRACE_FIELDS = ("x", "v", "omega", "creepage", "ang_acc", "p_cyl", "axle_x", "mu_used", "mu_peak",
                "nu_peak", "locked")


@dataclass
class Result:
    """KPIs (one dict per run), and for recorded runs the time series at the control period."""

    kpis: list
    energy: dict
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trace: dict = field(default_factory=dict)


def demand(scenario: Scenario, t: float) -> float:
    """The brake demand [Pa] at time ``t``: a step to ``demand_pressure`` at ``demand_start``."""
    run = scenario.run
    return run["demand_pressure"] if demand_started(t, run["demand_start"]) else 0.0


def make_controller(scenario: Scenario, shape) -> AxleController:
    c = scenario.control
    return AxleController(c["strategy"], c["q"], scenario.run["dt"], shape, c["safety_timer_s"])


def make_estimator(scenario: Scenario, n_runs: int) -> ReferenceSpeedEstimator:
    return ReferenceSpeedEstimator(dt=scenario.run["dt"], shape=(n_runs, 4), **scenario.control["estimator"])


def simulate(scenario: Scenario, seeds=None, record: bool = False, clean_rail: bool = True,
             progress=None, workers: int = 1) -> Result:
    """Run the stop for every seed in ``seeds`` (default: the scenario's seed) as one batch.

    ``record`` keeps the time series (memory grows with runs x steps); ``clean_rail`` adds the
    same stop without the contaminated patches for the extension figures; ``progress(k, steps)``
    is called every 100 control periods; ``workers`` > 1 splits the batch over that many
    processes (the runs are independent, so the figures are the same).
    """
    seeds = [scenario.run["seed"]] if seeds is None else [int(s) for s in seeds]
    if workers > 1 and len(seeds) > 1:
        if record:
            raise ValueError("simulate: record=True needs workers=1")
        chunks = [list(c) for c in np.array_split(seeds, min(workers, len(seeds)))]
        with ProcessPoolExecutor(len(chunks), mp_context=multiprocessing.get_context("fork")) as pool:
            parts = list(pool.map(_batch, [scenario] * len(chunks), chunks, [False] * len(chunks),
                                  [clean_rail] * len(chunks)))
        return Result([k for p in parts for k in p.kpis],
                      {k: np.concatenate([p.energy[k] for p in parts]) for k in parts[0].energy})
    return _batch(scenario, seeds, record, clean_rail, progress)


def _batch(scenario, seeds, record, clean_rail, progress=None) -> Result:
    result, acc = _run(scenario, seeds, record, progress)
    clean_distance = None
    if clean_rail:
        _, clean = _run(scenario.replace(patches=[]), seeds, False, None)
        clean_distance = [k["stopping_distance_m"] for k in clean.result()]
    result.kpis = _labelled(acc, scenario, seeds, clean_distance)
    return result


def _labelled(acc, scenario, seeds, clean_distance=None):
    rows = acc.result({"strategy": scenario.strategy, "measurement": scenario.control["measurement"]},
                      clean_distance)
    for row, seed in zip(rows, seeds):
        row["seed"] = seed
    return rows


def _run(scenario: Scenario, seeds, record, progress):
    """One batch of the stop; returns the unlabelled Result and the KPI accumulator."""
    n = len(seeds)
    run = scenario.run
    dt = run["dt"]
    coach = Coach(scenario, realise(scenario.track, scenario.patches, seeds), seeds)
    distributor = DistributorValve(scenario.distributor, (n,))
    controller = make_controller(scenario, (n, 4))
    estimator = make_estimator(scenario, n) if scenario.control["measurement"] == "estimated" else None
    acc = KpiAccumulator(n, dt, scenario.cylinder["volume"], run["demand_start"])
    steps = int(np.ceil(run["max_time"] / dt))
    times, rows = [], []
    for k in range(steps + 1):
        obs = coach.observe()
        p_h = distributor.p_h
        if estimator is None:
            nu, eps = obs.creepage, obs.ang_acc
        else:
            nu, eps, _ = estimator.step(obs.omega)
        command = controller.step(nu, eps, p_h, nu_peak=obs.nu_peak, mu_peak=obs.mu_peak)
        acc.update(obs, command, p_h)
        if record:
            times.append(obs.t)
            rows.append({**{f: getattr(obs, f) for f in TRACE_FIELDS}, "p_cmd": command, "p_h": p_h.copy()})
        if obs.stopped.all() or k == steps:
            break
        coach.advance(command, p_h, dt)
        distributor.step(demand(scenario, k * dt), dt)
        if progress is not None and k % 100 == 0:
            progress(k, steps)
    energy = {**coach.energy, "initial_kinetic": coach.initial_kinetic, "kinetic": coach.kinetic_energy(),
              "spring": coach.spring_energy(), "vented_free_air_l": coach.cylinders.vented_free_air_l.sum(1)}
    trace = {f: np.stack([r[f] for r in rows], axis=1) for f in rows[0]} if record else {}
    return Result([], energy, np.asarray(times), trace), acc
