"""Every node's inputs bound to their publishers (``contract.HANDSHAKE``, run identity and source
binding), by the publisher GID that rclpy's ``MessageInfo`` carries with every message.

A :class:`Source` is one input topic of a node and the publisher it is bound to. It binds either
at step 0 to the topic's only publisher (the plant's command topics and /distributor/pressure,
:class:`Sources`, after :meth:`Sources.conflicts` has named what another graph or an outside
process shares with the plant), or, with ``expected``, at the first message of the node that the
handshake names as the topic's publisher (the plant's state, /brake_demand, /run/end and
/run/scenario in the nodes that act on them), or as soon as the graph shows that node's publisher
(:meth:`Source.bind_expected`). Two graphs that come up at once in one namespace both have a
node of that name: until the bound publisher has sent a message of the node's own run (its
``run_id``, which a message with a header carries as ``header.frame_id``), a message of that run
from another publisher of the expected node binds that one instead. From then on a message of
another publisher is foreign: never used, counted and named from the graph (node name and GID;
one already gone by its GID) in a warning and in the node's :class:`ForeignLog`, which
``antislip run`` reads to exit 3 with "foreign publisher <node> on <topic>". A publisher that
replaces a departed bound one of a step-0 source (a rejoining controller) is bound in its place.
``received`` counts the bound publishers' messages only, so that an outside one-shot message does
not count as lost in the recording.

:func:`bound` makes a subscription callback that gets the ``MessageInfo`` on either executor:
rclpy 9's events executor hands (message, info) to such a callback as one tuple, its
SingleThreadedExecutor as two arguments; the events executor keeps its speed.
"""
from __future__ import annotations

import inspect
import json
import os
import time
from contextlib import ExitStack

from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from msg_defs import contract
from msg_defs.convert import NS_PER_S

UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"
"""rmw's node name of an endpoint whose participant's node list has not come in yet."""
PARTICIPANT_BYTES = 12
"""The leading bytes of an endpoint GID that name its DDS participant (the RTPS GUID prefix)."""
GRAPH_WAIT_S = 3.0
"""Wall time a first message waits for its publisher to appear in this node's graph (discovery
runs in another thread) before it is judged: with two graphs starting at once on two cores, the
plant's graph named the track tribology's node more than 1 s after its transient-local field had
arrived, and the field, rejected, never came again."""
_WITH_INFO = inspect.Signature([inspect.Parameter(n, inspect.Parameter.POSITIONAL_ONLY)
                                for n in ("msg", "info")])
"""What rclpy reads off a subscription callback to hand it the ``MessageInfo``."""


def node_of(info) -> str:
    """The full node name of a ``TopicEndpointInfo``, or a text saying it is not known yet."""
    if info.node_name == UNKNOWN_NODE:
        return f"a node not yet discovered (GID {bytes(info.endpoint_gid)[:12].hex()})"
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


def full_name(node, name: str) -> str:
    """The full name of the node ``name`` in ``node``'s namespace."""
    return f"{node.get_namespace().rstrip('/')}/{name}"


def with_info(callback):
    """``callback(msg, info)`` as a subscription callback that gets the ``MessageInfo`` from
    either executor."""
    def on(msg, info=None):
        if info is None:  # the events executor: one tuple
            msg, info = msg
        callback(msg, info)
    on.__signature__ = _WITH_INFO
    return on


def bound(source: Source, callback):
    """A subscription callback that passes to ``callback(msg)`` the messages ``source``
    accepts."""
    def on(msg, info=None):
        if info is None:  # the events executor: one tuple
            msg, info = msg
        if source.accept(info, msg):
            callback(msg)
    on.__signature__ = _WITH_INFO
    return on


class ForeignLog:
    """The foreign publishers the node ``node`` (its full name) has rejected: per topic, per GID,
    the publisher's node (None: not known, or gone) and how many messages; written to ``path``
    (JSON: node, topics; if given) whenever a publisher is new or named, and by :meth:`write`."""

    def __init__(self, path: str = "", node: str = ""):
        self.path = path
        self.node = node
        self.topics: dict[str, dict[str, dict]] = {}

    def add(self, topic: str, gid: bytes, node: str | None) -> None:
        """One message of the publisher ``gid`` (of ``node``) rejected on ``topic``."""
        entry = self.topics.setdefault(topic, {}).setdefault(gid.hex(),
                                                             {"node": None, "messages": 0})
        entry["messages"] += 1
        if entry["messages"] == 1:
            self.write()
        self.named(topic, gid, node)

    def named(self, topic: str, gid: bytes, node: str | None) -> None:
        """The publisher ``gid`` of ``topic`` is of ``node`` (once it is known)."""
        entry = self.topics.get(topic, {}).get(gid.hex())
        if entry is not None and node is not None and entry["node"] is None:
            entry["node"] = node
            self.write()

    def total(self) -> int:
        return sum(e["messages"] for t in self.topics.values() for e in t.values())

    def write(self) -> None:
        if self.path and self.topics:
            tmp = f"{self.path}.tmp"
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump({"node": self.node, "topics": self.topics}, f)
            os.replace(tmp, self.path)


