"""PNG plots of ``antislip simulate --plot DIR``: every strategy of one in-process run compared.

``speed_distance.png`` overlays speed and distance over time of all strategies on shared axes;
``creepage.png`` (per-axle creepage with the controllers' thresholds and the adhesion peak) and
``pressures.png`` (cylinder pressure against ``p_h``) put the strategies side by side; all are
drawn by :mod:`antislip_ros.analysis.plots`. Each strategy is plotted for the first seed of its
batch.
"""
from __future__ import annotations

import os
from pathlib import Path

from ..core.params import ParameterError
from ..core.simulate import Result
from . import plots


def runs_of(labelled: list[tuple[object, Result]]) -> list[plots.Run]:
    """A :class:`plots.Run` per (scenario, recorded Result), from the batch's first run."""
    out = []
    for scenario, result in labelled:
        trace = {"t": result.t, **{name: series[0] for name, series in result.trace.items()}}
        label = f"{scenario.strategy} (seed {result.kpis[0]['seed']})"
        out.append(plots.Run(label, trace, scenario))
    return out


def output_dir(path) -> Path:
    """``path`` as a writable directory, created if needed; checked before anything runs."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(
            f"--plot: cannot create directory {path}: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK):
        raise ParameterError(f"--plot: directory {path} is not writable")
    return path


def write_plots(out_dir: Path, labelled: list[tuple[object, Result]]) -> list[Path]:
    """``speed_distance.png``, ``creepage.png`` and ``pressures.png`` in ``out_dir``."""
    runs = runs_of(labelled)
    return [plots.speed_distance(runs, out_dir / "speed_distance.png", overlay=True),
            plots.creepage(runs, out_dir / "creepage.png"),
            plots.pressures(runs, out_dir / "pressures.png")]
