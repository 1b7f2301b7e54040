"""Single nodes in their own processes, driven over DDS by a minimal fake peer in this process:
the lock-step handshake of a controller, the distributor's pipelining, the tribology field, and
the parameter descriptors."""
from __future__ import annotations

import array
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from antislip_ros.core.control import P_FULL
from antislip_ros.core.pneumatics import DistributorValve
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import make_controller
from antislip_ros.core.tribology import realise
from conftest import REPO
from msg_defs import contract, convert

DT_NS = 10_000_000


class Peer:
    """An in-process rclpy node standing in for the rest of the graph: named as the plant, whose
    publishers the nodes bind their inputs to."""

    def __init__(self, name=contract.PLANT):
        import rclpy
        from rclpy.node import Node
        rclpy.init()
        self.rclpy = rclpy
        self.node = Node(name)
        self.received: dict[str, list] = {}

    def publisher(self, topic, axle=None):
        from antislip_ros.nodes.common import message_class
        name = topic.for_axle(axle) if topic.per_axle else topic.name
        return self.node.create_publisher(message_class(topic), name, topic.qos.profile())

    def listen(self, topic, axle=None):
        from antislip_ros.nodes.common import message_class
        name = topic.for_axle(axle) if topic.per_axle else topic.name
        box = self.received.setdefault(name, [])
        self.node.create_subscription(message_class(topic), name, box.append, topic.qos.profile())
        return box

    def spin_until(self, condition, timeout=30.0):
        deadline = time.monotonic() + timeout
        while not condition() and time.monotonic() < deadline:
            self.rclpy.spin_once(self.node, timeout_sec=0.05)
        return condition()

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.rclpy.spin_once(self.node, timeout_sec=0.02)

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown()


@pytest.fixture
def peer(ros_env):
    p = Peer()
    yield p
    p.close()


