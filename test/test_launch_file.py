"""``launch/antislip.launch.yaml`` starts the graph of ``antislip run``.

``launch`` is not installed here, so the file is read with PyYAML and interpreted as ROS 2 launch
does for the few things it uses: ``arg`` (with ``choice``), ``node`` (``pkg``, ``exec``,
``name``, ``namespace``, ``param``, ``remap``, ``output``, ``on_exit``), ``if``/``unless``
conditions and the substitutions ``$(var ...)`` and ``$(eval ...)``. Parameter values follow
launch_ros: a plain string stays a string, a value with a substitution is read as YAML after the
substitution (so ``'$(var x)'`` in quotes stays a string). Anything else in the file is an error
here, so the file keeps to what launch accepts. For several argument combinations the nodes the
file starts are compared with :func:`antislip_ros.graph.graph_nodes` of the matching ``antislip
run`` options: executables, names, namespaces, parameters with their types, and remaps.
"""
from __future__ import annotations

import argparse
import ast
import math
import re
import shlex
from pathlib import Path

import pytest
import yaml

from antislip_ros import graph
from antislip_ros.cli import scenario_from_args
from antislip_ros.core import control
from antislip_ros.core.scenario import load_scenario
from antislip_ros.nodes.scenario_params import declare_scenario
from msg_defs import contract

REPO = Path(__file__).resolve().parents[1]
LAUNCH_FILE = REPO / "launch" / "antislip.launch.yaml"
PACKAGE = "antislip_ros"
SCENARIO_ARGS = {"control.strategy": "strategy", "run.seed": "seed",
                 "control.measurement": "measurement"}
"""Scenario parameters the launch file gives every node that reads the scenario, and the
argument of each."""
ATTRIBUTES = {
    "arg": {"name", "default", "description", "choice"},
    "node": {"pkg", "exec", "name", "namespace", "param", "remap", "output", "on_exit", "if",
             "unless"},
    "group": {"children", "scoped", "if", "unless"},
    "let": {"name", "value", "if", "unless"},
}


# --- the substitutions and conditions of ROS 2 launch, for what the file uses -------------------
def _substitution(text: str, i: int):
    """The substitution starting at ``text[i:]`` (``$(``) as (name, arguments) and the index
    after it; an argument is a list of characters and substitutions."""
    i += 2
    name = re.match(r"[A-Za-z][A-Za-z0-9_-]*", text[i:]).group()
    i += len(name)
    args = []
    while text[i] == " ":
        arg, i = _argument(text, i + 1)
        args.append(arg)
    assert text[i] == ")", f"bad substitution in {text!r}"
    return (name, args), i + 1


def _argument(text: str, i: int):
    """One argument: quoted (the quotes group and are dropped) or up to a space or ``)``."""
    quote = text[i] if text[i] in "'\"" else None
    i += bool(quote)
    parts, i = _parts(text, i, lambda j: (text[j] == quote) if quote
                      else (j >= len(text) or text[j] in " )"))
    return parts, i + bool(quote)


def _parts(text: str, i: int, at_end) -> tuple[list, int]:
    """Characters and substitutions of ``text`` from ``i`` until ``at_end(index)``."""
    parts = []
    while not at_end(i):
        if text.startswith("$(", i):
            sub, i = _substitution(text, i)
            parts.append(sub)
        else:
            parts.append(text[i])
            i += 1
    return parts, i


def _perform(parts, config: dict) -> str:
    out = ""
    for part in parts:
        if isinstance(part, str):
            out += part
            continue
        name, args = part
        args = [_perform(a, config) for a in args]
        if name == "var":
            assert len(args) == 1, args
            if args[0] not in config:
                raise KeyError(f"$(var {args[0]}): no such launch argument")
            out += config[args[0]]
        elif name == "eval":
            assert len(args) == 1, f"quote the expression of $(eval ...): {args}"
            out += str(eval(args[0], {}, math.__dict__))  # as launch's PythonExpression
        else:
            raise AssertionError(f"substitution $({name} ...) is not interpreted here")
    return out


def expand(text: str, config: dict) -> str:
    """``text`` with every substitution performed (top-level quotes are text, as in launch)."""
    parts, _ = _parts(text, 0, lambda j: j >= len(text))
    return _perform(parts, config)


def condition(entity: dict, config: dict) -> bool:
    """``if``/``unless`` of an entity, evaluated as launch's conditions are."""
    def truth(text):
        value = expand(_string(text, "condition"), config).strip().lower()
        if value in ("true", "1"):
            return True
        if value in ("false", "0"):
            return False
        raise ValueError(f"condition {text!r} evaluates to {value!r}, not true or false")
    ok = True
    if "if" in entity:
        ok = ok and truth(entity["if"])
    if "unless" in entity:
        ok = ok and not truth(entity["unless"])
    return ok


