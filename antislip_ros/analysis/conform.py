"""``antislip conform BAG --axle N``: check a recorded unit's commands against the reference law.

Every recorded state of the axle's controller (``/wheelsets/slip``, or ``/wheelsets/joint_states``
when the law estimates the reference speed, with ``p_h`` in its ``effort``; the axle's
``/axleN/cylinder_pressure``; ``/wheelsets/adhesion_peak`` for a law that reads the peak) is fed,
step by step, to the core's controller built and stepped as the graph's ``axle_controller`` does
(:func:`~antislip_ros.core.simulate.make_controller`, its estimator), and its command is compared
with the command the unit sent for the same stamp (``/axleN/cylinder_pressure_command``, the first
one whose ``frame_id`` is the axle's). The law
is the recording's own strategy and ``q`` unless ``--strategy`` names another (with its default
``q``). Latency is the recorder's receive time of the command minus that of the state it answers.

Exit 0: every state answered within ``--tolerance-pa``; 1: not; 2: the recording cannot be used.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from antislip_ros.core import control
from antislip_ros.core.params import ParameterError
from antislip_ros.core.scenario import Scenario
from antislip_ros.core.simulate import estimates, make_controller, make_estimator
from msg_defs import contract, convert

from . import bag_reader
from .bag_trace import TraceError, scenario_of

TOLERANCE_PA = 1.0
"""Default tolerance [Pa]: a unit computing the law in floating point differs from the core by
rounding (below 1e-6 Pa on pressures of bars), and 1 Pa is 1e-5 bar, far below what a valve or a
transducer resolves; a unit behind the CAN bridge needs half a DBC step of 10 Pa and what its
quantised inputs make of the law."""
PERCENTILES = (50, 90, 99)
SHOWN = 10
"""How many of the steps beyond the tolerance the JSON lists."""


def add_conform_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="bag directory (or its .mcap file) of a recorded run")
    parser.add_argument("--axle", type=int, required=True, choices=contract.AXLES,
                        help="the axle whose controller (unit) is checked")
    parser.add_argument("--strategy", default=None,
                        help="reference law (default: the recording's strategy and its q; "
                             "another strategy runs with its default q)")
    parser.add_argument("--tolerance-pa", type=float, default=TOLERANCE_PA, metavar="P",
                        help=f"largest deviation [Pa] that conforms (default {TOLERANCE_PA:g}: "
                             "rounding of a floating-point unit; a unit over CAN needs at least "
                             "5, half the DBC's 10 Pa step)")
    parser.add_argument("--output", "-o", metavar="DIR",
                        help="where the PNG plot goes (default: the bag directory)")
    parser.add_argument("--no-plot", action="store_true", help="write no plot")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


@dataclass
class Steps:
    """The recorded states of one axle's controller, one row per step (stamp order)."""

    t_ns: np.ndarray
    state_log_ns: np.ndarray
    inputs: list[dict]
    """Per step the keyword arguments of :func:`reference_commands`' controller step."""
    incomplete: list[int]
    """Stamps [ns] of states whose other inputs were not recorded (not stepped)."""


def _by_stamp(rec: bag_reader.Recording, name: str) -> dict[int, tuple[int, object]]:
    out: dict[int, tuple[int, object]] = {}
    for log_ns, msg in rec.messages.get(contract.default_name(name, rec.namespace), []):
        out.setdefault(convert.stamp_to_ns(msg.header.stamp), (log_ns, msg))
    return out


def _commands(rec: bag_reader.Recording, axle: int):
    """The unit's command of each stamp: the first one for its axle (``frame_id``), as
    ``{stamp: (log_ns, msg)}``; and how many more for a stamp, and for another axle, it sent."""
    out: dict[int, tuple[int, object]] = {}
    repeated = wrong_frame = 0
    for log_ns, msg in rec.messages.get(contract.COMMAND.for_axle(axle), []):
        if msg.header.frame_id != contract.AXLE_NAMES[axle - 1]:
            wrong_frame += 1
            continue
        t_ns = convert.stamp_to_ns(msg.header.stamp)
        repeated += t_ns in out
        out.setdefault(t_ns, (log_ns, msg))
    return out, repeated, wrong_frame


