"""The track ahead of each wheelset, as only an oracle knows it: the ``ideal`` bound's preview.

For an axle inside a contaminated stretch (one patch or several that touch, edges included):
the distance to its end, the lowest adhesion peak of its patches ahead at the axle's speed and
load with the distances to that patch's full-weight start and to its end, and the lowest peak
of the stretch beyond that end (a low patch inside a higher one ends before the stretch does);
outside one, the same of the next patch ahead. The patches are the scenario's fixed ones and the
run's drawn ones (:class:`.tribology.TribologyGrid`), at full weight: the cleaning of the rail by
the axles ahead is not foreseen, so the peak is the lower bound of what the axle meets. With
adhesion recovery on, an axle inside a stretch with axles behind it cleans the rail for them.
"""
from __future__ import annotations

import numpy as np

from .adhesion import adhesion_peak
from .tribology import TribologyGrid


class Preview:
    """The patch extents and Polach parameters of every run of a batch, and :meth:`ahead`."""

    def __init__(self, grid: TribologyGrid, n_runs: int, contact_stiffness: float,
                 v_min: float, sliding_floor: float, cleans: bool):
        names = grid.names
        fixed = np.array([[p["start_m"], p["length_m"], p["edge_m"], *(p[k] for k in names)]
                          for p in grid.patches], dtype=float).reshape(-1, 3 + len(names))
        self.rows = []
        for r in range(n_runs):
            drawn = grid.drawn[r if grid.drawn.shape[0] > 1 else 0]
            real = np.isfinite(drawn[:, 0]) & (drawn[:, 1] > 0)  # not the padding
            rows = np.vstack([fixed, drawn[real]])
            self.rows.append(rows[np.argsort(rows[:, 0] - rows[:, 2])])
        self.stiffness, self.v_min, self.floor = contact_stiffness, v_min, sliding_floor
        self.cleans = cleans
        """Whether the dissipated energy cleans the rail (adhesion recovery on)."""

    def ahead(self, axle_x, v, wheel_load) -> tuple[np.ndarray, ...]:
        """``(remaining_m, to_core_m, mu_patch, cleaning, to_low_end_m, mu_after)`` (runs, 4) at
        the axles' positions ``axle_x``: the distance to the end of the stretch each is in (0
        outside); the distance to the full-weight start of the stretch's lowest patch ahead, or
        outside one of the next patch ahead (inf without one); that patch's peak at the coach
        speed ``v`` (runs,) and the axle loads (1 without one); 1 where the axle's slip cleans
        the rail for the axles behind it (inside a stretch, recovery on, not the last axle),
        else 0; inside a stretch the distance to the end of its lowest patch (0 outside); and
        the lowest peak of the patches reaching beyond that end (1 without one)."""
        remaining = np.zeros(axle_x.shape)
        to_low_end = np.zeros(axle_x.shape)
        to_core = np.full(axle_x.shape, np.inf)
        params = np.zeros(axle_x.shape + (5,))
        beyond_known = np.zeros(axle_x.shape, dtype=bool)
        beyond_params = np.zeros(axle_x.shape + (5,))
        for r, rows in enumerate(self.rows):
            start, end = rows[:, 0] - rows[:, 2], rows[:, 0] + rows[:, 1] + rows[:, 2]
            for a in range(axle_x.shape[1]):
                x = axle_x[r, a]
                stretch = (start <= x) & (end > x)
                if stretch.any():
                    last = end[stretch].max()
                    while True:
                        touching = (start <= last) & (end > last)
                        if not touching.any():
                            break
                        last = end[touching].max()
                    chain = np.nonzero((end > x) & (start <= last))[0]
                    j = chain[np.argmin(rows[chain, 3])]
                    remaining[r, a], to_low_end[r, a] = last - x, end[j] - x
                    beyond = chain[end[chain] > end[j]]
                    if beyond.size:
                        beyond_known[r, a] = True
                        beyond_params[r, a] = rows[beyond[np.argmin(rows[beyond, 3])], 3:8]
                else:
                    later = np.nonzero(start > x)[0]
                    if later.size == 0:
                        continue
                    j = later[0]
                to_core[r, a] = rows[j, 0] - x
                params[r, a] = rows[j, 3:8]
        cleaning = np.zeros(axle_x.shape)
        if self.cleans:
            cleaning[:, :-1] = remaining[:, :-1] > 0.0
        speed = np.broadcast_to(np.abs(np.asarray(v, float))[:, None], axle_x.shape)
        load = np.asarray(wheel_load)
        mu = self._peaks(np.isfinite(to_core), params, speed, load)
        mu_after = self._peaks(beyond_known, beyond_params, speed, load)
        return remaining, to_core, mu, cleaning, to_low_end, mu_after

    def _peaks(self, known, params, speed, load) -> np.ndarray:
        """The adhesion peak of the patches ``params`` where ``known``, else 1."""
        mu = np.ones(known.shape)
        if known.any():
            mu[known], _ = adhesion_peak(speed[known], load[known], params[known],
                                         self.stiffness, self.v_min, floor=self.floor)
        return mu
