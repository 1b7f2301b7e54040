"""PNG plots of ``antislip simulate --plot DIR``: every strategy of one in-process run compared.

``speed_distance.png`` overlays speed and distance over time of all strategies on shared axes;
``creepage.png`` (per-axle creepage with the controllers' thresholds and the adhesion peak) and
``pressures.png`` (cylinder pressure against ``p_h``) put the strategies side by side, drawn by
:mod:`antislip_ros.analysis.plots`. Each strategy is plotted for the first seed of its batch.
"""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib.pyplot as plt

from .analysis import plots  # selects the Agg backend before pyplot draws
from .core.params import ParameterError
from .core.simulate import Result


def runs_of(labelled: list[tuple[object, Result]]) -> list[plots.Run]:
    """A :class:`plots.Run` per (scenario, recorded Result), from the batch's first run."""
    out = []
    for scenario, result in labelled:
        trace = {"t": result.t, **{name: series[0] for name, series in result.trace.items()}}
        out.append(plots.Run(f"{scenario.strategy} (seed {result.kpis[0]['seed']})", trace, scenario))
    return out


def speed_distance(runs: list[plots.Run], path: Path) -> Path:
    """Speed [km/h] and distance since the brake demand [m] over time, one line per strategy."""
    fig, (ax_v, ax_x) = plt.subplots(2, 1, figsize=(8.0, 6.5), sharex=True)
    fig.suptitle("Speed and distance of every strategy")
    for run in runs:
        tr = run.trace
        start = min(int((tr["t"] < run.scenario.run["demand_start"] - 1e-12).sum()), len(tr["t"]) - 1)
        ax_v.plot(tr["t"], 3.6 * tr["v"], lw=1.0, label=run.label)
        ax_x.plot(tr["t"], tr["x"] - tr["x"][start], lw=1.0, label=run.label)
    ax_v.set_ylabel("v [km/h]")
    ax_x.set_ylabel("distance [m]")
    ax_x.set_xlabel("t [s]")
    for ax in (ax_v, ax_x):
        ax.grid(alpha=0.3)
    ax_x.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def output_dir(path) -> Path:
    """``path`` as a writable directory, created if needed; checked before anything runs."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"--plot: cannot create directory {path}: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK):
        raise ParameterError(f"--plot: directory {path} is not writable")
    return path


def write_plots(out_dir: Path, labelled: list[tuple[object, Result]]) -> list[Path]:
    """``speed_distance.png``, ``creepage.png`` and ``pressures.png`` in ``out_dir``."""
    runs = runs_of(labelled)
    return [speed_distance(runs, out_dir / "speed_distance.png"),
            plots.creepage(runs, out_dir / "creepage.png"),
            plots.pressures(runs, out_dir / "pressures.png")]
