"""Recordings are rosbag2-compatible MCAP bags that other readers decode to what was published."""
from __future__ import annotations

import json
import resource
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys import Stores, get_typestore

import timeouts
from antislip_ros.recording import BagWriter, RecordingError, decode_run_info, run_info, schemas
from antislip_ros.recording.metadata import qos_entry
from antislip_ros.recording.recover import recover
from recording_helpers import REPO, go, start_publisher, start_recorder, wait_for_line

QOS = {"history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile"}


def test_schema_is_the_msg_text_with_each_dependency_once():
    text = schemas.message_definition("sensor_msgs/msg/JointState")
    root = (Path(sys.prefix) / "share/sensor_msgs/msg/JointState.msg").read_text()
    assert text.startswith(root)
    parts = text.split("\n" + "=" * 80 + "\n")
    assert [p.splitlines()[0] for p in parts[1:]] == ["MSG: std_msgs/Header",
                                                      "MSG: builtin_interfaces/Time"]
    event = schemas.message_definition("rcl_interfaces/msg/ParameterEvent")
    for dep in ("builtin_interfaces/Time", "rcl_interfaces/Parameter",
                "rcl_interfaces/ParameterValue"):
        assert event.count(f"MSG: {dep}\n") == 1


def test_type_hash_equals_an_independent_computation():
    store = get_typestore(Stores.ROS2_KILTED)
    for name in ("std_msgs/msg/Float64", "sensor_msgs/msg/FluidPressure",
                 "sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock"):
        assert schemas.type_hash(name) == store.hash_rihs01(name)


def test_unknown_type_is_a_clear_error():
    with pytest.raises(LookupError, match="nosuch_msgs/msg/Thing.msg"):
        schemas.message_definition("nosuch_msgs/msg/Thing")


STORE = get_typestore(Stores.ROS2_KILTED)


def _stream_messages(path: Path) -> list:
    """Messages mcap's StreamReader yields before the file ends or breaks off (a file cut inside
    a record's fixed-size fields ends in ``struct.error``, elsewhere in ``EndOfFile``)."""
    out = []
    try:
        for record in StreamReader(str(path)).records:
            if isinstance(record, Message):
                out.append(record)
    except (EndOfFile, struct.error):
        pass
    return out


def _float64(x: float):
    return STORE.types["std_msgs/msg/Float64"](data=x)


def _cdr(msg) -> bytes:
    # rosbags' serializer: canonical CDR as DDS delivers it (rclpy.serialization pads the end)
    return bytes(STORE.serialize_cdr(msg, msg.__msgtype__))


def _write_sample_bag(bag: Path, n: int = 50, info=None) -> list:
    """A bag of two topics; the messages written, in order."""
    T = STORE.types
    sent = []
    with BagWriter(bag, run_info=info) as w:
        ca = w.add_topic("/a", "std_msgs/msg/Float64", [QOS])
        cj = w.add_topic("/wheels", "sensor_msgs/msg/JointState",
                         [dict(QOS, durability="transient_local", depth=1)])
        for i in range(n):
            t = 1_700_000_000_000_000_000 + i * 10_000_000
            a = _float64(0.1 * i)
            j = T["sensor_msgs/msg/JointState"](
                header=T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=7), frame_id="bogie1"),
                name=["axle1", "axle2"], position=np.zeros(0), velocity=np.array([30.0 - i, 31.0]),
                effort=np.zeros(0))
            w.write(ca, t, _cdr(a))
            w.write(cj, t + 1, _cdr(j))
            sent += [("/a", t, a), ("/wheels", t + 1, j)]
    return sent