def recorded_states(rec: bag_reader.Recording, scenario: Scenario, axle: int) -> Steps:
    """What the controller of ``axle`` running ``scenario``'s law reads, step by step."""
    i = axle - 1
    state_topic = contract.JOINT_STATES if estimates(scenario) else contract.SLIP
    state = _by_stamp(rec, state_topic.name)
    if not state:
        raise TraceError(f"{rec.path}: no {state_topic.name} messages; not a recording of the "
                         f"graph's state")
    cylinder = _by_stamp(rec, contract.CYLINDER.for_axle(axle))
    needs_peak = control.strategy(scenario.strategy).needs_peak
    peak = _by_stamp(rec, contract.ADHESION_PEAK.name) if needs_peak else {}
    stamps, logs, inputs, incomplete = [], [], [], []
    for t_ns in sorted(state):
        if t_ns not in cylinder or (needs_peak and t_ns not in peak):
            incomplete.append(t_ns)
            continue
        log_ns, msg = state[t_ns]
        row = {"p_h": convert.vector(msg, "effort")[i:i + 1],
               "p_cyl": np.array([float(cylinder[t_ns][1].fluid_pressure)])}
        if state_topic is contract.SLIP:
            nu, eps = convert.slip_arrays(msg)
            row.update(creepage=nu[i:i + 1], ang_acc=eps[i:i + 1])
        else:
            row["omega"] = convert.wheel_speeds(msg)
        if needs_peak:
            p = peak[t_ns][1]
            row.update(nu_peak=convert.vector(p, "position")[i:i + 1],
                       mu_peak=convert.vector(p, "velocity")[i:i + 1])
        stamps.append(t_ns)
        logs.append(log_ns)
        inputs.append(row)
    if not inputs:
        raise TraceError(f"{rec.path}: no step has the whole state of axle {axle}")
    return Steps(np.array(stamps), np.array(logs), inputs, incomplete)


def reference_commands(scenario: Scenario, axle: int, inputs: list[dict]) -> np.ndarray:
    """The command [Pa] of ``scenario``'s law for each step's ``inputs``: the core's controller
    of one axle (and its reference-speed estimator) stepped as the graph's controller node does."""
    i = axle - 1
    controller = make_controller(scenario, (1,))
    estimator = (make_estimator(scenario, [scenario.run["seed"]]) if estimates(scenario)
                 else None)
    out = np.empty(len(inputs))
    for k, row in enumerate(inputs):
        row = dict(row)
        if estimator is not None:
            nu, eps, _ = estimator.step(row.pop("omega")[None, :])
            row.update(creepage=nu[0, i:i + 1], ang_acc=eps[0, i:i + 1])
        out[k] = controller.step(**row)[0]
    return out


