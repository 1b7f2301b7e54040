"""The coach's control period as one kernel (:func:`advance_period`), compiled by
:mod:`.kernel`: wheel loads, then per substep the tribology at the wheels, guidance and
traction-rod forces, the wheelset rotation (:func:`rotate_wheel`), translation, rail cleaning,
energy accounting, the stop, the cylinder valves and the brake-air supply. :class:`.vehicle.Coach`
holds the state and the set-up; the equations are documented there.

Runs are independent: the kernel loops over runs, then substeps, then axles; a run that has come
to rest is left as it is. Sums over axles and bogies run in index order.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .adhesion import peak_at, polach
from .kernel import entry, jit
from .params import G
from .pneumatics import cylinder_step
from .recovery import deposit_at, remaining_at
from .supply import fill_bound, recharge
from .tribology import sample_point
from .valves import FILL, pulse_request, valve_flow

NEWTON_ITERATIONS = 1
CROSSING_ITERATIONS = 6


RUN_ROWS = ("x_body", "v_body", "a_body", "stop_time", "stop_x", "p_supply", "supply_min",
            "supply_recharge", "supply_short")
BOGIE_ROWS = ("d_bogie", "v_bogie", "a_bogie")
AXLE_ROWS = ("d_wheelset", "v_wheelset", "a_wheelset", "omega", "ang_acc", "f_creep",
             "wheel_load", "p_cyl", "vented", "refill", "valve", "valve_request", "valve_since",
             "stuck")
"""The rows of the state blocks, (9, runs), (3, runs, 2) and (14, runs, 4), of which
:func:`_state` builds the :class:`State`."""


class Constants(NamedTuple):
    """The coach's fixed figures, as the kernel reads them (see :class:`.vehicle.Coach`)."""

    R: float
    J: float
    m_wheelset: float
    m_bogie: float
    m_body: float
    mass: float
    slip_mass: float
    k_guidance: float
    c_guidance: float
    k_secondary: float
    c_secondary: float
    h_body: float
    h_secondary: float
    h_bogie: float
    bogie_distance: float
    axle_spacing: float
    q_static: float
    moment_per_pa: float
    return_pressure: float
    static_hold: float
    contact_stiffness: float
    v_min: float
    c0: float
    c2: float
    vent_rate: float
    refill_rate: float
    litres_per_pa: float
    solenoid: float
    """1.0 for ``cylinder.model: solenoid`` (:mod:`.valves`), 0.0 for ``linear``."""
    fill_factor: float
    vent_factor: float
    switch_delay: float
    min_pulse: float
    band: float
    supply: float
    """1.0 for ``supply.model: reservoir`` (:mod:`.supply`), 0.0 for ``none``."""
    cylinder_over_reservoir: float
    reservoir_litres_per_pa: float
    choke_factor: float
    brake_pipe_released: float
    brake_pipe_braking: float
    demand_start: float
    sliding_floor: float
    """The falling friction's floor (:func:`.adhesion.sliding_floor`), 0 for Polach's law."""
    pad_speed: float
    """``brake.pad_model: speed`` (:func:`pad_moment`): the speed [m/s] at which the pads'
    friction reaches ``pad_high`` from ``pad_low`` at standstill; 0.0 for ``constant``."""
    pad_low: float
    pad_high: float


