"""``-p NAME:=VALUE`` wins over the installed parameter file, in a namespace too.

rclpy lets a node's own section of a parameter file (``/plant:``) beat ``-p`` (which counts as
``/**``), so ``config/default.yaml`` and the file ``antislip run`` generates hold nothing but the
scenario under ``/**``; node settings have their defaults in code. Real rclpy, in this process.
"""
from __future__ import annotations

import sys

import pytest
import yaml

from antislip_ros import graph
from antislip_ros.core.scenario import load_scenario
from conftest import REPO
from msg_defs import contract

DEFAULT_YAML = REPO / "config" / "default.yaml"


@pytest.fixture
def rclpy_args(ros_env):
    """``init(args)`` rclpy with these command-line arguments; shut down after the test."""
    import rclpy

    def init(args):
        rclpy.init(args=args)
    yield init
    rclpy.try_shutdown()


def test_installed_parameter_file_names_no_node():
    doc = yaml.safe_load(DEFAULT_YAML.read_text())
    assert list(doc) == ["/**"]
    params = doc["/**"]["ros__parameters"]
    for name in ("timing_mode", "use_sim_time", "controller_axles", "axle",
                 *contract.PLANT_SETTINGS):
        assert name not in params


def test_plant_settings_from_p_win_over_the_installed_file(rclpy_args):
    from antislip_ros.nodes.plant import Plant

    rclpy_args(["--ros-args", "--params-file", str(DEFAULT_YAML),
                "-p", "timing_mode:=realtime", "-p", "command_timeout:=2.5",
                "-p", "clock_period:=0.0", "-p", "controller_axles:=[1, 3]"])
    plant = Plant()
    try:
        assert plant.pacing.name == "realtime"
        assert plant.settings["command_timeout"] == 2.5
        assert plant.settings["clock_period"] == 0.0
        assert list(plant.get_parameter("controller_axles").value) == [1, 3]
        assert plant.scenario.flat() == load_scenario(None).flat()
    finally:
        plant.destroy_node()


@pytest.mark.parametrize("namespace", ["", "/rig1"])
def test_controller_keeps_use_sim_time_from_p_in_a_namespace(rclpy_args, monkeypatch, namespace):
    """As ``ros2 run antislip_ros axle_controller --ros-args --params-file default.yaml
    -p use_sim_time:=true -p axle:=2 -r __ns:=/rig1`` starts it (the node takes its name from
    ``axle:=N`` on the command line)."""
    from antislip_ros.nodes.axle_controller import AxleControllerNode

    args = ["--ros-args", "--params-file", str(DEFAULT_YAML), "-p", "use_sim_time:=true",
            "-p", "axle:=2", *(["-r", f"__ns:={namespace}"] if namespace else [])]
    monkeypatch.setattr(sys, "argv", ["axle_controller", *args])
    rclpy_args(args)
    node = AxleControllerNode()
    try:
        assert node.get_parameter("use_sim_time").value is True
        assert node.get_fully_qualified_name() == f"{namespace}/axle_controller_2"
        assert node.axle == 2
        assert node.strategy == load_scenario(None).strategy
    finally:
        node.destroy_node()


def test_controller_is_on_wall_time_unless_told(rclpy_args, monkeypatch):
    """use_sim_time is no longer in the installed file: the graph passes it."""
    from antislip_ros.nodes.axle_controller import AxleControllerNode

    args = ["--ros-args", "--params-file", str(DEFAULT_YAML), "-p", "axle:=1"]
    monkeypatch.setattr(sys, "argv", ["axle_controller", *args])
    rclpy_args(args)
    node = AxleControllerNode()
    try:
        assert node.get_parameter("use_sim_time").value is False
    finally:
        node.destroy_node()


