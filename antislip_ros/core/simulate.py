"""The in-process simulation: the lock-step order of :mod:`.lockstep` over function calls.

The transport of this module steps the distributor valve, the estimator and the axle controllers
of a whole batch in process, the same core objects the graph's nodes step one by one.
"""
from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from . import whole_stop
from .control import AxleController
from .estimator import ReferenceSpeedEstimator
from .faults import stepped_except
from .kpi import KpiAccumulator
from .lockstep import Trace, run_lockstep, step_count
from .pneumatics import DistributorValve
from .preview import Preview
from .scenario import Scenario
from .strategies import strategy
from .tribology import realise
from .vehicle import Coach


@dataclass
class Result:
    """KPIs (one dict per run), and for recorded runs the time series at the control period."""

    kpis: list
    energy: dict
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trace: dict = field(default_factory=dict)
    faults: list = field(default_factory=list)
    """Per run, its faults' onsets and reactions (:meth:`.faults.Faults.report`)."""


def make_controller(scenario: Scenario, shape) -> AxleController:
    c = scenario.control
    return AxleController(c["strategy"], c["q"], scenario.run["dt"], shape, c["safety_timer_s"],
                          scenario.brake["return_pressure"])


def estimates(scenario: Scenario) -> bool:
    """Whether the controllers read estimated creepage: ``measurement: estimated``, unless the
    strategy takes the true creepage whatever the measurement (``ideal``, a bound)."""
    return (scenario.control["measurement"] == "estimated"
            and not strategy(scenario.strategy).reads_true_creepage)


def make_estimator(scenario: Scenario, seeds) -> ReferenceSpeedEstimator:
    """The estimator of a batch of runs of ``seeds``, whose sensor noise they fix."""
    return ReferenceSpeedEstimator(dt=scenario.run["dt"], shape=(len(seeds), 4), seeds=seeds,
                                   **scenario.control["estimator"])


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
        fork = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(len(chunks), mp_context=fork) as pool:
            parts = list(pool.map(_batch, [scenario] * len(chunks), chunks, [False] * len(chunks),
                                  [clean_rail] * len(chunks)))
        return Result([k for p in parts for k in p.kpis],
                      {k: np.concatenate([p.energy[k] for p in parts]) for k in parts[0].energy},
                      faults=[f for p in parts for f in p.faults])
    return _batch(scenario, seeds, record, clean_rail, progress)


def _batch(scenario, seeds, record, clean_rail, progress=None) -> Result:
    result, acc = _run(scenario, seeds, record, progress)
    clean = clean_rail_distance(scenario, seeds) if clean_rail else None
    result.kpis = kpi_rows(acc, scenario, seeds, clean)
    return result


def make_preview(coach, n: int) -> Preview:
    """The track ahead of ``n`` runs of ``coach`` for a strategy with preview (``ideal``)."""
    return Preview(coach.grid, n, coach.contact_stiffness, coach.v_min, coach.sliding_floor,
                   cleans=coach.cleaning is not None and coach.cleaning.max_cleaned > 0.0)


def clean_rail_distance(scenario: Scenario, seeds, compiled: bool = True) -> list[float]:
    """The stopping distance [m] of the same stops without the contaminated patches, the fixed
    and the drawn ones, and without faults; ``compiled`` as for :func:`_run` (the plant takes
    the loop it steps, so that its kernels are loaded before step 0)."""
    return clean_rail_distances([scenario], seeds, compiled)[0]


def clean_rail_distances(scenarios: list[Scenario], seeds,
                         compiled: bool = True) -> list[list[float]]:
    """:func:`clean_rail_distance` of each of ``scenarios``, stops that differ only in their
    controller (strategy, ``q``), from one stop where it can: the first scenario's controller
    drives it and the others' controllers answer the same observations beside it; one that
    commands differently at any step (a strategy that acts on clean rail) gets its own stop."""
    seeds = [int(s) for s in seeds]
    clean = [s.replace(patches=[], contamination={"rate_per_km": 0.0}, faults=[])
             for s in scenarios]
    shadows = [InProcess(s, seeds, False) for s in clean[1:]]
    _, acc = _run(clean[0], seeds, False, None, shadows, compiled)
    first = [k["stopping_distance_m"] for k in acc.result()]
    return [first] + [first if shadow.same else
                      [k["stopping_distance_m"]
                       for k in _run(s, seeds, False, None, compiled=compiled)[1].result()]
                      for s, shadow in zip(clean[1:], shadows, strict=True)]


def simulate_strategies(scenarios: list[Scenario], seeds) -> list[Result]:
    """``simulate(s, seeds)`` for each of ``scenarios``, stops that differ only in their
    controller: the same KPIs, with the clean-rail stops of :func:`clean_rail_distances`."""
    seeds = [int(s) for s in seeds]
    results = []
    for scenario, clean in zip(scenarios, clean_rail_distances(scenarios, seeds), strict=True):
        result, acc = _run(scenario, seeds, False, None)
        result.kpis = kpi_rows(acc, scenario, seeds, clean)
        results.append(result)
    return results


def kpi_rows(acc: KpiAccumulator, scenario: Scenario, seeds, clean_distance=None) -> list[dict]:
    """The KPIs of ``acc`` labelled with strategy, measurement and seed."""
    rows = acc.result({"strategy": scenario.strategy,
                       "measurement": scenario.control["measurement"]}, clean_distance)
    for row, seed in zip(rows, seeds, strict=True):
        row["seed"] = seed
    return rows


