"""The figures the manual quotes, regenerated from the code: ``make figures``.

    python tools/figures.py [NAME ...] [--cheap] [--campaign DIR] [--campaign-estimated DIR]
                            [--long-campaign DIR] [--optimise DIR] [--out DIR]

Each figure runs the commands or the core functions behind one table or set of numbers and writes
its files into ``doc/figures/`` (``--out``): text and Markdown tables the pages include, and its
numbers into ``values.json`` (per figure), which the pages quote as ``{{ name }}`` (MyST
substitutions). Without
NAME every figure is made; ``--cheap`` makes only the quick ones, which ``test/test_docs.py``
re-runs and compares with the committed files. ``campaign`` runs ``antislip campaign`` on the
true creepage (about ten minutes on two cores), ``campaign_estimated`` the same on the estimated
creepage (the default) and ``optimise`` ``antislip optimise`` (about as long) unless
``--campaign DIR``, ``--campaign-estimated DIR``, ``--long-campaign DIR`` or ``--optimise DIR``
names a finished directory of the same command.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from antislip_ros import cli  # noqa: E402
from antislip_ros.core import control  # noqa: E402
from antislip_ros.core.scenario import load_scenario  # noqa: E402
from antislip_ros.core.simulate import simulate  # noqa: E402

OUT = ROOT / "doc" / "figures"
CAMPAIGN = ("random_contamination", "oil_spot")
CAMPAIGN_SEEDS = 200
BOUNDS = ("none", "ideal")
"""Strategies that are no device: no device at all, and the bound of what one could reach."""
MARGIN_M = 0.5
"""The equivalence margin [m] of the paired comparisons the results page quotes."""
TRUE = ("--measurement", "true")
"""The figures of the true creepage, an upper bound (the campaigns' default is estimated)."""
LONG_CAMPAIGN = ("oily_section", "uniform_oil", "--strategies", "none,root,quadratic",
                 "--seeds", "40", *TRUE)
OPTIMISE = ("root", "random_contamination", "--generations", "10", "--train-seeds", "20",
            "--test-seeds", "1001:1041", *TRUE)
LOCK_M = 0.01
"""A run locks a wheel when an axle slides locked more than this [m] (the campaign's P(lock))."""


def _cli(*argv: str) -> str:
    """The standard output of ``antislip ARGV`` run in this process."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cli.main(list(argv))
    if code:
        raise RuntimeError(f"antislip {' '.join(argv)} exited {code}")
    return out.getvalue()


def _stop(scenario, strategy, seeds=None, **kw):
    """The KPI rows of ``strategy`` on ``scenario``."""
    return simulate(scenario.with_strategy(strategy), seeds, **kw).kpis


def _r(x, digits=2) -> str:
    """``x`` with ``digits`` decimals, as the pages quote it."""
    text = f"{float(x):.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def fig_simulate():
    """``antislip simulate --strategy all`` on the default scenario, and its numbers."""
    text = _cli("simulate", "--strategy", "all")
    rows = {r["strategy"]: r for r in map(json.loads, _cli("simulate", "--strategy", "all",
                                                           "--json").splitlines())}
    none, root = rows["none"], rows["root"]
    locked = [a for a in none["axles"] if a["locked_distance_m"] > LOCK_M]
    feedback_locks = max(r["max_locked_distance_m"] for name, r in rows.items() if name != "none")
    values = {
        "sim_none_stop": _r(none["stopping_distance_m"]),
        "sim_root_stop": _r(root["stopping_distance_m"]),
        "sim_clean_stop": _r(none["clean_rail_stopping_distance_m"]),
        "sim_root_minus_none": _r(root["stopping_distance_m"] - none["stopping_distance_m"]),
        "sim_none_locked_axles": len(locked),
        "sim_none_slid_locked": _r(none["max_locked_distance_m"], 1),
        "sim_device_worst_locked": _r(feedback_locks),
    }
    return {"simulate_all.txt": text}, values


def fig_valves():
    """Root against no device with faster valves and a lighter wheelset (the cost's causes)."""
    base = load_scenario()
    fast = {"cylinder": {"vent_rate": 100e5, "refill_rate": 50e5}}
    light = {**fast, "vehicle": {"J_wheelset": base.vehicle["J_wheelset"] / 4}}
    cases = (("default (vent {vent:g} bar/s, refill {refill:g} bar/s, J = {J:g} kg m^2)", {}),
             ("near-instant valves (vent 100 bar/s, refill 50 bar/s)", fast),
             ("near-instant valves, J / 4", light))
    rows = ["| valves and wheelset | none [m] | root [m] | root - none [m] |", "|---|---|---|---|"]
    values = {}
    for i, (label, change) in enumerate(cases):
        s = base.replace(**change) if change else base
        none = _stop(s, "none", clean_rail=False)[0]["stopping_distance_m"]
        root = _stop(s, "root", clean_rail=False)[0]["stopping_distance_m"]
        label = label.format(vent=base.cylinder["vent_rate"] / 1e5,
                             refill=base.cylinder["refill_rate"] / 1e5,
                             J=base.vehicle["J_wheelset"])
        rows.append(f"| {label} | {none:.2f} | {root:.2f} | {root - none:+.2f} |")
        values[f"valves_{i}_diff"] = _r(root - none)
    return {"valves.md": "\n".join(rows) + "\n"}, values


def fig_thresholds():
    """``antislip thresholds``: the creep-curve derivation of the default thresholds."""
    from antislip_ros.analysis.thresholds import derivation

    d = derivation()
    dry, oil = (np.asarray(d["peaks"][r]["nu_peak"]) for r in ("dry", "oil"))
    values = {"dry_peak_low_speed": _r(dry[0], 3), "dry_peak_high_speed": _r(dry[-1], 3),
              "oil_peak_low_speed": _r(oil[0], 3), "oil_peak_high_speed": _r(oil[-1], 3),
              "nu_act": d["in_use"]["nu_act"], "nu_shallow": d["in_use"]["nu_shallow"],
              "nu_margin": d["margin"]}
    return {"thresholds.txt": _cli("thresholds")}, values


def fig_recovery():
    """Adhesion recovery: a stop without the device from 12 m/s over 60 m of oil, on and off."""
    oil = {"name": "oil", "start_m": 30.0, "length_m": 60.0}
    points = np.linspace(oil["start_m"] + 10.0, oil["start_m"] + oil["length_m"] - 10.0, 25)
    values = {}
    for enabled in (1, 0):
        s = load_scenario().replace(run={"v0": 12.0}, patches=[oil],
                                    recovery={"enabled": enabled})
        result = simulate(s.with_strategy("none"), record=True, clean_rail=False)
        x, peak = result.trace["axle_x"][0], result.trace["mu_peak"][0]
        seen = [float(np.interp(points, x[:, a], peak[:, a]).mean()) for a in range(4)]
        tag = "on" if enabled else "off"
        values[f"recovery_{tag}_stop"] = _r(result.kpis[0]["stopping_distance_m"], 1)
        values.update({f"recovery_{tag}_peak_{a + 1}": _r(m, 3) for a, m in enumerate(seen)})
    return {}, values


def fig_scenarios():
    """The shipped scenarios' stops quoted in the guide and the model pages."""
    values = {}
    oily = load_scenario("oily_section")
    rows = {s: _stop(oily, s)[0] for s in control.STRATEGIES}
    none, root = rows["none"], rows["root"]
    near = [s for s in control.STRATEGIES if s not in ("none", "two_tact", "three_tact", "ideal")]
    values.update({
        "oily_none_stop": _r(none["stopping_distance_m"], 1),
        "oily_clean_stop": _r(none["clean_rail_stopping_distance_m"], 1),
        "oily_none_ext_pct": _r(none["stopping_distance_extension_pct"], 0),
        "oily_none_locked_min": _r(min(a["locked_distance_m"] for a in none["axles"]), 0),
        "oily_none_locked_max": _r(max(a["locked_distance_m"] for a in none["axles"]), 0),
        "oily_root_stop": _r(root["stopping_distance_m"], 1),
        "oily_root_ext_pct": _r(root["stopping_distance_extension_pct"], 1),
        "oily_root_air": _r(root["air_consumption_l"], 0),
        "oily_root_locked": _r(root["max_locked_distance_m"]),
        "oily_spread_m": _r(max(abs(rows[s]["stopping_distance_m"] - root["stopping_distance_m"])
                                for s in near), 1),
        **{f"oily_util_{s}": _r(rows[s]["low_adhesion_utilisation"]) for s in rows},
        "oily_util_device_min": _r(min(rows[s]["low_adhesion_utilisation"] for s in near)),
        "oily_util_device_max": _r(max(rows[s]["low_adhesion_utilisation"] for s in near)),
        "oily_whole_min": _r(min(r["whole_stop_adhesion_utilisation"] for r in rows.values())),
        "oily_whole_max": _r(max(r["whole_stop_adhesion_utilisation"] for r in rows.values())),
    })
    uniform = load_scenario("uniform_oil")
    u_none = _stop(uniform, "none", clean_rail=False)[0]
    u_root = _stop(uniform, "root", clean_rail=False)[0]
    long_timer = uniform.replace(control={"safety_timer_s": 120.0})
    estimated = uniform.replace(control={"measurement": "estimated"})
    values.update({
        "uniform_none_stop": _r(u_none["stopping_distance_m"], 1),
        "uniform_root_stop": _r(u_root["stopping_distance_m"], 1),
        "uniform_root_timer120_stop": _r(
            _stop(long_timer, "root", clean_rail=False)[0]["stopping_distance_m"], 1),
        "uniform_root_estimated_stop": _r(
            _stop(estimated, "root", clean_rail=False)[0]["stopping_distance_m"], 1),
    })
    random = load_scenario("random_contamination")
    seeds = list(range(1, 201))
    for strategy in ("none", "root"):
        rows = _stop(random, strategy, seeds)
        d = np.array([r["stopping_distance_m"] for r in rows])
        ext = np.array([r["stopping_distance_extension_m"] for r in rows])
        values[f"rc200_{strategy}_unaffected_pct"] = _r(100 * np.mean(ext < 0.1), 0)
        p5, p50, p95 = np.percentile(d, [5, 50, 95])
        values.update({f"rc200_{strategy}_p5": _r(p5, 1), f"rc200_{strategy}_p50": _r(p50, 1),
                       f"rc200_{strategy}_p95": _r(p95, 1),
                       f"rc200_{strategy}_mean": _r(d.mean(), 1),
                       f"rc200_{strategy}_max": _r(d.max(), 1),
                       f"rc200_{strategy}_spread_pct": _r(100 * (p95 - p5) / d.mean(), 1)})
    return {}, values


def fig_step_size():
    """Stopping distance of every strategy at 2, 4, 8 and 16 substeps per control period."""
    scenarios = {"oil_spot": load_scenario(), "oily_section": load_scenario("oily_section"),
                 "uniform_oil": load_scenario("uniform_oil")}
    steps = (2, 4, 8, 16)
    head = " | ".join(f"{name} {' / '.join(map(str, steps))} [m]" for name in scenarios)
    rows = [f"| strategy | {head} | largest 4 vs 8 or 16 |", "|---" * (len(scenarios) + 2) + "|"]
    worst = 0.0
    for strategy in control.STRATEGIES:
        cells, off = [], 0.0
        for s in scenarios.values():
            d = {n: _stop(s.replace(run={"substeps": n}), strategy,
                          clean_rail=False)[0]["stopping_distance_m"] for n in steps}
            cells.append(" / ".join(f"{d[n]:.2f}" for n in steps))
            off = max(off, *(abs(d[4] - d[n]) / d[n] for n in (8, 16)))
        worst = max(worst, off)
        rows.append(f"| {strategy} | {' | '.join(cells)} | {100 * off:.2f} % |")
    return {"step_size.md": "\n".join(rows) + "\n"}, {"substeps_worst_pct": _r(100 * worst)}


def _campaign(given: Path | None, name: str, command: tuple) -> Path:
    """The directory of ``antislip campaign COMMAND``: ``given``, or run afresh into ``build/``
    (the runs of an earlier campaign there may be those of older code)."""
    if given is not None:
        return given
    out = ROOT / "build" / name
    shutil.rmtree(out, ignore_errors=True)
    subprocess.run([sys.executable, "-m", "antislip_ros.cli", "campaign", *command, "--output",
                    str(out)], check=True, cwd=ROOT)
    return out


def _report(directory: Path, reference: str) -> tuple[str, dict]:
    """``antislip report DIR --reference REF --margin-m MARGIN``: its summary text and JSON."""
    out = ROOT / "build" / f"figures-report-{directory.name}-{reference}"
    argv = [sys.executable, "-m", "antislip_ros.cli", "report", str(directory), "--reference",
            reference, "--margin-m", f"{MARGIN_M:g}", "--no-plots", "--output", str(out)]
    subprocess.run(argv, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return ((out / "summary.txt").read_text(encoding="utf-8"),
            json.loads((out / "summary.json").read_text(encoding="utf-8")))


def _ci(ci, digits=2, sign=False) -> str:
    fmt = f"{{:{'+' if sign else ''}.{digits}f}}"
    return "[" + ", ".join(fmt.format(x) for x in ci) + "]"


def _paired(values: dict, tags: dict, rows: list[dict]):
    """``<scenario tag>_<strategy>_<reference>_*``: the mean difference (``diff`` signed,
    ``size`` without its sign; three decimals below 1 m, one above 100 m), its CIs, wins, ties
    and losses, the p values."""
    for r in rows:
        key = f"{tags[r['scenario']]}_{r['strategy']}_{r['reference']}"
        d = r["mean_diff_m"]
        digits = 3 if abs(d) < 1 else 2 if abs(d) < 100 else 1
        values.update({f"{key}_diff": f"{d:+.{digits}f}", f"{key}_size": _r(abs(d), digits),
                       f"{key}_ci": _ci(r["ci95_m"], digits, sign=True),
                       f"{key}_boot_ci": _ci(r["bootstrap_ci95_m"], digits, sign=True),
                       f"{key}_wins": r["wins"], f"{key}_ties": r["ties"],
                       f"{key}_losses": r["losses"],
                       f"{key}_sign_p": f"{r['sign_test_p']:.1g}",
                       f"{key}_holm_p": f"{r['sign_test_p_holm']:.1g}",
                       f"{key}_tost_p": f"{r['tost_p']:.1g}"})


def _against_none_and_root(directory: Path, tags: dict):
    """The campaign's report against no device (its text too) and against root, and the values
    of their paired differences for the scenarios of ``tags`` (scenario -> tag)."""
    text, against_none = _report(directory, "none")
    _, against_root = _report(directory, "root")
    values = {}
    _paired(values, tags, against_none["paired"] + against_root["paired"])
    return text, against_none, against_root, values


def fig_campaign(campaign: Path | None = None):
    """The campaign of the results page, its summary as ``antislip report`` prints it, and the
    figures the page quotes: paired differences with their 95 % CIs (against no device and
    against root), P(lock) with its Wilson CI, and the bootstrap ranks of the devices."""
    from antislip_ros.analysis import load_campaign
    from antislip_ros.campaign import paired

    directory = _campaign(campaign, "figures-campaign",
                          (*CAMPAIGN, "--seeds", str(CAMPAIGN_SEEDS), *TRUE))
    tags = {"oil_spot": "os", "random_contamination": "rc"}
    text, against_none, against_root, values = _against_none_and_root(directory, tags)
    for g in against_none["groups"]:
        key = f"{tags[g['scenario']]}_{g['strategy']}"
        values[f"{key}_mean"] = _r(g["stopping_distance_m"]["mean"])
        values[f"{key}_lock_pct"] = _r(100 * g["p_any_lock"], 1)
        values[f"{key}_lock_ci_pct"] = _ci([100 * x for x in g["p_any_lock_ci95"]], 1)
        values[f"{key}_lock_ci"] = _ci(g["p_any_lock_ci95"], 3)
        values[f"{key}_worst_slid"] = _r(g["worst_slid_m"], 2)
    df = load_campaign(directory)
    for scenario, tag in tags.items():
        part = df[df.scenario == scenario]
        stop = part.pivot(index="seed", columns="strategy", values="stopping_distance_m")
        slid = part.pivot(index="seed", columns="strategy", values="max_locked_distance_m")
        values[f"{tag}_runs"] = int(len(stop))
        values[f"{tag}_none_slid_min"] = _r(slid["none"].min(), 1)
        values[f"{tag}_none_slid_max"] = _r(slid["none"].max(), 1 if tag == "os" else 0)
        sliding = slid["none"] > 1.0
        diff = (stop["root"] - stop["none"])[sliding]
        values[f"{tag}_none_slides_1m_seeds"] = int(sliding.sum())
        values[f"{tag}_root_none_when_sliding"] = _r(diff.mean(), 1)
        values[f"{tag}_root_none_when_sliding_ci"] = _ci(paired.t_interval(diff.to_numpy()), 1)
        devices = [s for s in stop.columns if s not in BOUNDS]
        _, v = paired.common(df, scenario, devices, "stopping_distance_m")
        ranks = paired.rank_probabilities(v)
        for i, s in enumerate(devices):
            seen = np.nonzero(ranks[i] > 0)[0] + 1
            values[f"{tag}_{s}_best_device_pct"] = _r(100 * ranks[i, 0], 1)
            values[f"{tag}_{s}_device_ranks"] = (f"{seen.min()}" if seen.min() == seen.max()
                                                 else f"{seen.min()} to {seen.max()}")
        values[f"{tag}_devices"] = len(devices)
        feedback = [r for r in against_root["paired"] if r["scenario"] == scenario
                    and r["strategy"] in ("piecewise_linear", "quadratic", "exponential")]
        values[f"{tag}_feedback_tost_max"] = f"{max(r['tost_p'] for r in feedback):.1g}"
    return {"campaign_summary.txt": text}, values


def fig_campaign_estimated(campaign: Path | None = None):
    """The campaign of the results page on the estimated creepage (the default): a table per
    scenario and strategy (paired against no device and to ideal, P(lock) and
    P(lock above 1 m/s) with their Wilson CIs) and the figures the page quotes."""
    directory = _campaign(campaign, "figures-campaign-estimated",
                          (*CAMPAIGN, "--seeds", str(CAMPAIGN_SEEDS)))
    tags = {"oil_spot": "est_os", "random_contamination": "est_rc"}
    _, against_none, _, values = _against_none_and_root(directory, tags)
    paired = {(r["scenario"], r["strategy"]): r for r in against_none["paired"]}
    rows = ["| scenario | strategy | stop [m] | - none [m] | 95 % CI | - ideal [m] | 95 % CI "
            "| P(lock) | 95 % CI | P(lock > 1 m/s) | 95 % CI |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for g in against_none["groups"]:
        r, key = paired.get((g["scenario"], g["strategy"])), (f"{tags[g['scenario']]}_"
                                                               f"{g['strategy']}")
        ideal = None if g["strategy"] == "ideal" else g["to_ideal_ci95_m"]
        rows.append(" | ".join([
            f"| {g['scenario']}", g["strategy"], _r(g["stopping_distance_m"]["mean"]),
            "" if r is None else f"{r['mean_diff_m']:+.2f}",
            "" if r is None else _ci(r["ci95_m"], 2, sign=True),
            "" if g["strategy"] == "ideal" else f"{g['to_ideal_m']:+.2f}",
            "" if ideal is None else _ci(ideal, 2, sign=True),
            f"{g['p_any_lock']:.3f}", _ci(g["p_any_lock_ci95"], 3),
            f"{g['p_moving_lock']:.3f}", _ci(g["p_moving_lock_ci95"], 3)]) + " |")
        values[f"{key}_mean"] = _r(g["stopping_distance_m"]["mean"])
        values[f"{key}_lock_ci"] = _ci(g["p_any_lock_ci95"], 3)
        values[f"{key}_lock"] = f"{g['p_any_lock']:.3f}"
        values[f"{key}_moving_lock"] = f"{g['p_moving_lock']:.3f}"
        values[f"{key}_moving_lock_ci"] = _ci(g["p_moving_lock_ci95"], 3)
        values[f"{key}_worst_slid"] = _r(g["worst_slid_m"], 2)
        if g["strategy"] != "ideal":
            values[f"{key}_to_ideal"] = f"{g['to_ideal_m']:+.2f}"
            values[f"{key}_to_ideal_ci"] = _ci(ideal, 2, sign=True)
    return {"campaign_estimated.md": "\n".join(rows) + "\n"}, values


MODEL_CHOICES = {
    "default": {},
    "solenoid": {"cylinder": {"model": "solenoid"}},
    "curtius_kniffler": {"track": {"dry_set": "curtius_kniffler"}},
    "sliding_floor": {"adhesion": {"sliding_model": "floor"}},
    "pads_over_speed": {"brake": {"pad_model": "speed"}},
    "reservoir": {"supply": {"model": "reservoir"}},
}
"""Each modelling choice off its default, one at a time: the scenario sections it sets."""
CHOICES_CAMPAIGN = ("none,root", "200")
"""Strategies and seeds of the comparison of modelling choices."""


def _merged(base: dict, override: dict) -> dict:
    out = {**base}
    for section, values in override.items():
        out[section] = {**out.get(section, {}), **values}
    return out


def fig_model_choices(campaign: Path | None = None):
    """Root against no device on the oil spot and random contamination under each modelling
    choice of :data:`MODEL_CHOICES`: one campaign over the shipped files, each with one choice
    off its default (written from the shipped YAML, so that a choice's own defaults apply)."""
    import yaml

    files = ROOT / "build" / "figures-choice-scenarios"
    files.mkdir(parents=True, exist_ok=True)
    names = []
    for name in CAMPAIGN[::-1]:
        shipped = yaml.safe_load((ROOT / "antislip_ros" / "scenarios" / f"{name}.yaml")
                                 .read_text(encoding="utf-8"))
        for tag, override in MODEL_CHOICES.items():
            path = files / f"{name}__{tag}.yaml"
            path.write_text(yaml.safe_dump(_merged(shipped, override)), encoding="utf-8")
            names.append(str(path))
    strategies, seeds = CHOICES_CAMPAIGN
    directory = _campaign(campaign, "figures-choice-campaign",
                          (*names, "--strategies", strategies, "--seeds", seeds, *TRUE))
    _, summary = _report(directory, "none")
    means = {(g["scenario"], g["strategy"]): g for g in summary["groups"]}
    rows = ["| scenario | modelling choice | none [m] | root [m] | root - none [m] "
            "| 95 % CI (t) | air, root [l] |", "|---|---|---|---|---|---|---|"]
    values = {}
    for r in summary["paired"]:
        name, tag = r["scenario"].split("__")
        none, root = means[(r["scenario"], "none")], means[(r["scenario"], "root")]
        setting = ", ".join(f"`{section}.{key}: {value}`" for section, keys in
                            MODEL_CHOICES[tag].items() for key, value in keys.items())
        rows.append(f"| {name} | {setting or 'the defaults'} | "
                    f"{_r(none['stopping_distance_m']['mean'])} | "
                    f"{_r(root['stopping_distance_m']['mean'])} | {r['mean_diff_m']:+.2f} | "
                    f"{_ci(r['ci95_m'], 2, sign=True)} | "
                    f"{_r(root['air_consumption_l_mean'], 1)} |")
        key = f"choice_{name}_{tag}"
        values[f"{key}_diff"] = f"{r['mean_diff_m']:+.2f}"
        values[f"{key}_ci"] = _ci(r["ci95_m"], 2, sign=True)
    values["choice_seeds"] = summary["groups"][0]["runs"]
    return {"model_choices.md": "\n".join(rows) + "\n"}, values


def fig_long_campaign(campaign: Path | None = None):
    """Long contamination: none, root and quadratic on ``oily_section`` and ``uniform_oil``."""
    directory = _campaign(campaign, "figures-long-campaign", LONG_CAMPAIGN)
    tags = {"oily_section": "long_oily", "uniform_oil": "long_uniform"}
    _, against_none, against_root, values = _against_none_and_root(directory, tags)
    for g in against_none["groups"]:
        values[f"{tags[g['scenario']]}_{g['strategy']}_mean"] = _r(
            g["stopping_distance_m"]["mean"], 1)
    values["long_seeds"] = against_none["groups"][0]["runs"]
    return {}, values


def fig_optimise(directory: Path | None = None):
    """``antislip optimise root random_contamination``: the table and the numbers quoted."""
    from antislip_ros.campaign.optimise_output import table

    if directory is None:
        directory = ROOT / "build" / "figures-optimise"
        subprocess.run([sys.executable, "-m", "antislip_ros.cli", "optimise", *OPTIMISE,
                        "--output", str(directory)], check=True, cwd=ROOT)
    result = json.loads((directory / "result.json").read_text(encoding="utf-8"))
    start, best = result["start"], result["best"]
    test = (best["test"], start["test"])
    runs = len(test[0]["stopping_distance_m"])
    values = {"opt_generation": best["generation"], "opt_generations": len(result["history"]),
              **{f"opt_best_{k}": float(f"{v:.3g}") for k, v in best["q"].items()},
              "opt_test_change_m": _r(test[0]["mean_m"] - test[1]["mean_m"]),
              "opt_test_change_pct": _r(100 * (test[0]["mean_m"] / test[1]["mean_m"] - 1), 1),
              "opt_test_p95_change_m": _r(test[0]["p95_m"] - test[1]["p95_m"], 1),
              "opt_test_worst_slid_m": _r(test[0]["worst_slid_m"]),
              "opt_start_test_worst_slid_m": _r(test[1]["worst_slid_m"]),
              "opt_test_locks": int(round(test[0]["p_lock"] * runs)), "opt_test_runs": runs}
    return {"optimise.txt": table(result) + "\n"}, values


def fig_picture():
    """The front page's picture: creepage per axle without the device and with root."""
    from antislip_ros.analysis.simulate_plots import write_plots

    base = load_scenario()
    recorded = [(s, simulate(s, record=True, clean_rail=False))
                for s in (base.with_strategy(name) for name in ("none", "root"))]
    out = ROOT / "build" / "figures-picture"
    out.mkdir(parents=True, exist_ok=True)
    creepage = next(p for p in write_plots(out, recorded) if p.name == "creepage.png")
    return {"creepage.png": creepage.read_bytes()}, {}


FIGURES = {"simulate": fig_simulate, "valves": fig_valves, "thresholds": fig_thresholds,
           "recovery": fig_recovery, "scenarios": fig_scenarios, "step_size": fig_step_size,
           "campaign": fig_campaign, "campaign_estimated": fig_campaign_estimated,
           "long_campaign": fig_long_campaign,
           "model_choices": fig_model_choices,
           "optimise": fig_optimise, "picture": fig_picture}
CHEAP = ("simulate", "valves", "thresholds", "recovery")
"""The figures that take seconds: the drift test re-runs these."""


def make(names, out: Path = OUT, campaign: Path | None = None,
         optimise: Path | None = None, long_campaign: Path | None = None,
         campaign_estimated: Path | None = None) -> dict:
    """Make the figures ``names`` into ``out``; each one's values replace its entry of
    ``out/values.json`` (``{figure: {name: value}}``)."""
    out.mkdir(parents=True, exist_ok=True)
    made = {}
    for name in names:
        given = {"campaign": campaign, "long_campaign": long_campaign,
                 "campaign_estimated": campaign_estimated, "optimise": optimise}.get(name)
        files, found = FIGURES[name](given) if given else FIGURES[name]()
        for file, content in files.items():
            path = out / file
            if isinstance(content, bytes):
                path.write_bytes(content)
            else:
                path.write_text(content, encoding="utf-8")
        made[name] = dict(sorted((k, f"{v:g}" if isinstance(v, float) else v)
                                 for k, v in found.items()))
        print(f"{name}: {', '.join(files) or 'values only'}", file=sys.stderr)
    store = out / "values.json"
    values = json.loads(store.read_text(encoding="utf-8")) if store.exists() else {}
    values = {**values, **made}  # the other figures' values, as they are now
    store.write_text(json.dumps(values, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return made


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"figures to make (default: all): {', '.join(FIGURES)}")
    parser.add_argument("--cheap", action="store_true", help=f"only {', '.join(CHEAP)}")
    parser.add_argument("--campaign", type=Path, help="a finished campaign directory to use")
    parser.add_argument("--campaign-estimated", type=Path,
                        help="a finished campaign directory on the estimated creepage to use")
    parser.add_argument("--long-campaign", type=Path,
                        help="a finished campaign directory of the long contamination to use")
    parser.add_argument("--optimise", type=Path, help="a finished optimise directory to use")
    parser.add_argument("--out", type=Path, default=OUT, help="output directory")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.names) - set(FIGURES))
    if unknown:
        parser.error(f"unknown figure(s) {', '.join(unknown)}; known: {', '.join(FIGURES)}")
    names = args.names or (CHEAP if args.cheap else tuple(FIGURES))
    make(names, args.out, args.campaign, args.optimise, args.long_campaign,
         args.campaign_estimated)
    return 0


if __name__ == "__main__":
    sys.exit(main())
