"""Figures of merit of a stop, accumulated step by step from observations.

The same accumulator serves the in-process simulation, the node graph's plant and the analysis of
a recording, so that all three report the same numbers for the same run. Definitions follow the
figures test labs report under EN 15595 (as a test lab's public description lists them; the
standard's text was not verified): stopping distance and its extension against the same stop on
clean rail, adhesion utilisation, air consumption, wheel-slide criteria.
"""
from __future__ import annotations

import numpy as np

from .pneumatics import demand_started, dumped_free_air_l

CREEPAGE_MIN_SPEED = 0.5
"""Vehicle speed [m/s] below which creepage figures are not accumulated: near standstill creepage
is ill-defined (the guidance springs rock the wheelsets) and devices stop acting."""


class KpiAccumulator:
    """Feed :meth:`update` once per control period with the observation at ``t_k`` and the
    commands applied over ``[t_k, t_k+1)``; read :meth:`result` at the end.

    ``obs`` needs the attributes ``t, x, v, creepage, nu_peak, mu_used, mu_peak, wheel_load,
    locked, p_cyl, stopped, stop_time, stop_x`` (arrays over runs, axles last).
    """

    def __init__(self, n_runs: int, dt: float, cylinder_volume: float, demand_start: float):
        self.dt = dt
        self.cylinder_volume = cylinder_volume
        self.demand_start = demand_start
        self.max_abs_creepage = np.zeros((n_runs, 4))
        self.beyond_peak = np.zeros((n_runs, 4))
        self.locked_time = np.zeros((n_runs, 4))
        self.locked_distance = np.zeros((n_runs, 4))
        self.vented = np.zeros((n_runs, 4))
        self.used = np.zeros(n_runs)
        self.available = np.zeros(n_runs)
        self.x_start = np.full(n_runs, np.nan)
        self.v_start = np.full(n_runs, np.nan)
        self.last = None
        self.stop_time = np.full(n_runs, np.nan)
        self.stop_x = np.full(n_runs, np.nan)
        self.t_end = 0.0
        self.x_end = np.zeros(n_runs)

    def update(self, obs, p_cmd, p_h) -> None:
        """Account for one control period. ``p_cmd`` (runs, 4), ``p_h`` (runs,) [Pa]."""
        p_h = np.asarray(p_h, float)
        if demand_started(obs.t, self.demand_start):
            first = np.isnan(self.x_start)
            self.x_start = np.where(first, obs.x, self.x_start)
            self.v_start = np.where(first, obs.v, self.v_start)
        if self.last is not None:
            p_prev, cmd_prev, p_h_prev = self.last
            self.vented += dumped_free_air_l(p_prev, obs.p_cyl, cmd_prev, p_h_prev[:, None],
                                             self.cylinder_volume)
        self.last = (np.asarray(obs.p_cyl, float).copy(), np.asarray(p_cmd, float).copy(),
                     p_h.copy())
        running = ~np.asarray(obs.stopped, bool)
        axle_running = running[:, None]
        rolling = axle_running & (np.abs(obs.v) >= CREEPAGE_MIN_SPEED)[:, None]
        self.max_abs_creepage = np.where(
            rolling, np.maximum(self.max_abs_creepage, np.abs(obs.creepage)),
            self.max_abs_creepage)
        dt = self.dt
        self.beyond_peak += np.where(rolling & (obs.creepage < obs.nu_peak), dt, 0.0)
        locked = axle_running & np.asarray(obs.locked, bool)
        self.locked_time += np.where(locked, dt, 0.0)
        self.locked_distance += np.where(locked, np.abs(obs.v)[:, None] * dt, 0.0)
        braking = running & (p_h > 0.0)
        self.used += np.where(braking, (obs.mu_used * obs.wheel_load).sum(-1), 0.0)
        self.available += np.where(braking, (obs.mu_peak * obs.wheel_load).sum(-1), 0.0)
        self.stop_time = np.asarray(obs.stop_time, float)
        self.stop_x = np.asarray(obs.stop_x, float)
        self.t_end, self.x_end = obs.t, np.asarray(obs.x, float)

    def result(self, labels: dict | None = None, clean_rail_distance=None) -> list[dict]:
        """One dict per run. ``clean_rail_distance`` (runs,) gives the extension figures."""
        stopped = np.isfinite(self.stop_time)
        end_t = np.where(stopped, self.stop_time, self.t_end)
        end_x = np.where(stopped, self.stop_x, self.x_end)
        distance = end_x - self.x_start
        braking_time = end_t - self.demand_start
        with np.errstate(invalid="ignore", divide="ignore"):
            utilisation = np.where(self.available > 0, self.used / self.available, np.nan)
        out = []
        for k in range(distance.size):
            row = dict(labels or {})
            row.update({
                "stopped": bool(stopped[k]),
                "stopping_distance_m": float(distance[k]),
                "braking_time_s": float(braking_time[k]),
                "mean_deceleration_m_s2": (float(self.v_start[k] / braking_time[k])
                                           if stopped[k] else None),
                "adhesion_utilisation": _num(utilisation[k]),
                "air_consumption_l": float(self.vented[k].sum()),
            })
            if clean_rail_distance is not None:
                clean = float(np.asarray(clean_rail_distance)[k])
                row["clean_rail_stopping_distance_m"] = clean
                row["stopping_distance_extension_m"] = float(distance[k] - clean)
                row["stopping_distance_extension_pct"] = float(
                    100.0 * (distance[k] - clean) / clean)
            row["axles"] = [
                {"axle": i + 1,
                 "max_abs_creepage": float(self.max_abs_creepage[k, i]),
                 "time_beyond_peak_s": float(self.beyond_peak[k, i]),
                 "locked_time_s": float(self.locked_time[k, i]),
                 "locked_distance_m": float(self.locked_distance[k, i]),
                 "air_consumption_l": float(self.vented[k, i])}
                for i in range(4)]
            out.append(row)
        return out


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None
