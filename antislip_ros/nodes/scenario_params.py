"""A scenario as ROS parameters: ``scenario_file`` plus one read-only parameter per setting.

The flat names are :meth:`Scenario.flat`'s (``run.v0``, ``patches.0.start_m``,
``control.q.nu_0``, ``faults.0.kind`` ...). Each numeric parameter is declared with the
description, unit, source and range of its :class:`~antislip_ros.core.params.Spec`; the values
of ``scenario_file`` (or the built-in default) are the defaults, a parameter file or ``-p``
overrides them, and the result is validated as a scenario file would be.
"""
from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor, ParameterType

from ..core import control, estimator, faults
from ..core import scenario as scenario_mod
from ..core.adhesion import DRY_SETS, SLIDING_MODELS
from ..core.params import ParameterError, Spec
from ..core.scenario import Scenario, load_scenario
from ..core.vehicle import PAD_MODELS
from .common import descriptor


def spec_of(name: str, strategy: str) -> Spec | None:
    """The Spec of flat scenario key ``name`` (None for strings and lists)."""
    parts = name.split(".")
    if parts[0] in scenario_mod.SECTIONS and len(parts) == 2:
        return scenario_mod.SECTIONS[parts[0]].get(parts[1])
    if parts[0] == "patches" and len(parts) == 3:
        return scenario_mod.PATCH_SPECS.get(parts[2])
    if parts[0] == "faults" and len(parts) == 3:
        return faults.FAULT_SPECS.get(parts[2])
    if parts[:2] == ["control", "q"]:
        return control.q_specs(strategy).get(parts[2])
    if parts[:2] == ["control", "estimator"]:
        return estimator.ESTIMATOR_SPECS.get(parts[2])
    if name == "control.safety_timer_s":
        return control.CONTROLLER_SPECS["safety_timer_s"]
    return None


def _choice(name: str):
    """(description, allowed values) of a string parameter with a fixed set of values, or None."""
    if name.startswith("faults.") and name.endswith(".kind"):
        return "fault the plant injects", faults.KINDS
    return {
        "control.strategy": ("anti-slip control strategy (paper, section 3)", control.STRATEGIES),
        "control.measurement": ("controller inputs: 'true' creepage and angular acceleration of "
                                "the plant, or 'estimated' from the four wheel speeds",
                                scenario_mod.MEASUREMENTS),
        "track.dry_set": ("Polach set of the clean rail, the defaults of track.base_*: Polach's "
                          "dry set or the set calibrated to Curtius-Kniffler", DRY_SETS),
        "adhesion.sliding_model": ("falling friction of a sliding wheel: Polach's law at any "
                                   "slip velocity, or no lower than adhesion.sliding_floor",
                                   SLIDING_MODELS),
        "brake.pad_model": ("pad friction: constant, or over the wheel's speed with a static "
                            "coefficient for a held disc", PAD_MODELS),
    }.get(name)


def descriptor_for(name: str, value, strategy: str) -> ParameterDescriptor:
    """A read-only descriptor with the Spec's description, unit, source and range."""
    spec = spec_of(name, strategy)
    if spec is not None:
        kind = ParameterType.PARAMETER_INTEGER if spec.integer else ParameterType.PARAMETER_DOUBLE
        return descriptor(
            f"{spec.description} [{spec.unit}]; default {spec.default:g}: {spec.source}",
            kind=kind, lo=spec.lo, hi=spec.hi)
    d = ParameterDescriptor(read_only=True)
    choice = _choice(name)
    if choice is not None:
        d.type = ParameterType.PARAMETER_STRING
        d.description, choices = choice
        d.additional_constraints = "one of: " + ", ".join(choices)
    elif isinstance(value, list):
        d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
        d.description = {
            "coupler.time_s": "coupler force sample times [s], increasing",
            "coupler.force_N": "coupler force on the body, positive forward [N]"}.get(name, name)
    else:
        d.type = ParameterType.PARAMETER_STRING
        d.description = "patch name" if name.endswith(".name") else name
    return d


def _plain(value):
    """Array parameters come back as array.array or tuple; the scenario takes lists."""
    return value if isinstance(value, (str, int, float, bool)) else list(value)


