"""``antislip replay BAG``: republish a recording with its original timing, as ``ros2 bag play``.

Every recorded topic (or those of ``--topics``) is published with its recorded type and offered
QoS (reliability, durability, depth), as the serialized bytes that were recorded: a receiver gets
exactly what the original publisher sent. ``/clock`` is republished as recorded, so nodes with
``use_sim_time`` follow the recorded simulation time; that is how a controller, real hardware
included, is exercised open-loop against recorded plant data.

Timing: ``--timing log`` (default) keeps the recorded receive-time spacing, like ``ros2 bag play``;
``--timing sim`` paces by the recorded ``/clock`` instead, so one simulated second takes one wall
second (a lock-step run, recorded faster or slower than real time, is replayed in real time).
``--rate`` scales either. ``/rosout`` and ``/parameter_events`` are only replayed when named in
``--topics``.

A recording that cannot be read (damaged or foreign ``metadata.yaml`` or MCAP, a message type
this ROS environment has no Python class for) ends the replay with one line on stderr and exit
code 1, as ``antislip report`` does.
"""
from __future__ import annotations

import argparse
import itertools
import sys
import time

from rosbags.typesys import Stores, get_typestore

from msg_defs import contract
from msg_defs.convert import NS_PER_S, message_class, stamp_to_ns

from .bag_reader import BagError, bag_dir, messages, open_reader

CLOCK = "/clock"
NOT_REPLAYED_BY_DEFAULT = ("/rosout", "/parameter_events")
_LEAD_S = 0.0005  # sleep until this close to a deadline, then spin


def add_replay_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="bag directory (or its .mcap file)")
    parser.add_argument("--rate", type=float, default=1.0,
                        help="playback speed factor (default 1.0)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC",
                        help="replay only these topics (default: all but /rosout and "
                             "/parameter_events)")
    parser.add_argument("--timing", choices=("log", "sim"), default="log",
                        help="pace by the recorded receive times (log, as ros2 bag play) or by "
                             "the recorded /clock (sim)")
    parser.add_argument("--delay", type=float, default=1.0,
                        help="wall time to wait for subscribers to be discovered before the "
                             "first message [s] (default 1.0)")
    parser.add_argument("--wait-subscribers", type=float, default=0.0, metavar="S",
                        help="first wait up to S seconds until every replayed topic has a "
                             "subscriber (default 0: do not wait)")


def _clock_ns(raw: bytes, store) -> int:
    stamp = store.deserialize_cdr(raw, "rosgraph_msgs/msg/Clock").clock
    return stamp_to_ns(stamp)


def schedule(messages, rate: float, timing: str, store=None):
    """``(offset_s, topic, raw)`` for ``(topic, log_time_ns, raw)`` in log order: the wall-time
    offset from the start at which each message is due."""
    store = store or get_typestore(Stores.ROS2_KILTED)
    origin = None
    sim_now = None
    for topic, log_ns, raw in messages:
        if timing == "sim":
            if topic == CLOCK:
                sim_now = _clock_ns(raw, store)
            stamp = sim_now
        else:
            stamp = log_ns
        if stamp is None:  # before the first /clock: due at once
            yield 0.0, topic, raw
            continue
        if origin is None:
            origin = stamp
        yield max(0.0, (stamp - origin) / NS_PER_S / rate), topic, raw


def _qos(profiles):
    from rclpy.qos import (  # noqa: PLC0415
        DurabilityPolicy,
        HistoryPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10)
    if profiles:
        p = profiles[0]
        if p.reliability.name in ("RELIABLE", "BEST_EFFORT"):
            qos.reliability = ReliabilityPolicy[p.reliability.name]
        if p.durability.name in ("VOLATILE", "TRANSIENT_LOCAL"):
            qos.durability = DurabilityPolicy[p.durability.name]
        if p.history.name == "KEEP_LAST" and p.depth > 0:
            qos.depth = p.depth
    return qos


def _wait_for_subscribers(pubs: dict, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end and any(p.get_subscription_count() < 1 for p in pubs.values()):
        time.sleep(0.01)
    missing = sorted(t for t, p in pubs.items() if p.get_subscription_count() < 1)
    if timeout > 0 and missing:
        print(f"replay: no subscriber after {timeout:g} s on {', '.join(missing)}; "
              "replaying anyway")


def run_replay(args: argparse.Namespace) -> int:
    """Replay ``args.bag``; returns the exit code."""
    if not args.rate > 0:
        print(f"replay: --rate must be positive, got {args.rate}")
        return 2
    try:
        directory = bag_dir(args.bag)
        reader = open_reader(directory)
    except BagError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 1
    try:
        wanted = set(args.topics) if args.topics else {
            c.topic for c in reader.connections if c.topic not in NOT_REPLAYED_BY_DEFAULT}
        unknown = sorted(wanted - {c.topic for c in reader.connections})
        if unknown:
            print(f"replay: not in {directory}: {', '.join(unknown)}")
            return 1
        classes = {}
        for conn in reader.connections:
            if conn.topic in wanted and conn.topic not in classes:
                try:
                    classes[conn.topic] = message_class(conn.msgtype)
                except (ImportError, AttributeError, ValueError):
                    print(f"replay: {directory}: topic {conn.topic} has type {conn.msgtype}, "
                          "which this ROS environment does not provide", file=sys.stderr)
                    return 1
        return _publish(args, directory, reader, wanted, classes)
    finally:
        reader.close()


def _publish(args, directory, reader, wanted, classes) -> int:
    """Publish the ``wanted`` topics of the open ``reader``; returns the exit code."""
    import rclpy  # noqa: PLC0415  (the report and this module's schedule need no rclpy)
    from rclpy.duration import Duration  # noqa: PLC0415
    from rclpy.signals import SignalHandlerOptions  # noqa: PLC0415

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("antislip_replay")
    published: dict[str, int] = {}
    try:
        pubs = {}
        for conn in reader.connections:
            if conn.topic in wanted and conn.topic not in pubs:
                pubs[conn.topic] = node.create_publisher(
                    classes[conn.topic], conn.topic, _qos(conn.ext.offered_qos_profiles))
        timed = [c for c in reader.connections
                 if c.topic in wanted or (args.timing == "sim" and c.topic == CLOCK)]
        stream = ((c.topic, t, raw) for c, t, raw in messages(reader, directory, timed))
        _wait_for_subscribers(pubs, args.wait_subscribers)
        time.sleep(max(0.0, args.delay))
        due = schedule(stream, args.rate, args.timing)
        first = next(due, None)  # the bag is open and the first message read before the clock
        start = time.monotonic()
        for offset, topic, raw in itertools.chain([first] if first else [], due):
            wait = start + offset - time.monotonic()
            if wait > _LEAD_S:
                time.sleep(wait - _LEAD_S)
            while time.monotonic() < start + offset:
                pass
            if topic in pubs:
                pubs[topic].publish(bytes(raw))
                published[topic] = published.get(topic, 0) + 1
        for pub in pubs.values():
            pub.wait_for_all_acked(Duration(seconds=contract.FINAL_ACK_TIMEOUT_S))
        elapsed = time.monotonic() - start
    except BagError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("replay: interrupted")
        return 130
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    total = sum(published.values())
    print(f"replayed {total} messages of {len(published)} topics from {directory} in "
          f"{elapsed:.2f} s: " + ", ".join(f"{k}={v}" for k, v in sorted(published.items())))
    return 0