class Source:
    """One input topic of a node (full name ``topic``) and the publisher it is bound to; its
    foreign messages go into ``log``. ``expected``: the full name of the node the handshake
    names as the publisher (bound at its first message), else None (bound by :meth:`bind`)."""

    def __init__(self, node, topic: str, log: ForeignLog, expected: str | None = None,
                 sub=None, run_of=None, run_id: str = ""):
        self.node = node
        self.topic = topic
        self.log = log
        self.expected = expected
        self.sub = sub
        self.run_of = run_of
        """The run identity a message carries (``run_of(msg)``; None: the topic has none)."""
        self.run_id = run_id
        """The node's own run ('': any, and no rebinding by it)."""
        self.bound: bytes | None = None
        self.confirmed = run_of is None or not run_id
        """Whether the bound publisher has sent a message of the node's own run (from the start
        when the topic or the node has no run identity: nothing to confirm by)."""
        self.armed = expected is not None
        """From now on only the bound publisher counts (a step-0 source: once bound)."""
        self.seen: set[bytes] = set()
        """Publishers heard before binding."""
        self.received = 0
        self.foreign = 0
        self.names: dict[bytes, str] = {}
        """The node of each publisher named so far."""
        self.participants: set[bytes] = set()
        """The DDS participants of the expected node (:meth:`of_expected`)."""
        self.intruders: list[str] = []
        """The extra publishers while the topic has more than one."""

    def publishers(self) -> list:
        return self.node.get_publishers_info_by_topic(self.topic)

    def bind(self) -> None:
        """Bind the topic to its only publisher (none: the first that appears alone)."""
        infos = self.publishers()
        self.bound = bytes(infos[0].endpoint_gid) if len(infos) == 1 else None
        self.armed = True

    def of_expected(self, info) -> bool:
        """Whether the endpoint ``info`` is the expected node's: by its node name, or, while the
        graph does not name its node, by its DDS participant (the GID's first
        :data:`PARTICIPANT_BYTES` bytes), which the graph shows hosting the expected node (a
        participant is one process)."""
        if info.node_name != UNKNOWN_NODE:
            return node_of(info) == self.expected
        return bytes(info.endpoint_gid)[:PARTICIPANT_BYTES] in self._expected_participants()

    def _expected_participants(self) -> set[bytes]:
        """The participants of the expected node's named publishers (once found, kept)."""
        if not self.participants:
            namespace, _, name = self.expected.rpartition("/")
            try:
                topics = self.node.get_publisher_names_and_types_by_node(name, namespace or "/")
            except Exception:  # noqa: BLE001 (rclpy raises NodeNameNonExistentError and others)
                return set()
            self.participants = {bytes(e.endpoint_gid)[:PARTICIPANT_BYTES]
                                 for topic, _ in topics
                                 for e in self.node.get_publishers_info_by_topic(topic)
                                 if e.node_name != UNKNOWN_NODE and node_of(e) == self.expected}
        return self.participants

    def bind_expected(self) -> bool:
        """Bind the topic to the expected node's publisher once the graph shows exactly one
        (before its first message: :meth:`accept` then takes its fast path); whether bound."""
        if self.bound is None:
            mine = [e for e in self.publishers() if self.of_expected(e)]
            if len(mine) == 1:
                self.bound = bytes(mine[0].endpoint_gid)
        return self.bound is not None

    def accept(self, info, msg=None) -> bool:
        """Whether the message ``msg`` with ``info`` comes from the bound publisher (before a
        step-0 binding: any, remembered); counts it."""
        gid = info["publisher_gid"]["data"]
        if gid == self.bound or self._admit(gid) or self._rebind_to_own_run(gid, msg):
            self.received += 1
            if not self.confirmed:
                self.confirmed = self._of_own_run(msg)
            return True
        self.foreign += 1
        node = self.name(gid)
        self.log.add(self.topic, gid, node)
        self.node.get_logger().warning(
            f"{self.topic}: message of a foreign publisher rejected: {self.text(gid)} "
            f"({self.foreign} so far)", throttle_duration_sec=1.0)
        return False

    def _admit(self, gid: bytes) -> bool:
        """Whether the publisher ``gid``, not the bound one, is admitted (and maybe bound)."""
        if not self.armed:
            self.seen.add(gid)
            return True
        if self.expected is not None:
            if self.bound is None and self._is_expected(gid):
                self.bound = gid
                return True
            return False
        return self._rebind(gid)

    def _of_own_run(self, msg) -> bool:
        return msg is not None and self.run_of(msg) == self.run_id

    def _rebind_to_own_run(self, gid: bytes, msg) -> bool:
        """Bind ``gid`` in place of a bound publisher not yet confirmed, when its message is of
        the node's own run and it is the expected node's: the bound one was another graph's,
        named alike."""
        if self.confirmed or self.expected is None or self.bound is None \
                or not self._of_own_run(msg):
            return False
        if not any(bytes(e.endpoint_gid) == gid and self.of_expected(e)
                   for e in self.publishers()):
            return False
        old, self.bound = self.bound, gid
        self.node.get_logger().warning(
            f"{self.topic}: bound to {self.text(gid)}, whose messages are of this run, in place "
            f"of {self.text(old)} (another graph's node of the same name)")
        return True

    def _is_expected(self, gid: bytes) -> bool:
        """Whether ``gid`` is a publisher of the expected node: the graph names its node within
        :data:`GRAPH_WAIT_S`, or it is the topic's only publisher, its node not known then."""
        deadline = time.monotonic() + GRAPH_WAIT_S
        while True:
            infos = self.publishers()
            mine = [e for e in infos if bytes(e.endpoint_gid) == gid]
            if mine and mine[0].node_name != UNKNOWN_NODE:
                return node_of(mine[0]) == self.expected
            if mine and self.of_expected(mine[0]):  # unnamed, of the expected node's process
                return True
            if time.monotonic() >= deadline:
                return bool(mine) and len(infos) == 1
            time.sleep(0.01)

    def _rebind(self, gid: bytes) -> bool:
        """Bind ``gid`` when it is the only publisher and the bound one has left."""
        gids = [bytes(e.endpoint_gid) for e in self.publishers()]
        if gids != [gid] or self.bound in gids:
            return False
        self.bound = gid
        self.node.get_logger().info(f"{self.topic}: bound to its new publisher (the bound one "
                                    "has left)")
        return True

    def name(self, gid: bytes) -> str | None:
        """The full node name of the publisher ``gid`` from the graph; None while it is not
        known (or the publisher has gone)."""
        if gid not in self.names:
            for e in self.publishers():
                if bytes(e.endpoint_gid) == gid and e.node_name != UNKNOWN_NODE:
                    self.names[gid] = node_of(e)
                    self.log.named(self.topic, gid, self.names[gid])
        return self.names.get(gid)

    def text(self, gid: bytes) -> str:
        """The publisher ``gid`` in words: its node and GID."""
        return f"{self.name(gid) or 'a node not known (or gone)'} (GID {gid.hex()})"

    def check_intruders(self) -> bool:
        """Whether the topic has a publisher besides the bound one (``intruders`` names them):
        matched now, or still in the graph once found."""
        if not self.intruders and self.sub.get_publisher_count() <= 1:
            return False
        others = [bytes(e.endpoint_gid) for e in self.publishers()
                  if bytes(e.endpoint_gid) != self.bound]
        if not others and self.sub.get_publisher_count() <= 1:
            self.intruders = []
            return False
        self.intruders = [self.text(g) for g in others] or self.intruders or ["unknown"]
        return True