def _string(value, what: str) -> str:
    assert isinstance(value, str), f"{what}: launch wants a string, not {value!r}"
    return value


def parameter_value(value, config: dict):
    """A ``param`` value as launch_ros evaluates it."""
    if isinstance(value, str) and "$(" in value:
        text = expand(value, config)
        loaded = yaml.safe_load(text) if text else ""
        assert isinstance(loaded, (bool, int, float, str)), f"{value!r} -> {loaded!r}"
        return loaded
    assert isinstance(value, (bool, int, float, str)), value
    return value


def node_namespace(text: str) -> str:
    """The namespace launch_ros gives a node (no pushed namespace): relative ones are made
    absolute, '' stays the root namespace."""
    return text if text.startswith("/") else ("/" + text).rstrip("/")


def launch_nodes(arguments: dict[str, str] | None = None, path: Path = LAUNCH_FILE):
    """The arguments and the nodes (as :class:`graph.NodeSpec`, plus ``on_exit``) that the launch
    file starts with the command-line ``arguments``."""
    arguments = dict(arguments or {})
    doc = yaml.safe_load(path.read_text())
    assert set(doc) == {"launch"} and isinstance(doc["launch"], list)
    config: dict[str, str] = {}
    declared: dict[str, dict] = {}
    nodes = []

    def visit(entities):
        for item in entities:
            assert isinstance(item, dict) and len(item) == 1, item
            (kind, entity), = item.items()
            assert kind in ATTRIBUTES, f"entity {kind!r} is not interpreted here"
            unknown = set(entity) - ATTRIBUTES[kind]
            assert not unknown, f"{kind}: unknown attributes {unknown}"
            if not condition(entity, config):
                continue
            if kind == "arg":
                name = _string(entity["name"], "arg name")
                choices = [_string(c["value"], "choice") for c in entity.get("choice", [])]
                default = entity.get("default")
                value = arguments.pop(name) if name in arguments else (
                    expand(_string(default, f"{name} default"), config)
                    if default is not None else None)
                assert value is not None, f"launch argument {name} has no value"
                assert not choices or value in choices, f"{name}:={value} not in {choices}"
                declared[name] = {"default": default, "choices": choices,
                                  "description": entity.get("description", "")}
                config[name] = value
            elif kind == "let":
                config[_string(entity["name"], "let")] = expand(_string(entity["value"], "let"),
                                                                config)
            elif kind == "group":
                visit(entity["children"])
            else:
                nodes.append(_node(entity, config))

    visit(doc["launch"])
    assert not arguments, f"not arguments of the launch file: {sorted(arguments)}"
    return declared, nodes


def _node(entity: dict, config: dict):
    assert expand(_string(entity["pkg"], "pkg"), config) == PACKAGE
    params = {}
    for p in entity.get("param", []):
        assert set(p) == {"name", "value"}, f"param entries are name/value: {p}"
        params[expand(_string(p["name"], "param name"), config)] = parameter_value(p["value"],
                                                                                 config)
    remaps = tuple((expand(_string(r["from"], "remap"), config),
                    expand(_string(r["to"], "remap"), config)) for r in entity.get("remap", []))
    if "output" in entity:
        assert _string(entity["output"], "output") in ("screen", "log", "both")
    on_exit = entity.get("on_exit")
    assert on_exit in (None, "shutdown"), "launch's on_exit attribute knows only shutdown"
    spec = graph.NodeSpec(expand(_string(entity["exec"], "exec"), config),
                          expand(_string(entity["name"], "name"), config),
                          node_namespace(expand(_string(entity.get("namespace", ""),
                                                        "namespace"), config)),
                          params, remaps)
    return spec, on_exit


# --- what the comparison needs ----------------------------------------------------------------
class _ParameterNode:
    """What :func:`declare_scenario` needs of a node: parameters that take ``overrides``."""

    def __init__(self, overrides: dict):
        self.overrides = overrides
        self.values = {}

    def declare_parameter(self, name, value, descriptor=None):
        self.values[name] = self.overrides.get(name, value)
        return argparse.Namespace(value=self.values[name])

    def declare_parameters(self, namespace, parameters):
        for name, value, descriptor in parameters:
            self.declare_parameter(name, value, descriptor)

    def get_parameter(self, name):
        return argparse.Namespace(value=self.values[name])


def _typed(parameters: dict) -> dict:
    """Parameters with their types: 1, 1.0 and True are different parameters to ROS."""
    return {k: (type(v).__name__, v) for k, v in parameters.items()}