def test_bag_reads_back_with_rosbags_and_mcap_ros2(tmp_path):
    bag = tmp_path / "sample"
    sent = _write_sample_bag(bag)
    with Reader(bag) as r:
        assert r.message_count == len(sent)
        conns = {c.topic: c for c in r.connections}
        assert conns["/wheels"].msgtype == "sensor_msgs/msg/JointState"
        qos = conns["/wheels"].ext.offered_qos_profiles[0]
        assert (qos.durability.name, qos.depth) == ("TRANSIENT_LOCAL", 1)
        assert conns["/a"].digest == schemas.type_hash("std_msgs/msg/Float64")
    with AnyReader([bag]) as r:  # decodes with the definitions stored in the bag
        got = [(c.topic, t, r.deserialize(raw, c.msgtype)) for c, t, raw in r.messages()]
    assert [(tp, t) for tp, t, _ in got] == [(tp, t) for tp, t, _ in sent]
    for (_, _, mine), (_, _, theirs) in zip(sent, got, strict=True):
        if mine.__msgtype__ == "std_msgs/msg/Float64":
            assert theirs.data == mine.data
        else:
            assert list(theirs.velocity) == list(mine.velocity)
            assert theirs.name == mine.name
            assert theirs.header.stamp.sec == mine.header.stamp.sec
            assert theirs.header.frame_id == "bogie1"
    with open(bag / "sample.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        decoded = [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages()]
        summary = reader.get_summary()
    assert header.profile == "ros2"
    for ch in summary.channels.values():
        assert summary.schemas[ch.schema_id].encoding == "ros2msg"
        assert ch.message_encoding == "cdr"
        assert yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]["reliability"] == "reliable"
        assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
    assert [d.data for tp, _, d in decoded if tp == "/a"] == [m.data for tp, _, m in sent
                                                               if tp == "/a"]


def test_metadata_yaml_lists_what_was_written(tmp_path):
    bag = tmp_path / "sample"
    sent = _write_sample_bag(bag, n=20)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["message_count"] == len(sent)
    assert {t["topic_metadata"]["name"]: t["message_count"]
            for t in info["topics_with_message_count"]} == {"/a": 20, "/wheels": 20}
    assert info["starting_time"]["nanoseconds_since_epoch"] == sent[0][1]
    assert info["duration"]["nanoseconds"] == sent[-1][1] - sent[0][1]
    assert info["relative_file_paths"] == ["sample.mcap"] == [f["path"] for f in info["files"]]
    with open(bag / "sample.mcap", "rb") as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert yaml.safe_load(records["rosbag2"]["serialized_metadata"]) == info


def test_qos_entry_of_an_rclpy_profile():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: PLC0415
    entry = qos_entry(QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL))
    assert entry["history"] == "keep_last" and entry["depth"] == 5
    assert entry["reliability"] == "best_effort" and entry["durability"] == "transient_local"
    assert entry["deadline"] == {"sec": 9223372036, "nsec": 854775807}


