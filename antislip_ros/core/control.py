"""The anti-slip device of the paper, section 3, one per wheelset; pressures in Pa.

:class:`AxleController` steps the strategy records of :mod:`.strategies` once per control period
and adds what every device has whatever its strategy: fail-safe on invalid measurements, a
watchdog on time without effective braking, and for a strategy that observes its adhesion
(``OBSERVER_INPUTS``) the on-line adhesion observer. The strategy names, parameter tables and
checks are re-exported here.

Watchdog (the purpose of EN 15595:2018 5.1.4 as far as it could be established: the
standard's text was not available here, so the reading below is not verified against it): the
timer measures the time an axle goes without effective braking while its device reduces the
pressure, not the length of one unbroken vent. A period without effective braking is a command
below ``p_h`` that vents (below the measured cylinder pressure) or asks for no more than the
return-spring pressure (the pads do not clamp, whether the valves hold or vent); it counts the
timer up by one period. A period of the reduction that brakes (holding or refilling above the
return-spring pressure) counts it down by one, to no lower than zero, so a short hold between
vents does not reset it and the timer trips when the time without braking exceeds the time with
it by ``safety_timer_s``. It restarts when the device hands the axle back to the distributor (a
command of ``p_h``). Holding a steady reduced pressure that brakes, as a device does on long low
adhesion, runs it down; the other possible reading, "reducing or holding below p_h", would
switch the device off on every low-adhesion section longer than the timer. When the timer expires
the axle brakes plainly (commands ``p_h``) until :meth:`AxleController.reset` at standstill.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from . import valves
from .kernel import contiguous, entry, jit
from .params import Spec, check
from .strategies import (
    DEFAULT_STRATEGY,
    OBSERVER_INPUTS,
    P_FULL,
    REGISTRY,
    STRATEGIES,
    Strategy,
    default_q,
    maximum,
    minimum,
    q_specs,
    strategy,
    validate_q,
)
from .vehicle import BRAKE_SPECS

__all__ = ["CONTROLLER_SPECS", "DEFAULT_STRATEGY", "OBSERVER_INPUTS", "P_FULL",
           "REDUCTION_TOLERANCE", "STRATEGIES", "AdhesionObserver", "AxleController", "Strategy",
           "default_q", "q_specs", "strategy", "validate_q"]

CONTROLLER_SPECS = {
    "safety_timer_s": Spec("s", 7.0, 0.1, 120.0,
                           "Open Rails locks a dump valve out after 7 s of venting until "
                           "standstill; EN 15595:2018 5.1.4 has a normative WSP watchdog "
                           "clause whose text and value were not available (not verified)",
                           "largest excess of time without effective braking (venting, or at "
                           "most the return-spring pressure) over time braking, in one "
                           "reduction"),
    "dt": Spec("s", 0.01, 1e-4, 1.0, "10 ms, a common WSP control period (typical)",
               "control period"),
}
REDUCTION_TOLERANCE = valves.REDUCTION_TOLERANCE
"""A command this far [Pa] or more below ``p_h`` is a reduction, this far below the cylinder
pressure venting, and up to this far above the return-spring pressure no braking, for the
watchdog."""


@jit
def _observe(nu, eps, p_cyl, mu, mu_peak, nu_peak, moment_per_pa, return_pressure, inertia,
             wheel_radius, axle_load, alpha, decay):
    """One element of :class:`AdhesionObserver` that learns this period: ``(mu, mu_peak,
    nu_peak)`` after it."""
    moment = moment_per_pa * maximum(p_cyl - return_pressure, 0.0)
    raw = (moment + inertia * eps) / (wheel_radius * axle_load)
    mu = raw if np.isnan(mu) else mu + alpha * (raw - mu)
    decayed = mu_peak if nu < nu_peak else mu_peak * decay
    if mu >= decayed:
        return mu, mu, minimum(nu, 0.0)
    return mu, decayed, nu_peak


@jit
def _observe_all(nu, eps, p_cyl, update, mu, mu_peak, nu_peak, params):
    """:func:`_observe` on the ``update`` elements of flat arrays; the state in place."""
    moment_per_pa, return_pressure, inertia, wheel_radius, axle_load, alpha, decay = params
    for i in range(nu.size):
        if update[i]:
            mu[i], mu_peak[i], nu_peak[i] = _observe(
                nu[i], eps[i], p_cyl[i], mu[i], mu_peak[i], nu_peak[i], moment_per_pa,
                return_pressure, inertia, wheel_radius, axle_load, alpha, decay)


class AdhesionObserver:
    """The classic on-line adhesion observer of a wheelset, from what the device measures.

    The wheelset's rotation ``J eps = R F - M_f`` gives the adhesion it transmits,
    ``mu = (M_f + J eps) / (R Q)`` (``eps`` negative while decelerating), with the disc moment
    ``M_f`` known from the measured cylinder pressure through the brake rigging, ``R``, ``J``
    and the nominal axle load ``Q`` configured in the device (``q`` of the observing strategy).
    ``mu`` is low-pass filtered; the adhesion peak is taken as the largest filtered ``mu`` seen
    and the creepage where it was seen. While the wheel creeps less than at that peak the
    remembered peak decays with ``peak_memory``, so that the estimate follows falling adhesion;
    beyond it (on the falling branch) it is kept.
    """

    def __init__(self, q: Mapping, dt: float, shape):
        self.q = q
        self.params = (q["brake_moment_per_pa"], q["return_pressure"], q["inertia"],
                       q["wheel_radius"], q["axle_load"], dt / (q["mu_filter_time"] + dt),
                       float(np.exp(-dt / q["peak_memory"])))
        """What :func:`_observe` reads of ``q``; the filter factor and the decay per period."""
        self.shape = shape
        self.reset()

    def reset(self) -> None:
        self.mu = np.full(self.shape, np.nan)
        """Filtered adhesion estimate [1]; NaN before the first sample."""
        self.mu_peak = np.zeros(self.shape)
        self.nu_peak = np.zeros(self.shape)
        self.state = (self.mu.reshape(-1), self.mu_peak.reshape(-1), self.nu_peak.reshape(-1))
        """Flat views of ``mu``, ``mu_peak``, ``nu_peak``, which the kernels update in place."""

    def step(self, nu, eps, p_cyl, update):
        """``(nu_peak, mu_peak)`` estimated after this period; only ``update`` elements learn."""
        nu, eps, p_cyl = (_flat(x, float, self.shape) for x in (nu, eps, p_cyl))
        _observe_all(nu, eps, p_cyl, _flat(update, bool, self.shape), *self.state, self.params)
        return self.nu_peak.copy(), self.mu_peak.copy()


def _flat(x, dtype, shape):
    """``x`` broadcast to ``shape``, as a flat contiguous array of ``dtype``."""
    return contiguous(x, shape, dtype).reshape(-1)


@entry
def _prepare(nu, eps, p_h, per_run, p_cyl, nu_peak, mu_peak, needs_peak, observes, locked_out,
             observed, observer, valid, active, nu_ok, eps_ok, p_ok, fail_safe, nu_pk, mu_pk):
    """Validity, quiet stand-ins for invalid elements, and the observer's step where it learns
    (``observed`` its state, ``observer`` its params), into the arrays from ``valid`` on; flat
    arrays, ``p_h`` one per ``per_run`` elements."""
    mu, mu_est, nu_est = observed
    moment_per_pa, return_pressure, inertia, wheel_radius, axle_load, alpha, decay = observer
    for i in range(nu.size):
        p = p_h[i // per_run]
        ok = np.isfinite(nu[i]) and np.isfinite(eps[i]) and np.isfinite(p) and p >= 0.0
        if observes:
            ok = ok and np.isfinite(p_cyl[i])
        if needs_peak:
            ok = ok and np.isfinite(nu_peak[i]) and np.isfinite(mu_peak[i])
        valid[i] = ok
        active[i] = ok and not locked_out[i]
        nu_ok[i] = nu[i] if ok else 0.0
        eps_ok[i] = eps[i] if ok else 0.0
        p_ok[i] = p if ok else 0.0
        fail_safe[i] = maximum(p, 0.0) if np.isfinite(p) else P_FULL
        if observes:
            if active[i]:
                mu[i], mu_est[i], nu_est[i] = _observe(
                    nu_ok[i], eps_ok[i], p_cyl[i], mu[i], mu_est[i], nu_est[i], moment_per_pa,
                    return_pressure, inertia, wheel_radius, axle_load, alpha, decay)
            nu_pk[i] = nu_est[i] if ok else -1.0
            mu_pk[i] = mu_est[i] if ok else 0.0
        else:
            nu_pk[i] = nu_peak[i] if ok else -1.0
            mu_pk[i] = mu_peak[i] if ok else 0.0


@entry
def _supervise(command, valid, active, fail_safe, p_ok, p_cyl, unbraked_steps, locked_out,
               invalid_inputs, lockout_steps, return_pressure):
    """Fail-safe for invalid elements, the watchdog and the lock-out (state in place); the
    command [Pa] of every element."""
    out = np.empty(command.size)
    for i in range(command.size):
        c = command[i] if valid[i] else fail_safe[i]
        reducing = active[i] and c < p_ok[i] - REDUCTION_TOLERANCE
        unbraked = reducing and (c < p_cyl[i] - REDUCTION_TOLERANCE
                                 or c < return_pressure + REDUCTION_TOLERANCE)
        if unbraked:
            unbraked_steps[i] += 1
        elif not reducing:
            unbraked_steps[i] = 0
        elif unbraked_steps[i] > 0:
            unbraked_steps[i] -= 1
        locked_out[i] = locked_out[i] or unbraked_steps[i] > lockout_steps
        if not valid[i]:
            invalid_inputs[i] += 1
        out[i] = fail_safe[i] if locked_out[i] else c
    return out


class AxleController:
    """One controller per element of ``shape`` (e.g. ``(runs, 4)``), stepped once per period.

    Watchdog (see the module text): an element whose time without effective braking exceeds
    its time braking in one reduction by ``safety_timer_s`` (``return_pressure`` [Pa] is the
    cylinder's return-spring pressure, below which the pads do not clamp) is locked out and
    commands ``p_h`` until :meth:`reset` (the owner calls it at standstill or for a new run).
    Without a cylinder-pressure measurement the device takes its cylinder to be at its previous
    command. A non-finite input or a negative ``p_h`` is no valid measurement: that element
    commands ``p_h`` (or ``P_FULL`` when ``p_h`` itself is not finite), keeps its state and
    counts it in ``invalid_inputs``. The state arrays are updated in place.
    """

    def __init__(self, strategy: str, q: Mapping | None = None, dt: float = 0.01, shape=(1,),
                 safety_timer_s: float = CONTROLLER_SPECS["safety_timer_s"].default,
                 return_pressure: float = BRAKE_SPECS["return_pressure"].default):
        self.q = validate_q(strategy, q)
        self.strategy = strategy
        self.record: Strategy = REGISTRY[strategy]
        self.params = self.record.params(self.q)
        """What the record's law reads of ``q``."""
        self.dt = check("control.dt", dt, CONTROLLER_SPECS["dt"])
        self.safety_timer_s = check("control.safety_timer_s", safety_timer_s,
                                    CONTROLLER_SPECS["safety_timer_s"])
        self.shape = tuple(np.zeros(shape).shape)
        self._lockout_steps = int(round(self.safety_timer_s / self.dt))
        self.return_pressure = check("brake.return_pressure", return_pressure,
                                     BRAKE_SPECS["return_pressure"])
        self.observer = (AdhesionObserver(self.q, self.dt, self.shape)
                         if self.record.observes else None)
        n = int(np.prod(self.shape))
        self._quiet = np.zeros(n)
        """Stand-in for inputs the strategy does not read (peak, observer state)."""
        self._work = (*np.zeros((2, n), dtype=bool), *np.zeros((6, n)))
        """One period's ``valid``, ``active`` and the law's inputs (see :func:`_prepare`)."""
        self._needs_peak, self._observes = self.record.needs_peak, self.record.observes
        self.reset()
        self._load_kernels()

    def reset(self) -> None:
        """Clear held reductions, watchdog state, lock-outs, the observer and the invalid-input
        counts."""
        self.reduction = np.zeros(self.shape)
        """Held reduction [Pa] of a stateful strategy; it commands ``max(0, p_h - reduction)``."""
        self.unbraked_steps = np.zeros(self.shape, dtype=np.int64)
        """The watchdog's timer in periods: up without effective braking, down with it."""
        self.locked_out = np.zeros(self.shape, dtype=bool)
        self.invalid_inputs = np.zeros(self.shape, dtype=np.int64)
        self.last_command = np.full(self.shape, np.inf)
        """The previous command [Pa]: the cylinder pressure taken when none is measured."""
        self._state = tuple(a.reshape(-1) for a in (self.reduction, self.unbraked_steps,
                                                    self.locked_out, self.invalid_inputs))
        if self.observer is not None:
            self.observer.reset()

    @property
    def state_arrays(self) -> tuple:
        """The flat arrays a period updates in place (the observer's with them); not
        :attr:`last_command`, which it replaces."""
        return self._state + (self.observer.state if self.observer is not None else ())

    @property
    def unbraked_time(self) -> np.ndarray:
        """The watchdog's timer [s] per element (see the module text)."""
        return self.unbraked_steps * self.dt

    def _input(self, name, x):
        try:
            return _flat(x, float, self.shape)
        except ValueError:
            raise ValueError(f"{name}: shape {np.shape(x)} does not fit the controller's "
                             f"{self.shape}") from None

    def _distributor(self, p_h):
        """``p_h`` flat and how many elements share each value (one distributor per run)."""
        p_h = np.asarray(p_h, dtype=float)
        if len(self.shape) > 1 and p_h.ndim and p_h.shape == self.shape[:-1]:
            return np.ascontiguousarray(p_h).reshape(-1), self.shape[-1]
        return self._input("p_h", p_h), 1

    def step(self, creepage, ang_acc, p_h, nu_peak=None, mu_peak=None,
             p_cyl=None, preview=None) -> np.ndarray:
        """Commanded cylinder pressure [Pa] for this period. ``p_h`` may be shaped ``shape[:-1]``
        (one distributor per run). ``p_cyl`` is the measured cylinder pressure [Pa] at this
        instant. A strategy that ``needs_peak`` needs ``nu_peak`` and ``mu_peak``, one that
        ``observes`` needs ``p_cyl``; the others ignore the peak. ``preview`` ``(remaining_m,
        to_core_m, mu_patch, cleaning, to_low_end_m, mu_after, v)``
        (:meth:`.preview.Preview.ahead`, the coach speed per run) is the track ahead for a
        strategy that ``previews``; without it that one does without."""
        p_h, per_run = self._distributor(p_h)
        nu, eps = self._input("creepage", creepage), self._input("ang_acc", ang_acc)
        if p_cyl is None:
            if self._observes:
                raise ValueError(f"the {self.strategy} strategy needs p_cyl")
            p_cyl = self.last_command
        p_cyl = self._input("p_cyl", p_cyl)
        peak = (self._quiet, self._quiet)
        if self._needs_peak:
            if nu_peak is None or mu_peak is None:
                raise ValueError(f"the {self.strategy} strategy needs nu_peak and mu_peak")
            peak = (self._input("nu_peak", nu_peak), self._input("mu_peak", mu_peak))
        previewed = preview is not None and self.record.previews
        if previewed:
            remaining, to_core, mu_patch, cleaning, to_low_end, mu_after, v = preview
            peak = (self.record.aim(peak[0], self._input("cleaning", cleaning), self.params),
                    peak[1])
        observed = self.observer.state if self.observer is not None else (self._quiet,) * 3
        command = self._period(nu, eps, p_h, per_run, p_cyl, peak, self._state, self._work,
                               observed)
        if previewed:
            speed = np.broadcast_to(np.asarray(v, float)[..., None], self.shape)
            supervised = command
            command = self.record.preview(command, nu, eps, np.repeat(p_h, per_run), peak[1],
                                          self._input("remaining_m", remaining),
                                          self._input("to_core_m", to_core),
                                          self._input("mu_patch", mu_patch),
                                          self._input("to_low_end_m", to_low_end),
                                          self._input("mu_after", mu_after),
                                          np.ascontiguousarray(speed).reshape(-1), self.params)
            command = np.where(self._work[0], command, supervised)  # invalid: fail-safe stays
        self.last_command = command.reshape(self.shape)
        return self.last_command

    def _period(self, nu, eps, p_h, per_run, p_cyl, peak, state, work, observed):
        """The kernels of one period on flat arrays (see :meth:`step`): the command [Pa]."""
        observer_params = self.observer.params if self.observer is not None else (0.0,) * 7
        reduction, unbraked_steps, locked_out, invalid_inputs = state
        _prepare(nu, eps, p_h, per_run, p_cyl, *peak, self._needs_peak, self._observes,
                 locked_out, observed, observer_params, *work)
        valid, active, nu, eps, p_ok, fail_safe, nu_peak, mu_peak = work
        command = self.record.law(nu, eps, p_ok, reduction, active, nu_peak, mu_peak, self.dt,
                                  self.params)
        return _supervise(command, valid, active, fail_safe, p_ok, p_cyl, unbraked_steps,
                          locked_out, invalid_inputs, self._lockout_steps, self.return_pressure)

    def _load_kernels(self) -> None:
        """One period of no element: the kernels are loaded (compiled on the first run after an
        install) while the controller is built, not in its first period."""
        f, b, i = np.empty(0), np.empty(0, dtype=bool), np.empty(0, dtype=np.int64)
        self._period(f, f, f, 1, f, (f, f), (f, i, b, i), (b, b, f, f, f, f, f, f), (f, f, f))
