"""The order of one control period, written once for every transport.

Step k of the lock-step handshake (doc/reference/contract.md, rendered from
``msg_defs.contract.HANDSHAKE``):

1. observe the coach at ``t_k`` and take the distributor pressure ``p_h(t_k)``; the units read
   both with the scenario's faults (:meth:`.faults.Faults.sense`);
2. send the state, then the brake demand of step k (it does not depend on the commands, so the
   distributor computes ``p_h(t_{k+1})`` while the controllers answer);
3. while the controllers answer: account step k-1 (KPIs, outputs) and send what nobody waits for;
4. collect the commands stamped ``t_k``;
5. advance the coach to ``t_{k+1}``.

The in-process loop (:mod:`.simulate`) supplies a transport of function calls, the plant node one
of topics; both run :func:`run_lockstep`, which is why the graph equals the core bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .kpi import KpiAccumulator
from .pneumatics import demand_started
from .vehicle import Coach, Observation

TRACE_FIELDS = ("x", "v", "omega", "creepage", "ang_acc", "p_cyl", "axle_x", "mu_used", "mu_peak",
                "nu_peak", "locked")
"""Observation fields kept in a trace, besides ``p_cmd`` and ``p_h``."""


class Transport(Protocol):
    """How the step's messages travel: function calls in process, topics in the graph."""

    def wants_peak(self, k: int) -> bool:
        """Whether step k's state must carry the adhesion peak (a controller waits for it);
        asked once per step, before the observation."""

    def distributor_pressure(self, k: int) -> np.ndarray:
        """``p_h(t_k)`` [Pa] per run, once it is there."""

    def send_state(self, k: int, obs: Observation, p_h: np.ndarray) -> None:
        """The state of step k, to the controllers, as they read it: ``p_h`` per run, or per
        run and axle when a state is late (:mod:`.faults`); none to the units of the axles
        ``obs.withheld`` marks."""

    def send_demand(self, k: int, demand: float) -> None:
        """The brake demand of step k [Pa], from which the distributor computes p_h(t_{k+1})
        (the ``p_h`` of step k in hand stays as it is)."""

    def send_late(self, k: int, obs: Observation) -> None:
        """What only the recorder reads (``obs`` now holds the adhesion peak)."""

    def commands(self, k: int, obs: Observation, p_h: np.ndarray) -> np.ndarray:
        """The cylinder-pressure commands of step k [Pa], shaped (runs, 4), to the state the
        units read (as :meth:`send_state`'s)."""

    def outputs(self, k: int, obs: Observation, command: np.ndarray, p_h: np.ndarray) -> None:
        """Step k is accounted: its outputs (cylinder pressures, diagnostics, trace)."""


@dataclass
class Finish:
    """How a lock-step run ended: ``steps`` run, the last observation."""

    steps: int
    obs: Observation

    @property
    def reason(self) -> str:
        return "standstill" if self.obs.stopped.all() else "max_time"


def step_count(run: dict) -> int:
    """The index of the last control instant: ``ceil(max_time / dt)``."""
    return int(np.ceil(run["max_time"] / run["dt"]))


def brake_demand(run: dict, t: float) -> float:
    """The brake demand [Pa] at time ``t``: a step to ``demand_pressure`` at ``demand_start``."""
    return run["demand_pressure"] if demand_started(t, run["demand_start"]) else 0.0


def run_lockstep(coach: Coach, transport: Transport, run: dict, acc: KpiAccumulator) -> Finish:
    """Step ``coach`` until every run stands still or ``run.max_time``; KPIs go into ``acc``
    (the supply's at the end)."""
    dt, last = run["dt"], step_count(run)
    pending = None
    for k in range(last + 1):
        with_peak = transport.wants_peak(k) or coach.faults.delayed
        obs = coach.observe(with_peak=with_peak)
        p_h = transport.distributor_pressure(k)
        sensed, p_read = coach.faults.sense(obs, p_h)
        transport.send_state(k, sensed, p_read)
        transport.send_demand(k, brake_demand(run, k * dt))
        if pending is not None:
            _account(transport, acc, coach, dt, *pending)
        if not with_peak:
            coach.add_peak(obs)  # into the arrays ``sensed`` shares with ``obs``
        transport.send_late(k, sensed)
        command = transport.commands(k, sensed, p_read)
        pending = (k, obs, command, p_h)
        if obs.stopped.all() or k == last:
            break
        coach.advance(command, p_h, dt)
    _account(transport, acc, coach, dt, *pending)
    acc.end_supply(coach.supply_figures())
    return Finish(pending[0] + 1, pending[1])


def _account(transport, acc, coach, dt, k, obs, command, p_h) -> None:
    acc.update(obs, command, p_h)
    coach.faults.account(obs.t, command, p_h, dt)
    transport.outputs(k, obs, command, p_h)


class Trace:
    """The time series of a run at the control period: :data:`TRACE_FIELDS`, ``p_cmd``, ``p_h``."""

    def __init__(self):
        self.times: list[float] = []
        self.rows: list[dict] = []

    def append(self, obs: Observation, command: np.ndarray, p_h: np.ndarray) -> None:
        self.times.append(obs.t)
        self.rows.append({**{f: getattr(obs, f) for f in TRACE_FIELDS}, "p_cmd": command,
                          "p_h": np.array(p_h, dtype=float)})

    def arrays(self) -> tuple[np.ndarray, dict]:
        """``(t, {field: array shaped (runs, steps, ...)})``."""
        fields = {f: np.stack([r[f] for r in self.rows], axis=1) for f in self.rows[0]}
        return np.asarray(self.times), fields
