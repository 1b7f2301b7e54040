"""``launch/antislip.launch.py`` run by the real ``ros2 launch`` (upstream launch, with the
package built once by colcon, see ros2_tools.py): its arguments (``--show-args``) are those of
the manual's guide to running the graph, with ``antislip run``'s defaults; it runs the graph to
standstill and records a bag whose stop is the core's; a plant that refuses fails the launch
(exit code 1, the only non-zero code launch 3.7 has). Also the graph's nodes
(:func:`graph.graph_nodes`, which the launch file starts) against setup.py's executables and the
manual's ``ros2 run`` lines.
"""
from __future__ import annotations

import argparse
import ast
import re
import shlex

import pytest
import yaml

import timeouts
from antislip_ros import graph
from antislip_ros.analysis.report import load_run
from antislip_ros.core.scenario import load_scenario, scenario_from_args
from antislip_ros.core.simulate import simulate
from antislip_ros.nodes import start
from conftest import REPO
from msg_defs import contract
from ros2_tools import PACKAGE, ros2, ros2_env, ros2_test, start_ros2, stop

LAUNCH = ("launch", PACKAGE, "antislip.launch.py")
RUN_PAGE = REPO / "doc" / "guide" / "run.md"
LAUNCH_PAGES = (REPO / "README.md", RUN_PAGE, REPO / "doc" / "guide" / "install.md")
"""The pages that name ``ros2 launch`` commands."""
TIMEOUTS = (f"discovery_timeout:={timeouts.MATCH}", f"command_timeout:={timeouts.SILENCE}")
"""The plant's wall-time limits where they are not what a test checks."""


