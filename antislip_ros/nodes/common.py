"""What every node of the graph shares: endpoints from the contract, parameter descriptors, the
executor, the run loop."""
from __future__ import annotations

import contextlib
import faulthandler
import json
import os
import sys
import threading
import time

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    NotInitializedException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_policy_name_from_kind,
)

from msg_defs import contract
from msg_defs.convert import message_class  # the nodes import it from here

from . import cdr
from . import realtime as realtime_module
from .sources import ForeignLog, Source, bound, full_name, with_info

RCLError = _rclpy.RCLError
BIND_POLL_S = 0.05
"""Wall time between two looks at the graph for the publishers of a node's unbound inputs."""
EXECUTORS = ("events", "single")
ACK_TIMEOUT_S = 0.5
"""Wall time a finishing node waits for its subscribers to acknowledge its last messages."""
TEARDOWN_TIMEOUT_S = 5.0
"""Wall time the ROS teardown of a finished node may take before the process exits anyway: Fast
DDS 3.2 can deadlock destroying a publisher while peers leave (event thread against discovery)."""
CONFIRM_POLL_S = 0.005


def as_qos(profile: QoSProfile) -> contract.QoS:
    """The contract's plain form of an rclpy ``profile``."""
    return contract.QoS(profile.reliability.name.lower(), profile.durability.name.lower(),
                        "keep_last", profile.depth)


def can_match(offered: QoSProfile, requested: QoSProfile) -> bool:
    """Whether a publisher offering ``offered`` and a subscription requesting ``requested`` match
    in reliability and durability, the policies the graph sets: a best-effort publisher serves no
    reliable subscription, a volatile one no transient_local subscription."""
    return not ((offered.reliability == ReliabilityPolicy.BEST_EFFORT
                 and requested.reliability == ReliabilityPolicy.RELIABLE)
                or (offered.durability == DurabilityPolicy.VOLATILE
                    and requested.durability == DurabilityPolicy.TRANSIENT_LOCAL))


def matchable_subscriptions(node: Node, pub) -> int:
    """The subscriptions of ``pub``'s topic that ``node``'s graph shows and that can match it."""
    return sum(can_match(pub.qos_profile, e.qos_profile)
               for e in node.get_subscriptions_info_by_topic(pub.topic_name))


def qos_events(node: Node, name: str, qos: contract.QoS, side: str, found: dict):
    """Event callbacks for a ``side`` ('subscription' or 'publisher') endpoint of the topic
    ``name`` (full) with ``qos``: a peer with incompatible QoS is logged in one line (topic,
    policy, what the peer must set, :func:`contract.qos_incompatible`) and the cause is kept in
    ``found[name]``. They replace rclpy's default message, which does not say what to set."""
    def on_incompatible(event) -> None:
        cause, line = contract.qos_incompatible(
            name, qos_policy_name_from_kind(event.last_policy_kind), qos, side)
        found[name] = cause
        node.get_logger().warning(line)
    if side == "subscription":
        return SubscriptionEventCallbacks(incompatible_qos=on_incompatible)
    return PublisherEventCallbacks(incompatible_qos=on_incompatible)


def descriptor(text: str, *, read_only: bool = True, kind: int | None = None,
               choices: tuple[str, ...] = (), lo: float | None = None,
               hi: float | None = None) -> ParameterDescriptor:
    """A parameter descriptor; ``lo``..``hi`` is the closed range of a ``kind`` double or
    integer parameter."""
    d = ParameterDescriptor(description=text, read_only=read_only)
    if kind is not None:
        d.type = kind
    if choices:
        d.additional_constraints = "one of: " + ", ".join(choices)
    if lo is not None and kind == ParameterType.PARAMETER_DOUBLE:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
    elif lo is not None and kind == ParameterType.PARAMETER_INTEGER:
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    elif lo is not None:
        raise ValueError(f"a range needs a double or integer parameter, not type {kind}")
    return d


