#!/usr/bin/env python3
"""An anti-slip controller for one axle, served from outside the antislip_ros graph.

The template for a hardware bridge: it uses only rclpy and standard messages, and the topics,
units, QoS and stamping rules of the wire contract (doc/reference/contract.md); it imports
nothing from antislip_ros. Run the graph without axle N's controller and start this in its place:

    antislip run --external-controller 2 &
    python3 examples/external_controller.py --ros-args -p axle:=2

Its topic names are relative, as the graph's: for a graph started with ``--namespace /rig1``
start it in the same namespace, ``--ros-args -r __ns:=/rig1 -p axle:=2``.

Per control step k the plant publishes one message, /wheelsets/slip stamped t_k: for each axle
the creepage (position), the angular acceleration (velocity) and the distributor pressure p_h
that feeds its cylinder in step k (effort). This node answers each new state once: the commanded
cylinder pressure of its axle on /axleN/cylinder_pressure_command, with the state's stamp and
header.frame_id 'axleN'. It subscribes to the state transient_local with depth 1, so it gets the
current state even when it matches the plant after the plant has sent it; a state it has already
answered is ignored. Its command publisher is reliable; volatile would do as well as the
transient_local of COMMAND_QOS, at any depth (the plant and the recorder subscribe volatile).
The law is the paper's square-root strategy (section 3.1.3): the pressure reduction
    g = min(c p_full, max(l_nu |nu - nu_0|^(1/2) if nu < nu_0,
                          l_eps |eps - eps_0|^(1/2) if eps < eps_0, 0))
and the command p_h - g, never below 0; on an unreadable input it commands p_h (p_full when p_h
itself is unreadable). It exits on /run/end.
"""
import math
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String

P_FULL = 3.8e5  # Pa, full-service cylinder pressure (gauge)
LAMBDA_NU = P_FULL / math.sqrt(0.02)  # Pa: full reduction 0.02 below the creepage threshold
LAMBDA_EPS = P_FULL / math.sqrt(5.0)  # Pa/(rad/s^2)^0.5: full reduction 5 rad/s^2 below eps_0

# The interface (doc/reference/contract.md): topics, their types and the QoS this node uses.
# The names are relative: ROS resolves them in the node's namespace (/wheelsets/slip under /).
STATE_TOPIC = "wheelsets/slip"  # sensor_msgs/msg/JointState, one per control step
COMMAND_TOPIC = "axle{axle}/cylinder_pressure_command"  # sensor_msgs/msg/FluidPressure
END_TOPIC = "run/end"  # std_msgs/msg/String, once at the end of the run
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
END_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class SquareRootLaw:
    """The square-root strategy with the graph's default parameters."""

    def __init__(self, nu_0=-0.075, eps_0=-10.0, lambda_nu=LAMBDA_NU, lambda_eps=LAMBDA_EPS,
                 c=1.0):
        self.nu_0 = nu_0            # creepage threshold [1]
        self.eps_0 = eps_0          # angular-acceleration threshold [rad/s^2]
        self.l_nu = lambda_nu       # Pa
        self.l_eps = lambda_eps     # Pa/(rad/s^2)^0.5
        self.c = c                  # largest reduction c * p_full

    def reduction(self, nu, eps):
        g_nu = self.l_nu * math.sqrt(self.nu_0 - nu) if nu < self.nu_0 else 0.0
        g_eps = self.l_eps * math.sqrt(self.eps_0 - eps) if eps < self.eps_0 else 0.0
        return min(self.c * P_FULL, max(0.0, g_nu, g_eps))

    def command(self, nu, eps, p_h):
        """Commanded cylinder pressure [Pa] for creepage ``nu``, angular acceleration ``eps``
        [rad/s^2] and distributor pressure ``p_h`` [Pa]."""
        if not (math.isfinite(p_h) and p_h >= 0.0):
            return P_FULL
        if not (math.isfinite(nu) and math.isfinite(eps)):
            return p_h
        return max(0.0, p_h - self.reduction(nu, eps))


def answer(state, axle, law):
    """The command of ``axle`` (1..4) answering ``state`` (a /wheelsets/slip JointState)."""
    name = f"axle{axle}"
    try:
        i = list(state.name).index(name)
        nu, eps, p_h = state.position[i], state.velocity[i], state.effort[i]
    except (ValueError, IndexError):
        nu = eps = p_h = math.nan
    cmd = FluidPressure()
    cmd.header.stamp = state.header.stamp  # the step it answers: t_k of the state
    cmd.header.frame_id = name
    cmd.fluid_pressure = float(law.command(nu, eps, p_h))
    cmd.variance = 0.0
    return cmd


class ExternalController(Node):
    def __init__(self):
        super().__init__("external_controller")
        self.axle = self.declare_parameter("axle", 2).value
        if self.axle not in (1, 2, 3, 4):
            raise ValueError(f"axle must be 1..4, got {self.axle}")
        defaults = SquareRootLaw()
        self.law = SquareRootLaw(
            nu_0=self.declare_parameter("nu_0", defaults.nu_0).value,
            eps_0=self.declare_parameter("eps_0", defaults.eps_0).value,
            lambda_nu=self.declare_parameter("lambda_nu", defaults.l_nu).value,
            lambda_eps=self.declare_parameter("lambda_eps", defaults.l_eps).value,
            c=self.declare_parameter("c", defaults.c).value)
        self.answered = -1  # stamp [ns] of the last state answered
        self.done = False
        self.pub = self.create_publisher(
            FluidPressure, COMMAND_TOPIC.format(axle=self.axle), COMMAND_QOS)
        self.create_subscription(JointState, STATE_TOPIC, self.on_state, STATE_QOS)
        self.create_subscription(String, END_TOPIC, self.on_end, END_QOS)
        self.get_logger().info(f"square-root controller for axle{self.axle}")

    def on_state(self, msg):
        t = stamp_ns(msg.header.stamp)
        if t <= self.answered:
            return  # a state already answered
        self.pub.publish(answer(msg, self.axle, self.law))
        self.answered = t

    def on_end(self, msg):
        self.get_logger().info("end of run")
        self.done = True


def main():
    rclpy.init()
    node = ExternalController()
    try:
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