WAIT_S = 0.1
"""The longest single wait of :class:`InputWait`."""


class InputWait:
    """The plant's input subscriptions, read without an executor: :meth:`spin_once` waits until
    one has data, then hands every message with its ``MessageInfo`` to its callback: the plant
    waits for its inputs in its own loop. rclpy's SingleThreadedExecutor would rebuild its wait
    set and a task per message, which doubles the cost of a lock-step step. The wait set is
    built once, on the first wait, and holds the subscriptions until :meth:`close`."""

    def __init__(self, context, subscriptions):
        self.context = context
        self.subscriptions = list(subscriptions)
        self.handles = ExitStack()
        self.entries: list[tuple] = []
        """(subscription, its handle) of each subscription, the handles held open."""
        self.wait_set = None

    def _open(self):
        for sub in self.subscriptions:
            handle = sub.handle
            self.handles.enter_context(handle)
            self.entries.append((sub, handle))
        self.handles.enter_context(self.context.handle)
        self.wait_set = _rclpy.WaitSet(len(self.subscriptions), 0, 0, 0, 0, 0,
                                       self.context.handle)
        return self.wait_set

    def close(self) -> None:
        """Let the subscriptions go (before their node is destroyed)."""
        self.wait_set = None
        self.entries = []
        self.handles.close()

    def spin_once(self, timeout: float) -> int:
        """Wait up to ``timeout`` s (at most :data:`WAIT_S`, so that a signal's shutdown is
        seen); the number of messages handled."""
        if not self.context.ok():
            raise ExternalShutdownException()
        wait_set = self.wait_set or self._open()
        wait_set.clear_entities()
        for _, handle in self.entries:
            wait_set.add_subscription(handle)
        wait_set.wait(max(0, int(min(timeout, WAIT_S) * NS_PER_S)))
        ready = wait_set.get_ready_entities("subscription")
        handled = 0
        for sub, handle in self.entries:
            if handle.pointer in ready:
                while (taken := handle.take_message(sub.msg_type, sub.raw)) is not None:
                    sub.callback(*taken)
                    handled += 1
        return handled


