"""The stochastic track tribology field p(nu, x, w) of the paper (sections 3 and 4).

Along the track the tribology vector ``p`` (Polach's parameters, :data:`adhesion.P_NAMES`) is the
base rail condition times a spatially correlated random variation (an exponentially correlated
Gaussian field per parameter, correlation length ``correlation_length_m``) with contaminated
patches laid over it (the paper's 4.7 m oil spot by default). A realisation ``w`` is fixed by its
seed: the same seed gives the same field, bit for bit, on any batch size.

The random part is held on a regular grid and the patches as a list (:class:`TribologyGrid`), so
that the track_tribology node can publish exactly what the in-process simulation samples.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .adhesion import P_NAMES, P_SPECS

SEED_STREAM_FIELD = 1
"""Child index of a run's SeedSequence used for the tribology field."""


@dataclass(frozen=True)
class TribologyGrid:
    """The field: ``values[..., i, j]`` is parameter ``names[j]`` of the random base condition at
    ``x0 + i*dx`` (shape (n, P), or (runs, n, P) for a batch), and ``patches`` lie over it.

    Each patch is a mapping with ``start_m``, ``length_m``, ``edge_m`` and one value per name.
    """

    x0: float
    dx: float
    names: tuple
    values: np.ndarray
    patches: tuple = ()

    def sample(self, x):
        """The field at positions ``x`` shaped (runs, ...) -> (runs, ..., P).

        Linear interpolation of the grid (a single-run grid serves every row of ``x``; outside the
        grid the end value holds), then each patch blended in by its weight.
        """
        n = self.values.shape[-2]
        u = np.minimum(np.maximum((x - self.x0) / self.dx, 0.0), n - 1.000001)
        i = u.astype(np.intp)
        if self.values.ndim == 3:
            i += (n * np.arange(x.shape[0])).reshape((-1,) + (1,) * (x.ndim - 1))
        segment = self._segments.take(i, axis=0)  # (..., 2, P): value and rise to the next point
        p = segment[..., 0, :] + (u - np.floor(u))[..., None] * segment[..., 1, :]
        for patch in self.patches:
            w = patch_weight(x, patch["start_m"], patch["length_m"], patch["edge_m"])
            if w.any():
                target = np.array([patch[k] for k in self.names])
                p = p + w[..., None] * (target - p)
        return p

    @cached_property
    def _segments(self):
        """Per grid interval: the value at its start and the rise to its end (runs stacked)."""
        v = self.values
        rise = np.diff(v, axis=-2, append=v[..., -1:, :])
        return np.stack([v, rise], axis=-2).reshape(-1, 2, v.shape[-1])

    def run(self, k: int) -> TribologyGrid:
        """The single-run field of batch row ``k``."""
        return TribologyGrid(self.x0, self.dx, self.names, self.values[k], self.patches)

    @property
    def x(self):
        return self.x0 + self.dx * np.arange(self.values.shape[-2])


def correlated_normals(seeds, stream: int, n: int, count: int, rho: float) -> np.ndarray:
    """Per seed, ``count`` independent stationary unit-variance AR(1) sequences of length ``n``
    with lag-one correlation ``rho``, from child ``stream`` of the seed's SeedSequence.

    Shape (runs, n, count); each run's rows depend on its own seed only.
    """
    xi = np.stack([np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(2)[stream])
                   .standard_normal((n, count)) for seed in seeds], axis=1)
    z = np.empty_like(xi)
    z[0] = xi[0]
    scale = np.sqrt(1.0 - rho * rho)
    for i in range(1, n):
        z[i] = rho * z[i - 1] + scale * xi[i]
    return np.moveaxis(z, 0, 1)


def patch_weight(x, start, length, edge):
    """1 inside [start, start+length], 0 outside, rising linearly over ``edge`` inside each end."""
    if edge <= 0.0:
        return ((x >= start) & (x <= start + length)).astype(float)
    rise = (x - start) / edge
    fall = (start + length - x) / edge
    return np.maximum(np.minimum(np.minimum(rise, fall), 1.0), 0.0)


def realise(track: dict, patches: list, seeds) -> TribologyGrid:
    """The field for each seed in ``seeds`` (a sequence of ints): values shaped (runs, n, P).

    ``track`` is the validated ``track`` section of a scenario, ``patches`` its ``patches`` list
    (each with ``start_m``, ``length_m``, ``edge_m`` and a full tribology vector).
    The patches are carried along, not burnt into the grid.
    """
    dx = track["grid_step_m"]
    x0 = track["start_m"]
    n = int(np.floor((track["end_m"] - x0) / dx)) + 1
    base = np.array([track[f"base_{k}"] for k in P_NAMES])
    sigma = np.array([track[f"sigma_{k}"] for k in P_NAMES])
    rho = float(np.exp(-dx / track["correlation_length_m"]))
    z = correlated_normals(seeds, SEED_STREAM_FIELD, n, len(P_NAMES), rho)
    values = base * np.exp(sigma * z - 0.5 * sigma * sigma)
    lo = np.array([P_SPECS[k].lo for k in P_NAMES])
    hi = np.array([P_SPECS[k].hi for k in P_NAMES])
    return TribologyGrid(float(x0), float(dx), P_NAMES, np.clip(values, lo, hi),
                         tuple(dict(p) for p in patches))