def test_run_description_survives_the_recording(tmp_path):
    from antislip_ros.core.scenario import Scenario, load_scenario
    scenario = load_scenario(None).replace(run={"seed": 17})
    bag = tmp_path / "run"
    _write_sample_bag(bag, n=2, info=run_info(scenario.flat(), strategy=scenario.strategy,
                                              seed=17, mode="lockstep"))
    with open(bag / "run.mcap", "rb") as f:
        record = {m.name: m.metadata for m in make_reader(f).iter_metadata()}["antislip_ros"]
    stored = decode_run_info(record)
    assert stored["seed"] == 17 and stored["mode"] == "lockstep"
    assert Scenario.from_flat(stored["scenario"]) == scenario
    custom = yaml.safe_load((bag / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["custom_data"]
    assert json.loads(custom["scenario"]) == json.loads(record["scenario"])


def test_unwritable_or_used_path_fails_before_recording(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(RecordingError, match="cannot record into"):
        BagWriter(blocker / "bag")
    used = tmp_path / "used"
    used.mkdir()
    (used / "old.mcap").write_text("x")
    with pytest.raises(RecordingError, match="not an empty directory"):
        BagWriter(used)
    with pytest.raises(RecordingError, match="MiB free"):
        BagWriter(tmp_path / "big", min_free_bytes=2**62)


FILL_DISK = textwrap.dedent("""
    import resource, signal, sys
    from antislip_ros.recording import BagWriter, RecordingError
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
    w = BagWriter(sys.argv[1], min_free_bytes=0)
    c = w.add_topic("/a", "std_msgs/msg/Float64", [{QOS!r}])
    for i in range(100_000):
        try:
            w.write(c, i, b"\\0\\1\\0\\0" + bytes(8))
        except RecordingError as exc:
            print("stopped at", i, "|", exc)
            sys.exit(3)
    sys.exit(0)
""").replace("{QOS!r}", repr(QOS))


def test_full_disk_stops_the_recording_at_once(ros_env, tmp_path):
    bag = tmp_path / "full"
    proc = subprocess.run([sys.executable, "-c", FILL_DISK, str(bag)], env=ros_env,
                          cwd=REPO, capture_output=True, text=True, timeout=timeouts.COMMAND)
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "File too large" in proc.stdout and "recording stops here" in proc.stdout
    written = int(proc.stdout.split()[2])
    # each message takes at least 43 bytes (record) and at most 100 (with its index entry):
    # it stopped at the limit, give or take one open chunk, not at the end of the loop
    assert 200_000 / 100 < written < (200_000 + 32 * 1024) / 43
    found = _stream_messages(bag / "full.mcap")
    assert 0 < len(found) <= written


def test_recorder_node_records_every_message_published(ros_env, tmp_path):
    rec = start_recorder(tmp_path, "node", ros_env)
    pub = start_publisher(200, 0.002, ros_env)
    try:
        wait_for_line(rec, "matched the publishers")
        wait_for_line(pub, "matched")
        go(pub)
        out, _ = pub.communicate(timeout=timeouts.RUN)
        assert pub.returncode == 0, out
    finally:
        rec.send_signal(signal.SIGINT)
        log, _ = rec.communicate(timeout=timeouts.EXIT)
    assert rec.returncode == 0, log
    bag = tmp_path / "node"
    with Reader(bag) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in r.connections}
    assert counts == {"/a": 200, "/p": 200, "/latched": 1}
    assert qos["/latched"].durability.name == "TRANSIENT_LOCAL"
    with AnyReader([bag]) as r:
        values = {}
        for c, _, raw in r.messages():
            values.setdefault(c.topic, []).append(r.deserialize(raw, c.msgtype))
    assert [m.data for m in values["/a"]] == [0.25 * i for i in range(200)]
    assert [m.fluid_pressure for m in values["/p"]] == [1.0e5 + i for i in range(200)]
    assert values["/p"][123].header.stamp.sec == 1
    assert values["/p"][123].header.stamp.nanosec == 230_000_000
    assert values["/p"][5].header.frame_id == "axle2"
    assert values["/latched"][0].data == "scenario-42"


def _file_size_limit():
    # in the recorder's process: files may not grow beyond 300 kB ("disk full")
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))


def test_recorder_exits_at_once_when_the_disk_fills(ros_env, tmp_path):
    rec = start_recorder(tmp_path, "full", ros_env, preexec_fn=_file_size_limit)
    pub = start_publisher(5000, 0.0005, ros_env)
    try:
        wait_for_line(rec, "matched the publishers")
        wait_for_line(pub, "matched")
        go(pub)
        log, _ = rec.communicate(timeout=timeouts.RUN)
        exited_ns = time.time_ns()
    finally:
        pub.kill()
        out, _ = pub.communicate()
    assert rec.returncode == 1, log
    assert "File too large; the recording stops here" in log
    # it stopped while the messages came in: the publisher, which prints its count and the
    # time every 100 messages, had not sent all 5000 when the recorder had exited (on the
    # machine's clock, not a wall-time limit that a loaded machine could miss)
    counts = [int(count) for _, count, stamp in
              (line.split() for line in out.splitlines() if line.startswith("published "))
              if int(stamp) < exited_ns]
    assert max(counts, default=0) < 5000, out[-2000:]