class State(NamedTuple):
    """The state arrays of a batch, runs first (updated in place by the kernel)."""

    x_body: np.ndarray
    v_body: np.ndarray
    a_body: np.ndarray
    d_bogie: np.ndarray
    v_bogie: np.ndarray
    a_bogie: np.ndarray
    d_wheelset: np.ndarray
    v_wheelset: np.ndarray
    a_wheelset: np.ndarray
    omega: np.ndarray
    ang_acc: np.ndarray
    locked: np.ndarray
    f_creep: np.ndarray
    wheel_load: np.ndarray
    stopped: np.ndarray
    stop_time: np.ndarray
    stop_x: np.ndarray
    p_cyl: np.ndarray
    vented: np.ndarray
    refill: np.ndarray
    valve: np.ndarray
    """The valves' state (:data:`.valves.FILL`, ``HOLD``, ``VENT``) of the solenoid model."""
    valve_request: np.ndarray
    valve_since: np.ndarray
    """Time since the request changed [s]: the valves follow it after the switching delay, and
    the request is kept for the minimum pulse."""
    p_supply: np.ndarray
    """The auxiliary reservoir's gauge pressure [Pa] (:mod:`.supply`), its least so far, the
    free air it took from the brake pipe [l] and the time its supply was short [s]."""
    supply_min: np.ndarray
    supply_recharge: np.ndarray
    supply_short: np.ndarray
    energy: np.ndarray
    """(runs, 5): disc, creep, resistance, damping, coupler [J]."""
    stuck: np.ndarray
    """1.0 where the WSP valve is stuck (:mod:`.faults`): the cylinder neither vents nor fills."""


class Field(NamedTuple):
    """A sampled field (:class:`.tribology.TribologyGrid`) as arrays: ``segments`` (runs or 1,
    n, 2, P), ``fixed`` (1, m, 3 + P), ``drawn`` (runs or 1, m, 3 + P)."""

    segments: np.ndarray
    x0: float
    dx: float
    fixed: np.ndarray
    drawn: np.ndarray


class Cleaning(NamedTuple):
    """The rail's dissipated energy (:class:`.recovery.RailCleaning`): ``energy`` (runs, 4,
    cells) [J/m]. Without recovery one zero row (1, 4, 1) and ``max_cleaned`` 0, which leaves
    every patch's weight as it is, exactly: the kernel has no branch for it."""

    energy: np.ndarray
    x0: float
    cell: float
    scale: float
    max_cleaned: float


