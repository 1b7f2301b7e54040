"""The graph's messages in bare rclpy: the baselines of ``bench_graph.py``.

- :func:`ping_pong`: a FluidPressure echoed between two processes, the round trip and the CPU the
  echoing process spends per message it takes and publishes again.
- :func:`skeleton`: the lock-step step's messages alone. Six processes exchange exactly the
  messages of a default step, with the contract's topics, types, QoS and sizes, and do nothing
  else: a plant that publishes the state (/wheelsets/slip), the four cylinder pressures and the
  brake demand, then waits for the four commands and p_h; four controllers that answer once
  they hold their state and their cylinder pressure; a distributor that answers the demand;
  /clock every :data:`CLOCK_EVERY` steps, taken by every node (``use_sim_time``). Messages go
  out as prepared bytes and are taken as bytes, as the graph's nodes do, with the events
  executor; no node parses, checks or computes anything. Its wall time and CPU per step are what
  the contract's message exchange costs in rclpy on this machine: the floor of the graph's.

Both run their processes as the graph would: with ``rt_priority`` > 0 the plant (and ping) under
SCHED_FIFO at it, the others one lower (:func:`antislip_ros.nodes.realtime.apply`).

    python bench/bare_rclpy.py ROLE RT_PRIORITY [ARG]     (one process; the functions start them)
"""
from __future__ import annotations

import os
import select
import subprocess
import sys
import time
from pathlib import Path

import cpu_split

STEPS = 2000
WARM_UP = 100
CLOCK_EVERY = 10
"""Steps between /clock messages: the plant's default clock_period of 0.1 s at dt 10 ms."""
ECHOES = 2000
TIMEOUT_S = 120.0
"""The longest wait for a line of a timing process (discovery, then the timed part)."""


def cpu_seconds(pid: int) -> float | None:
    """CPU time [s] of every thread of ``pid``, None once it has gone."""
    try:
        return 1e-9 * sum(int(Path(f"/proc/{pid}/task/{t}/schedstat").read_text().split()[0])
                          for t in os.listdir(f"/proc/{pid}/task"))
    except (OSError, ValueError):
        return None


def _node(name: str, priority: int):
    """An rclpy node on simulation time, its process under SCHED_FIFO ``priority`` (if > 0)."""
    import rclpy
    from rclpy.parameter import Parameter

    from antislip_ros.nodes import realtime

    rclpy.init()
    node = rclpy.create_node(name, parameter_overrides=[Parameter("use_sim_time", value=True)])
    warning = realtime.apply(priority).warning()
    if warning:
        print(f"{name}: {warning}", file=sys.stderr)
    return node


def _bytes(msg) -> bytes:
    from rclpy.serialization import serialize_message
    return serialize_message(msg)


def _pressure(frame_id: str) -> bytes:
    from sensor_msgs.msg import FluidPressure
    msg = FluidPressure(fluid_pressure=2.5e5)
    msg.header.frame_id = frame_id
    return _bytes(msg)


def _executor(node):
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor()
    executor.add_node(node)
    return executor


def _serve(node) -> None:
    """Spin until SIGTERM."""
    import rclpy

    executor = _executor(node)
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.2)


def _matched(executor, pubs, subs) -> None:
    """Spin until every publisher and subscription has matched, then 0.5 s more."""
    while (any(p.get_subscription_count() < 1 for p in pubs)
           or any(s.get_publisher_count() < 1 for s in subs)):
        executor.spin_once(timeout_sec=0.05)
    settle = time.monotonic() + 0.5
    while time.monotonic() < settle:
        executor.spin_once(timeout_sec=0.05)


def pong(priority: int) -> None:
    from sensor_msgs.msg import FluidPressure

    from msg_defs import contract

    node = _node("bench_pong", priority)
    qos = contract.STEP_QOS.profile()
    pub = node.create_publisher(FluidPressure, "/bench/pong", qos)
    node.create_subscription(FluidPressure, "/bench/ping", pub.publish, qos, raw=True)
    _serve(node)


