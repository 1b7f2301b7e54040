"""Figures of merit of a stop, accumulated step by step from observations.

The same accumulator serves the in-process simulation, the node graph's plant and the analysis of
a recording, so that all three report the same numbers for the same run. The figures are those
test labs report after WSP tests under EN 15595 (as a test lab's public description lists them;
the standard's text, and with it its "WSP efficiency" formula, was not available): stopping
distance and its extension against the same stop on clean rail, adhesion utilisation on the
low-adhesion sections, air consumption, wheel-slide criteria (longest lock and longest slide
per axle). Definitions: the manual, doc/reference/kpis.md.
"""
from __future__ import annotations

import numpy as np

from .kernel import jit, maximum
from .params import Spec
from .pneumatics import P_ATM, demand_started

CREEPAGE_MIN_SPEED = 0.5
"""Vehicle speed [m/s] below which creepage figures are not accumulated: near standstill creepage
is ill-defined (the guidance springs rock the wheelsets) and devices stop acting."""

KPI_SPECS = {
    "low_adhesion_mu": Spec(
        "1", 0.15, 0.01, 1.0,
        "derived: above the 0.11 to 0.12 adhesion that full service braking at 1.0 to "
        "1.2 m/s^2 demands (with margin for the load transfer off the trailing axles), so every "
        "contact where adhesion can limit the brake counts; below the peak of the Polach wet "
        "set (0.23 to 0.27), which never limits it; oil and leaf layers lie below 0.1, the level "
        "taken as needed for safe operation (typical, not verified)",
        "local adhesion peak mu_peak below which an axle's contact is on a low-adhesion "
        "section"),
}
AXLE_FIGURES = ("max_abs_creepage", "time_beyond_peak_s", "locked_time_s", "locked_distance_m",
                "longest_lock_s", "longest_lock_m", "longest_slide_s", "longest_slide_m",
                "low_adhesion_distance_m", "air_consumption_l")
"""The figures of each entry of a row's ``axles`` list, besides ``axle`` (1..4); all numbers."""
WORST_AXLE = ("longest_lock_s", "longest_lock_m", "longest_slide_s", "longest_slide_m")
"""Per-axle figures a row also gives as their largest over the axles."""


class Episodes:
    """The longest uninterrupted episode of a per-axle condition, in time and in distance (each
    its own longest: the two may come from different episodes); :func:`_accumulate` updates it
    in place."""

    def __init__(self, shape):
        self.time = np.zeros(shape)
        self.distance = np.zeros(shape)
        self.longest_time = np.zeros(shape)
        self.longest_distance = np.zeros(shape)

    @property
    def arrays(self) -> tuple:
        return self.time, self.distance, self.longest_time, self.longest_distance


@jit
def _episode(active, dt, ds, time, distance, longest_time, longest_distance):
    """One period of ``dt`` [s] over which the coach travels ``ds`` [m], at one element: its
    ``(time, distance, longest_time, longest_distance)`` after it."""
    time = time + dt if active else 0.0
    distance = distance + ds if active else 0.0
    return time, distance, maximum(longest_time, time), maximum(longest_distance, distance)


@jit
def _count_air(p_cyl, p_cmd, p_h, air, litres_per_pa):
    """Free air [l at ``P_ATM``, ``litres_per_pa`` per Pa of one cylinder] let out through the
    dump valves over the period that ends with the pressures ``p_cyl`` [Pa], into ``air``'s
    sums; then this period's pressures, commands ``p_cmd`` and ``p_h`` [Pa] into ``air`` for
    the next. A pressure fall counts where the period's command was below its p_h; a fall that
    follows p_h itself is the distributor's. Nothing counts before the first period."""
    vented, p_prev, cmd_prev, p_h_prev, counted = air
    runs, axles = p_cyl.shape
    for r in range(runs):
        for a in range(axles):
            if counted[0]:
                fall = maximum(p_prev[r, a] - p_cyl[r, a], 0.0)
                vented[r, a] += (fall if cmd_prev[r, a] < p_h_prev[r] else 0.0) * litres_per_pa
            p_prev[r, a], cmd_prev[r, a] = p_cyl[r, a], p_cmd[r, a]
        p_h_prev[r] = p_h[r]
    counted[0] = True