def kpi_accumulator(scenario: Scenario, n_runs: int) -> KpiAccumulator:
    run = scenario.run
    return KpiAccumulator(n_runs, run["dt"], scenario.cylinder["volume"], run["demand_start"])


class InProcess:
    """The transport of a batch in process: the controllers answer at once."""

    def __init__(self, scenario: Scenario, seeds, record: bool, progress=None):
        self.dt = scenario.run["dt"]
        self.steps = step_count(scenario.run)
        self.distributor = DistributorValve(scenario.distributor, (len(seeds),))
        self.controller = make_controller(scenario, (len(seeds), 4))
        self.estimator = make_estimator(scenario, seeds) if estimates(scenario) else None
        self.own_estimators = ({f["axle"] - 1: make_estimator(scenario, seeds)
                                for f in scenario.faults if f["kind"] == "state_drop"}
                               if self.estimator is not None else {})
        """Per axle whose states may be dropped: its unit's estimator, which steps only on the
        states it gets (the others' estimators step on every one)."""
        self.trace = Trace() if record else None
        self.progress = progress
        self.preview = None
        """The track ahead (:class:`.preview.Preview`) for a strategy that reads it."""
        self.same = True
        """As a shadow (:func:`_run`): whether every command so far equalled the driver's."""

    def wants_peak(self, k):
        return True

    def distributor_pressure(self, k):
        return self.distributor.p_h

    def send_state(self, k, obs, p_h):
        pass

    def send_late(self, k, obs):
        pass

    def commands(self, k, obs, p_h):
        dropped = obs.withheld
        nu, eps = self._measure(obs, dropped)
        ahead = (None if self.preview is None else
                 (*self.preview.ahead(obs.axle_x, obs.v, obs.wheel_load), obs.v))
        c = self.controller

        def step():
            return c.step(nu, eps, p_h, nu_peak=obs.nu_peak, mu_peak=obs.mu_peak,
                          p_cyl=obs.p_cyl, preview=ahead)
        if dropped is None or not dropped.any():
            return step()
        # a unit without this step's state neither steps nor answers: its previous command holds
        previous = c.last_command.copy()
        command = stepped_except(step, c.state_arrays, dropped.reshape(-1)).copy()
        c.last_command[dropped] = previous[dropped]
        p_axle = np.broadcast_to(np.reshape(p_h, (len(command), -1)), command.shape)
        return np.where(dropped, np.where(np.isfinite(previous), previous, p_axle), command)

    def _measure(self, obs, dropped):
        """The units' creepage and angular acceleration: the plant's, or each unit's estimate."""
        if self.estimator is None:
            return obs.creepage, obs.ang_acc
        nu, eps, _ = self.estimator.step(obs.omega)
        for axle, own in self.own_estimators.items():
            mine, mine_eps, _ = stepped_except(lambda own=own: own.step(obs.omega),
                                               own.state_arrays, dropped[:, axle])
            nu[:, axle], eps[:, axle] = mine[:, axle], mine_eps[:, axle]
        return nu, eps

    def send_demand(self, k, demand):
        self.distributor.step(demand, self.dt)

    def outputs(self, k, obs, command, p_h):
        if self.trace is not None:
            self.trace.append(obs, command, p_h)
        if self.progress is not None and k % 100 == 0:
            self.progress(k, self.steps)


class Shadowed(InProcess):
    """The in-process transport with ``shadows``, the transports of other controllers, asked for
    their commands on the same observations; a shadow whose command differs is dropped."""

    def __init__(self, scenario: Scenario, seeds, record: bool, progress, shadows):
        super().__init__(scenario, seeds, record, progress)
        self.shadows = list(shadows)

    def commands(self, k, obs, p_h):
        command = super().commands(k, obs, p_h)
        for shadow in [s for s in self.shadows if s.same]:
            shadow.same = np.array_equal(shadow.commands(k, obs, p_h), command)
        return command


def _run(scenario: Scenario, seeds, record, progress, shadows=(), compiled=True):
    """One batch of the stop; returns the unlabelled Result and the KPI accumulator.
    ``shadows``: transports of other controllers that answer beside it (:class:`Shadowed`);
    ``compiled``: in the whole-stop kernel where it covers the batch (:mod:`.whole_stop`), else
    the Python loop, the reference."""
    n = len(seeds)
    coach = Coach(scenario, realise(scenario.track, scenario.patches, seeds,
                                    scenario.contamination), seeds)
    transport = (Shadowed(scenario, seeds, record, progress, shadows) if shadows else
                 InProcess(scenario, seeds, record, progress))
    for t in (transport, *shadows):
        if t.controller.record.previews:
            t.preview = make_preview(coach, n)
    acc = kpi_accumulator(scenario, n)
    if compiled and whole_stop.covered(scenario, record, shadows):
        whole_stop.run_stop(coach, transport, scenario.run, acc, progress)
    else:
        run_lockstep(coach, transport, scenario.run, acc)
    energy = {**coach.energy, "initial_kinetic": coach.initial_kinetic,
              "kinetic": coach.kinetic_energy(), "spring": coach.spring_energy(),
              "vented_free_air_l": coach.cylinders.vented_free_air_l.sum(1)}
    faults = [coach.faults.report(r) for r in range(n)]
    if not record:
        return Result([], energy, faults=faults), acc
    t, trace = transport.trace.arrays()
    return Result([], energy, t, trace, faults), acc