def _number(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _distribution(values: np.ndarray) -> dict:
    if values.size == 0:
        return {}
    return {**{f"p{p}": float(np.percentile(values, p)) for p in PERCENTILES},
            "max": float(values.max())}


def check(rec: bag_reader.Recording, axle: int, strategy: str | None = None,
          tolerance_pa: float = TOLERANCE_PA) -> dict:
    """The comparison of ``axle``'s recorded commands with the reference law, as a JSON-ready
    dict; ``series`` holds the arrays of the plot. A command that is not a finite number counts
    as beyond the tolerance and is left out of the distribution."""
    recorded_scenario = scenario_of(rec)
    if strategy is not None and strategy not in control.STRATEGIES:
        raise ParameterError(f"--strategy: unknown {strategy!r}; allowed: "
                             f"{', '.join(control.STRATEGIES)}")
    scenario = recorded_scenario.with_strategy(strategy or recorded_scenario.strategy)
    steps = recorded_states(rec, scenario, axle)
    reference = reference_commands(scenario, axle, steps.inputs)
    commands, repeated, wrong_frame = _commands(rec, axle)
    answered = np.array([t in commands for t in steps.t_ns])
    recorded = np.array([float(commands[t][1].fluid_pressure) if t in commands else np.nan
                         for t in steps.t_ns])
    command_log = np.array([commands[t][0] if t in commands else -1 for t in steps.t_ns])
    deviation = recorded - reference
    beyond = answered & ~(np.abs(deviation) <= tolerance_pa)
    dt_ns = convert.dt_to_ns(scenario.run["dt"])
    latency_ms = (command_log - steps.state_log_ns)[answered] / 1e6

    def step(j: int) -> dict:
        return {"step": int(steps.t_ns[j] // dt_ns),
                "t_s": float(steps.t_ns[j] / convert.NS_PER_S),
                "recorded_pa": _number(recorded[j]), "reference_pa": float(reference[j]),
                "deviation_pa": _number(deviation[j])}

    where = np.flatnonzero(beyond)
    finite = np.flatnonzero(answered & np.isfinite(recorded))
    abs_dev = np.abs(deviation[finite])
    worst = int(finite[np.argmax(abs_dev)]) if abs_dev.size else None
    unanswered = [int(t // dt_ns) for t in steps.t_ns[~answered]]
    state_stamps = set(steps.t_ns.tolist()) | set(steps.incomplete)
    return {
        "bag": str(rec.path), "axle": axle, "strategy": scenario.strategy,
        "recorded_strategy": recorded_scenario.strategy, "mode": rec.run_info.get("mode"),
        "tolerance_pa": tolerance_pa, "steps": int(len(steps.t_ns)),
        "answered": int(answered.sum()), "unanswered_steps": unanswered,
        "incomplete_states": len(steps.incomplete),
        "commands_without_state": sum(t not in state_stamps for t in commands),
        "repeated_commands": repeated, "commands_for_another_axle": wrong_frame,
        "deviation_pa": _distribution(abs_dev),
        "non_finite_commands": int(answered.sum() - finite.size),
        "worst": None if worst is None else step(worst),
        "beyond_tolerance": int(where.size),
        "first_beyond": step(where[0]) if where.size else None,
        "beyond_steps": [step(j) for j in where[:SHOWN]],
        "latency_ms": _distribution(latency_ms),
        "latency_largest_step": (int(steps.t_ns[answered][np.argmax(latency_ms)] // dt_ns)
                                 if latency_ms.size else None),
        "conform": bool(where.size == 0 and not unanswered),
        "series": {"t": steps.t_ns / convert.NS_PER_S, "recorded": recorded,
                   "reference": reference, "p_h": np.array([r["p_h"][0] for r in steps.inputs])},
    }


def _figures(d: dict, unit: str, fmt: str) -> str:
    return "  ".join(f"{k} {v:{fmt}}" for k, v in d.items()) + f" {unit}" if d else "-"


def _pa(x: float | None, fmt: str = ".1f") -> str:
    return "not a number" if x is None else f"{x:{fmt}} Pa"


def text(result: dict) -> str:
    """The plain-text account of :func:`check`'s ``result``."""
    r = result
    law = r["strategy"] + ("" if r["strategy"] == r["recorded_strategy"]
                           else f" (the recording's strategy is {r['recorded_strategy']})")
    lines = [f"{r['bag']}, axle {r['axle']}: {r['answered']} of {r['steps']} states answered, "
             f"against the reference law {law}",
             f"deviation |recorded - reference|: {_figures(r['deviation_pa'], 'Pa', '.4g')}"]
    if r["worst"] is not None and r["worst"]["deviation_pa"] != 0.0:
        w = r["worst"]
        lines.append(f"  largest at step {w['step']}, t = {w['t_s']:.3f} s: recorded "
                     f"{_pa(w['recorded_pa'])}, reference {_pa(w['reference_pa'])}")
    lines.append(f"beyond {r['tolerance_pa']:g} Pa: {r['beyond_tolerance']} steps")
    if r["first_beyond"] is not None:
        f = r["first_beyond"]
        lines.append(f"  first at step {f['step']}, t = {f['t_s']:.3f} s: recorded "
                     f"{_pa(f['recorded_pa'])}, reference {_pa(f['reference_pa'])}, "
                     f"deviation {_pa(f['deviation_pa'], '+.1f')}")
    if r["non_finite_commands"]:
        lines.append(f"commands that are not finite numbers: {r['non_finite_commands']}")
    if r["unanswered_steps"]:
        lines.append(f"unanswered states: {len(r['unanswered_steps'])}, the first at step "
                     f"{r['unanswered_steps'][0]}")
    ignored = {"states with inputs missing": r["incomplete_states"],
               "commands for no recorded state": r["commands_without_state"],
               "more commands for a step already answered": r["repeated_commands"],
               "commands for another axle": r["commands_for_another_axle"]}
    if any(ignored.values()):
        lines.append("not compared: " + ", ".join(f"{n} {what}" for what, n in ignored.items()
                                                   if n))
    lines.append(f"latency (command minus state, receive times): "
                 f"{_figures(r['latency_ms'], 'ms', '.2f')}"
                 + (f", the largest at step {r['latency_largest_step']}"
                    if r["latency_largest_step"] is not None else ""))
    lines.append("CONFORM" if r["conform"] else "NOT CONFORM")
    return "\n".join(lines)


def write_plot(result: dict, path: Path) -> Path:
    """Recorded and reference command over time, with ``p_h``, and their deviation."""
    from .plots import plt

    s = result["series"]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6), sharex=True,
                                      gridspec_kw={"height_ratios": (3, 2)})
    fig.suptitle(f"axle {result['axle']}: recorded unit against the reference law "
                 f"{result['strategy']}", fontsize=10)
    top.plot(s["t"], s["p_h"] / 1e5, color="0.6", linestyle="--", label="p_h")
    top.plot(s["t"], s["reference"] / 1e5, color="tab:blue", label="reference")
    top.plot(s["t"], s["recorded"] / 1e5, color="tab:orange", linestyle=":", label="recorded")
    top.set_ylabel("command [bar]")
    top.legend(fontsize=8)
    deviation = s["recorded"] - s["reference"]
    bottom.plot(s["t"], deviation, color="tab:red")
    beyond = ~(np.abs(deviation) <= result["tolerance_pa"])
    bottom.plot(s["t"][beyond], np.nan_to_num(deviation[beyond]), "o", color="tab:red",
                markersize=3, label=f"beyond {result['tolerance_pa']:g} Pa or unanswered")
    if beyond.any():
        bottom.legend(fontsize=8)
    for sign in (1, -1):
        bottom.axhline(sign * result["tolerance_pa"], color="0.5", linewidth=0.8)
    bottom.set_ylabel("recorded - reference [Pa]")
    bottom.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_conform(args: argparse.Namespace) -> int:
    """``antislip conform``; the exit code."""
    if not args.tolerance_pa >= 0:
        raise ParameterError(f"--tolerance-pa: expected a number >= 0, got {args.tolerance_pa}")
    try:
        rec = bag_reader.read(args.bag)
        result = check(rec, args.axle, args.strategy, args.tolerance_pa)
    except (bag_reader.BagError, TraceError, ValueError) as exc:
        print(f"conform: {bag_reader.one_line(exc)}", file=sys.stderr)
        return 2
    series = result.pop("series")
    if not args.no_plot:
        out = Path(args.output) if args.output else rec.path
        out.mkdir(parents=True, exist_ok=True)
        plot = out / f"conform_axle{args.axle}_{result['strategy']}.png"
        result["plot"] = str(write_plot({**result, "series": series}, plot))
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(text(result) + (f"\nplot: {result['plot']}" if "plot" in result else ""))
    return 0 if result["conform"] else 1