def float_parameter(node: Node, name: str, default: float, lo: float, hi: float,
                    text: str) -> float:
    """Declare the read-only double parameter ``name`` in [``lo``, ``hi``]; its value."""
    return node.declare_parameter(name, float(default), descriptor(
        text, kind=ParameterType.PARAMETER_DOUBLE, lo=lo, hi=hi)).value


def setting_parameter(node: Node, name: str, setting: contract.Setting | None = None) -> float:
    """Declare the run setting ``name`` (``setting``, default
    ``contract.PLANT_SETTINGS[name]``) as with :func:`float_parameter`; its value."""
    s = setting or contract.PLANT_SETTINGS[name]
    return float_parameter(node, name, s.default, s.lo, s.hi, f"{s.description} [{s.unit}]")


def _frame_id(msg) -> str:
    return msg.header.frame_id


def _run_of(topic: contract.Topic, raw: bool):
    """How to read the run identity off a message of ``topic`` (its ``header.frame_id``; None
    for a message without a header)."""
    if "header" not in message_class(topic).get_fields_and_field_types():
        return None
    return cdr.frame_id if raw else _frame_id


def end_fields(msg) -> tuple[str, str | None]:
    """The ``reason`` ('?' when it names none) and ``run_id`` (None) of a /run/end message."""
    try:
        end = json.loads(msg.data)
        return end.get("reason", "?"), end.get("run_id")
    except (ValueError, AttributeError):
        return "?", None


def end_run_id(msg) -> str | None:
    """The ``run_id`` of a /run/end message (None when it names none)."""
    return end_fields(msg)[1]


