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
- ``state_delay``: the axle's part of the state is ``periods`` control periods late. From the
  onset, the state stamped ``t_k`` carries for that axle its readings of step ``max(k - periods,
  0)``: wheel speed, creepage, angular acceleration, cylinder pressure, adhesion peak and
  ``p_h``. The axle's unit (with ``measurement: true``, whose inputs are its own axle's) thus
  computes its command of step k from the state of step k - periods; with ``estimated`` every
  unit reads that axle's late wheel speed.
- ``state_drop``: the axle's unit does not get the state of some steps: from the onset, the
  ``every``-th, 2 ``every``-th ... state (``every: 1``: each one), while ``t < onset +
  duration_s``. The unit then neither steps nor answers; the plant does not wait for it and
  holds the axle's previous command (zero-order hold, as in real time; ``p_h`` before its first
  one). The graph's plant withholds that axle's cylinder pressure, without which its unit does
  not answer.

An axle takes at most one ``state_*`` fault. The whole-stop kernel (:mod:`.whole_stop`) carries
no faults: a scenario with faults runs the Python loop. A fault's onset per run and, for a lost
sensor, the unit's reaction (the time from the onset until its axle is braked at ``p_h`` for the
rest of the stop), for a dropped state the count of states dropped, are in :meth:`Faults.report`.
"""
from __future__ import annotations

import dataclasses
from collections import deque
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
    "state_delay": "the axle's part of the state (wheel speed, creepage, angular acceleration, "
                   "cylinder pressure, adhesion peak, p_h) is `periods` control periods late: at "
                   "step k it is that of step k - periods (step 0 before it)",
    "state_drop": "the axle's unit does not get the `every`-th state from the onset on (1: each "
                  "one) while within `duration_s` of it; it does not answer them and the plant "
                  "holds the axle's previous command (p_h before the first)",
}
"""Fault kinds of the scenario section ``faults``, with what they do."""

_TEST_VALUE = "a test setting, not from a standard"
FAULT_SPECS = {
    "axle": Spec("1", 1, 1, 4, "any axle, 1..4 in the running direction",
                 "axle of the fault", integer=True),
    "t_s": Spec("s", 0.0, 0.0, 1200.0, "simulated time, 0 when the run starts",
                "simulated time from which the fault acts"),
    "x_m": Spec("m", 0.0, 0.0, 20000.0, "the car body's track position, 0 where braking starts",
                "car-body position from which the fault acts"),
    "periods": Spec("1", 1, 1, 100, f"{_TEST_VALUE}; up to 100 periods (1 s at 10 ms)",
                    "state_delay only: control periods the axle's state is late", integer=True),
    "every": Spec("1", 1, 1, 1000, _TEST_VALUE,
                  "state_drop only: every how many states one is dropped (1: all)",
                  integer=True),
    "duration_s": Spec("s", 1200.0, 0.001, 1200.0, f"{_TEST_VALUE}; 1200 s: to the end of any "
                       "stop", "state_drop only: simulated time from the onset the drop lasts"),
}
"""The numbers of a fault; a fault gives ``t_s`` or ``x_m``, not both (neither: from t = 0),
and the keys of its kind (:data:`KIND_KEYS`, their defaults filled in)."""
KIND_KEYS = {"speed_sensor_loss": (), "stuck_valve": (), "state_delay": ("periods",),
             "state_drop": ("every", "duration_s")}
"""The keys each kind takes besides ``axle``, ``t_s`` and ``x_m``."""
STATE_KINDS = ("state_delay", "state_drop")
MAX_FAULTS = 16
_DELAYED = ("omega", "creepage", "ang_acc", "p_cyl", "nu_peak", "mu_peak")
"""The axle's readings a late state carries from its step."""


def validate(items) -> tuple:
    """The ``faults`` of a scenario as a tuple of dicts ``{kind, axle, t_s | x_m, ...}``; a
    :class:`ParameterError` of one line for anything else."""
    if items is None:
        return ()
    if not isinstance(items, (list, tuple)):
        raise ParameterError(f"faults: expected a list of faults, got {type(items).__name__}")
    if len(items) > MAX_FAULTS:
        raise ParameterError(f"faults: {len(items)} faults, at most {MAX_FAULTS}")
    out = tuple(check_fault(f"faults[{i}]", item) for i, item in enumerate(items))
    state = {}
    for i, fault in enumerate(out):
        if fault["kind"] in STATE_KINDS:
            if fault["axle"] in state:
                raise ParameterError(f"faults[{i}]: axle {fault['axle']} has a state fault "
                                     f"already (faults[{state[fault['axle']]}])")
            state[fault["axle"]] = i
    return out


def check_fault(name: str, item) -> dict:
    """One fault ``{kind, axle, t_s | x_m, ...}`` checked (``name`` the errors' prefix), the
    defaults of its kind's keys filled in."""
    if not isinstance(item, Mapping):
        raise ParameterError(f"{name}: expected {{kind: KIND, axle: N, t_s: S or x_m: M}}, got "
                             f"{short(item)}")
    item = dict(item)
    kind = item.pop("kind", None)
    if kind not in KINDS:
        raise ParameterError(f"{name}.kind: {short(kind)} is not one of {', '.join(KINDS)}")
    allowed = ("axle", "t_s", "x_m", *KIND_KEYS[kind])
    unknown = set(item) - set(allowed)
    if unknown:
        raise ParameterError(f"{name}: unknown key(s) {key_names(unknown)} for {kind}; "
                             f"allowed: kind, {key_names(allowed)}")
    if "axle" not in item:
        raise ParameterError(f"{name}: no axle (1..4)")
    if "t_s" in item and "x_m" in item:
        raise ParameterError(f"{name}: give t_s or x_m, not both")
    item = {**item, **{k: FAULT_SPECS[k].default for k in KIND_KEYS[kind] if k not in item}}
    return {"kind": kind, **{k: check(f"{name}.{k}", v, FAULT_SPECS[k]) for k, v in item.items()}}


