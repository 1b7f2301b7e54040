"""The stochastic track tribology field p(nu, x, w) of the paper (sections 3 and 4).

Along the track the tribology vector ``p`` (Polach's parameters, :data:`adhesion.P_NAMES`) is the
base rail condition times a spatially correlated random variation (an exponentially correlated
Gaussian field per parameter, correlation length ``correlation_length_m``) with contaminated
patches laid over it (the paper's 4.7 m oil spot by default). A realisation ``w`` is fixed by its
seed: the same seed gives the same field, bit for bit, on any batch size.

The field is held on a regular grid (:class:`TribologyGrid`) so that the track_tribology node can
publish exactly what the in-process simulation samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .adhesion import P_NAMES, P_SPECS

SEED_STREAM_FIELD = 1
"""Child index of a run's SeedSequence used for the tribology field."""


@dataclass(frozen=True)
class TribologyGrid:
    """``values[..., i, j]`` is parameter ``names[j]`` at ``x0 + i*dx``; shape (n, P) or (runs, n, P)."""

    x0: float
    dx: float
    names: tuple
    values: np.ndarray

    def sample(self, x):
        """Linear interpolation at positions ``x`` shaped (runs, ...) -> (runs, ..., P).

        A single-run grid (n, P) serves every row of ``x``. Outside the grid the end value holds.
        """
        n = self.values.shape[-2]
        u = np.clip((x - self.x0) / self.dx, 0.0, n - 1.000001)
        i = u.astype(np.intp)
        f = (u - i)[..., None]
        if self.values.ndim == 2:
            lo, hi = self.values[i], self.values[i + 1]
        else:
            runs = np.arange(x.shape[0]).reshape((-1,) + (1,) * (x.ndim - 1))
            lo, hi = self.values[runs, i], self.values[runs, i + 1]
        return lo + f * (hi - lo)

    def run(self, k: int) -> "TribologyGrid":
        """The single-run grid of batch row ``k``."""
        return TribologyGrid(self.x0, self.dx, self.names, self.values[k])

    @property
    def x(self):
        return self.x0 + self.dx * np.arange(self.values.shape[-2])


def ar1(xi: np.ndarray, rho: float) -> np.ndarray:
    """Stationary unit-variance AR(1) along axis 0 (lag-one correlation ``rho``) driven by ``xi``."""
    z = np.empty_like(xi)
    z[0] = xi[0]
    scale = np.sqrt(1.0 - rho * rho)
    for i in range(1, xi.shape[0]):
        z[i] = rho * z[i - 1] + scale * xi[i]
    return z


def _patch_weight(x, start, length, edge):
    """1 inside [start, start+length], 0 outside, with linear edges of width ``edge`` inside the patch."""
    if edge <= 0.0:
        return ((x >= start) & (x <= start + length)).astype(float)
    rise = np.clip((x - start) / edge, 0.0, 1.0)
    fall = np.clip((start + length - x) / edge, 0.0, 1.0)
    return np.minimum(rise, fall)


def realise(track: dict, patches: list, seeds) -> TribologyGrid:
    """The field for each seed in ``seeds`` (a sequence of ints): values shaped (runs, n, P).

    ``track`` is the validated ``track`` section of a scenario, ``patches`` its ``patches`` list
    (each with ``start_m``, ``length_m``, ``edge_m`` and a full tribology vector).
    """
    dx = track["grid_step_m"]
    x0 = track["start_m"]
    n = int(np.floor((track["end_m"] - x0) / dx)) + 1
    x = x0 + dx * np.arange(n)
    base = np.array([track[f"base_{k}"] for k in P_NAMES])
    sigma = np.array([track[f"sigma_{k}"] for k in P_NAMES])
    rho = float(np.exp(-dx / track["correlation_length_m"]))
    xi = np.stack([
        np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(2)[SEED_STREAM_FIELD])
        .standard_normal((n, len(P_NAMES)))
        for seed in seeds], axis=1)
    z = np.moveaxis(ar1(xi, rho), 0, 1)
    values = base * np.exp(sigma * z - 0.5 * sigma * sigma)
    for patch in patches:
        weight = _patch_weight(x, patch["start_m"], patch["length_m"], patch["edge_m"])[None, :, None]
        target = np.array([patch[k] for k in P_NAMES])
        values = values * (1.0 - weight) + target * weight
    lo = np.array([P_SPECS[k].lo for k in P_NAMES])
    hi = np.array([P_SPECS[k].hi for k in P_NAMES])
    return TribologyGrid(float(x0), float(dx), P_NAMES, np.clip(values, lo, hi))