def ping(priority: int, pong_pid: int) -> None:
    """Time :data:`ECHOES` round trips; print the mean [ms] and pong's CPU per echo [ms]."""
    from sensor_msgs.msg import FluidPressure

    from msg_defs import contract

    node = _node("bench_ping", priority)
    qos = contract.STEP_QOS.profile()
    pub = node.create_publisher(FluidPressure, "/bench/ping", qos)
    got = []
    sub = node.create_subscription(FluidPressure, "/bench/pong", got.append, qos, raw=True)
    executor = _executor(node)
    _matched(executor, [pub], [sub])
    data = _pressure("")
    cpu_start = cpu_seconds(pong_pid)
    start = time.perf_counter()
    for _ in range(ECHOES):
        got.clear()
        pub.publish(data)
        while not got:
            executor.spin_once(timeout_sec=1.0)
    total = time.perf_counter() - start
    print(1e3 * total / ECHOES, 1e3 * (cpu_seconds(pong_pid) - cpu_start) / ECHOES, flush=True)


def controller(priority: int, axle: int) -> None:
    """Publish the command once the state and this axle's cylinder pressure are in."""
    from sensor_msgs.msg import FluidPressure, JointState

    from msg_defs import contract

    node = _node(f"skeleton_controller_{axle}", priority)
    pub = node.create_publisher(FluidPressure, contract.COMMAND.for_axle(axle),
                                contract.COMMAND.qos.profile())
    command = _pressure(f"axle{axle}")
    held = set()

    def take(key):
        held.add(key)
        if len(held) == 2:
            held.clear()
            pub.publish(command)

    node.create_subscription(JointState, contract.SLIP.name, lambda _: take("state"),
                             contract.STATE_READER_QOS.profile(), raw=True)
    node.create_subscription(FluidPressure, contract.CYLINDER.for_axle(axle),
                             lambda _: take("cylinder"), contract.CYLINDER_READER_QOS.profile(),
                             raw=True)
    _serve(node)


def distributor(priority: int) -> None:
    """Answer every brake demand with p_h."""
    from sensor_msgs.msg import FluidPressure

    from msg_defs import contract

    node = _node("skeleton_distributor", priority)
    pub = node.create_publisher(FluidPressure, contract.DISTRIBUTOR_PRESSURE.name,
                                contract.DISTRIBUTOR_PRESSURE.qos.profile())
    p_h = _pressure("")
    node.create_subscription(FluidPressure, contract.BRAKE_DEMAND.name,
                             lambda _: pub.publish(p_h), contract.BRAKE_DEMAND.qos.profile(),
                             raw=True)
    _serve(node)