def _own(spec: graph.NodeSpec) -> graph.NodeSpec:
    """``spec`` without the scenario parameters."""
    own = {k: v for k, v in spec.parameters.items() if k not in SCENARIO_ARGS}
    return graph.NodeSpec(spec.executable, spec.name, spec.namespace, own, spec.remaps)


def _view(spec: graph.NodeSpec):
    return (spec.executable, spec.name, spec.namespace, _typed(spec.parameters),
            tuple(spec.remaps))


def _run_options(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    graph.add_run_arguments(parser)
    return parser.parse_args(argv)


CASES = {
    "defaults": ({}, [], {"record_dir": "runs"}),
    "strategy and seed": ({"strategy": "adaptive", "seed": "7"},
                          ["--strategy", "adaptive", "--seed", "7"], {"record_dir": "runs"}),
    "realtime": ({"mode": "realtime"}, ["--mode", "realtime"],
                 {"mode": "realtime", "record_dir": "runs"}),
    "no record": ({"record": "false"}, ["--no-record"], {}),
    "external controller 2": ({"external_controller": "2"}, ["--external-controller", "2"],
                              {"external": (2,), "record_dir": "runs"}),
    "namespace, bag, timeouts, estimated": (
        {"namespace": "rig1", "output": "/tmp/bags", "bag_name": "123", "command_timeout": "2",
         "discovery_timeout": "90.5", "measurement": "estimated", "strategy": "two_tact",
         "external_controller": "4", "mode": "realtime"},
        ["--measurement", "estimated", "--strategy", "two_tact", "--external-controller", "4",
         "--mode", "realtime", "--command-timeout", "2", "--discovery-timeout", "90.5",
         "--bag-name", "123"],
        {"namespace": "rig1", "record_dir": "/tmp/bags", "bag_name": "123",
         "command_timeout": 2.0, "discovery_timeout": 90.5, "external": (4,),
         "mode": "realtime"}),
}


@pytest.mark.parametrize("case", CASES)
def test_launch_file_starts_the_graph_of_antislip_run(case):
    launch_args, run_argv, options = CASES[case]
    _, started = launch_nodes(launch_args)
    specs = [spec for spec, _ in started]
    expected = graph.graph_nodes(**options)
    assert [_view(_own(s)) for s in specs] == [_view(n) for n in expected]
    assert [n.essential for n in expected].count(False) == len(
        [s for s in specs if s.executable == "axle_controller"])

    # the scenario: the launch file's overrides on the built-in scenario, as every node reads
    # them, equal the scenario antislip run writes for the same options
    run = _run_options(run_argv)
    scenario = scenario_from_args(run, run.strategy)
    for spec in specs:
        given = {k: v for k, v in spec.parameters.items() if k in SCENARIO_ARGS}
        if spec.executable == "mcap_recorder":
            assert given == {}  # the recorder does not read the scenario
            continue
        assert set(given) == set(SCENARIO_ARGS), spec.name
        assert declare_scenario(_ParameterNode(given)).flat() == scenario.flat(), spec.name


def test_every_option_of_the_cases_is_an_antislip_run_option():
    for _launch_args, run_argv, options in CASES.values():
        run = _run_options(run_argv)
        assert options.get("mode", contract.TIMING_MODES[0]) == run.mode
        assert tuple(options.get("external", ())) == tuple(run.external_controller)
        assert ("record_dir" in options) == (not run.no_record)
        for name in graph.RUN_SETTINGS:
            default = contract.PLANT_SETTINGS[name].default
            assert options.get(name, default) == getattr(run, name)
        assert options.get("bag_name", "") == run.bag_name


def test_launch_arguments_default_to_antislip_run_and_the_built_in_scenario():
    declared, started = launch_nodes()
    scenario = load_scenario(None)
    run = _run_options([])
    defaults = {name: a["default"] for name, a in declared.items()}
    assert defaults == {
        "strategy": scenario.strategy, "seed": str(scenario.run["seed"]),
        "measurement": scenario.control["measurement"], "mode": run.mode, "namespace": "",
        "record": "true", "output": run.output, "bag_name": run.bag_name,
        "external_controller": "0",
        **{name: repr(getattr(run, name)) for name in graph.RUN_SETTINGS}}
    assert declared["strategy"]["choices"] == []  # the nodes check it: no list to keep here
    assert declared["mode"]["choices"] == list(contract.TIMING_MODES)
    assert declared["record"]["choices"] == ["true", "false"]
    assert declared["external_controller"]["choices"] == ["0", *map(str, contract.AXLES)]
    assert all(a["description"] for a in declared.values())
    # the launch ends with the plant, as antislip run does
    assert [spec.name for spec, on_exit in started if on_exit == "shutdown"] == [contract.PLANT]


@pytest.mark.parametrize("strategy", control.STRATEGIES)
def test_every_strategy_reaches_every_node(strategy):
    _, started = launch_nodes({"strategy": strategy})
    readers = [spec for spec, _ in started if spec.executable != "mcap_recorder"]
    assert {spec.parameters["control.strategy"] for spec in readers} == {strategy}
    scenario = declare_scenario(_ParameterNode(readers[0].parameters))
    assert scenario.strategy == strategy


def test_a_bad_argument_value_is_refused():
    with pytest.raises(AssertionError, match="not in"):
        launch_nodes({"mode": "fast"})
    with pytest.raises(AssertionError, match="not arguments"):
        launch_nodes({"stratgy": "root"})


def test_launch_executables_are_the_packages_node_executables():
    tree = ast.parse((REPO / "setup.py").read_text())
    executables = next(ast.literal_eval(node.value) for node in ast.walk(tree)
                       if isinstance(node, ast.Assign)
                       and getattr(node.targets[0], "id", None) == "EXECUTABLES")
    _, started = launch_nodes()
    for spec, _ in started:
        assert executables[spec.executable] == f"antislip_ros.nodes.{spec.executable}:main"
        assert graph.NODE_MODULE.format(spec.executable) == f"antislip_ros.nodes.{spec.executable}"


def test_node_arguments_quote_strings_so_they_stay_strings():
    spec = graph.NodeSpec("mcap_recorder", contract.RECORDER, "/rig1",
                          {"bag_name": "123", "output_dir": "/tmp/a b", "flag": True, "n": 2,
                           "t": 1.0}, (("/in", "/out"),))
    args = spec.ros_arguments()
    assert args == ["-r", "__ns:=/rig1", "-r", "/in:=/out", "-p", 'bag_name:="123"',
                    "-p", 'output_dir:="/tmp/a b"', "-p", "flag:=true", "-p", "n:=2",
                    "-p", "t:=1.0"]
    values = [yaml.safe_load(a.split(":=", 1)[1]) for a in args[5::2]]
    assert values == ["123", "/tmp/a b", True, 2, 1.0]
    assert graph.absolute_namespace("rig1/") == "/rig1" and graph.absolute_namespace("/") == ""


# --- the README's ways to start the graph ------------------------------------------------------
README = REPO / "README.md"


def _readme_ros2_run_lines() -> list[list[str]]:
    """The ``ros2 run`` lines of the README's section on starting the graph."""
    text = README.read_text(encoding="utf-8")
    section = text.split("### Starting the graph", 1)[1].split("\n#", 1)[0]
    lines = [line.strip() for line in section.splitlines()]
    return [shlex.split(line.split("#", 1)[0]) for line in lines
            if line.startswith("ros2 run antislip_ros ") and "--ros-args" in line
            and "antislip " not in line]


def test_readme_ros2_run_lines_start_the_graph_with_its_parameters():
    """One ``ros2 run`` line per node of the default graph, with the node's own parameters
    (those that differ from the node's default in code)."""
    code_defaults = {"use_sim_time": False, "timing_mode": contract.TIMING_MODES[0],
                     "recorder": False, "bag_name": "",
                     **{k: s.default for k, s in contract.PLANT_SETTINGS.items()}}
    runs = {}
    for argv in _readme_ros2_run_lines():
        assert argv[:3] == ["ros2", "run", PACKAGE] and argv[4] == "--ros-args", argv
        params = {}
        rest = argv[5:]
        while rest:
            flag, value, *rest = rest
            assert flag == "-p", f"{argv}: only -p NAME:=VALUE here"
            name, text = value.split(":=", 1)
            params[name] = yaml.safe_load(text)
        runs.setdefault(argv[3], []).append(params)
    expected = {}
    for node in graph.graph_nodes(record_dir="runs"):
        own = {k: v for k, v in node.parameters.items()
               if k not in code_defaults or v != code_defaults[k]}
        expected.setdefault(node.executable, []).append(_typed(own))
    assert {exe: [_typed(p) for p in ps] for exe, ps in runs.items()} == expected


def test_readme_names_the_launch_command_with_real_arguments():
    text = README.read_text(encoding="utf-8")
    commands = re.findall(r"ros2 launch antislip_ros antislip\.launch\.yaml([^\n`]*)", text)
    assert commands, "README.md lacks the ros2 launch command"
    declared, _ = launch_nodes()
    for tail in commands:
        given = dict(a.split(":=", 1) for a in shlex.split(tail.split("#", 1)[0])
                     if not a.startswith("-"))
        assert set(given) <= set(declared), given
        launch_nodes(given)  # values the file accepts
