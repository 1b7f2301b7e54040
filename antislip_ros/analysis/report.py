"""``antislip report BAG [BAG ...]``: KPIs and plots of recorded runs, from the recordings alone;
``antislip report DIR``: the summary of a campaign directory (``antislip campaign --output``).

Each bag is decoded with rosbags (no rclpy, no re-simulation); its run description gives the
scenario; the recorded plant state, distributor pressure and controller commands are put back
together step by step (by their stamps) into the time series of the run, and the core's
:class:`~antislip_ros.core.kpi.KpiAccumulator` computes the KPIs from them exactly as the
in-process simulation does. Several bags are compared side by side.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from antislip_ros.campaign.summary import add_paired_arguments
from antislip_ros.core.kpi import KpiAccumulator
from antislip_ros.core.params import ParameterError
from antislip_ros.core.scenario import Scenario
from msg_defs.convert import strict_json

from . import bag_reader, plots, summary
from .bag_trace import TraceError, end_of_run, scenario_of, trace_from_recording


@dataclass
class RecordedRun:
    """One bag's run: its label, scenario, time series and KPIs."""

    bag: Path
    label: str
    scenario: Scenario
    trace: dict
    kpis: dict


def add_report_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bags", nargs="+", metavar="BAG",
                        help="bag directories to report on, or one campaign directory")
    parser.add_argument("--output", "-o", metavar="DIR",
                        help="where report.json and the PNG plots go (default: the bag "
                             "directory for one bag, <parent>/comparison for several)")
    parser.add_argument("--json", action="store_true",
                        help="print the KPI objects as JSON instead of the table")
    parser.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    add_paired_arguments(parser)


class _Obs:
    """One control period of a trace with the attribute names KpiAccumulator reads."""

    def __init__(self, trace: dict, k: int):
        for name, series in trace.items():
            value = series[k]
            setattr(self, name, value if name == "t" else np.asarray(value)[None, ...])
        self.t = float(trace["t"][k])


def compute_kpis(trace: dict, scenario: Scenario, labels: dict | None = None,
                 clean_rail_distance: float | None = None) -> dict:
    """The core's KPIs of one recorded run (``trace``: arrays over control periods)."""
    acc = KpiAccumulator(1, scenario.run["dt"], scenario.cylinder["volume"],
                         scenario.run["demand_start"])
    for k in range(len(trace["t"])):
        obs = _Obs(trace, k)
        acc.update(obs, obs.p_cmd, obs.p_h)
    clean = None if clean_rail_distance is None else [clean_rail_distance]
    return acc.result(labels, clean)[0]


def load_run(path: str | Path) -> RecordedRun:
    """Read one bag and compute its KPIs. The clean-rail distance (for the extension figures)
    is the one the run recorded, if any: the report does not simulate."""
    rec = bag_reader.read(path)
    scenario = scenario_of(rec)
    trace = trace_from_recording(rec)
    info = rec.run_info
    seed = info.get("seed", scenario.run["seed"])
    end = end_of_run(rec) or {}
    clean = info.get("clean_rail_stopping_distance_m",
                     (end.get("kpi") or {}).get("clean_rail_stopping_distance_m"))
    labels = {"bag": str(rec.path), "strategy": scenario.strategy,
              "measurement": scenario.control["measurement"], "seed": seed,
              "mode": info.get("mode")}
    kpis = compute_kpis(trace, scenario, labels, clean)
    return RecordedRun(rec.path, f"{rec.name}: {scenario.strategy}, seed {seed}", scenario,
                       trace, kpis)


def _output_dir(args, runs: list[RecordedRun]) -> Path:
    if args.output:
        return Path(args.output)
    return runs[0].bag if len(runs) == 1 else runs[0].bag.parent / "comparison"


def write_report(runs: list[RecordedRun], out: Path, plot: bool = True) -> list[Path]:
    """Write ``report.json`` and, if ``plot``, the PNG plots into ``out``; the PNG paths."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(strict_json([r.kpis for r in runs], indent=1) + "\n")
    if not plot:
        return []
    return plots.write_all([plots.Run(r.label, r.trace, r.scenario) for r in runs], out)


def report_campaign(args: argparse.Namespace) -> int:
    """The summary table (or ``summary.json``) and plots of the campaign ``args.bags[0]``,
    recomputed from its dataset; 1 if the dataset is incomplete."""
    from antislip_ros.campaign import dataset
    from antislip_ros.campaign.summary import check_paired_arguments, write_summary

    if len(args.bags) != 1:
        raise ParameterError("report: give one campaign directory, or recordings only")
    path = Path(args.bags[0])
    manifest = dataset.read_manifest(path)
    check_paired_arguments(args, manifest["strategies"])
    df = dataset.load_campaign(path)
    check = dataset.check(df, manifest)
    out = Path(args.output) if args.output else path
    paired = {"reference": args.reference, "margin_m": args.margin_m, "tie_m": args.tie_m}
    _, written = write_summary(out, df, manifest, check, plots=not args.no_plots, paired=paired)
    if args.json:
        print((out / "summary.json").read_text(), end="")
    else:
        print((out / "summary.txt").read_text(), end="")
        print("\nwritten: " + "\n         ".join(str(p) for p in written))
    return 0 if check["complete"] else 1


def run_report(args: argparse.Namespace) -> int:
    """Report on ``args.bags``; returns the exit code."""
    from antislip_ros.campaign.dataset import is_campaign

    if any(is_campaign(p) for p in args.bags):
        return report_campaign(args)
    try:
        runs = [load_run(p) for p in args.bags]
    except (bag_reader.BagError, TraceError, ValueError) as exc:
        print(f"report: {exc}", file=sys.stderr)
        return 1
    out = _output_dir(args, runs)
    written = write_report(runs, out, plot=not args.no_plots)
    kpis = [r.kpis for r in runs]
    if args.json:
        print(strict_json(kpis, indent=1))
    else:
        print(summary.comparison([r.bag.name for r in runs], kpis))
        print(f"\nwritten: {out / 'report.json'}" + "".join(f"\n         {p}" for p in written))
    return 0