def test_antislip_run_node_arguments_reach_the_plant(rclpy_args, tmp_path):
    """The plant's command line of ``antislip run`` (generated file, a user's file with a /**
    entry, then the node's own ``-p``): every setting arrives with its type."""
    from antislip_ros.nodes.plant import Plant

    scenario = load_scenario(None).replace(run={"seed": 5})
    generated = graph.write_params(tmp_path, scenario, executor="single")
    doc = yaml.safe_load(generated.read_text())
    assert list(doc) == ["/**"]
    user = tmp_path / "user.yaml"
    user.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"timing_mode": "lockstep"}}}))
    plant_spec = graph.graph_nodes(mode="realtime", record_dir=str(tmp_path / "123"),
                                   namespace="rig1", command_timeout=2.5,
                                   discovery_timeout=30,
                                   report_file=str(tmp_path / "true"))[-1]
    assert plant_spec.executable == "plant"
    rclpy_args(["--ros-args", "--params-file", str(generated), "--params-file", str(user),
                *plant_spec.ros_arguments()])
    plant = Plant()
    try:
        assert plant.get_fully_qualified_name() == "/rig1/plant"
        assert plant.pacing.name == "realtime"
        assert plant.settings["command_timeout"] == 2.5
        assert plant.settings["discovery_timeout"] == 30.0
        assert plant.get_parameter("recorder").value is True
        assert plant.get_parameter("use_sim_time").value is False
        assert plant.report_file == str(tmp_path / "true")
        assert plant.executor_kind == "single"
        assert plant.scenario.run["seed"] == 5
    finally:
        plant.destroy_node()


def _scenario_of(args):
    """The scenario a node declares from these command-line arguments (real rclpy)."""
    import rclpy
    from rclpy.node import Node

    from antislip_ros.nodes.scenario_params import declare_scenario
    rclpy.init(args=args)
    node = Node("probe")
    try:
        return declare_scenario(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def test_another_strategy_over_the_installed_file_gets_its_own_q(ros_env):
    from antislip_ros.core import control
    scenario = _scenario_of(["--ros-args", "--params-file", str(DEFAULT_YAML),
                             "-p", "control.strategy:=quadratic"])
    assert scenario.strategy == "quadratic"
    assert scenario.control["q"] == {k: s.default
                                     for k, s in control.q_specs("quadratic").items()}
    assert "q" not in yaml.safe_load(DEFAULT_YAML.read_text())["/**"]["ros__parameters"][
        "control"]


def test_another_dry_set_over_the_installed_file_gets_its_own_base(ros_env):
    from antislip_ros.core.params import ParameterError
    scenario = _scenario_of(["--ros-args", "--params-file", str(DEFAULT_YAML),
                             "-p", "track.dry_set:=curtius_kniffler", "-p", "track.base_A:=0.5"])
    ck = load_scenario(None).replace(track={"dry_set": "curtius_kniffler", "base_A": 0.5})
    assert scenario.track == ck.track and scenario.track["base_mu_0"] == 0.357
    with pytest.raises(ParameterError, match=r"^track.dry_set: 'dry' is not one of polach, "):
        _scenario_of(["--ros-args", "-p", "track.dry_set:=dry"])


def test_another_strategys_q_is_an_error_that_names_the_foreign_keys(ros_env, tmp_path):
    from antislip_ros.core.params import ParameterError
    from antislip_ros.nodes.scenario_params import parameter_tree
    root = tmp_path / "root.yaml"  # a copy of the scenario with root's q, as a user may write
    root.write_text(yaml.safe_dump({"/**": {"ros__parameters": parameter_tree(
        load_scenario(None))}}))
    with pytest.raises(ParameterError) as err:
        _scenario_of(["--ros-args", "--params-file", str(root),
                      "-p", "control.strategy:=quadratic"])
    assert "control.q.n" in str(err.value) and "quadratic" in str(err.value)
    assert "control.q.nu_0" not in str(err.value)  # quadratic has nu_0
    assert _scenario_of(["--ros-args", "--params-file", str(root)]).strategy == "root"