def _start(module, env, *ros_args):
    return subprocess.Popen([sys.executable, "-m", f"antislip_ros.nodes.{module}",
                             "--ros-args", *ros_args],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _stop(proc):
    proc.send_signal(2)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _slip(t_ns, creepage, ang_acc, p_h=None):
    """A /wheelsets/slip message; ``p_h`` None leaves ``effort`` (p_h) out."""
    from sensor_msgs.msg import JointState
    msg = JointState(name=list(contract.AXLE_NAMES), position=array.array("d", creepage),
                     velocity=array.array("d", ang_acc),
                     effort=array.array("d", [] if p_h is None else [p_h] * len(contract.AXLES)))
    convert.set_stamp(msg.header.stamp, t_ns)
    return msg


def _pressure(t_ns, value, frame=""):
    from sensor_msgs.msg import FluidPressure
    msg = FluidPressure(fluid_pressure=float(value))
    msg.header.frame_id = frame
    convert.set_stamp(msg.header.stamp, t_ns)
    return msg


def test_controller_answers_each_state_once_with_the_p_h_it_carries(peer, ros_env):
    proc = _start("axle_controller", ros_env, "-p", "axle:=3")
    try:
        slip_pub = peer.publisher(contract.SLIP)
        cylinder_pub = peer.publisher(contract.CYLINDER, 3)
        commands = peer.listen(contract.COMMAND, 3)
        assert peer.spin_until(lambda: slip_pub.get_subscription_count() > 0), proc.stderr
        assert peer.spin_until(lambda: cylinder_pub.get_subscription_count() > 0)
        peer.spin_for(0.3)
        reference = make_controller(load_scenario(None), (1,))
        creepage = [[-0.001, -0.002, -0.06, 0.0], [-0.001, -0.002, -0.08, 0.0],
                    [0.0, 0.0, -0.01, 0.0]]
        ang_acc = [[-2.0, -2.0, -25.0, -2.0], [-2.0, -2.0, -1.0, -2.0], [0.0, 0.0, 0.0, 0.0]]
        p_h = [3.0e5, math.nan, 3.2e5]  # the state of step 1 comes without p_h: full pressure
        p_cyl = [2.9e5, 1.0e5, 3.0e5]  # its own cylinder pressure comes with each state

        def send(k, *p_h_k):
            cylinder_pub.publish(_pressure(k * DT_NS, p_cyl[k], "axle3"))
            slip_pub.publish(_slip(k * DT_NS, creepage[k], ang_acc[k], *p_h_k))

        send(0, p_h[0])
        assert peer.spin_until(lambda: len(commands) == 1)
        # a repeated state: no second answer
        send(0, p_h[0])
        send(1)
        assert peer.spin_until(lambda: len(commands) == 2)
        send(2, p_h[2])
        assert peer.spin_until(lambda: len(commands) == 3)
        peer.spin_for(0.2)
        assert len(commands) == 3
        for k, msg in enumerate(commands):
            expected = reference.step(np.array([creepage[k][2]]), np.array([ang_acc[k][2]]),
                                      np.array([p_h[k]]), p_cyl=np.array([p_cyl[k]]))
            assert convert.stamp_to_ns(msg.header.stamp) == k * DT_NS
            assert msg.header.frame_id == "axle3"
            assert msg.fluid_pressure == expected[0]
        assert commands[0].fluid_pressure < p_h[0]  # the device acts on this state
        assert commands[1].fluid_pressure == P_FULL
    finally:
        _stop(proc)


def test_distributor_publishes_p_h_of_the_next_step_on_each_demand(peer, ros_env):
    proc = _start("distributor_valve", ros_env)
    try:
        demand_pub = peer.publisher(contract.BRAKE_DEMAND)
        p_h = peer.listen(contract.DISTRIBUTOR_PRESSURE)
        assert peer.spin_until(lambda: len(p_h) == 1)  # p_h(t_0), transient local
        assert convert.stamp_to_ns(p_h[0].header.stamp) == 0 and p_h[0].fluid_pressure == 0.0
        assert peer.spin_until(lambda: demand_pub.get_subscription_count() > 0)
        valve = DistributorValve(load_scenario(None).distributor, (1,))
        demands = [3.8e5, 3.8e5, 0.0, 3.8e5]
        for k, d in enumerate(demands):
            demand_pub.publish(_pressure(k * DT_NS, d))
            if k == 1:
                demand_pub.publish(_pressure(k * DT_NS, d))  # stale: rejected
                demand_pub.publish(_pressure(k * DT_NS + 5, d))  # off the step grid: rejected
        assert peer.spin_until(lambda: len(p_h) == 1 + len(demands))
        peer.spin_for(0.3)
        assert len(p_h) == 1 + len(demands)
        for k, d in enumerate(demands):
            expected = valve.step(np.array([d]), 0.01)[0]
            assert convert.stamp_to_ns(p_h[k + 1].header.stamp) == (k + 1) * DT_NS
            assert p_h[k + 1].fluid_pressure == expected
    finally:
        _stop(proc)


def test_track_tribology_publishes_the_realised_field_to_late_joiners(peer, ros_env):
    proc = _start("track_tribology", ros_env, "-p", "run.seed:=7")
    try:
        time.sleep(3.0)  # subscribe after the node has published
        grid_box, patch_box = peer.listen(contract.TRIBOLOGY), peer.listen(contract.PATCHES)
        assert peer.spin_until(lambda: grid_box and patch_box)
        scenario = load_scenario(None)
        field = realise(scenario.track, list(scenario.patches), [7])
        x0, dx, names, values = convert.grid_from_msg(grid_box[0])
        assert (x0, dx, names) == (field.x0, field.dx, field.names)
        np.testing.assert_array_equal(values, field.values[0])
        patches = convert.patches_from_msg(patch_box[0])
        assert len(patches) == len(field.patches) == 1
        for key, value in patches[0].items():
            assert field.patches[0][key] == value
    finally:
        _stop(proc)


def test_parameters_are_declared_with_ranges_from_the_specs(ros_env):
    import rclpy
    from rcl_interfaces.msg import ParameterType

    from antislip_ros.core.scenario import RUN_SPECS
    from antislip_ros.nodes.plant import Plant

    rclpy.init(args=["--ros-args", "-p", "run.v0:=9.5"])
    try:
        plant = Plant()
        d = plant.describe_parameter("run.v0")
        assert d.read_only and d.type == ParameterType.PARAMETER_DOUBLE
        rng = d.floating_point_range[0]
        assert (rng.from_value, rng.to_value) == (RUN_SPECS["v0"].lo, RUN_SPECS["v0"].hi)
        assert "m/s" in d.description
        assert plant.scenario.run["v0"] == 9.5
        seed = plant.describe_parameter("run.seed")
        assert (seed.type == ParameterType.PARAMETER_INTEGER
                and seed.integer_range[0].to_value == 2**31 - 1)
        assert "one of" in plant.describe_parameter("control.strategy").additional_constraints
        assert plant.describe_parameter("timing_mode").read_only
        plant.destroy_node()
    finally:
        rclpy.shutdown()


def test_out_of_range_parameter_stops_the_node_with_a_clear_error(ros_env):
    done = subprocess.run([sys.executable, "-m", "antislip_ros.nodes.distributor_valve",
                           "--ros-args", "-p", "distributor.filling_time:=99.0"],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert "distributor.filling_time" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr  # one line, no traceback
    axle = subprocess.run([sys.executable, "-m", "antislip_ros.nodes.axle_controller",
                           "--ros-args", "-p", "axle:=9"],  # rclpy's own range check
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert axle.returncode == 2, axle.stderr
    assert axle.stderr.strip().splitlines() == [
        "AxleControllerNode: error: Invalid parameter value (9) for parameter. Reason: "
        "Parameter axle out of range. Min: 1, Max: 4, value: 9: axle"]


def test_installed_parameter_file_is_the_default_scenario(ros_env):
    import rclpy

    from antislip_ros.nodes.plant import Plant
    from antislip_ros.nodes.scenario_params import default_parameter_file

    path = REPO / "config" / "default.yaml"
    assert path.read_text() == default_parameter_file(), \
        "regenerate: python -m antislip_ros.nodes.scenario_params > config/default.yaml"
    rclpy.init(args=["--ros-args", "--params-file", str(path)])
    try:
        plant = Plant()
        assert plant.scenario.flat() == load_scenario(None).flat()
        assert plant.pacing.name == "lockstep" and plant.settings["clock_period"] == 0.1
        plant.destroy_node()
    finally:
        rclpy.shutdown()


def test_a_node_whose_teardown_hangs_still_exits_with_its_code(ros_env):
    code = ("import time\nfrom antislip_ros.nodes import common\ncommon.TEARDOWN_TIMEOUT_S = 0.2\n"
            "common.exit_after_teardown_timeout(7)\ntime.sleep(30)\n")
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code], env=ros_env, capture_output=True,
                          text=True, timeout=20)
    assert done.returncode == 7 and time.monotonic() - start < 15
    assert "ROS teardown took longer than 0.2 s" in done.stderr
