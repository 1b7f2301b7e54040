"""Helpers of the graph tests: a short scenario, a misbehaving controller, process inspection.

Run as a script, this module is the misbehaving controller:
``python graph_helpers.py --ros-args -p axle:=2``.
"""
from __future__ import annotations

import contextlib
import math
import os
import sys
import threading
import time
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
EXAMPLE = HERE.parent / "examples" / "external_controller.py"
HELPERS = Path(__file__).resolve()  # run as a script: the misbehaving controller

# step -> (fluid_pressure, frame_id or None for the right one, stamp offset in ns)
DT_NS = 10_000_000
BAD_COMMANDS = {
    20: (math.nan, None, 0),
    21: (math.inf, None, 0),
    22: (-1.0e3, None, 0),
    23: (1.0e7, None, 0),
    24: ("half", "axle3", 0),
    25: ("half", None, -DT_NS),
    26: ("half", None, DT_NS),
    27: ("half", None, 1),
}
EXPECTED_REJECTS = {"not_finite": 2, "negative": 1, "over_range": 1, "wrong_axle": 1,
                    "stale": 1, "future": 1, "off_grid": 1}


def short_scenario(directory: Path, **run) -> Path:
    """The oil-spot stop from 6 m/s with the spot 12 m ahead: without a device the rear wheels
    lock, the square-root device keeps them rolling; about 8 s of braking."""
    data = {"run": {"v0": 6.0, "seed": 3, **run},
            "patches": [{"name": "oil spot", "start_m": 12.0, "length_m": 4.7}],
            "control": {"strategy": "root"}}
    path = directory / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def wait_graph_within(run, timeout: float, log: Path | None = None) -> dict | None:
    """:func:`antislip_ros.graph.wait_graph`, but once the run has taken ``timeout`` seconds of
    wall time it is stopped and the test fails, naming the processes still running and quoting
    the end of ``log``: a hung run fails its test instead of hanging it."""
    from antislip_ros import graph

    deadline = time.monotonic() + timeout
    hung = []

    def too_late() -> bool:
        if time.monotonic() <= deadline:
            return False
        hung.extend(c.name for c in run.children if c.proc.poll() is None)
        return True

    report = graph.wait_graph(run, stop_requested=too_late)
    if hung:
        raise AssertionError(f"the graph run took longer than {timeout:g} s; still running: "
                             f"{', '.join(hung)}\n" + (log.read_text()[-3000:] if log else ""))
    return report


def held_sources(applied, p_h, sent: dict) -> list[int]:
    """For each step k, the step j <= k whose command ``sent[j]`` the plant applied at k
    (zero-order hold), the earliest one that keeps the sources from going backwards; -1 while no
    command was held yet, when the plant brakes at p_h. Fails when a step applied anything else: a
    value never sent, sent only for a later step, or older than what an earlier step applied."""
    sources, j = [], -1
    for k, value in enumerate(applied):
        nxt = next((i for i in range(max(j, 0), k + 1) if sent.get(i) == value), None)
        if nxt is None and j < 0 and value == p_h[k]:
            sources.append(-1)  # nothing held yet: p_h
            continue
        assert nxt is not None, (
            f"step {k} applied {value!r} Pa: not a command sent for a step {max(j, 0)}..{k} "
            f"(sent: {[sent.get(i) for i in range(max(j, 0), k + 1)]})")
        sources.append(j := nxt)
    return sources


@contextlib.contextmanager
def spun_node(name: str, events: bool = False, until: threading.Event | None = None):
    """An rclpy node of this process in a context of its own, spun in a thread (by rclpy's
    EventsExecutor with ``events``) until the test ends or ``until`` is set."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor

    import timeouts

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context)
    executor = (EventsExecutor if events else SingleThreadedExecutor)(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not (stop.is_set() or (until is not None and until.is_set())):
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        yield node
    finally:
        stop.set()
        spinner.join(timeouts.EXIT)
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@contextlib.contextmanager
def outside_controller(name: str, axle: int, answer):
    """A node of this process that serves ``axle`` from outside the graph: ``answer(state, pub)``
    gets each /wheelsets/slip with the axle's command publisher. Yields the event set once
    /run/end has reached the node."""
    from sensor_msgs.msg import FluidPressure, JointState
    from std_msgs.msg import String

    from msg_defs import contract

    ended = threading.Event()
    with spun_node(name, events=True, until=ended) as node:
        pub = node.create_publisher(FluidPressure, contract.COMMAND.for_axle(axle),
                                    contract.COMMAND.qos.profile())
        node.create_subscription(JointState, contract.SLIP.name,
                                 lambda state: answer(state, pub), contract.SLIP.qos.profile())
        node.create_subscription(String, contract.END_OF_RUN.name, lambda _: ended.set(),
                                 contract.END_OF_RUN.qos.profile())
        yield ended


def descendants(pid: int) -> set[int]:
    """Every living process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    out, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.add(child)
            todo.append(child)
    return out


def alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def bad_controller() -> int:
    """Serve an axle with half of p_h, sending the invalid commands of BAD_COMMANDS first."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from sensor_msgs.msg import FluidPressure, JointState
    from std_msgs.msg import String

    from msg_defs import contract, convert

    rclpy.init()
    node = Node("bad_controller")
    axle = node.declare_parameter("axle", 2).value
    pub = node.create_publisher(FluidPressure, contract.COMMAND.for_axle(axle),
                                contract.COMMAND.qos.profile())
    state = {"t": None, "p_h": {}, "done": False}

    def send(t_ns, value, frame):
        msg = FluidPressure()
        convert.set_stamp(msg.header.stamp, t_ns)
        msg.header.frame_id = frame
        msg.fluid_pressure = float(value)
        pub.publish(msg)

    def answer():
        t = state["t"]
        if t is None or t not in state["p_h"]:
            return
        half = 0.5 * state["p_h"].pop(t)
        own = contract.AXLE_NAMES[axle - 1]
        bad = BAD_COMMANDS.get(t // DT_NS)
        if bad is not None:
            value, frame, offset = bad
            send(t + offset, half if value == "half" else value, frame or own)
        send(t, half, own)
        state["t"] = None

    def on_slip(msg):
        state["t"] = convert.stamp_to_ns(msg.header.stamp)
        answer()

    def on_p_h(msg):
        state["p_h"][convert.stamp_to_ns(msg.header.stamp)] = msg.fluid_pressure
        answer()

    node.create_subscription(JointState, contract.SLIP.name, on_slip, contract.SLIP.qos.profile())
    node.create_subscription(FluidPressure, contract.DISTRIBUTOR_PRESSURE.name, on_p_h,
                             contract.DISTRIBUTOR_PRESSURE.qos.profile())
    node.create_subscription(String, contract.END_OF_RUN.name, lambda m: state.update(done=True),
                             contract.END_OF_RUN.qos.profile())
    try:
        while not state["done"]:
            rclpy.spin_once(node, timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(bad_controller())


def simulate_without_preview(scenario, seeds=None, record: bool = False,
                             clean_rail: bool = True):
    """The core's stop of ``scenario`` with a controller given no track ahead: what ``ideal``
    is without its preview, as the graph runs it (its controllers do not read the track)."""
    from antislip_ros.core import simulate as sim
    original = sim.InProcess.commands

    def blind(self, k, obs, p_h):
        self.preview = None
        return original(self, k, obs, p_h)

    sim.InProcess.commands = blind
    try:
        return sim.simulate(scenario, seeds, record=record, clean_rail=clean_rail)
    finally:
        sim.InProcess.commands = original
