"""The whole stop of a batch in one compiled kernel (:func:`run_stop`).

:func:`stop_kernel` runs the lock-step order of :func:`.lockstep.run_lockstep` with the in-process
transport of :mod:`.simulate` (observation with the adhesion peak, distributor, estimator,
controller with its fail-safe, watchdog and observer, KPI accumulation, the coach's period)
inside numba: the same kernels the Python loop calls, called in the same order, so that the
figures are the same bit for bit, without a return to Python per control period. The
strategies' laws are integer-coded branches (:data:`LAW_CODES`).

Covered (:func:`covered`): every scenario without a coupler force, every strategy but ``ideal``
(its preview of the track ahead is Python) and ``exponential`` (:data:`LAW_CODES`), both
measurements, both cylinder models, with or without adhesion recovery, without faults
(:mod:`.faults`); unrecorded batches without shadows, compiled. The rest runs the Python
loop, which stays the reference and the graph's.
"""
from __future__ import annotations

import numpy as np

from .coach_kernel import advance_period, observe_axles
from .control import _prepare, _supervise
from .estimator import _estimate
from .kernel import COMPILED, entry, jit
from .kpi import _accumulate, _count_air
from .lockstep import Finish, step_count
from .pneumatics import DEMAND_TIME_TOLERANCE_S, _distributor_step
from .strategies import (
    _adaptive_law,
    _linear_law,
    _none_law,
    _quadratic_law,
    _root_law,
    _tact_law,
)
from .vehicle import Observation

LAW_CODES = {"none": 0, "piecewise_linear": 1, "quadratic": 2, "root": 3, "two_tact": 5,
             "three_tact": 5, "adaptive": 6, "adaptive_oracle": 6}
"""The strategies the kernel steps, by the code of their law's branch. Not ``exponential``:
its law takes numpy's ``exp``, which differs from the one a kernel calls in the last bit."""
PARAMS = 10
"""Room for the longest of the laws' parameter tuples (``adaptive``'s)."""
QUIET = np.zeros(0)


def covered(scenario, record: bool, shadows=()) -> bool:
    """Whether :func:`run_stop` runs this batch (see the module text)."""
    return (COMPILED and not record and not shadows and scenario.strategy in LAW_CODES
            and not np.asarray(scenario.coupler["time_s"]).size and not scenario.faults)


@jit
def _law(code, nu, eps, p_h, held, active, nu_peak, mu_peak, dt, q):
    """The command of strategy branch ``code`` (:data:`LAW_CODES`), ``q`` its parameters."""
    if code == 1:
        return _linear_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt,
                           (q[0], q[1], q[2], q[3], q[4]))
    if code == 2:
        return _quadratic_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt,
                              (q[0], q[1], q[2], q[3], q[4]))
    if code == 3:
        return _root_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt,
                         (q[0], q[1], q[2], q[3], q[4], q[5]))
    if code == 5:
        return _tact_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt,
                         (q[0], q[1], q[2], q[3], q[4], q[5], q[6]))
    if code == 6:
        return _adaptive_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt,
                             (q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8], q[9]))
    return _none_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, ())


@entry
def stop_kernel(k_start, k_end, last, t, p_h, a, o, run, coach, control, law_params, work,
                observed, observer, estimated, estimator, acc, axle_sums, beyond, slides,
                locks, episodes, run_sums, air):
    """Steps ``k_start .. k_end - 1`` of the stop (state in place); returns the index of the
    last step run, the coach's time and whether the stop ended there.

    ``a``: the coach's :func:`.coach_kernel.advance_period` arguments up to the coupler force;
    ``o``: the observation blocks :func:`.coach_kernel.observe_axles` fills, after its own
    arguments; ``run``: (dt, demand pressure, demand start, p_max, largest fall, largest rise
    of the distributor, lag of the cylinders); ``coach``: (substeps, the coupler forces);
    ``control``: (law code, needs peak, observes, lockout steps, return pressure) and the
    controller's state; the rest the estimator's, the adhesion observer's and the KPI
    accumulator's (see :mod:`.simulate`)."""
    dt, demand_pressure, demand_start, p_max, largest_fall, largest_rise, lag = run
    substeps, coupler = coach
    code, needs_peak, observes, lockout_steps, return_pressure = control[:5]
    reduction, unbraked_steps, locked_out, invalid_inputs = control[5:]
    obs_axles, obs_runs, obs_locked, obs_stopped, peak_search = o
    dt_kpi, low_mu, slide_dv, lock_speed, litres_per_pa = acc
    n = obs_runs.shape[1]
    quiet = np.zeros(n * 4)
    demand = np.empty(1)
    k = k_start
    while k < k_end:
        observe_axles(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10],
                      a[11], a[12], a[18], a[19], a[20], a[21], a[22], True, peak_search[0],
                      peak_search[1], peak_search[2], obs_axles, obs_runs, obs_locked,
                      obs_stopped)
        p_now = p_h.copy()
        tk = k * dt
        demand[0] = demand_pressure if tk >= demand_start - DEMAND_TIME_TOLERANCE_S else 0.0
        p_h[:] = _distributor_step(p_now, demand, p_max, largest_fall, largest_rise)
        omega, ang_acc, p_cyl = obs_axles[0], obs_axles[1], obs_axles[2]
        creepage, mu_used, mu_peak, nu_peak = obs_axles[5], obs_axles[6], obs_axles[7], \
            obs_axles[8]
        if estimated:
            nu, eps = _estimate(omega, estimator[0], estimator[1], estimator[2], estimator[3],
                                estimator[4], estimator[5], estimator[6], estimator[7])
        else:
            nu, eps = creepage, ang_acc
        flat_p_cyl = p_cyl.reshape(-1)
        if needs_peak:
            peak_nu, peak_mu = nu_peak.reshape(-1), mu_peak.reshape(-1)
        else:
            peak_nu, peak_mu = quiet, quiet
        _prepare(nu.reshape(-1), eps.reshape(-1), p_now, 4, flat_p_cyl, peak_nu, peak_mu,
                 needs_peak, observes, locked_out, observed, observer, work[0], work[1],
                 work[2], work[3], work[4], work[5], work[6], work[7])
        valid, active, nu_ok, eps_ok, p_ok, fail_safe, nu_pk, mu_pk = work
        wanted = _law(code, nu_ok, eps_ok, p_ok, reduction, active, nu_pk, mu_pk, dt,
                      law_params)
        command = _supervise(wanted, valid, active, fail_safe, p_ok, flat_p_cyl,
                             unbraked_steps, locked_out, invalid_inputs, lockout_steps,
                             return_pressure).reshape((n, 4))
        _count_air(p_cyl, command, p_now, air, litres_per_pa)
        started = t >= demand_start - DEMAND_TIME_TOLERANCE_S
        _accumulate(started, obs_runs[0], obs_runs[1], creepage, nu_peak, mu_used, mu_peak,
                    obs_axles[3], obs_locked, obs_stopped, p_now, dt_kpi, low_mu, slide_dv,
                    lock_speed, axle_sums, beyond, slides, locks, episodes, run_sums)
        if obs_stopped.all() or k == last:
            return k, t, True
        t = advance_period(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10],
                           a[11], a[12], a[13], a[14], a[15], a[16], a[17], a[18], a[19],
                           a[20], a[21], a[22], coupler, command, p_now, t, dt, substeps, lag)
        k += 1
    return k - 1, t, False