@jit
def axle_position(s, offset, r, a):
    """Track coordinate of wheelset ``a`` of run ``r`` [m]."""
    return s.x_body[r] + offset[a] - s.d_bogie[r, a // 2] - s.d_wheelset[r, a]


@jit
def tribology_at(f, cleaning, r, a, x, p):
    """The tribology vector of run ``r`` at wheelset ``a``'s position ``x`` into ``p``."""
    share = remaining_at(cleaning.energy, r, a, x, cleaning.x0, cleaning.cell, cleaning.scale,
                         cleaning.max_cleaned)
    sample_point(f.segments, f.fixed, f.drawn, f.x0, f.dx, r, x, share, p)


@jit
def _newton(slip_start, accel, mass, h, v_ref, load, p0, p1, p2, p3, p4, stiffness, floor, slip,
            iterations):
    """Newton iterations on the backward-Euler slip equation
    s = slip_start + h*(accel - F(s)/mass); returns the slip and the creep force there (the force
    at the last iterate carried to the root by its tangent, second-order small). The tribology
    vector is spelt out ``p0..p4`` (scalars only in the branches of the kernel)."""
    f_creep = df = step = 0.0
    for _ in range(iterations):
        f_creep, df = polach(slip, v_ref, load, p0, p1, p2, p3, p4, stiffness, floor)
        step = (slip - slip_start - h * (accel - f_creep / mass)) / (1.0 + h * df / mass)
        slip = slip - step
    return slip, f_creep - df * step


@jit
def _solve_slip(slip_start, accel, mass, h, v_ref, load, p0, p1, p2, p3, p4, stiffness, floor,
                guess):
    """Backward Euler for the slip of one wheelset; returns the creep force F(s).

    One Newton step from ``guess``. Where the step crosses zero slip, across the creep curve's
    steep middle, the tangent of the saturated branch is no guide: the iteration restarts from
    zero slip and runs to convergence.
    """
    slip, f_creep = _newton(slip_start, accel, mass, h, v_ref, load, p0, p1, p2, p3, p4,
                            stiffness, floor, guess, NEWTON_ITERATIONS)
    if slip * guess < 0.0 and abs(guess) > 0.0:
        _, f_creep = _newton(slip_start, accel, mass, h, v_ref, load, p0, p1, p2, p3, p4,
                             stiffness, floor, 0.0, CROSSING_ITERATIONS)
    return f_creep


@jit
def rotate_wheel(v, omega, locked, f_guid, M_f, load, p, c, h):
    """Rotation of one wheelset over the substep ``h``: returns (held, creep force, omega).

    A locked wheel stays held while the disc holds the creep moment at full sliding; a held wheel
    does not turn, its slip is the wheelset speed, driven by the guidance alone. A wheel whose
    angular speed would cross zero locks.
    """
    R, J, m_wheelset, stiffness = c.R, c.J, c.m_wheelset, c.contact_stiffness
    p0, p1, p2, p3, p4 = p[0], p[1], p[2], p[3], p[4]
    floor = c.sliding_floor
    v_ref = max(abs(v), c.v_min)
    hold = locked
    if hold:
        f_slide, _ = polach(v, v_ref, load, p0, p1, p2, p3, p4, stiffness, floor)
        hold = R * f_slide <= c.static_hold * M_f
    slip = v - R * omega
    if hold:
        force = _solve_slip(v, f_guid / m_wheelset + 0.0, m_wheelset, h, v_ref, load, p0, p1, p2,
                            p3, p4, stiffness, floor, slip)
        turned = 0.0
    else:
        force = _solve_slip(slip, f_guid / m_wheelset + R * M_f / J, c.slip_mass, h, v_ref,
                            load, p0, p1, p2, p3, p4, stiffness, floor, slip)
        turned = omega + h * (R * force - M_f) / J
    if turned < 0.0:
        hold = True
        force = _solve_slip(v, f_guid / m_wheelset, m_wheelset, h, v_ref, load, p0, p1, p2, p3,
                            p4, stiffness, floor, v)
        turned = 0.0
    return hold, force, turned


@jit
def pad_moment(c, omega, clamp):
    """The disc moment [N m] of the cylinder pressure ``clamp`` above the return pressure [Pa] at
    the wheel's angular speed ``omega``: ``brake.pad_model: constant`` the constant friction's
    (``c.moment_per_pa`` holds it); ``speed`` the pads' friction at the wheel's circumferential
    speed ``R*omega`` (the train's speed the pad figures are given over, while the wheel rolls),
    from ``pad_low`` at standstill linearly to ``pad_high`` at ``pad_speed`` and beyond
    (``c.moment_per_pa`` then holds the rigging without the friction)."""
    if c.pad_speed == 0.0:
        return c.moment_per_pa * clamp
    share = min(abs(c.R * omega) / c.pad_speed, 1.0)
    return c.moment_per_pa * (c.pad_low + (c.pad_high - c.pad_low) * share) * clamp


@jit
def wheel_loads(s, c, offset, load_field, r, relative):
    """Quasi-static axle loads of run ``r`` into ``s.wheel_load``: static share times the
    unevenness fluctuation (sampled into ``relative`` (1,)), plus the load transfer from the
    latest accelerations and traction-rod forces."""
    body = (-c.m_body * s.a_body[r] * (c.h_body - c.h_secondary)) / c.bogie_distance
    for a in range(4):
        b = a // 2
        f_secondary = (c.k_secondary * s.d_bogie[r, b]
                       + c.c_secondary * (s.v_body[r] - s.v_bogie[r, b]))
        a_wheelsets = s.a_wheelset[r, 2 * b] + s.a_wheelset[r, 2 * b + 1]
        bogie = (f_secondary * c.h_secondary - c.m_bogie * s.a_bogie[r, b] * c.h_bogie
                 - c.m_wheelset * a_wheelsets * c.R) / c.axle_spacing
        body_sign = 0.5 if a < 2 else -0.5
        bogie_sign = 1.0 if a % 2 == 0 else -1.0
        transfer = body * body_sign + bogie * bogie_sign
        sample_point(load_field.segments, load_field.fixed, load_field.drawn, load_field.x0,
                     load_field.dx, r, axle_position(s, offset, r, a), 1.0, relative)
        s.wheel_load[r, a] = c.q_static * relative[0] + transfer


# rows of the substep's scratch array
F_GUID, DV_GUIDANCE, M_F, F_CREEP, OMEGA, V_WHEELSET, AXLE_X, HELD = range(8)
F_SECONDARY, DV_SECONDARY, V_BOGIE, A_BOGIE = range(8, 12)
WORK_ROWS = 12


@jit
def substep(s, c, offset, f, cleaning, coupler, command, p_h, r, t, h, lag, w, p):
    """Advance run ``r`` by ``h`` from time ``t``: forces, wheelset rotation, translation,
    rail cleaning, energy, stop, valves, supply. ``w`` (WORK_ROWS, 4) and ``p`` (5,) are
    scratch."""
    for b in range(2):
        w[DV_SECONDARY, b] = s.v_body[r] - s.v_bogie[r, b]
        w[F_SECONDARY, b] = c.k_secondary * s.d_bogie[r, b] + c.c_secondary * w[DV_SECONDARY, b]
    for a in range(4):
        w[AXLE_X, a] = axle_position(s, offset, r, a)
        tribology_at(f, cleaning, r, a, w[AXLE_X, a], p)
        w[DV_GUIDANCE, a] = s.v_bogie[r, a // 2] - s.v_wheelset[r, a]
        w[F_GUID, a] = c.k_guidance * s.d_wheelset[r, a] + c.c_guidance * w[DV_GUIDANCE, a]
        w[M_F, a] = pad_moment(c, s.omega[r, a], max(s.p_cyl[r, a] - c.return_pressure, 0.0))
        held, w[F_CREEP, a], w[OMEGA, a] = rotate_wheel(
            s.v_wheelset[r, a], s.omega[r, a], s.locked[r, a], w[F_GUID, a], w[M_F, a],
            s.wheel_load[r, a], p, c, h)
        w[HELD, a] = 1.0 if held else 0.0
        w[V_WHEELSET, a] = (s.v_wheelset[r, a]
                            + h * (w[F_GUID, a] - w[F_CREEP, a]) / c.m_wheelset)
    for a in range(4):  # after every wheelset has met the rail as it was
        creep_energy = h * abs(w[F_CREEP, a] * (w[V_WHEELSET, a] - c.R * w[OMEGA, a]))
        deposit_at(cleaning.energy, r, a, w[AXLE_X, a], cleaning.x0, cleaning.cell,
                   creep_energy)
    for b in range(2):
        w[A_BOGIE, b] = (w[F_SECONDARY, b] - (w[F_GUID, 2 * b] + w[F_GUID, 2 * b + 1])) \
            / c.m_bogie
        w[V_BOGIE, b] = s.v_bogie[r, b] + h * w[A_BOGIE, b]
    v_old = s.v_body[r]
    f_res = c.mass * G * (c.c0 + c.c2 * (v_old * v_old)) if v_old > 0.0 else 0.0
    a_body = (coupler - f_res - (w[F_SECONDARY, 0] + w[F_SECONDARY, 1])) / c.m_body
    v_body = v_old + h * a_body
    _account(s, c, r, h, w, v_body, f_res, coupler)
    stopping = v_body <= 0.0
    if stopping:
        frac = v_old / max(v_old - v_body, 1e-12)
        s.stop_time[r] = t + frac * h
        s.stop_x[r] = s.x_body[r] + 0.5 * v_old * frac * h
        s.stopped[r] = True
    for a in range(4):
        s.a_wheelset[r, a] = (w[V_WHEELSET, a] - s.v_wheelset[r, a]) / h
        s.d_wheelset[r, a] = s.d_wheelset[r, a] + h * (w[V_BOGIE, a // 2] - w[V_WHEELSET, a])
        s.v_wheelset[r, a] = w[V_WHEELSET, a]
        s.omega[r, a], s.f_creep[r, a] = w[OMEGA, a], w[F_CREEP, a]
        s.locked[r, a] = w[HELD, a] != 0.0
    for b in range(2):
        s.d_bogie[r, b] = s.d_bogie[r, b] + h * (v_body - w[V_BOGIE, b])
        s.v_bogie[r, b] = w[V_BOGIE, b]
        s.a_bogie[r, b] = w[A_BOGIE, b]
    s.x_body[r] = s.stop_x[r] if stopping else s.x_body[r] + h * v_body
    s.v_body[r], s.a_body[r] = v_body, a_body
    short = False
    for a in range(4):
        if s.stuck[r, a] != 0.0:
            continue
        if c.solenoid != 0.0:
            s.valve_since[r, a] += h
            if s.valve_since[r, a] >= c.switch_delay - 1e-12:
                s.valve[r, a] = s.valve_request[r, a]
        old, bound = s.p_cyl[r, a], p_h[r]
        if c.supply != 0.0:  # scalars only: a call with arrays here costs every run its time
            fills = s.valve[r, a] == FILL if c.solenoid != 0.0 else True
            bound, starved = fill_bound(s.p_supply[r], old, p_h[r], command[r, a], fills,
                                        c.solenoid != 0.0, c.cylinder_over_reservoir)
            short = short or starved
        if c.solenoid != 0.0:
            s.p_cyl[r, a], dumped, refilled = valve_flow(
                old, int(s.valve[r, a]), bound, c.fill_factor, c.vent_factor, h)
            dumped, refilled = dumped * c.litres_per_pa, refilled * c.litres_per_pa
        else:
            s.p_cyl[r, a], dumped, refilled = cylinder_step(
                old, command[r, a], bound, lag, c.refill_rate * h, c.vent_rate * h,
                c.litres_per_pa)
        s.vented[r, a] += dumped
        s.refill[r, a] += refilled
        if c.supply != 0.0:
            s.p_supply[r] -= max(s.p_cyl[r, a] - old, 0.0) * c.cylinder_over_reservoir
    if c.supply != 0.0:
        before = s.p_supply[r]
        s.p_supply[r] = recharge(before, t >= c.demand_start - 1e-12, c.brake_pipe_released,
                                 c.brake_pipe_braking, c.choke_factor, h)
        s.supply_recharge[r] += (s.p_supply[r] - before) * c.reservoir_litres_per_pa
        s.supply_min[r] = min(s.supply_min[r], s.p_supply[r])
        s.supply_short[r] += h if short else 0.0


@jit
def pulse_logic(s, c, command, p_h, r):
    """The WSP unit's valve requests of run ``r`` for this period's ``command``
    (:func:`.valves.pulse_request`), each kept for at least the minimum pulse."""
    for a in range(4):
        wanted = float(pulse_request(command[r, a], s.p_cyl[r, a], p_h[r], c.band))
        if wanted != s.valve_request[r, a] and s.valve_since[r, a] >= c.min_pulse - 1e-12:
            s.valve_request[r, a] = wanted
            s.valve_since[r, a] = 0.0


@jit
def _account(s, c, r, h, w, v_body, f_res, coupler):
    """Energy bookkeeping of a substep with its mean velocities (exact for the kinetic
    energy): the moment the disc really exerted is the kinetic M_f while turning, else the
    holding moment."""
    disc = creep = damping_guidance = damping_secondary = 0.0
    v_body_mean = 0.5 * (s.v_body[r] + v_body)
    for a in range(4):
        b = a // 2
        if w[HELD, a] != 0.0:
            moment = c.R * w[F_CREEP, a] + c.J * s.omega[r, a] / h
        else:
            moment = w[M_F, a]
        omega_mean = 0.5 * (s.omega[r, a] + w[OMEGA, a])
        v_wheelset_mean = 0.5 * (s.v_wheelset[r, a] + w[V_WHEELSET, a])
        v_bogie_mean = 0.5 * (s.v_bogie[r, b] + w[V_BOGIE, b])
        disc += moment * omega_mean
        creep += w[F_CREEP, a] * (v_wheelset_mean - c.R * omega_mean)
        damping_guidance += (c.c_guidance * w[DV_GUIDANCE, a]
                             * (v_bogie_mean - v_wheelset_mean))
    for b in range(2):
        v_bogie_mean = 0.5 * (s.v_bogie[r, b] + w[V_BOGIE, b])
        damping_secondary += (c.c_secondary * w[DV_SECONDARY, b]
                              * (v_body_mean - v_bogie_mean))
    e = s.energy
    e[r, 0] += h * disc
    e[r, 1] += h * creep
    e[r, 2] += h * f_res * v_body_mean
    e[r, 3] += h * (damping_guidance + damping_secondary)
    e[r, 4] += h * coupler * v_body_mean


@jit
def _advance(s, c, offset, f, load_field, cleaning, coupler, command, p_h, t, dt, substeps,
             lag):
    """Advance every run that still moves by one control period ``dt`` in ``substeps`` from
    time ``t`` (``coupler`` [N]: the coupler force at each substep); returns the time at its
    end. Runs at rest keep their state (and loads)."""
    h = dt / substeps
    w = np.empty((WORK_ROWS, 4))
    p = np.empty(5)
    relative = np.empty(1)
    omega_start = np.empty(4)
    for r in range(s.x_body.size):
        for a in range(4):
            omega_start[a] = s.omega[r, a]
            s.ang_acc[r, a] = 0.0
        if s.stopped[r]:
            continue
        wheel_loads(s, c, offset, load_field, r, relative)
        if c.solenoid != 0.0:
            pulse_logic(s, c, command, p_h, r)
        tr = t
        for i in range(substeps):
            substep(s, c, offset, f, cleaning, coupler[i], command, p_h, r, tr, h, lag, w, p)
            tr += h
            if s.stopped[r]:
                break
        for a in range(4):
            s.ang_acc[r, a] = (s.omega[r, a] - omega_start[a]) / dt
    end = t
    for _ in range(substeps):
        end += h
    return end


@jit
def _state(runs, bogies, axles, locked, stopped, energy):
    """The :class:`State` of the blocks (:data:`RUN_ROWS`, :data:`BOGIE_ROWS`,
    :data:`AXLE_ROWS`), as views."""
    return State(runs[0], runs[1], runs[2], bogies[0], bogies[1], bogies[2], axles[0], axles[1],
                 axles[2], axles[3], axles[4], locked, axles[5], axles[6], stopped, runs[3],
                 runs[4], axles[7], axles[8], axles[9], axles[10], axles[11], axles[12],
                 runs[5], runs[6], runs[7], runs[8], energy, axles[13])


@jit
def _constants(v):
    """The :class:`Constants` of their array ``v`` (the fields in order)."""
    return Constants(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11],
                     v[12], v[13], v[14], v[15], v[16], v[17], v[18], v[19], v[20], v[21], v[22],
                     v[23], v[24], v[25], v[26], v[27], v[28], v[29], v[30], v[31], v[32],
                     v[33], v[34], v[35], v[36], v[37], v[38], v[39], v[40], v[41], v[42],
                     v[43])


@entry
def advance_period(runs, bogies, axles, locked, stopped, energy, constants, offset, segments,
                   fixed, drawn, x0, dx, load_segments, load_fixed, load_drawn, load_x0, load_dx,
                   cleaning_energy, cleaning_x0, cell, scale, max_cleaned, coupler, command, p_h,
                   t, dt, substeps, lag):
    """Advance every run that still moves by one control period ``dt`` in ``substeps`` from
    time ``t`` (``coupler`` [N]: the coupler force at each substep); returns the time at its
    end. Runs at rest keep their state (and loads).

    The state comes as blocks and the records as their fields, because a call's cost grows with
    the number of arrays it passes (a :class:`State` of 21 arrays costs 3 us, its 3 blocks
    0.8 us)."""
    return _advance(_state(runs, bogies, axles, locked, stopped, energy), _constants(constants),
                    offset, Field(segments, x0, dx, fixed, drawn),
                    Field(load_segments, load_x0, load_dx, load_fixed, load_drawn),
                    Cleaning(cleaning_energy, cleaning_x0, cell, scale, max_cleaned), coupler,
                    command, p_h, t, dt, substeps, lag)


OBSERVED_AXLE_ROWS = ("omega", "ang_acc", "p_cyl", "wheel_load", "axle_x", "creepage",
                      "mu_used", "mu_peak", "nu_peak")
OBSERVED_RUN_ROWS = ("x", "v", "stop_time", "stop_x")
"""The rows of the blocks :func:`observe_axles` fills, (9, runs, 4) and (4, runs)."""


@entry
def observe_axles(runs, bogies, axles, locked, stopped, energy, constants, offset, segments,
                  fixed, drawn, x0, dx, cleaning_energy, cleaning_x0, cell, scale, max_cleaned,
                  with_peak, creepages, log_creepages, log_step, out_axles, out_runs,
                  out_locked, out_stopped):
    """The observation of every run into fresh blocks: a copy of the state
    (:data:`OBSERVED_AXLE_ROWS`, :data:`OBSERVED_RUN_ROWS`, locks, stops), each wheelset's
    position, creepage (-1 for a locked wheel that slides), force-connection coefficient and,
    ``with_peak``, its local adhesion peak (:func:`.adhesion.peak_at`); else NaN."""
    s = _state(runs, bogies, axles, locked, stopped, energy)
    c = _constants(constants)
    o = out_axles
    for r in range(s.x_body.size):
        out_runs[0, r], out_runs[1, r] = s.x_body[r], s.v_body[r]
        out_runs[2, r], out_runs[3, r] = s.stop_time[r], s.stop_x[r]
        out_stopped[r] = s.stopped[r]
        for a in range(4):
            v = s.v_wheelset[r, a]
            o[0, r, a], o[1, r, a], o[2, r, a] = s.omega[r, a], s.ang_acc[r, a], s.p_cyl[r, a]
            o[3, r, a] = s.wheel_load[r, a]
            o[4, r, a] = axle_position(s, offset, r, a)
            if s.locked[r, a] and abs(v) > c.v_min:
                o[5, r, a] = -1.0
            else:
                o[5, r, a] = (c.R * s.omega[r, a] - v) / max(abs(v), c.v_min)
            o[6, r, a] = s.f_creep[r, a] / s.wheel_load[r, a]
            o[7, r, a] = o[8, r, a] = np.nan
            out_locked[r, a] = s.locked[r, a]
    if with_peak:
        _peaks(s, c, Field(segments, x0, dx, fixed, drawn),
               Cleaning(cleaning_energy, cleaning_x0, cell, scale, max_cleaned), creepages,
               log_creepages, log_step, o[4], o[7], o[8])


@jit
def observe_peaks(runs, bogies, axles, locked, stopped, energy, constants, offset, segments,
                  fixed, drawn, x0, dx, cleaning_energy, cleaning_x0, cell, scale, max_cleaned,
                  creepages, log_creepages, log_step, axle_x, mu_peak, nu_peak):
    """The local adhesion peak of every wheelset at ``axle_x`` (runs, 4) into ``mu_peak`` and
    ``nu_peak``: what :func:`observe_axles` adds ``with_peak``, for an observation of the same
    instant made without it."""
    _peaks(_state(runs, bogies, axles, locked, stopped, energy), _constants(constants),
           Field(segments, x0, dx, fixed, drawn),
           Cleaning(cleaning_energy, cleaning_x0, cell, scale, max_cleaned), creepages,
           log_creepages, log_step, axle_x, mu_peak, nu_peak)


@jit
def _peaks(s, c, f, cleaning, creepages, log_creepages, log_step, axle_x, mu_peak, nu_peak):
    """The local adhesion peak of every wheelset at its position ``axle_x``."""
    p = np.empty(5)
    scratch = np.empty((2, creepages.size))
    for r in range(s.x_body.size):
        for a in range(4):
            tribology_at(f, cleaning, r, a, axle_x[r, a], p)
            mu_peak[r, a], nu_peak[r, a] = peak_at(s.v_wheelset[r, a], s.wheel_load[r, a], p,
                                                   c.contact_stiffness, c.v_min, creepages,
                                                   log_creepages, log_step, scratch,
                                                   c.sliding_floor)