class Sources:
    """The command topic of each expected axle and /distributor/pressure of the plant, bound at
    step 0; their foreign messages go into ``log``."""

    def __init__(self, node, log: ForeignLog, p_h_sub, command_subs: dict):
        self.node = node
        self.p_h = Source(node, p_h_sub.topic_name, log, sub=p_h_sub)
        self.commands = {a: Source(node, sub.topic_name, log, sub=sub)
                         for a, sub in command_subs.items()}

    def all(self) -> list[Source]:
        return [self.p_h, *self.commands.values()]

    def conflicts(self, own_outputs) -> list[str]:
        """What another graph or an outside process shares with the plant, one text each: a
        second plant in this namespace, a second publisher of one of the plant's own topics
        (``own_outputs``: full names), more than one publisher of an input topic, or p_h heard
        from a publisher that is gone."""
        node, out = self.node, []
        plants = [ns for name, ns in node.get_node_names_and_namespaces()
                  if name == contract.PLANT and ns == node.get_namespace()]
        if len(plants) > 1:
            out.append(f"{len(plants)} nodes named {node.get_fully_qualified_name()}")
        out += self._other_publishers(own_outputs)
        for source in self.all():
            infos = source.publishers()
            gids = {bytes(e.endpoint_gid) for e in infos}
            if len(infos) > 1:
                names = ", ".join(sorted({node_of(e) for e in infos}))
                out.append(f"{len(infos)} publishers of {source.topic} ({names})")
            elif source.seen - gids:
                gone = ", ".join(g.hex() for g in sorted(source.seen - gids))
                out.append(f"{source.topic}: messages of another publisher (now gone, GID "
                           f"{gone}) before step 0")
        return out

    def _other_publishers(self, own_outputs) -> list[str]:
        """One text per topic of ``own_outputs`` (full names) that a node besides this one
        publishes."""
        node, out = self.node, []
        for name in own_outputs:
            others = [e for e in node.get_publishers_info_by_topic(name)
                      if (e.node_name, e.node_namespace) != (node.get_name(),
                                                             node.get_namespace())]
            if others:
                names = ", ".join(sorted({node_of(e) for e in others}))
                out.append(f"{len(others)} other publisher(s) of {name} ({names})")
        return out

    def joined(self, own_outputs) -> list[str]:
        """During the run, what shares the plant's topics, one text each: another publisher of
        one of ``own_outputs`` (full names), or of /distributor/pressure besides the bound one,
        matched or not (a command topic's are the command gate's, :meth:`Source.check_intruders`).
        """
        p_h = self.p_h
        others = [e for e in p_h.publishers() if bytes(e.endpoint_gid) != p_h.bound]
        out = self._other_publishers(own_outputs)
        if others:
            out.append(f"{len(others)} other publisher(s) of {p_h.topic} "
                       f"({', '.join(sorted({node_of(e) for e in others}))})")
        return out

    def bind(self) -> None:
        for source in self.all():
            source.bind()

    def received(self) -> dict[str, int]:
        return {s.topic: s.received for s in self.all()}