def test_recorder_refuses_an_unwritable_path(ros_env, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    rec = start_recorder(blocker, "bag", ros_env)
    log, _ = rec.communicate(timeout=timeouts.COMMAND)
    assert rec.returncode == 1
    assert f"cannot record into {blocker / 'bag'}" in log


def test_sigkill_loses_at_most_the_last_second_and_recover_repairs(ros_env, tmp_path):
    rec = start_recorder(tmp_path, "killed", ros_env)
    pub = start_publisher(3000, 0.001, ros_env)
    try:
        wait_for_line(rec, "matched the publishers")
        wait_for_line(pub, "matched")
        go(pub)
        lines = wait_for_line(pub, "published 1500", timeout=timeouts.RUN)
        killed_ns = time.time_ns()
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=timeouts.EXIT)
    finally:
        pub.kill()
        pub.communicate()
    assert "published 1500" in lines[-1]
    mcap_path = tmp_path / "killed" / "killed.mcap"
    assert not (tmp_path / "killed" / "metadata.yaml").exists()
    with pytest.raises(ReaderError):
        Reader(mcap_path).open()  # no footer: rosbags refuses the file as it is
    found = _stream_messages(mcap_path)
    assert found, "nothing readable after SIGKILL"
    last_ns = max(m.log_time for m in found)
    assert killed_ns - last_ns < 1_000_000_000
    info = recover(tmp_path / "killed")
    assert info["message_count"] == len(found)
    with Reader(tmp_path / "killed") as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        assert r.message_count == len(found)
    with AnyReader([tmp_path / "killed"]) as r:
        a = [r.deserialize(raw, c.msgtype).data for c, _, raw in r.messages()
             if c.topic == "/a"]
    assert a == [0.25 * i for i in range(len(a))]  # nothing missing before the cut
    assert counts["/a"] == len(a) >= 1000


def test_recover_leaves_a_complete_bag_as_it_is(tmp_path):
    bag = tmp_path / "whole"
    _write_sample_bag(bag, n=5)
    before = (bag / "whole.mcap").read_bytes()
    assert recover(bag)["message_count"] == 10
    assert (bag / "whole.mcap").read_bytes() == before


def test_recover_a_file_cut_mid_chunk(tmp_path):
    bag = tmp_path / "cut"
    with BagWriter(bag, chunk_size=2048) as w:
        c = w.add_topic("/a", "std_msgs/msg/Float64", [QOS])
        for i in range(2000):
            w.write(c, 10_000 + i, _cdr(_float64(float(i))))
    path = bag / "cut.mcap"
    data = path.read_bytes()
    cut = len(data) // 2 + 13
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    # log times are 10_000 + i: the messages of the chunks that end before the cut survive
    expected = sum(c.message_end_time - c.message_start_time + 1 for c in chunks
                   if c.chunk_start_offset + c.chunk_length <= cut)
    assert 0 < expected < 2000
    path.write_bytes(data[:cut])
    (bag / "metadata.yaml").unlink()
    info = recover(bag)
    n = info["message_count"]
    assert n == expected
    with AnyReader([bag]) as r:
        assert [r.deserialize(raw, c.msgtype).data for c, _, raw in r.messages()] == \
            [float(i) for i in range(n)]


def test_sigterm_finishes_the_bag(ros_env, tmp_path):
    rec = start_recorder(tmp_path, "term", ros_env)
    wait_for_line(rec, "recording 3 topics")
    rec.send_signal(signal.SIGTERM)
    log, _ = rec.communicate(timeout=timeouts.EXIT)
    assert rec.returncode == 0, log
    with Reader(tmp_path / "term") as r:
        assert sorted(c.topic for c in r.connections) == ["/a", "/latched", "/p"]
        assert r.message_count == 0
