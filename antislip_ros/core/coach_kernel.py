"""The coach's control period as one kernel (:func:`advance_period`), compiled by
:mod:`.kernel`: wheel loads, then per substep the tribology at the wheels, guidance and
traction-rod forces, the wheelset rotation (:func:`rotate_wheel`), translation, rail cleaning,
energy accounting, the stop, the cylinder valves. :class:`.vehicle.Coach` holds the state and
the set-up; the equations are documented there.

Runs are independent: the kernel loops over runs, then substeps, then axles; a run that has come
to rest is left as it is. Sums over axles and bogies run in index order.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .adhesion import peak_at, polach
from .kernel import jit
from .params import G
from .pneumatics import cylinder_step
from .recovery import deposit_at, remaining_at
from .tribology import sample_point

NEWTON_ITERATIONS = 1
CROSSING_ITERATIONS = 6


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
    track_energy: bool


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
    energy: np.ndarray
    """(runs, 5): disc, creep, resistance, damping, coupler [J]."""


class Field(NamedTuple):
    """A sampled field (:class:`.tribology.TribologyGrid`) as arrays: ``segments`` (runs or 1,
    n, 2, P), ``fixed`` (m, 3 + P), ``drawn`` (runs or 1, m, 3 + P)."""

    segments: np.ndarray
    x0: float
    dx: float
    fixed: np.ndarray
    drawn: np.ndarray


class Cleaning(NamedTuple):
    """The rail's dissipated energy (:class:`.recovery.RailCleaning`); ``enabled`` False leaves
    the contaminant as it is."""

    enabled: bool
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
    share = 1.0
    if cleaning.enabled:
        share = remaining_at(cleaning.energy[r], a, x, cleaning.x0, cleaning.cell,
                             cleaning.scale, cleaning.max_cleaned)
    grid = f.segments[r if f.segments.shape[0] > 1 else 0]
    drawn = f.drawn[r if f.drawn.shape[0] > 1 else 0]
    sample_point(grid, f.x0, f.dx, f.fixed, drawn, x, share, p)


@jit
def _newton(slip_start, accel, mass, h, v_ref, load, p, contact_stiffness, slip, iterations):
    """Newton iterations on the backward-Euler slip equation
    s = slip_start + h*(accel - F(s)/mass); returns the slip and the creep force there (the force
    at the last iterate carried to the root by its tangent, second-order small)."""
    f_creep = df = step = 0.0
    for _ in range(iterations):
        f_creep, df = polach(slip, v_ref, load, p[0], p[1], p[2], p[3], p[4], contact_stiffness)
        step = (slip - slip_start - h * (accel - f_creep / mass)) / (1.0 + h * df / mass)
        slip = slip - step
    return slip, f_creep - df * step


@jit
def _solve_slip(slip_start, accel, mass, h, v_ref, load, p, contact_stiffness, guess):
    """Backward Euler for the slip of one wheelset; returns the creep force F(s).

    One Newton step from ``guess``. Where the step crosses zero slip, across the creep curve's
    steep middle, the tangent of the saturated branch is no guide: the iteration restarts from
    zero slip and runs to convergence.
    """
    slip, f_creep = _newton(slip_start, accel, mass, h, v_ref, load, p, contact_stiffness, guess,
                            NEWTON_ITERATIONS)
    if slip * guess < 0.0 and abs(guess) > 0.0:
        _, f_creep = _newton(slip_start, accel, mass, h, v_ref, load, p, contact_stiffness, 0.0,
                             CROSSING_ITERATIONS)
    return f_creep


@jit
def rotate_wheel(v, omega, locked, f_guid, M_f, load, p, c, h):
    """Rotation of one wheelset over the substep ``h``: returns (held, creep force, omega).

    A locked wheel stays held while the disc holds the creep moment at full sliding; a held wheel
    does not turn, its slip is the wheelset speed, driven by the guidance alone. A wheel whose
    angular speed would cross zero locks.
    """
    R, J, m_wheelset, stiffness = c.R, c.J, c.m_wheelset, c.contact_stiffness
    v_ref = max(abs(v), c.v_min)
    hold = locked
    if hold:
        f_slide, _ = polach(v, v_ref, load, p[0], p[1], p[2], p[3], p[4], stiffness)
        hold = R * f_slide <= c.static_hold * M_f
    slip = v - R * omega
    if hold:
        force = _solve_slip(v, f_guid / m_wheelset + 0.0, m_wheelset, h, v_ref, load, p,
                            stiffness, slip)
        turned = 0.0
    else:
        force = _solve_slip(slip, f_guid / m_wheelset + R * M_f / J, c.slip_mass, h, v_ref,
                            load, p, stiffness, slip)
        turned = omega + h * (R * force - M_f) / J
    if turned < 0.0:
        hold = True
        force = _solve_slip(v, f_guid / m_wheelset, m_wheelset, h, v_ref, load, p, stiffness, v)
        turned = 0.0
    return hold, force, turned


@jit
def wheel_loads(s, c, offset, load_field, r, out):
    """Quasi-static axle loads of run ``r`` into ``out`` (4,): static share times the unevenness
    fluctuation, plus the load transfer from the latest accelerations and traction-rod forces."""
    body = (-c.m_body * s.a_body[r] * (c.h_body - c.h_secondary)) / c.bogie_distance
    relative = np.empty(1)  # once per run and period
    grid = load_field.segments[r if load_field.segments.shape[0] > 1 else 0]
    drawn = load_field.drawn[r if load_field.drawn.shape[0] > 1 else 0]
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
        sample_point(grid, load_field.x0, load_field.dx, load_field.fixed, drawn,
                     axle_position(s, offset, r, a), 1.0, relative)
        out[a] = c.q_static * relative[0] + transfer


@jit
def substep(s, c, offset, f, cleaning, coupler_t, coupler_f, command, p_h, r, t, h, lag, work,
            held):
    """Advance run ``r`` by ``h`` from time ``t``: forces, wheelset rotation, translation,
    rail cleaning, energy, stop, valves. ``work`` (13, 5) and ``held`` (4,) are scratch."""
    p, f_guid, dv_guidance, M_f = work[0], work[1, :4], work[2, :4], work[3, :4]
    f_creep, omega, v_wheelset, axle_x = work[4, :4], work[5, :4], work[6, :4], work[7, :4]
    f_secondary, dv_secondary = work[8, :2], work[9, :2]
    v_bogie, a_bogie = work[10, :2], work[11, :2]
    for b in range(2):
        dv_secondary[b] = s.v_body[r] - s.v_bogie[r, b]
        f_secondary[b] = c.k_secondary * s.d_bogie[r, b] + c.c_secondary * dv_secondary[b]
    for a in range(4):
        axle_x[a] = axle_position(s, offset, r, a)
        tribology_at(f, cleaning, r, a, axle_x[a], p)
        dv_guidance[a] = s.v_bogie[r, a // 2] - s.v_wheelset[r, a]
        f_guid[a] = c.k_guidance * s.d_wheelset[r, a] + c.c_guidance * dv_guidance[a]
        M_f[a] = c.moment_per_pa * max(s.p_cyl[r, a] - c.return_pressure, 0.0)
        held[a], f_creep[a], omega[a] = rotate_wheel(
            s.v_wheelset[r, a], s.omega[r, a], s.locked[r, a], f_guid[a], M_f[a],
            s.wheel_load[r, a], p, c, h)
        v_wheelset[a] = s.v_wheelset[r, a] + h * (f_guid[a] - f_creep[a]) / c.m_wheelset
    if cleaning.enabled:  # after every wheelset has met the rail as it was
        for a in range(4):
            creep_energy = h * abs(f_creep[a] * (v_wheelset[a] - c.R * omega[a]))
            deposit_at(cleaning.energy[r], a, axle_x[a], cleaning.x0, cleaning.cell,
                       creep_energy)
    for b in range(2):
        a_bogie[b] = (f_secondary[b] - (f_guid[2 * b] + f_guid[2 * b + 1])) / c.m_bogie
        v_bogie[b] = s.v_bogie[r, b] + h * a_bogie[b]
    coupler = np.interp(t, coupler_t, coupler_f) if coupler_t.size else 0.0
    v_old = s.v_body[r]
    f_res = c.mass * G * (c.c0 + c.c2 * (v_old * v_old)) if v_old > 0.0 else 0.0
    a_body = (coupler - f_res - (f_secondary[0] + f_secondary[1])) / c.m_body
    v_body = v_old + h * a_body
    if c.track_energy:
        _account(s, c, r, h, held, f_creep, M_f, omega, v_wheelset, v_bogie, v_body,
                 dv_guidance, dv_secondary, f_res, coupler)
    stopping = v_body <= 0.0
    if stopping:
        frac = v_old / max(v_old - v_body, 1e-12)
        s.stop_time[r] = t + frac * h
        s.stop_x[r] = s.x_body[r] + 0.5 * v_old * frac * h
        s.stopped[r] = True
    for a in range(4):
        s.a_wheelset[r, a] = (v_wheelset[a] - s.v_wheelset[r, a]) / h
        s.d_wheelset[r, a] = s.d_wheelset[r, a] + h * (v_bogie[a // 2] - v_wheelset[a])
        s.v_wheelset[r, a] = v_wheelset[a]
        s.omega[r, a], s.locked[r, a], s.f_creep[r, a] = omega[a], held[a], f_creep[a]
    for b in range(2):
        s.d_bogie[r, b] = s.d_bogie[r, b] + h * (v_body - v_bogie[b])
        s.v_bogie[r, b] = v_bogie[b]
        s.a_bogie[r, b] = a_bogie[b]
    s.x_body[r] = s.stop_x[r] if stopping else s.x_body[r] + h * v_body
    s.v_body[r], s.a_body[r] = v_body, a_body
    for a in range(4):
        before, target = s.p_cyl[r, a], command[r, a]
        new = cylinder_step(before, target, p_h[r], lag, c.refill_rate * h, c.vent_rate * h)
        if target < p_h[r]:
            s.vented[r, a] += max(before - new, 0.0) * c.litres_per_pa
        s.refill[r, a] += max(new - before, 0.0) * c.litres_per_pa
        s.p_cyl[r, a] = new


@jit
def _account(s, c, r, h, held, f_creep, M_f, omega, v_wheelset, v_bogie, v_body, dv_guidance,
             dv_secondary, f_res, coupler):
    """Energy bookkeeping of a substep with its mean velocities (exact for the kinetic
    energy): the moment the disc really exerted is the kinetic M_f while turning, else the
    holding moment."""
    disc = creep = damping_guidance = damping_secondary = 0.0
    v_body_mean = 0.5 * (s.v_body[r] + v_body)
    for a in range(4):
        b = a // 2
        moment = c.R * f_creep[a] + c.J * s.omega[r, a] / h if held[a] else M_f[a]
        omega_mean = 0.5 * (s.omega[r, a] + omega[a])
        v_wheelset_mean = 0.5 * (s.v_wheelset[r, a] + v_wheelset[a])
        v_bogie_mean = 0.5 * (s.v_bogie[r, b] + v_bogie[b])
        disc += moment * omega_mean
        creep += f_creep[a] * (v_wheelset_mean - c.R * omega_mean)
        damping_guidance += c.c_guidance * dv_guidance[a] * (v_bogie_mean - v_wheelset_mean)
    for b in range(2):
        v_bogie_mean = 0.5 * (s.v_bogie[r, b] + v_bogie[b])
        damping_secondary += c.c_secondary * dv_secondary[b] * (v_body_mean - v_bogie_mean)
    e = s.energy
    e[r, 0] += h * disc
    e[r, 1] += h * creep
    e[r, 2] += h * f_res * v_body_mean
    e[r, 3] += h * (damping_guidance + damping_secondary)
    e[r, 4] += h * coupler * v_body_mean


@jit
def advance_period(s, c, offset, f, load_field, cleaning, coupler_t, coupler_f, command, p_h,
                   t, dt, substeps, lag):
    """Advance every run that still moves by one control period ``dt`` in ``substeps`` from
    time ``t``; returns the time at its end. Runs at rest keep their state (and loads)."""
    h = dt / substeps
    work = np.empty((13, 5))
    held = np.empty(4, np.bool_)
    load, omega_start = work[12, :4], np.empty(4)
    for r in range(s.x_body.size):
        omega_start[:] = s.omega[r]
        if not s.stopped[r]:
            wheel_loads(s, c, offset, load_field, r, load)
            s.wheel_load[r] = load
        tr = t
        for _ in range(substeps):
            if not s.stopped[r]:
                substep(s, c, offset, f, cleaning, coupler_t, coupler_f, command, p_h, r, tr, h,
                        lag, work, held)
            tr += h
        for a in range(4):
            s.ang_acc[r, a] = (s.omega[r, a] - omega_start[a]) / dt
    end = t
    for _ in range(substeps):
        end += h
    return end


@jit
def observe_axles(s, c, offset, f, cleaning, with_peak, search, axle_x, creepage, mu_peak,
                  nu_peak):
    """Per wheelset of every run: its position, creepage (-1 for a locked wheel that slides)
    and, ``with_peak``, the local adhesion peak (``search``: the creepages, their logarithms and
    the log step of :func:`.adhesion.peak_at`); else NaN."""
    creepages, log_creepages, log_step = search
    p = np.empty(5)
    mu = np.empty(creepages.size)
    for r in range(s.x_body.size):
        for a in range(4):
            x = axle_position(s, offset, r, a)
            v = s.v_wheelset[r, a]
            axle_x[r, a] = x
            if s.locked[r, a] and abs(v) > c.v_min:
                creepage[r, a] = -1.0
            else:
                creepage[r, a] = (c.R * s.omega[r, a] - v) / max(abs(v), c.v_min)
            mu_peak[r, a] = nu_peak[r, a] = np.nan
            if with_peak:
                tribology_at(f, cleaning, r, a, x, p)
                mu_peak[r, a], nu_peak[r, a] = peak_at(v, s.wheel_load[r, a], p,
                                                       c.contact_stiffness, c.v_min, creepages,
                                                       log_creepages, log_step, mu)