def run_stop(coach, transport, run: dict, acc, progress=None) -> Finish:
    """:func:`.lockstep.run_lockstep` of ``coach`` with the in-process ``transport`` (its
    distributor, estimator and controller) in :func:`stop_kernel`; the KPIs go into ``acc``,
    the state of every part stays in its object. ``progress(k, steps)`` as the loop calls it, once
    step ``k`` (every hundredth) is accounted."""
    from .adhesion import PEAK_SEARCH

    dt, last = float(run["dt"]), step_count(run)
    n = coach.x_body.size
    controller, estimator, distributor = transport.controller, transport.estimator, \
        transport.distributor
    record = controller.record
    obs_axles = np.empty((9, n, 4))
    obs_runs = np.empty((4, n))
    obs_locked, obs_stopped = np.empty((n, 4), bool), np.empty(n, bool)
    o = (obs_axles, obs_runs, obs_locked, obs_stopped, PEAK_SEARCH)
    run_figures = (dt, float(run["demand_pressure"]), float(run["demand_start"]),
                   float(distributor.p_max), -distributor.release_rate * dt,
                   distributor.fill_rate * dt, float(coach._lag(dt)))
    quiet = np.zeros(n * 4)
    observer = controller.observer
    control = (LAW_CODES[controller.strategy], record.needs_peak, record.observes,
               controller._lockout_steps, float(controller.return_pressure),
               *controller._state)
    params = np.zeros(PARAMS)
    params[:len(controller.params)] = controller.params
    if estimator is None:
        est = ((0.0,) * 11, QUIET, QUIET, QUIET, np.zeros((0, 4)), np.zeros((0, 4)), QUIET,
               QUIET)
    else:
        est = (estimator._constants, *estimator._state)
    figures = (float(acc.dt), float(acc.low_adhesion_mu), float(acc.slide_speed_difference),
               float(acc.lock_speed), float(acc._litres_per_pa))
    p_h = np.array(distributor.p_h, dtype=float)
    k, t, step = 0, float(coach.t), 100 if progress is not None else last + 1
    while True:
        start = k
        k, t, done = stop_kernel(
            k, min(k + step, last + 1), last, t, p_h, coach._advance_args, o, run_figures,
            (coach.substeps, coach._coupler_forces()), control, params,
            controller._work, observer.state if observer is not None else (quiet,) * 3,
            observer.params if observer is not None else (0.0,) * 7, estimator is not None,
            est, figures, acc._axle_sums, acc.beyond.arrays, acc.slides.arrays,
            acc.locks.arrays, acc.slide_episodes.arrays, acc._run_sums, acc._air)
        if progress is not None:
            progress(start, last)
        if done:
            break
        k += 1
    coach.t, coach.h = t, dt / coach.substeps
    distributor.p_h = p_h
    x, v, stop_time, stop_x = obs_runs
    acc.stop_time, acc.stop_x, acc.t_end, acc.x_end = stop_time, stop_x, t, x
    acc.end_supply(coach.supply_figures())
    obs = Observation(t, x, v, *obs_axles[[0, 5, 1, 2, 4, 3, 6, 7, 8]], obs_locked,
                      obs_stopped, stop_time, stop_x)
    return Finish(k + 1, obs)