def onset_text(fault: Mapping) -> str:
    """Where ``fault`` starts: ``t = 2 s``, ``x = 30 m``."""
    return f"x = {fault['x_m']:g} m" if "x_m" in fault else f"t = {fault.get('t_s', 0.0):g} s"


def stepped_except(step, state, mask):
    """``step()``, whose result it returns, with the elements of ``state`` (arrays ``step``
    updates in place, first axis as ``mask``) that ``mask`` selects kept as they were: a unit
    that does not get this step's state does not step."""
    kept = [a[mask] for a in state]
    out = step()
    for a, before in zip(state, kept, strict=True):
        a[mask] = before
    return out


class Faults:
    """The faults of a batch of ``n_runs`` coaches: their onsets per run (latched), the lost
    sensors, the stuck valves (the coach's ``stuck`` state, which its kernel reads), the late
    and the dropped states."""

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
        self.drops = any(f["kind"] == "state_drop" for f in self.faults)
        """Whether a state may be dropped: each sensed observation then says to whom
        (``withheld``)."""
        self.states = np.zeros((len(self.faults), n_runs), dtype=np.int64)
        """Per fault: the states since its onset, this instant's included."""
        self.dropped = np.zeros((len(self.faults), n_runs), dtype=np.int64)
        late = [f["periods"] for f in self.faults if f["kind"] == "state_delay"]
        self.delayed = bool(late)
        """Whether a state is late: each observation then carries its adhesion peak."""
        self._past = deque(maxlen=max(late, default=0) + 1)
        """The observations and ``p_h`` of the last steps, for the late states."""

    def sense(self, obs, p_h: np.ndarray):
        """``(obs, p_h)`` as the units read them at this instant (the lost sensors' readings
        NaN, the late states' readings of their step, ``p_h`` then per axle); latches the
        onsets reached, sticks their valves and marks the dropped states (``withheld``).
        Without faults ``(obs, p_h)`` themselves."""
        if not self.faults:
            return obs, p_h
        if self.delayed:
            self._past.append((obs, np.array(p_h, dtype=float)))
        readings, p_read = {}, p_h
        if self.drops:
            readings["withheld"] = np.zeros(self.lost.shape, bool)
        for i, fault in enumerate(self.faults):
            on = (obs.x >= fault["x_m"] if "x_m" in fault
                  else np.full(obs.x.shape,
                               obs.t >= fault.get("t_s", 0.0) - DEMAND_TIME_TOLERANCE_S))
            new = on & np.isnan(self.onset_t[i])
            self.onset_t[i, new] = obs.t
            self.onset_x[i, new] = obs.x[new]
            active = ~np.isnan(self.onset_t[i])
            self.states[i, active] += 1
            axle, kind = fault["axle"] - 1, fault["kind"]
            if kind == "stuck_valve":
                self.stuck[active, axle] = 1.0
            elif kind == "speed_sensor_loss":
                self.lost[active, axle] = True
            elif kind == "state_drop":
                drop = (active & (self.states[i] % fault["every"] == 0)
                        & (obs.t < self.onset_t[i] + fault["duration_s"]
                           - DEMAND_TIME_TOLERANCE_S))
                readings["withheld"][drop, axle] = True
                self.dropped[i, drop & ~obs.stopped] += 1
            elif active.any():
                past, p_past = self._past[max(len(self._past) - 1 - fault["periods"], 0)]
                for f in _DELAYED:
                    value = readings.setdefault(f, getattr(obs, f).copy())
                    value[active, axle] = getattr(past, f)[active, axle]
                if p_read is p_h:
                    p_read = np.repeat(np.asarray(p_h, dtype=float)[:, None], 4, axis=1)
                p_read[active, axle] = p_past[active]
        if self.lost.any():
            for f in ("omega", "creepage", "ang_acc"):
                readings[f] = np.where(self.lost, np.nan, readings.get(f, getattr(obs, f)))
        return (dataclasses.replace(obs, **readings) if readings else obs), p_read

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
        time and position it started at; for a lost sensor ``reaction_s``, the time from the
        onset until the unit's last command below ``p_h`` plus a period (0: none after the
        onset); for a late state its ``periods``; for a dropped one its ``every``,
        ``duration_s`` and the count of states ``dropped`` before standstill."""
        out = []
        for i, fault in enumerate(self.faults):
            t0 = self.onset_t[i, run]
            row = {"kind": fault["kind"], "axle": fault["axle"], "from": onset_text(fault),
                   "active": bool(np.isfinite(t0)),
                   "onset_t_s": float(t0) if np.isfinite(t0) else None,
                   "onset_x_m": float(self.onset_x[i, run]) if np.isfinite(t0) else None,
                   **{k: fault[k] for k in KIND_KEYS[fault["kind"]]}}
            if fault["kind"] == "speed_sensor_loss" and np.isfinite(t0):
                last = self.last_wsp_t[i, run]
                row["reaction_s"] = 0.0 if np.isnan(last) else float(last + self.dt - t0)
            if fault["kind"] == "state_drop":
                row["dropped"] = int(self.dropped[i, run])
            out.append(row)
        return out