def plant(priority: int) -> None:
    """Run :data:`WARM_UP` then :data:`STEPS` steps; print 'go' before the timed ones and the
    wall time per step [ms] after them."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import FluidPressure, JointState

    from msg_defs import contract

    node = _node("skeleton_plant", priority)
    state = JointState(name=list(contract.AXLE_NAMES), position=[0.01] * 4,
                       velocity=[-3.0] * 4, effort=[2.5e5] * 4)
    state.header.frame_id = "skeleton"
    outputs = [(contract.SLIP, JointState, _bytes(state), None)]
    outputs += [(contract.CYLINDER, FluidPressure, _pressure(f"axle{a}"), a)
                for a in contract.AXLES]
    outputs.append((contract.BRAKE_DEMAND, FluidPressure, _pressure("skeleton"), None))
    pubs = [(node.create_publisher(cls, t.endpoint(a), t.qos.profile()), data)
            for t, cls, data, a in outputs]
    clock = node.create_publisher(Clock, contract.CLOCK.name, contract.CLOCK.qos.profile())
    clock_data = _bytes(Clock())
    answers = [0]
    inputs = [(contract.COMMAND, a) for a in contract.AXLES]
    inputs.append((contract.DISTRIBUTOR_PRESSURE, None))
    subs = [node.create_subscription(FluidPressure, t.endpoint(a),
                                     lambda _: answers.__setitem__(0, answers[0] + 1),
                                     t.qos.profile(), raw=True) for t, a in inputs]
    executor = _executor(node)
    _matched(executor, [p for p, _ in pubs], subs)
    for k in range(WARM_UP + STEPS):
        if k == WARM_UP:
            print("go", flush=True)
            start = time.perf_counter()
        if k % CLOCK_EVERY == 0:
            clock.publish(clock_data)
        answers[0] = 0
        for pub, data in pubs:
            pub.publish(data)
        while answers[0] < len(inputs):
            executor.spin_once(timeout_sec=1.0)
    print(1e3 * (time.perf_counter() - start) / STEPS, flush=True)


def _start(role: str, priority: int, *args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, __file__, role, str(priority), *map(str, args)],
                            stdout=subprocess.PIPE, text=True)


def _line(proc: subprocess.Popen) -> str:
    """The next line ``proc`` prints; a RuntimeError after :data:`TIMEOUT_S` or at its end."""
    ready, _, _ = select.select([proc.stdout], [], [], TIMEOUT_S)
    line = proc.stdout.readline() if ready else ""
    if not line:
        raise RuntimeError(f"bare_rclpy {' '.join(proc.args[2:])}: no answer within "
                           f"{TIMEOUT_S:g} s (exit code {proc.poll()})")
    return line


def _stop(procs) -> None:
    for p in procs:
        p.terminate()
    for p in procs:
        p.wait()


def _below(priority: int) -> int:
    """The priority of a node below the plant, as :class:`GraphNode` sets it."""
    return priority - 1 if priority > 1 else priority


def ping_pong(rt_priority: int = 0) -> tuple[float, float]:
    """(mean round trip [ms], pong's CPU per echoed message [ms])."""
    echo = _start("pong", _below(rt_priority))
    timer = _start("ping", rt_priority, echo.pid)
    try:
        mean, relay = map(float, _line(timer).split())
    finally:
        _stop([echo, timer])
    return mean, relay


def skeleton(rt_priority: int = 0, perf_s: float = 0.0) -> dict:
    """The skeleton step: wall time [ms], CPU summed over the processes [ms] and per process;
    with ``perf_s`` > 0 also each process's CPU per step split by library (``split``, see
    :mod:`cpu_split`), sampled for ``perf_s`` s from the start of the timed steps."""
    roles = {f"controller {a}": ("controller", _below(rt_priority), a) for a in (1, 2, 3, 4)}
    roles["distributor"] = ("distributor", _below(rt_priority))
    procs = {name: _start(*role) for name, role in roles.items()}
    procs["plant"] = driver = _start("plant", rt_priority)
    try:
        _line(driver)  # "go": the timed steps begin
        before = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        perf = cpu_split.Recording([p.pid for p in procs.values()], perf_s) if perf_s else None
        ms = float(_line(driver))
        after = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        if None in before.values() or None in after.values():
            raise RuntimeError("bare_rclpy: a skeleton process ended during the timed steps")
        cpu = {n: 1e3 * (after[n] - before[n]) / STEPS for n in procs}
        shares = perf.shares() if perf else {}
    finally:
        _stop(procs.values())
    out = {"ms_per_step": ms, "cpu_ms_per_step": sum(cpu.values()), "cpu": cpu}
    if perf:
        out["split"] = {n: cpu_split.split(shares.get(p.pid), cpu[n])
                        for n, p in procs.items()}
    return out


ROLES = {"ping": ping, "pong": pong, "controller": controller, "distributor": distributor,
         "plant": plant}

if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[1] not in ROLES:
        sys.exit(f"usage: {sys.argv[0]} {{{','.join(ROLES)}}} RT_PRIORITY [ARG] (one process of "
                 "bench_graph.py's baselines; run bench_graph.py instead)")
    from rclpy.executors import ExternalShutdownException
    try:
        ROLES[sys.argv[1]](*map(int, sys.argv[2:]))
    except (KeyboardInterrupt, ExternalShutdownException):  # stopped by its starter
        pass
