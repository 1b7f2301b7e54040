"""PNG plots of one or several runs, side by side (one column per run, shared axes).

A run is a :class:`Run`: a label, its time series at the control period (``t`` (steps,) [s];
``x``, ``v``, ``p_h`` (steps,); ``creepage``, ``p_cyl``, ``p_cmd``, ``axle_x``, ``mu_used``,
``mu_peak``, ``nu_peak`` (steps, 4); SI units) and its scenario.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from antislip_ros.core import control  # noqa: E402
from antislip_ros.core.params import BAR  # noqa: E402
from antislip_ros.core.pneumatics import demand_started  # noqa: E402

AXLES = 4
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


@dataclass
class Run:
    label: str
    trace: dict
    scenario: object  # antislip_ros.core.scenario.Scenario


def _columns(runs, rows, title, height=2.2):
    fig, axes = plt.subplots(rows, len(runs), figsize=(4.8 * len(runs), height * rows + 0.8),
                             sharex="row", sharey="row", squeeze=False)
    fig.suptitle(title)
    for j, run in enumerate(runs):
        axes[0, j].set_title(run.label, fontsize=9)
    return fig, axes


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def speed_distance(runs: list[Run], path: Path, overlay: bool = False) -> Path:
    """Speed [km/h] and distance since the brake demand [m] over time: one column per run, or
    with ``overlay`` one line per run on shared axes."""
    if overlay:
        fig, axes = plt.subplots(2, 1, figsize=(8.0, 6.5), sharex=True, squeeze=False)
        fig.suptitle("Speed and distance of every strategy")
    else:
        fig, axes = _columns(runs, 2, "Speed and distance")
    for j, run in enumerate(runs):
        ax_v, ax_x = axes[:, 0 if overlay else j]
        tr = run.trace
        t0 = run.scenario.run["demand_start"]
        braking = np.flatnonzero(demand_started(tr["t"], t0))
        x0 = tr["x"][braking[0] if braking.size else -1]
        style = {"lw": 1.0, "label": run.label} if overlay else {"color": "k"}
        ax_v.plot(tr["t"], 3.6 * tr["v"], **style)
        ax_x.plot(tr["t"], tr["x"] - x0, **style)
        if not overlay:
            for ax in (ax_v, ax_x):
                ax.axvline(t0, color="0.6", lw=0.8, ls=":")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].set_ylabel("v [km/h]")
    axes[1, 0].set_ylabel("distance [m]")
    if overlay:
        axes[1, 0].legend(fontsize=7, loc="lower right")
    return _save(fig, path)


def _creepage_thresholds(run: Run):
    """Creepage thresholds of the run's controller: constant values, or (steps, 4) arrays."""
    c, tr = run.scenario.control, run.trace
    return control.strategy(c["strategy"]).thresholds(c["q"], tr["nu_peak"], tr["mu_peak"])


def creepage(runs: list[Run], path: Path) -> Path:
    """Per-axle creepage with the controller's creepage thresholds and the adhesion peak."""
    fig, axes = _columns(runs, AXLES, "Creepage per axle")
    for j, run in enumerate(runs):
        tr = run.trace
        marks = _creepage_thresholds(run)
        for i in range(AXLES):
            ax = axes[i, j]
            ax.plot(tr["t"], tr["creepage"][:, i], color=COLOURS[i], lw=1.0, label="creepage")
            ax.plot(tr["t"], tr["nu_peak"][:, i], color="0.5", lw=0.8, ls="--",
                    label="adhesion peak")
            for k, (name, value) in enumerate(marks.items()):
                style = dict(color="k", lw=0.8, ls=(":", "-.")[k % 2], label=name)
                if np.ndim(value) == 0:
                    if math.isfinite(value):
                        ax.axhline(value, **style)
                else:
                    ax.plot(tr["t"], np.asarray(value)[:, i], **style)
            ax.set_ylabel(f"axle {i + 1}")
            ax.grid(alpha=0.3)
        axes[0, j].legend(fontsize=7, loc="lower left")
        axes[-1, j].set_xlabel("t [s]")
    return _save(fig, path)


def pressures(runs: list[Run], path: Path) -> Path:
    """Commanded and actual cylinder pressure per axle against the distributor pressure [bar]."""
    fig, axes = _columns(runs, AXLES, "Cylinder pressure per axle")
    for j, run in enumerate(runs):
        tr = run.trace
        for i in range(AXLES):
            ax = axes[i, j]
            ax.plot(tr["t"], tr["p_h"] / BAR, color="0.4", lw=1.6, label="distributor p_h")
            ax.plot(tr["t"], tr["p_cmd"][:, i] / BAR, color="k", lw=0.8, ls="--",
                    label="commanded")
            ax.plot(tr["t"], tr["p_cyl"][:, i] / BAR, color=COLOURS[i], lw=1.0, label="actual")
            ax.set_ylabel(f"axle {i + 1} [bar]")
            ax.grid(alpha=0.3)
        axes[0, j].legend(fontsize=7, loc="lower right")
        axes[-1, j].set_xlabel("t [s]")
    return _save(fig, path)


def adhesion(runs: list[Run], path: Path) -> Path:
    """Adhesion used and available at each axle along the track, contaminated patches shaded."""
    fig, axes = _columns(runs, AXLES, "Adhesion used and available along the track")
    for j, run in enumerate(runs):
        tr = run.trace
        braking = tr["p_h"] > 0
        for i in range(AXLES):
            ax = axes[i, j]
            x = tr["axle_x"][braking, i]
            for patch in run.scenario.patches:
                ax.axvspan(patch["start_m"], patch["start_m"] + patch["length_m"],
                           color="gold", alpha=0.35, lw=0, label=patch.get("name", "patch"))
            ax.plot(x, tr["mu_peak"][braking, i], color="0.4", lw=1.0, label="available (peak)")
            ax.plot(x, tr["mu_used"][braking, i], color=COLOURS[i], lw=1.0, label="used")
            ax.set_ylabel(f"axle {i + 1} mu")
            ax.grid(alpha=0.3)
        axes[0, j].legend(fontsize=7, loc="lower left")
        axes[-1, j].set_xlabel("axle position x [m]")
    return _save(fig, path)


PLOTS = {"speed_distance": speed_distance, "creepage": creepage, "pressures": pressures,
         "adhesion": adhesion}


def write_all(runs: list[Run], out_dir: Path, prefix: str = "") -> list[Path]:
    """Every plot as ``<out_dir>/<prefix><name>.png``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return [fn(runs, out_dir / f"{prefix}{name}.png") for name, fn in PLOTS.items()]
