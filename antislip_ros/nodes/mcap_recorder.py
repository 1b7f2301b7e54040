"""``mcap_recorder``: record every topic of the graph into a rosbag2-compatible MCAP bag.

Subscribes (raw: the serialized CDR bytes as received, never decoded) to every topic of the wire
contract ``msg_defs.contract.TOPICS`` (``/clock`` included) plus ``/rosout`` and
``/parameter_events``, with the contract's QoS (reliability and durability as offered, so
TRANSIENT_LOCAL data is received too, but volatile on the command topics, whose publishers may
offer either, and a deeper history so a burst is not dropped); a publisher with incompatible QoS
is logged in one line and not waited for below. It
subscribes at start-up, under the contract's relative names: the recorder records the graph of
its own namespace, and each topic goes into the bag under its full name (``/rig1/wheelsets/slip``
under ``-r __ns:=/rig1``; ``/clock`` stays ``/clock``). Once each subscription has matched
every publisher of its topic that this node has discovered, and at least one (a volatile sample
is only received from a publisher already matched), it logs "matched the publishers of all N
topics" and publishes /recorder/ready (latched, full topic name -> publishers matched); the plant,
when it expects a recorder, starts step 0 only after it. At the end it compares what it
recorded with the counts of the plant's /run/end report of its run (``run_id``; by full topic
name, the plant being in the same namespace; that report, like /run/scenario, counts only
from the plant's publisher, another's is recorded and named as foreign, :mod:`.sources`): fewer
messages of a topic than the plant published,
or received from the publishers it bound, is an error (exit code 1), never a silent loss; more
is logged as messages of outside publishers (they are recorded too).
It reports on /diagnostics (messages and bytes written, lag, write errors); its last report,
after the end, is written into the bag directly.

Times, as rosbag2 records them: a message's log time is its receive time on this node's clock,
the system clock unless ``use_sim_time`` is set; the publish time is the same (rclpy's events
executor, which triples the sustained message rate, does not deliver the DDS source timestamp).
Simulation time is in every message's stamp and in the recorded ``/clock``.

SIGINT or SIGTERM: the queued messages are drained, the file is finished (summary, footer) and
``metadata.yaml`` is written; exit code 0 (1 after a loss, see above). A recording that cannot be
started or continued (unwritable path, full disk) logs an error and exits with code 1 at once.
"""
from __future__ import annotations

import datetime
import functools
import json
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import (
    HistoryPolicy,
    QoSProfile,
    qos_profile_parameter_events,
    qos_profile_rosout_default,
)
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from antislip_ros.nodes.common import (
    as_qos,
    can_match,
    descriptor,
    exit_after_teardown_timeout,
    qos_events,
)
from antislip_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics
from antislip_ros.nodes.sources import ForeignLog, Source, full_name, with_info
from antislip_ros.recording import BagWriter, RecordingError, load_run_info_file
from msg_defs import contract
from msg_defs.convert import message_class

RECORD_DEPTH = 1000
"""History depth of the recorder's subscriptions (messages buffered while it writes)."""
UNMATCHED_WARNING_S = 5.0
"""Wall time after start-up from which topics still unmatched are named in a warning."""


@dataclass(frozen=True)
class RecordedTopic:
    """One topic to record: name (relative names are resolved in the recorder's namespace),
    ``pkg/msg/Type`` and the QoS its publishers offer."""

    name: str
    type: str
    qos: QoSProfile
    expect_publisher: bool = True
    requested: QoSProfile | None = None
    """What the recorder requests, when it differs from the offer ``qos``."""


SYSTEM_TOPICS = (
    RecordedTopic("/rosout", "rcl_interfaces/msg/Log", qos_profile_rosout_default, False),
    RecordedTopic("/parameter_events", "rcl_interfaces/msg/ParameterEvent",
                  qos_profile_parameter_events, False),
)


def contract_topics() -> list[RecordedTopic]:
    """Every topic of the wire contract (per-axle topics once per axle) under the name its
    nodes use (relative, but ``/clock``), then the system topics it does not list."""
    topics = [RecordedTopic(t.endpoint(a), t.type, t.qos.profile(),
                            requested=t.reader and t.reader.profile())
              for t in contract.TOPICS for a in (contract.AXLES if t.per_axle else (None,))]
    names = {t.name for t in topics}
    return topics + [t for t in SYSTEM_TOPICS if t.name not in names]