def _run_options(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    graph.add_run_arguments(parser)
    return parser.parse_args(argv)


def _tail(done) -> str:
    return (done.stdout + done.stderr)[-4000:]


@pytest.fixture()
def env(ros_env, colcon_prefix) -> dict:
    return ros2_env(ros_env, colcon_prefix)


@pytest.fixture(scope="module")
def shown(colcon_prefix) -> dict:
    """The launch arguments as ``ros2 launch ... --show-args`` prints them: name -> (default,
    choices or None, description)."""
    from ros_domain import ros_environment

    with ros_environment() as base:
        done = ros2(*LAUNCH, "--show-args", env=ros2_env(base, colcon_prefix))
    assert done.returncode == 0, _tail(done)
    out = {}
    for name, body in re.findall(r"^    '(\w+)':\n((?:        .*\n?)+)", done.stdout, re.M):
        text = " ".join(line.strip() for line in body.splitlines())
        default = re.search(r"\(default: '(.*?)'\)", text)
        choices = re.search(r"Valid choices are: \[(.*?)\]", text)
        out[name] = (default and default.group(1),
                     choices and [c.strip(" '") for c in choices.group(1).split(",")],
                     text.split(" (default:")[0])
    assert out, done.stdout
    return out


@ros2_test
def test_show_args_lists_the_arguments_with_antislip_runs_defaults(shown):
    scenario, run = load_scenario(None), _run_options([])
    assert {name: default for name, (default, _, _) in shown.items()} == {
        "strategy": scenario.strategy, "seed": str(scenario.run["seed"]),
        "measurement": scenario.control["measurement"], "mode": run.mode, "namespace": "",
        "record": "true", "output": run.output, "bag_name": run.bag_name,
        "external_controller": "0", "cpus": run.cpus,
        **{name: repr(getattr(run, name)) for name in graph.RUN_SETTINGS}}
    choices = {name: c for name, (_, c, _) in shown.items() if c}
    assert choices == {"measurement": ["true", "estimated"], "mode": list(contract.TIMING_MODES),
                       "record": ["true", "false"],
                       "external_controller": ["0", *map(str, contract.AXLES)]}
    assert all(text for _, _, text in shown.values())


@ros2_test
def test_manual_names_the_launch_arguments_and_commands(shown):
    """The arguments the run guide lists are those ``--show-args`` shows, and every ``ros2
    launch`` command of the README and the manual takes arguments the file declares."""
    listed = RUN_PAGE.read_text(encoding="utf-8").split(
        "Its arguments (`ros2 launch antislip_ros antislip.launch.py --show-args`):",
        1)[1].split("Every node", 1)[0]
    assert re.findall(r"`(\w+)`", re.sub(r"\([^)]*\)", "", listed)) == list(shown)
    text = "\n".join(p.read_text(encoding="utf-8") for p in LAUNCH_PAGES)
    commands = re.findall(r"ros2 launch antislip_ros antislip\.launch\.py([^\n`]*)", text)
    assert commands, "neither README.md nor the manual names the ros2 launch command"
    for tail in commands:
        for arg in shlex.split(tail.split("#", 1)[0]):
            if arg.startswith("-"):
                continue
            name, value = arg.split(":=", 1)
            assert name in shown, arg
            assert shown[name][1] is None or value in shown[name][1], arg


@ros2_test
@pytest.mark.slow
def test_launch_runs_the_graph_to_standstill_and_records_the_cores_stop(env, tmp_path):
    out = tmp_path / "runs"
    done = ros2(*LAUNCH, "strategy:=root", "seed:=1", f"output:={out}", "bag_name:=launched",
                *TIMEOUTS, env=env, cwd=tmp_path, timeout=timeouts.RUN)
    assert done.returncode == 0, _tail(done)
    log = done.stdout + done.stderr
    assert re.search(r"\[plant\]: standstill after \d+ steps", log), log[-4000:]
    run = _run_options(["--strategy", "root", "--seed", "1"])
    core = simulate(scenario_from_args(run, run.strategy)).kpis[0]
    recorded = load_run(out / "launched")
    assert recorded.kpis["stopping_distance_m"] == pytest.approx(core["stopping_distance_m"],
                                                                rel=1e-9)


@ros2_test
def test_a_plant_that_refuses_a_parameter_fails_the_launch(env, tmp_path):
    done = ros2(*LAUNCH, "strategy:=no_such_strategy", "record:=false", *TIMEOUTS, env=env,
                cwd=tmp_path, timeout=timeouts.RUN)
    log = done.stdout + done.stderr
    assert done.returncode == 1, log[-4000:]
    assert "control.strategy: 'no_such_strategy' is not one of" in log
    assert "Caught exception in launch (see debug for traceback): plant exited with code 2" in log
    assert "Traceback" not in log


@ros2_test
def test_a_plant_that_refuses_a_stranger_on_its_topic_fails_the_launch(env, tmp_path):
    """Someone else publishes the plant's state topic in the domain: the plant refuses to start
    (exit code 2), and so does the launch."""
    stranger = start_ros2("topic", "pub", "-r", "2", contract.SLIP.name, contract.SLIP.type,
                          "{}", env=env, log=tmp_path / "stranger.log")
    try:
        done = ros2(*LAUNCH, "record:=false", *TIMEOUTS, env=env, cwd=tmp_path,
                    timeout=timeouts.RUN)
    finally:
        stop(stranger)
    log = done.stdout + done.stderr
    assert done.returncode == 1, log[-4000:]
    assert "refusing to start: another graph or process shares this graph's topics" in log
    assert "plant exited with code 2" in log


@ros2_test
def test_an_unknown_argument_fails_the_launch(env, tmp_path):
    done = ros2(*LAUNCH, "stratgy:=root", env=env, cwd=tmp_path)
    assert done.returncode == 1, _tail(done)
    assert "not arguments of this launch file: stratgy" in done.stderr + done.stdout


def test_graph_executables_are_the_packages_node_executables():
    tree = ast.parse((REPO / "setup.py").read_text())
    executables = next(ast.literal_eval(node.value) for node in ast.walk(tree)
                       if isinstance(node, ast.Assign)
                       and getattr(node.targets[0], "id", None) == "EXECUTABLES")
    assert set(executables) == {"antislip", "can_unit", *start.EXECUTABLES}
    for spec in graph.graph_nodes(record_dir="runs"):
        assert executables[spec.executable] == f"antislip_ros.nodes.start:{spec.executable}"
        assert callable(getattr(start, spec.executable))
        module = start.NODE_MODULE.format(spec.executable)
        assert module == f"antislip_ros.nodes.{spec.executable}"


def _typed(parameters: dict) -> dict:
    """Parameters with their types: 1, 1.0 and True are different parameters to ROS."""
    return {k: (type(v).__name__, v) for k, v in parameters.items()}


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


# --- the manual's ways to start the graph ------------------------------------------------------


def _manual_ros2_run_lines() -> list[list[str]]:
    """The ``ros2 run`` lines of the manual's section on starting the graph."""
    text = RUN_PAGE.read_text(encoding="utf-8")
    section = text.split("## Starting the graph", 1)[1].split("\n#", 1)[0]
    lines = [line.strip() for line in section.splitlines()]
    return [shlex.split(line.split("#", 1)[0]) for line in lines
            if line.startswith("ros2 run antislip_ros ") and "--ros-args" in line
            and "antislip " not in line]


def test_manual_ros2_run_lines_start_the_graph_with_its_parameters():
    """One ``ros2 run`` line per node of the default graph, with the node's own parameters
    (those that differ from the node's default in code)."""
    code_defaults = {"use_sim_time": False, "timing_mode": contract.LOCKSTEP,
                     "recorder": False, "bag_name": "",
                     **{k: s.default for k, s in contract.PLANT_SETTINGS.items()}}
    runs = {}
    for argv in _manual_ros2_run_lines():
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