class GraphNode(Node):
    """A node of the graph: contract endpoints, inputs bound to their publishers
    (:meth:`subscribe_bound`, :mod:`.sources`), ``executor``, ``run_id`` and ``foreign_file``
    parameters (and ``rt_priority`` for a ``realtime`` node, one lower for a node
    ``below_plant``, applied at once: its endpoints, which the plant's discovery waits for, come
    after the scheduling and the memory locking), and an end that comes with its run's /run/end
    from its plant (or with :meth:`finish`)."""

    def __init__(self, name: str, *, listen_for_end: bool = True, realtime: bool = False,
                 below_plant: bool = False, **kwargs):
        super().__init__(name, **kwargs)
        self.incompatible: dict[str, str] = {}
        """Full topic name -> why the last incompatible peer of this node's endpoint on it cannot
        match (:func:`qos_events`)."""
        self.executor_kind = self.declare_parameter("executor", "events", descriptor(
            "rclpy executor: 'events' (rclpy.experimental.EventsExecutor) or 'single' "
            "(SingleThreadedExecutor)", kind=ParameterType.PARAMETER_STRING,
            choices=EXECUTORS)).value
        if self.executor_kind not in EXECUTORS:
            raise ValueError(f"executor: {self.executor_kind!r} is not one of "
                             f"{', '.join(EXECUTORS)}")
        self.run_id = self.declare_parameter(contract.RUN_ID_PARAMETER, "", descriptor(
            "identity of the run; the node acts only on messages of its run ('' = any)",
            kind=ParameterType.PARAMETER_STRING)).value
        self.foreign_log = ForeignLog(self.declare_parameter("foreign_file", "", descriptor(
            "JSON file this node writes the foreign publishers it rejected into ('' = none)",
            kind=ParameterType.PARAMETER_STRING)).value, self.get_fully_qualified_name())
        self._unbound: list[Source] = []
        self._bind_timer = None
        self.rt_priority, self.cpus = 0, ""
        if realtime:
            lo, hi = realtime_module.PRIORITY_RANGE
            self.rt_priority = self.declare_parameter(
                contract.RT_PRIORITY_PARAMETER, 0, descriptor(
                    "SCHED_FIFO priority of the process, with locked memory and no cyclic "
                    "garbage collection (0 = normal scheduling)",
                    kind=ParameterType.PARAMETER_INTEGER, lo=lo, hi=hi)).value
            if below_plant and self.rt_priority > 1:  # the plant's tick preempts this node
                self.rt_priority -= 1
            self.cpus = self.declare_parameter(contract.CPUS_PARAMETER, "", descriptor(
                "CPUs every thread of the process is pinned to, e.g. '1' or '0-1,3' ('' = "
                "not pinned)", kind=ParameterType.PARAMETER_STRING)).value
            realtime_module.parse_cpus(self.cpus)  # a ValueError names what is wrong
        self.realtime = realtime_module.RealtimeStatus()
        if self.rt_priority or self.cpus:
            self.prepare_realtime()
        self.exit_code: int | None = None
        self.foreign_ends = 0
        """/run/end messages of another run, ignored."""
        self.diagnostics = None
        """The node's /diagnostics reporter (:class:`.diagnostics.Diagnostics`), if it has one."""
        if listen_for_end:
            self.end_source = Source(self, self.resolve_topic_name(
                contract.END_OF_RUN.endpoint()), self.foreign_log, full_name(self, contract.PLANT),
                run_of=end_run_id, run_id=self.run_id)
            self.subscribe(contract.END_OF_RUN, with_info(self._on_end))
            self._bind_early(self.end_source)

    def own_run(self, frame_id: str) -> bool:
        """Whether a message with ``header.frame_id`` ``frame_id`` is of this node's run."""
        return not self.run_id or frame_id == self.run_id

    def prepare_realtime(self) -> None:
        """:func:`.realtime.prepare` of ``rt_priority`` and ``cpus``; a refusal is one warning
        line."""
        self.realtime = r = realtime_module.prepare(self.rt_priority, self.cpus)
        if r.warning():
            self.get_logger().warning(f"real time: {r.warning()}")
        else:
            self.get_logger().info("real time: " + ", ".join(
                (["memory locked"] if r.memory_locked else [])
                + ([f"pinned to CPUs {r.cpus}"] if self.cpus else [])
                + ([f"SCHED_FIFO priority {r.requested} from the run's first step"]
                   if r.requested else [])))

    def start_realtime(self) -> None:
        """:func:`.realtime.schedule`, once, at the run's first step (nothing for
        ``rt_priority`` 0); a refusal is one warning line."""
        r = self.realtime
        if not r.requested or r.gc_disabled:  # gc_disabled: schedule has run
            return
        before = len(r.warnings)
        realtime_module.schedule(r)
        if len(r.warnings) > before:
            self.get_logger().warning(f"real time: {r.warnings[-1]}")
        else:
            self.get_logger().info(f"real time: SCHED_FIFO priority {r.priority}")

    def realtime_figures(self) -> dict:
        """The scheduling of this process, for /diagnostics."""
        r = self.realtime
        return {"scheduling": f"{r.policy} {r.priority}" if r.priority else r.policy,
                "memory locked": r.memory_locked, "CPUs": r.cpus or "",
                "real-time warning": r.warning() or ""}

    def publisher(self, topic: contract.Topic, axle: int | None = None):
        """A publisher of ``topic`` (of ``axle``) under its relative name, in this node's
        namespace, with the topic's QoS; its ``topic_name`` is the full name. An incompatible
        subscription is logged (:func:`qos_events`)."""
        name = topic.endpoint(axle)
        return self.create_publisher(message_class(topic), name, topic.qos.profile(),
                                     event_callbacks=qos_events(
                                         self, self.resolve_topic_name(name), topic.qos,
                                         "publisher", self.incompatible))

    def subscribe(self, topic: contract.Topic, callback, axle: int | None = None,
                  raw: bool = False, qos: contract.QoS | None = None):
        """A subscription as :meth:`publisher`, with the QoS the topic's subscribers request
        (``Topic.reader_qos``), or ``qos``. ``raw``: ``callback`` gets the serialized bytes (read
        them with :mod:`.cdr`)."""
        name, qos = topic.endpoint(axle), qos or topic.reader_qos
        return self.create_subscription(
            message_class(topic), name, callback, qos.profile(), raw=raw,
            event_callbacks=qos_events(self, self.resolve_topic_name(name), qos, "subscription",
                                       self.incompatible))

    def when_confirmed(self, out: StepOutput, action) -> None:
        """Call ``action()`` once ``out``'s publisher has matched every subscription the graph
        shows on its topic (:meth:`StepOutput.confirmed`): at once when it has, else from a timer,
        after ``contract.CONFIRM_TIMEOUT_S`` anyway, with a warning. A volatile subscription gets
        only what is sent after its match: so the recorder gets the first message."""
        if out.confirmed():
            action()
            return
        if out.waiting is not None:
            return
        out.waiting = time.monotonic() + contract.CONFIRM_TIMEOUT_S

        def check() -> None:
            late = time.monotonic() > out.waiting
            if not (out.confirmed() or late):
                return
            self.destroy_timer(timer)
            if late:
                self.get_logger().warning(
                    f"{out.name}: its publisher matched {out.pub.get_subscription_count()} of "
                    f"the {self.count_subscribers(out.name)} subscriptions the graph shows within "
                    f"{contract.CONFIRM_TIMEOUT_S:g} s; sending anyway (one may miss the first "
                    "messages)")
                out.confirm()
            out.waiting = None
            action()
        timer = self.create_timer(CONFIRM_POLL_S, check)

    def subscribe_bound(self, topic: contract.Topic, callback, axle: int | None = None,
                        raw: bool = False, qos: contract.QoS | None = None) -> Source:
        """A subscription as :meth:`subscribe` of a topic that a node of the graph publishes
        (``topic.publisher``, in this node's namespace): ``callback`` gets only the messages of
        the publisher it is bound to; its :class:`.sources.Source`."""
        source = Source(self, self.resolve_topic_name(topic.endpoint(axle)), self.foreign_log,
                        full_name(self, topic.publisher), run_of=_run_of(topic, raw),
                        run_id=self.run_id)
        self.subscribe(topic, bound(source, callback), axle, raw=raw, qos=qos)
        self._bind_early(source)
        return source

    def _bind_early(self, source: Source) -> None:
        """Bind ``source`` from a wall-clock timer as soon as the graph shows its publisher."""
        self._unbound.append(source)
        if self._bind_timer is None:
            self._bind_timer = self.create_timer(BIND_POLL_S, self._bind_poll,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _bind_poll(self) -> None:
        self._unbound = [s for s in self._unbound if not s.bind_expected()]
        if not self._unbound:
            self.destroy_timer(self._bind_timer)
            self._bind_timer = None

    def is_peer(self, info) -> bool:
        """Whether the endpoint ``info`` (``get_*_info_by_topic``) is of a node in this node's
        namespace: only those belong to its graph."""
        return info.node_namespace == self.get_namespace()

    def finish(self, code: int = 0) -> None:
        """Leave the run loop with exit code ``code``, after a last /diagnostics report."""
        if self.exit_code is None:
            self.exit_code = code
            self.foreign_log.write()
            if self.diagnostics is not None:
                self.diagnostics.publish()

    def _on_end(self, msg, info) -> None:
        """/run/end: of another run (a latched one may outlive its run), ignored and counted; of
        this run, the end when its plant sent it, else foreign."""
        reason, run_id = end_fields(msg)
        if self.run_id and run_id != self.run_id:
            self.foreign_ends += 1
            self.get_logger().warning(
                f"{contract.END_OF_RUN.name} of another run ({str(run_id)[:40]!r}) ignored "
                f"({self.foreign_ends} so far)", throttle_duration_sec=1.0)
            return
        if not self.end_source.accept(info, msg):
            return
        self.get_logger().info(f"end of run ({reason})")
        self.finish(0)


class StepOutput:
    """A contract publisher and its message, serialized once (:class:`cdr.Template`): set the
    stamp and the numbers in place, then :meth:`send`; ``sent`` counts the messages; ``name`` is
    the full topic name, in the node's namespace."""

    def __init__(self, node: GraphNode, topic: contract.Topic, msg, axle: int | None = None):
        self.pub = node.publisher(topic, axle)
        self.name = self.pub.topic_name
        self.template = cdr.Template(msg)
        self.set_stamp = self.template.set_stamp
        self.view = self.template.view
        self.sent = 0
        self.node = node
        self._confirmed = False
        self.waiting: float | None = None
        """Wall time until which :meth:`GraphNode.when_confirmed` waits, while it does."""

    def confirmed(self) -> bool:
        """Whether the publisher has matched every subscription the graph shows on the topic that
        can match it (:func:`can_match`), and at least one (from its own side:
        ``get_subscription_count`` counts matched readers), the recorder's among them when the
        graph shows a recorder node in this namespace; once true, it stays true."""
        if not self._confirmed:
            node = self.node
            self._confirmed = self.pub.get_subscription_count() >= max(
                1, matchable_subscriptions(node, self.pub)) and (
                any(e.node_name == contract.RECORDER and node.is_peer(e)
                    for e in node.get_subscriptions_info_by_topic(self.name))
                or (contract.RECORDER, node.get_namespace())
                not in node.get_node_names_and_namespaces())
        return self._confirmed

    def confirm(self) -> None:
        """Take the publisher as confirmed from now on."""
        self._confirmed = True

    def send(self) -> None:
        self.pub.publish(self.template.data())
        self.sent += 1


def make_executor(kind: str):
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def exit_after_teardown_timeout(code: int) -> None:
    """From now on, exit with ``code`` if the process has not ended within
    :data:`TEARDOWN_TIMEOUT_S`; with 1 and the threads' tracebacks if even that cannot run (a
    teardown that blocks inside the DDS library while holding Python's interpreter lock)."""
    faulthandler.dump_traceback_later(2 * TEARDOWN_TIMEOUT_S, exit=True)
    def force():
        print(f"ROS teardown took longer than {TEARDOWN_TIMEOUT_S:g} s; exiting", file=sys.stderr)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    timer = threading.Timer(TEARDOWN_TIMEOUT_S, force)
    timer.daemon = True
    timer.start()


def exit_process(code: int):
    """``sys.exit(code)`` without the interpreter's finalization, for a node whose ROS teardown
    is done (:func:`run_node`): with numba, scipy and rclpy loaded, that finalization (its
    garbage collection of the modules, ``Py_FinalizeEx``) took more than 10 s in every node under
    ``ros2 launch`` on a loaded machine, and the teardown watchdog then ended the node with 1."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


def run_node(factory, args=None) -> int:
    """Create the node with ``factory()``, spin until it finishes or SIGINT/SIGTERM; exit code.

    The loop uses ``spin_once``: the events executor's ``spin()`` does not return on a signal.
    A node with a ``run(executor)`` method drives its own loop (the plant). As in ros2/demos'
    ``talker.py``, ``with rclpy.init(args=args)`` shuts rclpy down and a signal
    (``KeyboardInterrupt``, ``ExternalShutdownException``) ends the node, here with 130 (also in
    the teardown); the teardown's watchdog is armed with the code before it. The caller ends the
    process with :func:`exit_process` (the interpreter's finalization after it can take > 10 s).
    """
    node = None
    code = 1  # unless the run ends as planned
    try:
        with rclpy.init(args=args):
            try:
                try:
                    node = factory()
                except (ValueError, LookupError, InvalidParameterTypeException,
                        InvalidParameterValueException) as exc:  # out of range, of a type
                    print(f"{factory.__name__}: error: {exc}", file=sys.stderr)
                    code = 2
                    return code
                executor = make_executor(node.executor_kind)
                executor.add_node(node)
                if hasattr(node, "run"):
                    node.run(executor)
                else:
                    while node.exit_code is None:
                        executor.spin_once(timeout_sec=0.2)
                code = node.exit_code or 0
                for pub in node.publishers:  # what is not acknowledged would die with the node
                    pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
            except (KeyboardInterrupt, ExternalShutdownException, RCLError,
                    NotInitializedException) as exc:
                if isinstance(exc, (RCLError, NotInitializedException)) and rclpy.ok():
                    raise
                # a signal; or a callback that published, or the node's start-up that created an
                # entity, while the signal shut the context down
                code = 130 if node is None or node.exit_code is None else node.exit_code
            finally:
                exit_after_teardown_timeout(code)
                if node is not None:
                    node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):  # a signal in the teardown
        code = 130
    return code