@jit
def _accumulate(started, x, v, creepage, nu_peak, mu_used, mu_peak, wheel_load, locked_obs,
                stopped, p_h, dt, low_mu, axle, slides, locks, run):
    """One period of :meth:`KpiAccumulator.update` after the air count (``started``: the
    brake demand is on), state in place: ``axle`` the per-axle sums, ``slides`` and ``locks``
    the episodes, ``run`` the sums and start values per run."""
    (max_abs_creepage, beyond_peak, locked_time, locked_distance, low_distance, low_used,
     low_available) = axle
    used, available, x_start, v_start = run
    slide_t, slide_d, slide_longest_t, slide_longest_d = slides
    lock_t, lock_d, lock_longest_t, lock_longest_d = locks
    runs, axles = creepage.shape
    for r in range(runs):
        if started and np.isnan(x_start[r]):
            x_start[r], v_start[r] = x[r], v[r]
        running = not stopped[r]
        rolling = running and abs(v[r]) >= CREEPAGE_MIN_SPEED
        ds = abs(v[r]) * dt
        braking = running and p_h[r] > 0.0
        used_sum = available_sum = 0.0
        for a in range(axles):
            if rolling:
                max_abs_creepage[r, a] = maximum(max_abs_creepage[r, a], abs(creepage[r, a]))
            sliding = rolling and creepage[r, a] < nu_peak[r, a]
            beyond_peak[r, a] += dt if sliding else 0.0
            (slide_t[r, a], slide_d[r, a], slide_longest_t[r, a],
             slide_longest_d[r, a]) = _episode(sliding, dt, ds, slide_t[r, a], slide_d[r, a],
                                               slide_longest_t[r, a], slide_longest_d[r, a])
            locked = running and locked_obs[r, a]
            locked_time[r, a] += dt if locked else 0.0
            locked_distance[r, a] += ds if locked else 0.0
            (lock_t[r, a], lock_d[r, a], lock_longest_t[r, a],
             lock_longest_d[r, a]) = _episode(locked, dt, ds, lock_t[r, a], lock_d[r, a],
                                              lock_longest_t[r, a], lock_longest_d[r, a])
            u, av = mu_used[r, a] * wheel_load[r, a], mu_peak[r, a] * wheel_load[r, a]
            used_sum = u if a == 0 else used_sum + u
            available_sum = av if a == 0 else available_sum + av
            low = braking and mu_peak[r, a] < low_mu
            low_distance[r, a] += ds if low else 0.0
            low_used[r, a] += u * ds if low else 0.0
            low_available[r, a] += av * ds if low else 0.0
        used[r] += used_sum if braking else 0.0
        available[r] += available_sum if braking else 0.0


def _floats(x):
    return np.ascontiguousarray(x, dtype=float)


