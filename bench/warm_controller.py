"""The axle controller node's own work per step, warm: the node in this process takes the
state and its cylinder pressure of :data:`STEPS` steps, one after the other, as its
subscriptions would hand them over (bytes), with nothing else running between them.

Its figures are the thread CPU time of the two callbacks per step (reading both messages, the
run and stamp checks, the control law and the command's publication, to a topic nobody reads)
and, apart, of that publication alone: the rest is the node's own work, which the floor's
controller (``bare_rclpy.controller``) does not do.
Inside the graph the same code shares two cores with six other processes; ``bench_graph.py
--perf`` shows what it costs there.
"""
from __future__ import annotations

import statistics
import time

STEPS = 3000
WARM_UP = 300


def per_step_us() -> tuple[float, float]:
    """Median thread CPU times [us] of one step's two callbacks of axle 1's controller (the
    scenario's defaults: strategy root) and of publishing its command alone."""
    import rclpy

    from antislip_ros.nodes import cdr
    from antislip_ros.nodes.axle_controller import AxleControllerNode
    from antislip_ros.nodes.plant_topics import _pressure, _vector
    from msg_defs import contract, convert

    rclpy.init(args=[])
    try:
        rclpy.logging.set_logger_level("axle_controller", rclpy.logging.LoggingSeverity.WARN)
        node = AxleControllerNode()
        state = cdr.Template(_vector(contract.AXLE_NAMES, ("position", "velocity", "effort")))
        state.view("position")[:] = 0.01
        state.view("velocity")[:] = -3.0
        state.view("effort")[:] = 2.5e5
        cylinder = cdr.Template(_pressure(contract.AXLE_NAMES[0]))
        cylinder.view("fluid_pressure")[0] = 2.4e5
        dt_ns = convert.dt_to_ns(0.01)
        times = []
        for k in range(WARM_UP + STEPS):
            state.set_stamp(k * dt_ns)
            cylinder.set_stamp(k * dt_ns)
            inputs = ((contract.SLIP.name, state.data()), (contract.CYLINDER.name,
                                                           cylinder.data()))
            start = time.thread_time_ns()
            for key, data in inputs:
                node._on_input(key, data)
            times.append(time.thread_time_ns() - start)
        if node.answered != WARM_UP + STEPS:
            raise RuntimeError(f"the warm controller answered {node.answered} of "
                               f"{WARM_UP + STEPS} steps")
        command = node.out.template.data()
        publish = []
        for _ in range(WARM_UP + STEPS):
            start = time.thread_time_ns()
            node.out.pub.publish(command)
            publish.append(time.thread_time_ns() - start)
        node.destroy_node()
    finally:
        rclpy.shutdown()
    return tuple(1e-3 * statistics.median(t[WARM_UP:]) for t in (times, publish))
