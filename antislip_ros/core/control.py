"""The anti-slip device of the paper, section 3, one per wheelset; pressures in Pa.

:class:`AxleController` steps the strategy records of :mod:`.strategies` once per control period
and adds what every device has whatever its strategy: fail-safe on invalid measurements and a
safety timer on continuous venting. The strategy names, parameter tables and checks are
re-exported here.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .params import BAR, Spec, check
from .strategies import (
    DEFAULT_STRATEGY,
    P_FULL,
    REGISTRY,
    STRATEGIES,
    Period,
    Strategy,
    default_q,
    q_specs,
    strategy,
    validate_q,
)

__all__ = ["CONTROLLER_SPECS", "DEFAULT_STRATEGY", "P_FULL", "REDUCTION_TOLERANCE",
           "STRATEGIES", "AxleController", "Strategy", "default_q", "q_specs", "strategy",
           "validate_q"]

CONTROLLER_SPECS = {
    "safety_timer_s": Spec("s", 7.0, 0.1, 120.0,
                           "Open Rails locks a dump valve out after 7 s of continuous venting "
                           "until standstill; EN 15595:2018 5.1.4 has a normative WSP watchdog "
                           "clause whose value was not available",
                           "longest continuous pressure reduction"),
    "dt": Spec("s", 0.01, 1e-4, 1.0, "10 ms, a common WSP control period (typical)",
               "control period"),
}
REDUCTION_TOLERANCE = 0.01 * BAR
"""A command this far [Pa] or more below ``p_h`` counts as a reduction for the safety timer."""


class AxleController:
    """One controller per element of ``shape`` (e.g. ``(runs, 4)``), stepped once per period.

    Safety timer: an element that commands a reduction (at least ``REDUCTION_TOLERANCE`` below
    ``p_h``) for more than ``safety_timer_s`` without a break is locked out and commands ``p_h``
    until :meth:`reset` (the owner calls it at standstill or for a new run). A non-finite input
    or a negative ``p_h`` is no valid measurement: that element commands ``p_h`` (or ``P_FULL``
    when ``p_h`` itself is not finite), keeps its state and counts it in ``invalid_inputs``.
    """

    def __init__(self, strategy: str, q: Mapping | None = None, dt: float = 0.01, shape=(1,),
                 safety_timer_s: float = CONTROLLER_SPECS["safety_timer_s"].default):
        self.q = validate_q(strategy, q)
        self.strategy = strategy
        self.record: Strategy = REGISTRY[strategy]
        self.dt = check("control.dt", dt, CONTROLLER_SPECS["dt"])
        self.safety_timer_s = check("control.safety_timer_s", safety_timer_s,
                                    CONTROLLER_SPECS["safety_timer_s"])
        self.shape = tuple(np.zeros(shape).shape)
        self._lockout_steps = int(round(self.safety_timer_s / self.dt))
        self.reset()

    def reset(self) -> None:
        """Clear held reductions, safety-timer state, lock-outs and the invalid-input counts."""
        self.reduction = np.zeros(self.shape)
        """Held reduction [Pa] of a stateful strategy; it commands ``max(0, p_h - reduction)``."""
        self.venting_steps = np.zeros(self.shape, dtype=np.int64)
        self.locked_out = np.zeros(self.shape, dtype=bool)
        self.invalid_inputs = np.zeros(self.shape, dtype=np.int64)

    @property
    def venting_time(self) -> np.ndarray:
        """Time [s] of the current uninterrupted reduction, per element."""
        return self.venting_steps * self.dt

    def _input(self, name, x):
        try:
            return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), self.shape))
        except ValueError:
            raise ValueError(f"{name}: shape {np.shape(x)} does not fit the controller's "
                             f"{self.shape}") from None

    def step(self, creepage, ang_acc, p_h, nu_peak=None, mu_peak=None) -> np.ndarray:
        """Commanded cylinder pressure [Pa] for this period. ``p_h`` may be shaped ``shape[:-1]``
        (one distributor per run). A strategy that ``needs_peak`` needs ``nu_peak`` and
        ``mu_peak``; the others ignore them."""
        p_h = np.asarray(p_h, dtype=float)
        if len(self.shape) > 1 and p_h.ndim and p_h.shape == self.shape[:-1]:
            p_h = p_h[..., None]
        p_h = self._input("p_h", p_h)
        nu, eps = self._input("creepage", creepage), self._input("ang_acc", ang_acc)
        valid = np.isfinite(nu) & np.isfinite(eps) & np.isfinite(p_h) & (p_h >= 0.0)
        peak = {}
        if self.record.needs_peak:
            if nu_peak is None or mu_peak is None:
                raise ValueError(f"the {self.strategy} strategy needs nu_peak and mu_peak")
            nu_peak, mu_peak = self._input("nu_peak", nu_peak), self._input("mu_peak", mu_peak)
            valid &= np.isfinite(nu_peak) & np.isfinite(mu_peak)
            peak = {"nu_peak": np.where(valid, nu_peak, -1.0),
                    "mu_peak": np.where(valid, mu_peak, 0.0)}
        nu, eps = np.where(valid, nu, 0.0), np.where(valid, eps, 0.0)
        fail_safe = np.where(np.isfinite(p_h), np.maximum(p_h, 0.0), P_FULL)
        p_ok = np.where(valid, p_h, 0.0)
        command = np.where(valid, self._command(Period(nu, eps, p_ok, self.reduction, self.dt,
                                                       **peak), valid), fail_safe)

        reducing = valid & ~self.locked_out & (command < p_ok - REDUCTION_TOLERANCE)
        self.venting_steps = np.where(reducing, self.venting_steps + 1, 0)
        self.locked_out = self.locked_out | (self.venting_steps > self._lockout_steps)
        self.invalid_inputs = self.invalid_inputs + ~valid
        return np.where(self.locked_out, fail_safe, command)

    def _command(self, x: Period, valid):
        """The record's command; a stateful one first steps the held reduction of every valid
        element that is not locked out."""
        if self.record.stateful:
            active = valid & ~self.locked_out
            self.reduction = np.where(active, self.record.step(x, self.q), self.reduction)
            x = x._replace(held=self.reduction)
        return self.record.command(x, self.q)