class KpiAccumulator:
    """Feed :meth:`update` once per control period with the observation at ``t_k`` and the
    commands applied over ``[t_k, t_k+1)``; read :meth:`result` at the end.

    ``obs`` needs the attributes ``t, x, v, creepage, nu_peak, mu_used, mu_peak, wheel_load,
    locked, p_cyl, stopped, stop_time, stop_x`` (arrays over runs, axles last). Each period
    counts as ``dt`` at the state observed at its start; ``ds = |v| dt`` is the coach's travel.
    """

    def __init__(self, n_runs: int, dt: float, cylinder_volume: float, demand_start: float,
                 low_adhesion_mu: float = KPI_SPECS["low_adhesion_mu"].default):
        self.dt = dt
        self.demand_start = demand_start
        self.low_adhesion_mu = low_adhesion_mu
        shape = (n_runs, 4)
        self.max_abs_creepage = np.zeros(shape)
        self.beyond_peak = np.zeros(shape)
        self.locked_time = np.zeros(shape)
        self.locked_distance = np.zeros(shape)
        self.locks = Episodes(shape)
        self.slides = Episodes(shape)
        self.vented = np.zeros(shape)
        self._air = (self.vented, np.zeros(shape), np.zeros(shape), np.zeros(n_runs),
                     np.zeros(1, dtype=bool))
        """:func:`_count_air`'s state: the sums and the previous period's pressures, commands
        and p_h, and whether there was one."""
        self._litres_per_pa = 1e3 * cylinder_volume / P_ATM
        self.used = np.zeros(n_runs)
        self.available = np.zeros(n_runs)
        self.low_distance = np.zeros(shape)
        self.low_used = np.zeros(shape)
        self.low_available = np.zeros(shape)
        self._axle_sums = (self.max_abs_creepage, self.beyond_peak, self.locked_time,
                           self.locked_distance, self.low_distance, self.low_used,
                           self.low_available)
        """The per-axle figures :func:`_accumulate` updates in place."""
        self.x_start = np.full(n_runs, np.nan)
        self.v_start = np.full(n_runs, np.nan)
        self._run_sums = (self.used, self.available, self.x_start, self.v_start)
        """The figures per run :func:`_accumulate` updates in place."""
        self.stop_time = np.full(n_runs, np.nan)
        self.stop_x = np.full(n_runs, np.nan)
        self.t_end = 0.0
        self.x_end = np.zeros(n_runs)
        # one period of no run: the kernel is loaded (compiled on the first run after an
        # install) while the accumulator is built, not in its first period
        runs, axles = np.empty(0), np.empty((0, 4))
        _accumulate(False, runs, runs, axles, axles, axles, axles, axles, np.empty((0, 4), bool),
                    np.empty(0, bool), runs, float(dt), float(low_adhesion_mu), (axles,) * 7,
                    (axles,) * 4, (axles,) * 4, (runs,) * 4)
        _count_air(axles, axles, runs, (axles, axles, axles, runs, np.zeros(1, dtype=bool)),
                   self._litres_per_pa)

    def update(self, obs, p_cmd, p_h) -> None:
        """Account for one control period. ``p_cmd`` (runs, 4), ``p_h`` (runs,) [Pa]."""
        p_h = _floats(p_h)
        _count_air(_floats(obs.p_cyl), _floats(p_cmd), p_h, self._air, self._litres_per_pa)
        _accumulate(bool(demand_started(obs.t, self.demand_start)), _floats(obs.x),
                    _floats(obs.v), _floats(obs.creepage), _floats(obs.nu_peak),
                    _floats(obs.mu_used), _floats(obs.mu_peak), _floats(obs.wheel_load),
                    np.ascontiguousarray(obs.locked, dtype=bool),
                    np.ascontiguousarray(obs.stopped, dtype=bool), p_h, float(self.dt),
                    float(self.low_adhesion_mu), self._axle_sums, self.slides.arrays,
                    self.locks.arrays, self._run_sums)
        self.stop_time = np.asarray(obs.stop_time, float)
        self.stop_x = np.asarray(obs.stop_x, float)
        self.t_end, self.x_end = obs.t, np.asarray(obs.x, float)

    def axle_figures(self) -> dict:
        """Every figure of :data:`AXLE_FIGURES` as an array (runs, 4)."""
        return {"max_abs_creepage": self.max_abs_creepage,
                "time_beyond_peak_s": self.beyond_peak,
                "locked_time_s": self.locked_time,
                "locked_distance_m": self.locked_distance,
                "longest_lock_s": self.locks.longest_time,
                "longest_lock_m": self.locks.longest_distance,
                "longest_slide_s": self.slides.longest_time,
                "longest_slide_m": self.slides.longest_distance,
                "low_adhesion_distance_m": self.low_distance,
                "air_consumption_l": self.vented}

    def result(self, labels: dict | None = None, clean_rail_distance=None) -> list[dict]:
        """One dict per run. ``clean_rail_distance`` (runs,) gives the extension figures."""
        stopped = np.isfinite(self.stop_time)
        end_t = np.where(stopped, self.stop_time, self.t_end)
        end_x = np.where(stopped, self.stop_x, self.x_end)
        distance = end_x - self.x_start
        braking_time = end_t - self.demand_start
        whole_stop = _ratio(self.used, self.available)
        low = _ratio(self.low_used.sum(-1), self.low_available.sum(-1))
        axles = self.axle_figures()
        out = []
        for k in range(distance.size):
            row = dict(labels or {})
            row.update({
                "stopped": bool(stopped[k]),
                "stopping_distance_m": float(distance[k]),
                "braking_time_s": float(braking_time[k]),
                "mean_deceleration_m_s2": (float(self.v_start[k] / braking_time[k])
                                           if stopped[k] else None),
                "low_adhesion_utilisation": _num(low[k]),
                "whole_stop_adhesion_utilisation": _num(whole_stop[k]),
                "air_consumption_l": float(self.vented[k].sum()),
                "max_locked_distance_m": float(self.locked_distance[k].max()),
                **{name: float(axles[name][k].max()) for name in WORST_AXLE},
            })
            if clean_rail_distance is not None:
                clean = float(np.asarray(clean_rail_distance)[k])
                row["clean_rail_stopping_distance_m"] = clean
                row["stopping_distance_extension_m"] = float(distance[k] - clean)
                row["stopping_distance_extension_pct"] = float(
                    100.0 * (distance[k] - clean) / clean)
            row["axles"] = [{"axle": i + 1, **{name: float(axles[name][k, i])
                                               for name in AXLE_FIGURES}}
                            for i in range(4)]
            out.append(row)
        return out


def _ratio(a, b):
    """``a / b`` where ``b > 0``, else NaN."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(b > 0, a / np.where(b > 0, b, 1.0), np.nan)


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None