def check_q_names(names, strategy: str) -> None:
    """A ParameterError if the flat parameter ``names`` hold ``control.q`` keys that
    ``strategy`` does not have (another strategy's q, which would otherwise be half applied)."""
    own = control.q_specs(strategy)
    foreign = sorted(k for k in names
                     if k.startswith("control.q.") and k.split(".", 2)[2] not in own)
    if foreign:
        raise ParameterError(
            f"control.strategy {strategy}: the parameters {', '.join(foreign)} are not "
            f"{strategy}'s q (it has {', '.join(own) or 'none'}); give {strategy}'s own "
            "control.q.* with the strategy, or a parameter file without control.q")


def declare_scenario(node, prefixes: tuple[str, ...] | None = None) -> Scenario:
    """Declare ``scenario_file`` and the flat parameters starting with ``prefixes`` (all when
    None) on ``node``; returns the validated scenario (a ParameterError if it is not valid)."""
    path = node.declare_parameter("scenario_file", "", ParameterDescriptor(
        description="scenario YAML file; '' = the built-in default (the paper's oil-spot stop). "
                    "The flat parameters override its values.",
        type=ParameterType.PARAMETER_STRING, read_only=True)).value
    base = load_scenario(path or None)
    strategy = node.declare_parameter(
        "control.strategy", base.strategy, descriptor_for("control.strategy", None, "")).value
    base = base.with_strategy(strategy)
    if prefixes is None or "track.dry_set".startswith(prefixes):
        # declared first, as the strategy: a new dry set brings its own track.base_* defaults
        dry = node.declare_parameter("track.dry_set", base.track["dry_set"],
                                     descriptor_for("track.dry_set", None, "")).value
        base = base.replace(track={"dry_set": dry}) if dry != base.track["dry_set"] else base
    # rclpy keeps the overrides of parameter files and -p in _parameter_overrides (no public
    # accessor); a key the node never declares would otherwise be dropped without a word
    check_q_names(node._parameter_overrides, strategy)
    flat = base.flat()
    names = [k for k in flat if k not in ("control.strategy", "track.dry_set")
             and (prefixes is None or k.startswith(prefixes))]
    node.declare_parameters(
        "", [(k, flat[k], descriptor_for(k, flat[k], strategy)) for k in names])
    values = {k: _plain(node.get_parameter(k).value) for k in names}
    return Scenario.from_flat({**flat, **values, "control.strategy": strategy,
                               "track.dry_set": base.track["dry_set"]})


def parameter_tree(scenario: Scenario) -> dict:
    """The flat parameters of ``scenario`` nested by their dots, as a ROS parameter file holds
    them. Empty lists are left out: a parameter file cannot give an empty array its type."""
    tree: dict = {}
    for name, value in scenario.flat().items():
        if isinstance(value, list) and not value:
            continue
        node = tree
        *parents, leaf = name.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


_HEADER = """\
# ROS parameters of the default scenario (the paper's oil-spot stop) for every node of the graph:
#   ros2 run antislip_ros plant --ros-args --params-file <share>/antislip_ros/config/default.yaml
# Each value's unit, source and allowed range are in its parameter descriptor and in
# antislip_ros/core. Only the scenario is here, under /**: node settings (timing_mode, axle,
# use_sim_time, ...) have their defaults in code and are given with -p NAME:=VALUE, which a
# node's own section in a parameter file would beat. control.q is left out: each strategy's
# defaults apply, so -p control.strategy:=NAME gets NAME's own q; track.base_* likewise, so
# -p track.dry_set:=NAME gets the dry set's own values. Written by
# `python -m antislip_ros.nodes.scenario_params` from the built-in scenario (test/test_nodes.py
# checks that the two agree).
"""


def default_parameter_file() -> str:
    """The text of config/default.yaml: the scenario parameters of every node, under ``/**``."""
    import yaml

    scenario = {"scenario_file": "", **parameter_tree(load_scenario(None))}
    del scenario["control"]["q"]
    for key in DRY_SETS["polach"]:
        del scenario["track"][f"base_{key}"]
    return _HEADER + yaml.safe_dump({"/**": {"ros__parameters": scenario}}, sort_keys=False)


if __name__ == "__main__":
    print(default_parameter_file(), end="")
