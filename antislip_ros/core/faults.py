"""Faults the plant injects (scenario section ``faults``): per axle, from a time or a position.

A fault is ``{kind: KIND, axle: N}`` with its onset, ``t_s`` (simulated time) or ``x_m`` (the car
body's position, 0 where braking starts); without either it acts from the start. It acts from
the first control instant at or after its onset, in every transport alike: the lock-step order
(:func:`.lockstep.run_lockstep`) asks :meth:`Faults.sense` for what the units read at each
instant, so the graph's plant and the in-process loop inject it at the same step. The kinds
(:data:`KINDS`):

- ``speed_sensor_loss``: the axle's wheel-speed sensor gives no reading. The units read NaN for
  that axle's wheel speed, creepage and angular acceleration (the contract's invalid
  measurement: a unit's sensor supervision tells a dead sensor input, no pulses or an open
  circuit, from a wheel at rest, so the loss reaches its law as no reading, not as a speed of
  0). The reaction expected: the unit stops controlling that axle
  and brakes it at ``p_h``, without WSP, for the rest of the stop. The core's controller does so
  from the first sample (its fail-safe on an invalid input, counted in ``invalid_inputs``); its
  estimator leaves the wheel out of the reference speed. The coach, the KPIs and the trace keep
  the true values.
- ``stuck_valve``: the axle's WSP valve neither vents nor fills: its cylinder pressure stays at
  its value at the onset whatever the commands and ``p_h``, and the pads brake at it. No
  reaction of the unit can change it; the other axles keep their WSP.

The whole-stop kernel (:mod:`.whole_stop`) carries no faults: a scenario with faults runs the
Python loop. A fault's onset per run and, for a lost sensor, the unit's reaction (the time from
the onset until its axle is braked at ``p_h`` for the rest of the stop) are in
:meth:`Faults.report`.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from .params import ParameterError, Spec, check, key_names, short
from .pneumatics import DEMAND_TIME_TOLERANCE_S
from .valves import REDUCTION_TOLERANCE

KINDS = {
    "speed_sensor_loss": "the axle's wheel-speed sensor gives no reading (NaN); the unit is "
                         "expected to brake the axle at p_h without WSP",
    "stuck_valve": "the axle's WSP valve neither vents nor fills: the cylinder pressure stays at "
                   "its value at the onset",
}
"""Fault kinds of the scenario section ``faults``, with what they do."""

FAULT_SPECS = {
    "axle": Spec("1", 1, 1, 4, "any axle, 1..4 in the running direction",
                 "axle of the fault", integer=True),
    "t_s": Spec("s", 0.0, 0.0, 1200.0, "simulated time, 0 when the run starts",
                "simulated time from which the fault acts"),
    "x_m": Spec("m", 0.0, 0.0, 20000.0, "the car body's track position, 0 where braking starts",
                "car-body position from which the fault acts"),
}
"""The numbers of a fault; a fault gives ``t_s`` or ``x_m``, not both (neither: from t = 0)."""
MAX_FAULTS = 16


def validate(items) -> tuple:
    """The ``faults`` of a scenario as a tuple of dicts ``{kind, axle, t_s | x_m}``; a
    :class:`ParameterError` of one line for anything else."""
    if items is None:
        return ()
    if not isinstance(items, (list, tuple)):
        raise ParameterError(f"faults: expected a list of faults, got {type(items).__name__}")
    if len(items) > MAX_FAULTS:
        raise ParameterError(f"faults: {len(items)} faults, at most {MAX_FAULTS}")
    return tuple(check_fault(f"faults[{i}]", item) for i, item in enumerate(items))


def check_fault(name: str, item) -> dict:
    """One fault ``{kind, axle, t_s | x_m}`` checked (``name`` the errors' prefix)."""
    if not isinstance(item, Mapping):
        raise ParameterError(f"{name}: expected {{kind: KIND, axle: N, t_s: S or x_m: M}}, got "
                             f"{short(item)}")
    item = dict(item)
    kind = item.pop("kind", None)
    if kind not in KINDS:
        raise ParameterError(f"{name}.kind: {short(kind)} is not one of {', '.join(KINDS)}")
    unknown = set(item) - set(FAULT_SPECS)
    if unknown:
        raise ParameterError(f"{name}: unknown key(s) {key_names(unknown)}; allowed: kind, "
                             f"{key_names(FAULT_SPECS)}")
    if "axle" not in item:
        raise ParameterError(f"{name}: no axle (1..4)")
    if "t_s" in item and "x_m" in item:
        raise ParameterError(f"{name}: give t_s or x_m, not both")
    return {"kind": kind, **{k: check(f"{name}.{k}", v, FAULT_SPECS[k]) for k, v in item.items()}}


def onset_text(fault: Mapping) -> str:
    """Where ``fault`` starts: ``t = 2 s``, ``x = 30 m``."""
    return f"x = {fault['x_m']:g} m" if "x_m" in fault else f"t = {fault.get('t_s', 0.0):g} s"


class Faults:
    """The faults of a batch of ``n_runs`` coaches: their onsets per run (latched), the lost
    sensors and the stuck valves (the coach's ``stuck`` state, which its kernel reads)."""

    def __init__(self, faults: tuple, n_runs: int, stuck: np.ndarray):
        self.faults = tuple(faults)
        self.stuck = stuck
        """(runs, 4): 1.0 where the valve is stuck; a view of the coach's state."""
        self.onset_t = np.full((len(self.faults), n_runs), np.nan)
        self.onset_x = np.full((len(self.faults), n_runs), np.nan)
        self.lost = np.zeros(stuck.shape, bool)
        self.last_wsp_t = np.full((len(self.faults), n_runs), np.nan)
        """Per lost sensor: the last instant after its onset at which its axle's command was
        below ``p_h`` (the unit still controlled it)."""
        self.dt = 0.0

    def sense(self, obs):
        """``obs`` as the units read it (the lost sensors' readings NaN); latches the onsets
        reached at this instant and sticks their valves. Without faults ``obs`` itself."""
        if not self.faults:
            return obs
        for i, fault in enumerate(self.faults):
            on = (obs.x >= fault["x_m"] if "x_m" in fault
                  else np.full(obs.x.shape,
                               obs.t >= fault.get("t_s", 0.0) - DEMAND_TIME_TOLERANCE_S))
            new = on & np.isnan(self.onset_t[i])
            self.onset_t[i, new] = obs.t
            self.onset_x[i, new] = obs.x[new]
            active = ~np.isnan(self.onset_t[i])
            axle = fault["axle"] - 1
            if fault["kind"] == "stuck_valve":
                self.stuck[active, axle] = 1.0
            else:
                self.lost[active, axle] = True
        if not self.lost.any():
            return obs
        return dataclasses.replace(obs, **{f: np.where(self.lost, np.nan, getattr(obs, f))
                                           for f in ("omega", "creepage", "ang_acc")})

    def account(self, t: float, command: np.ndarray, p_h: np.ndarray, dt: float) -> None:
        """Note, per lost sensor, whether the unit still reduced its axle's pressure at ``t``."""
        self.dt = dt
        for i, fault in enumerate(self.faults):
            if fault["kind"] != "speed_sensor_loss":
                continue
            axle = fault["axle"] - 1
            reducing = (~np.isnan(self.onset_t[i])
                        & (command[:, axle] < np.asarray(p_h) - REDUCTION_TOLERANCE))
            self.last_wsp_t[i, reducing] = t

    def report(self, run: int = 0) -> list[dict]:
        """Each fault of run ``run``: kind, axle, its onset as given, whether it acted, the
        time and position it started at, and for a lost sensor ``reaction_s``, the time from
        the onset until the unit's last command below ``p_h`` plus a period (0: none after the
        onset)."""
        out = []
        for i, fault in enumerate(self.faults):
            t0 = self.onset_t[i, run]
            row = {"kind": fault["kind"], "axle": fault["axle"], "from": onset_text(fault),
                   "active": bool(np.isfinite(t0)),
                   "onset_t_s": float(t0) if np.isfinite(t0) else None,
                   "onset_x_m": float(self.onset_x[i, run]) if np.isfinite(t0) else None}
            if fault["kind"] == "speed_sensor_loss" and np.isfinite(t0):
                last = self.last_wsp_t[i, run]
                row["reaction_s"] = 0.0 if np.isnan(last) else float(last + self.dt - t0)
            out.append(row)
        return out