def subscription_qos(offered: QoSProfile) -> QoSProfile:
    """What the recorder requests for the offer ``offered`` (or for the QoS the contract's
    subscribers request, ``RecordedTopic.requested``): its reliability and durability, a deep
    history."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(RECORD_DEPTH, offered.depth),
                      reliability=offered.reliability, durability=offered.durability)


def default_bag_name() -> str:
    return datetime.datetime.now().strftime("antislip_%Y_%m_%d-%H_%M_%S")


class McapRecorder(Node):
    """Raw subscriptions to ``topics`` written into one bag."""

    def __init__(self, topics: list[RecordedTopic] | None = None, **node_kwargs):
        super().__init__("mcap_recorder", **node_kwargs)
        self.diagnostics = Diagnostics(self, self._diagnostics)
        p = self.declare_parameter
        output_dir = p("output_dir", ".", descriptor(
            "directory the bag directory is created in")).value
        bag_name = p("bag_name", "", descriptor(
            "bag directory name (new or empty); '' = antislip_<date>-<time>")).value
        run_info_file = p("run_info_file", "", descriptor(
            "JSON run description (scenario flat dict, strategy, seed, mode) stored in the bag; "
            "'' = none")).value
        chunk_size = p("chunk_size", 32 * 1024, descriptor(
            "MCAP chunk size [byte]", kind=ParameterType.PARAMETER_INTEGER,
            lo=1024, hi=64 * 2**20)).value
        flush_period = p("flush_period", 0.25, descriptor(
            "longest time a received message stays in memory before it is written [s]",
            kind=ParameterType.PARAMETER_DOUBLE, lo=0.01, hi=1.0)).value
        self.run_id = p(contract.RUN_ID_PARAMETER, "", descriptor(
            "identity of the run: the /run/end report checked against is its run's "
            "('' = any)")).value

        self.foreign_log = ForeignLog(p("foreign_file", "", descriptor(
            "JSON file this node writes the foreign publishers it rejected into ('' = none)"
        )).value, self.get_fully_qualified_name())
        self.bag_dir = Path(output_dir) / (bag_name or default_bag_name())
        run_info = load_run_info_file(run_info_file) if run_info_file else None
        self.writer = BagWriter(self.bag_dir, run_info=run_info, chunk_size=chunk_size,
                                flush_period_s=flush_period)
        self._sim_time = self.get_parameter("use_sim_time").value
        self.failure: RecordingError | None = None
        self._recorded = []
        self._awaited = []
        self._end_report = None
        self._end_channel = None
        plant = full_name(self, contract.PLANT)
        self.sources = {self.resolve_topic_name(t.endpoint()): Source(
            self, self.resolve_topic_name(t.endpoint()), self.foreign_log, plant)
            for t in (contract.END_OF_RUN, contract.SCENARIO)}
        """The topics the recorder acts on, bound to the plant: the end report it checks the
        recording against, and the scenario (foreign messages are recorded, and named)."""
        end_topic = self.resolve_topic_name(contract.END_OF_RUN.endpoint())
        for topic in topics if topics is not None else contract_topics():
            name = self.resolve_topic_name(topic.name)
            channel = self.writer.add_topic(name, topic.type, [topic.qos])
            if name == end_topic:
                self._end_channel = channel
            qos = subscription_qos(topic.requested or topic.qos)
            callback = functools.partial(self._on_message, channel)
            if name in self.sources:
                callback = with_info(functools.partial(self._on_bound, self.sources[name],
                                                       channel))
            sub = self.create_subscription(
                message_class(topic.type), name, callback, qos, raw=True,
                event_callbacks=qos_events(self, name, as_qos(qos), "subscription", {}))
            self._recorded.append(sub)
            if topic.expect_publisher:
                self._awaited.append(sub)
        self._ready = self.create_publisher(
            message_class(contract.RECORDER_READY.type), contract.RECORDER_READY.endpoint(),
            contract.RECORDER_READY.qos.profile())
        self.create_timer(flush_period / 2, self._flush)
        self._started = time.monotonic()
        self._match_timer = self.create_timer(0.02, self._check_matched)
        self.incomplete: list[str] = []
        """Topics the end-of-run check found incomplete (:meth:`lost`), once it has run."""
        self.get_logger().info(
            f"recording {len(self._recorded)} topics into {self.writer.path}")

    def unmatched(self) -> list[str]:
        """Awaited topics whose subscription has matched fewer publishers than this node has
        discovered on the topic (of those that can match it: an incompatible one is logged, not
        waited for), or none has been discovered."""
        out = []
        for sub in self._awaited:
            infos = self.get_publishers_info_by_topic(sub.topic_name)
            needed = sum(can_match(e.qos_profile, sub.qos_profile) for e in infos) if infos else 1
            if sub.get_publisher_count() < needed:
                out.append(sub.topic_name)
        return out

    def _check_matched(self) -> None:
        missing = self.unmatched()
        if missing:
            if time.monotonic() - self._started > UNMATCHED_WARNING_S:
                self.get_logger().warning(
                    f"not yet matched with every publisher on {', '.join(missing)}",
                    throttle_duration_sec=5.0)
            return
        self._match_timer.cancel()
        counts = {sub.topic_name: sub.get_publisher_count() for sub in self._awaited}
        self._ready.publish(message_class(contract.RECORDER_READY.type)(data=json.dumps(counts)))
        self.get_logger().info(f"matched the publishers of all {len(self._awaited)} topics")

    def _diagnostics(self) -> list:
        counts = self.writer.counts
        ready = self._match_timer.is_canceled()
        if self.failure is not None:
            level, message = ERROR, str(self.failure)
        elif self.incomplete:
            level, message = ERROR, "recording incomplete: " + "; ".join(self.incomplete)
        elif not ready and time.monotonic() - self._started > UNMATCHED_WARNING_S:
            level = WARN
            message = f"not matched with every publisher on {len(self.unmatched())} topics yet"
        else:
            level, message = OK, "recording" if ready else "matching the publishers"
        return [self.diagnostics.status("recording", level, message, {
            "bag": str(self.writer.path), "topics": len(self._recorded), "ready": ready,
            "messages written": sum(counts.values()), "bytes written": self.writer.bytes_written,
            "lag (s)": self.writer.lag_s, "write errors": int(self.failure is not None),
            "end of run received": self._end_report is not None,
            "topics incomplete": len(self.incomplete)})]

    def final_report(self) -> None:
        """The last /diagnostics report, published and, while the bag is open, written into it
        (the recorder's own subscription would not receive it any more)."""
        msg = self.diagnostics.publish()
        if self.failure is None and contract.ROS_DIAGNOSTICS.name in self.writer.counts:
            try:
                self.writer.write(self.writer.channel(contract.ROS_DIAGNOSTICS.name),
                                  self._now_ns(), serialize_message(msg))
            except RecordingError as exc:
                self.failure = exc

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds if self._sim_time else time.time_ns()

    def _on_bound(self, source: Source, channel: int, data: bytes, info) -> None:
        """A message of a topic the recorder acts on: recorded; the end report of this run
        taken from the plant only."""
        if channel != self._end_channel:
            source.accept(info)
        elif self._own_end(data) and source.accept(info):
            self._end_report = data
        self._on_message(channel, data)

    def _on_message(self, channel: int, data: bytes) -> None:
        if self.failure is not None:
            return
        try:
            self.writer.write(channel, self._now_ns(), data)
        except RecordingError as exc:
            self.failure = exc

    def _flush(self) -> None:
        if self.failure is None:
            try:
                self.writer.flush_if_due()
            except RecordingError as exc:
                self.failure = exc

    def _own_end(self, data: bytes) -> bool:
        if not self.run_id:
            return True
        try:
            return json.loads(deserialize_message(data, String).data).get("run_id") == self.run_id
        except (ValueError, AttributeError, TypeError):
            return False

    def outside(self) -> list[str]:
        """Topics with more messages recorded than the plant's report counts (of outside
        publishers), one text each."""
        expected = self._expected()
        recorded = self.writer.counts
        return [f"{name}: {recorded[name] - n} more than the graph sent"
                for name, n in (expected or {}).items() if recorded.get(name, 0) > n]

    def _expected(self) -> dict | None:
        report = json.loads(deserialize_message(self._end_report, String).data)
        return {**report.get("received", {}), **report.get("published", {})}

    def lost(self) -> list[str]:
        """Topics with fewer messages recorded than the plant's end-of-run report counts as
        published or received (both by full topic name), one text each; [] without a report."""
        if self._end_report is None:
            return []
        try:
            expected = self._expected()
        except (ValueError, AttributeError, TypeError) as exc:
            return [f"the end-of-run report cannot be read: {exc}"]
        recorded = self.writer.counts
        return [f"{name}: {recorded[name]} messages recorded, {n} sent"
                for name, n in expected.items() if name in recorded and recorded[name] < n]

    def finish(self) -> dict:
        """Close the bag; returns its ``rosbag2_bagfile_information``."""
        return self.writer.close()


def run(args: list[str] | None = None, topics: list[RecordedTopic] | None = None) -> int:
    """Record until SIGINT/SIGTERM; the process exit code."""
    stop = []
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    node = None
    code = 1
    try:
        try:
            node = McapRecorder(topics)
        except (RecordingError, ValueError, LookupError) as exc:
            print(f"mcap_recorder: {exc}", file=sys.stderr)
            return code
        code = _record(node, stop)
        return code
    finally:
        exit_after_teardown_timeout(code)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def _record(node: McapRecorder, stop: list) -> int:
    """Spin until a signal (``stop``) or a failure, drain the queue, finish the bag; exit code."""
    executor = EventsExecutor()
    executor.add_node(node)
    while not stop and node.failure is None:
        executor.spin_once(timeout_sec=0.1)
    drain_until = time.monotonic() + 0.2
    while node.failure is None and time.monotonic() < drain_until:
        executor.spin_once(timeout_sec=0.02)
    if node.failure is not None:
        node.get_logger().error(str(node.failure))
        node.final_report()
        return 1
    lost = node.incomplete = node.lost()
    for text in lost:
        node.get_logger().error(f"recording incomplete: {text}")
    if not lost and node._end_report is not None:
        for text in node.outside():
            node.get_logger().warning(f"messages of outside publishers recorded: {text}")
    node.final_report()
    node.foreign_log.write()
    try:
        info = node.finish()
    except RecordingError as exc:
        node.get_logger().error(str(exc))
        return 1
    counts = ", ".join(f"{t['topic_metadata']['name']}={t['message_count']}"
                       for t in info["topics_with_message_count"])
    node.get_logger().info(f"recorded {info['message_count']} messages into "
                           f"{node.writer.path}: {counts}")
    return 1 if lost else 0


def main(args: list[str] | None = None) -> None:
    sys.exit(run(args))


if __name__ == "__main__":
    main()
