#!/usr/bin/env python3
"""An anti-slip controller for one axle, served from outside the antislip_ros graph.

The template for a hardware bridge: it uses only rclpy and standard messages, and the topics,
units, QoS and stamping rules of the README's "Interface" section; it imports nothing from
antislip_ros. Run the graph without axle N's controller and start this in its place:

    antislip run --external-controller 2 &
    python3 examples/external_controller.py --ros-args -p axle:=2

Per control step k the plant publishes /wheelsets/slip stamped t_k (creepage and angular
acceleration per axle) and the distributor valve /distributor/pressure (p_h) stamped t_k. Once
both are in, this node publishes the commanded cylinder pressure of its axle on
/axleN/cylinder_pressure_command, stamped t_k, header.frame_id 'axleN'. The law is the paper's
square-root strategy (section 3.1.3): the pressure reduction
    g = min(c p_full, max(l_nu |nu - nu_0|^(1/2) if nu < nu_0, l_eps |eps - eps_0|^(1/2) if eps < eps_0, 0))
and the command p_h - g, never below 0. It exits on /run/end.
"""
import math
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String

P_FULL = 3.8e5  # Pa, full-service cylinder pressure (gauge)
STEP_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
PH_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
END_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class SquareRootController(Node):
    def __init__(self):
        super().__init__("external_controller")
        self.axle = self.declare_parameter("axle", 2).value
        if self.axle not in (1, 2, 3, 4):
            raise ValueError(f"axle must be 1..4, got {self.axle}")
        self.nu_0 = self.declare_parameter("nu_0", -0.04).value          # creepage threshold [1]
        self.eps_0 = self.declare_parameter("eps_0", -10.0).value        # angular acceleration [rad/s^2]
        self.l_nu = self.declare_parameter("lambda_nu", P_FULL / math.sqrt(0.02)).value  # Pa
        self.l_eps = self.declare_parameter("lambda_eps", P_FULL / math.sqrt(5.0)).value  # Pa/(rad/s^2)^0.5
        self.c = self.declare_parameter("c", 1.0).value                  # largest reduction c * p_full
        self.name = f"axle{self.axle}"
        self.state = None       # (stamp ns, creepage, angular acceleration) of the newest step
        self.answered = -1      # stamp of the last step answered
        self.p_h = {}           # stamp ns -> distributor pressure [Pa]
        self.done = False
        self.pub = self.create_publisher(
            FluidPressure, f"/axle{self.axle}/cylinder_pressure_command", STEP_QOS)
        self.create_subscription(JointState, "/wheelsets/slip", self.on_slip, STEP_QOS)
        self.create_subscription(FluidPressure, "/distributor/pressure", self.on_p_h, PH_QOS)
        self.create_subscription(String, "/run/end", self.on_end, END_QOS)
        self.get_logger().info(f"square-root controller for {self.name}")

    def on_slip(self, msg):
        t = stamp_ns(msg.header.stamp)
        if t <= self.answered:
            return  # a step already answered
        i = list(msg.name).index(self.name)
        self.state = (t, msg.position[i], msg.velocity[i])
        self.answer()

    def on_p_h(self, msg):
        self.p_h[stamp_ns(msg.header.stamp)] = msg.fluid_pressure
        self.answer()

    def on_end(self, msg):
        self.get_logger().info("end of run")
        self.done = True

    def reduction(self, nu, eps):
        g_nu = self.l_nu * math.sqrt(self.nu_0 - nu) if nu < self.nu_0 else 0.0
        g_eps = self.l_eps * math.sqrt(self.eps_0 - eps) if eps < self.eps_0 else 0.0
        return min(self.c * P_FULL, max(0.0, g_nu, g_eps))

    def answer(self):
        if self.state is None or self.state[0] not in self.p_h:
            return
        t, nu, eps = self.state
        p_h = self.p_h.pop(t)
        for old in [s for s in self.p_h if s < t]:
            del self.p_h[old]
        ok = math.isfinite(nu) and math.isfinite(eps)
        cmd = FluidPressure()
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = divmod(t, 1_000_000_000)
        cmd.header.frame_id = self.name
        cmd.fluid_pressure = max(0.0, p_h - self.reduction(nu, eps)) if ok else p_h
        self.pub.publish(cmd)
        self.answered, self.state = t, None


def main():
    rclpy.init()
    node = SquareRootController()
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
