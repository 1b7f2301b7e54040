"""The node graph of ``antislip run`` for ROS 2 launch:

    ros2 launch antislip_ros antislip.launch.py strategy:=adaptive seed:=3
    ros2 launch antislip_ros antislip.launch.py mode:=realtime external_controller:=2

The nodes are those of :func:`antislip_ros.graph.graph_nodes` for the arguments, each started
as the package's executable (where ``ros2 run`` finds it) with the node's own arguments, as
``antislip run`` starts them; every node but the recorder gets the strategy, seed and
measurement as ``-p`` over the built-in scenario. Plain processes (``ExecuteProcess``): this
needs ``launch`` only, not ``launch_ros``.

Exit code: launch 3.7 returns 1 when an action raises, else 0, whatever its processes' exit
codes (``LaunchService.run_async``; ``on_exit: shutdown`` of a YAML file only shuts down).
So the plant's and the recorder's exits are checked here: the plant's end shuts the launch
down, and a non-zero code of either raises, which ``ros2 launch`` prints as "Caught exception in
launch (see debug for traceback): plant exited with code 2 ..." and exits with code 1. Unknown,
misspelt or malformed arguments raise too.
"""
import argparse
import os

from ament_index_python.packages import get_package_prefix
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration

from antislip_ros import graph
from antislip_ros.core.scenario import load_scenario
from msg_defs import contract

PACKAGE = "antislip_ros"
SCENARIO_ARGS = {"strategy": "control.strategy", "seed": "run.seed",
                 "measurement": "control.measurement"}
"""Launch arguments given to every node that reads the scenario, and the parameter of each."""
RECORDER_STOP_S = "30.0"
"""Wall time the recorder has, after SIGINT and again after SIGTERM, to finish its bag."""


def _arguments() -> list[DeclareLaunchArgument]:
    parser = argparse.ArgumentParser()
    graph.add_run_arguments(parser)
    run = parser.parse_args([])
    scenario = load_scenario(None)
    args = [
        ("strategy", scenario.strategy, None,
         "anti-slip control strategy of every axle controller (control.strategy), a strategy "
         "of antislip_ros/core/strategies.py such as root, exponential, three_tact, adaptive "
         "or none; the nodes refuse another name"),
        ("seed", str(scenario.run["seed"]), None,
         "seed of the track tribology realisation (run.seed)"),
        ("measurement", scenario.control["measurement"], ["true", "estimated"],
         "controller inputs: true creepage, or estimated from the wheel speeds "
         "(control.measurement)"),
        ("mode", run.mode, list(contract.TIMING_MODES),
         "the plant's timing_mode: lockstep (deterministic) or realtime (wall clock)"),
        ("namespace", "", None, "ROS namespace of every node ('' = the root namespace)"),
        ("record", "true", ["true", "false"],
         "start the mcap_recorder, and have the plant wait for it"),
        ("output", run.output, None,
         "directory the recording (a rosbag2 bag directory) goes into"),
        ("bag_name", run.bag_name, None,
         "name of the bag directory under output ('' = antislip_<date>-<time>)"),
        ("external_controller", "0", ["0", *map(str, contract.AXLES)],
         "axle whose controller is left out, for an outside controller to serve it (0 = none)"),
        ("cpus", run.cpus, None,
         "CPUs the plant, the controllers and the distributor are pinned to, e.g. 1 or 0-1 "
         "('' = not pinned)"),
        *((name, repr(getattr(run, name)), None,
          f"{contract.PLANT_SETTINGS[name].description} [{contract.PLANT_SETTINGS[name].unit}]")
          for name in graph.RUN_SETTINGS),
    ]
    return [DeclareLaunchArgument(name, default_value=default, choices=choices,
                                  description=text) for name, default, choices, text in args]


ARGUMENTS = _arguments()


def _number(context, name: str, kind):
    text = LaunchConfiguration(name).perform(context)
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"launch argument {name}:={text!r} is not {kind.__name__}") from None


def _check_exit(context, name: str):
    """The plant's end ends the launch; a non-zero exit code fails it (see above)."""
    code = context.locals.event.returncode
    if code != 0:
        raise RuntimeError(f"{name} exited with code {code}: the run failed (see its log above)")
    return [Shutdown(reason=f"{name} ended the run")] if name == contract.PLANT else None


def _nodes(context):
    declared = {a.name for a in ARGUMENTS}
    given = {a.split(":=", 1)[0] for a in context.argv if ":=" in a}
    unknown = sorted(given - declared - {"launch-prefix", "launch-prefix-filter"})
    if unknown:
        raise ValueError(f"not arguments of this launch file: {', '.join(unknown)} "
                         f"(they are: {', '.join(a.name for a in ARGUMENTS)})")
    value = {name: LaunchConfiguration(name).perform(context) for name in declared}
    contract.check_namespace(graph.absolute_namespace(value["namespace"]) or "/")
    axle = _number(context, "external_controller", int)
    nodes = graph.graph_nodes(
        mode=value["mode"], external=(axle,) if axle else (),
        record_dir=value["output"] if value["record"] == "true" else None,
        bag_name=value["bag_name"], namespace=value["namespace"], cpus=value["cpus"],
        **{name: _number(context, name, float) for name in graph.RUN_SETTINGS})
    scenario = ["-p", f"{SCENARIO_ARGS['strategy']}:={graph.parameter_text(value['strategy'])}",
                "-p", f"{SCENARIO_ARGS['seed']}:={_number(context, 'seed', int)}",
                "-p", f"{SCENARIO_ARGS['measurement']}:="
                      f"{graph.parameter_text(value['measurement'])}"]
    lib = os.path.join(get_package_prefix(PACKAGE), "lib", PACKAGE)
    actions = []
    for node in nodes:
        checked = node.name in (contract.PLANT, contract.RECORDER)
        recorder = node.name == contract.RECORDER
        actions.append(ExecuteProcess(
            cmd=[os.path.join(lib, node.executable), "--ros-args",
                 *([] if recorder else scenario), *node.ros_arguments()],
            name=node.name, output="screen", additional_env=graph.dds_profile_env(os.environ),
            on_exit=[OpaqueFunction(function=_check_exit, args=[node.name])] if checked else None,
            **({"sigterm_timeout": RECORDER_STOP_S, "sigkill_timeout": RECORDER_STOP_S}
               if recorder else {})))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([*ARGUMENTS, OpaqueFunction(function=_nodes)])
