"""The plant's inputs bound to their publishers: each command topic to its controller, p_h to the
distributor (``contract.HANDSHAKE``, run identity and source binding).

At the end of discovery :meth:`Sources.conflicts` names what another graph or an outside process
shares with the plant; then :meth:`Sources.bind` takes the one publisher of each input topic (its
GID, as rclpy's ``MessageInfo`` carries it with every message). From then on a message of another
publisher is foreign: counted, never used; a publisher that replaces a departed bound one (a
rejoining controller) is bound in its place. ``received`` counts the bound publishers' messages
only, so that an outside one-shot message does not count as lost in the recording.
"""
from __future__ import annotations

from contextlib import ExitStack

from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from msg_defs import contract

UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"
"""rmw's node name of an endpoint whose participant's node list has not come in yet."""


def node_of(info) -> str:
    """The full node name of a ``TopicEndpointInfo``, or a text saying it is not known yet."""
    if info.node_name == UNKNOWN_NODE:
        return f"a node not yet discovered (GID {bytes(info.endpoint_gid)[:12].hex()})"
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


def _gid(info) -> bytes:
    """The publisher GID of a ``MessageInfo``."""
    return bytes((info.get("publisher_gid") or {}).get("data", b""))


class Source:
    """One input topic of the plant and the publisher it is bound to."""

    def __init__(self, node, sub):
        self.node = node
        self.sub = sub
        self.topic = sub.topic_name
        self.bound: bytes | None = None
        self.armed = False
        """Bound (at step 0): from now on only the bound publisher counts."""
        self.seen: set[bytes] = set()
        """Publishers heard before binding."""
        self.received = 0
        self.foreign = 0
        self.intruders: list[str] = []
        """Nodes of the extra publishers while the topic has more than one."""

    def publishers(self) -> list:
        return self.node.get_publishers_info_by_topic(self.topic)

    def bind(self) -> None:
        """Bind the topic to its only publisher (none: the first that appears alone)."""
        infos = self.publishers()
        self.bound = bytes(infos[0].endpoint_gid) if len(infos) == 1 else None
        self.armed = True

    def accept(self, info) -> bool:
        """Whether a message with ``info`` comes from the bound publisher (before binding:
        any, remembered); counts it."""
        gid = _gid(info)
        if not self.armed:
            self.seen.add(gid)
        elif gid != self.bound and not self._rebind(gid):
            self.foreign += 1
            return False
        self.received += 1
        return True

    def _rebind(self, gid: bytes) -> bool:
        """Bind ``gid`` when it is the only publisher and the bound one has left."""
        gids = [bytes(e.endpoint_gid) for e in self.publishers()]
        if gids != [gid] or self.bound in gids:
            return False
        self.bound = gid
        self.node.get_logger().info(f"{self.topic}: bound to its new publisher (the bound one "
                                    "has left)")
        return True

    def check_intruders(self) -> bool:
        """Whether the topic has more than one matched publisher now (``intruders`` names the
        others)."""
        if self.sub.get_publisher_count() <= 1:
            self.intruders = []
            return False
        if not self.intruders:
            self.intruders = [node_of(e) for e in self.publishers()
                              if bytes(e.endpoint_gid) != self.bound]
        return True


WAIT_S = 0.1
"""The longest single wait of :class:`InputWait`."""


class InputWait:
    """The plant's input subscriptions, read without an executor: :meth:`spin_once` waits until
    one has data, then hands every message with its ``MessageInfo`` to its callback. rclpy's
    events executor does not deliver ``MessageInfo``; its SingleThreadedExecutor rebuilds its
    wait set and a task per message, which doubles the cost of a lock-step step. The wait set is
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
        wait_set.wait(max(0, int(min(timeout, WAIT_S) * 1e9)))
        ready = wait_set.get_ready_entities("subscription")
        handled = 0
        for sub, handle in self.entries:
            if handle.pointer in ready:
                while (taken := handle.take_message(sub.msg_type, sub.raw)) is not None:
                    sub.callback(*taken)
                    handled += 1
        return handled


class Sources:
    """The command topic of each expected axle and /distributor/pressure, bound at step 0."""

    def __init__(self, node, p_h_sub, command_subs: dict):
        self.node = node
        self.p_h = Source(node, p_h_sub)
        self.commands = {a: Source(node, sub) for a, sub in command_subs.items()}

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
        for name in own_outputs:
            n = node.count_publishers(name)
            if n > 1:
                out.append(f"{n - 1} other publisher(s) of {name}")
        for source in self.all():
            infos = source.publishers()
            gids = {bytes(e.endpoint_gid) for e in infos}
            if len(infos) > 1:
                names = ", ".join(sorted({node_of(e) for e in infos}))
                out.append(f"{len(infos)} publishers of {source.topic} ({names})")
            elif source.seen - gids:
                out.append(f"{source.topic}: messages of another publisher (now gone) before "
                           "step 0")
        return out

    def bind(self) -> None:
        for source in self.all():
            source.bind()

    def received(self) -> dict[str, int]:
        return {s.topic: s.received for s in self.all()}

    def foreign(self) -> dict[str, int]:
        return {s.topic: s.foreign for s in self.all() if s.foreign}
