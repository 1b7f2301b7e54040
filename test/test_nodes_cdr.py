"""The CDR fast paths read and write exactly what rclpy's own serializer reads and writes."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from antislip_ros.nodes import cdr
from msg_defs import contract

RNG = np.random.default_rng(7)
FRAMES = ("", "a", "axle1", "axle12", "frame_of_seven", "ünïcode")


def _pressure(frame, t_ns, value):
    msg = FluidPressure()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
    msg.fluid_pressure, msg.variance = value, 0.25
    return msg


def _joint_state(names, t_ns, position, velocity, effort):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
    msg.header.frame_id = "f" * (t_ns % 5)
    msg.name = list(names)
    msg.position, msg.velocity, msg.effort = list(position), list(velocity), list(effort)
    return msg


@pytest.mark.parametrize("frame", FRAMES)
def test_read_pressure_equals_rclpy(frame):
    for _ in range(20):
        t_ns = int(RNG.integers(0, 10**12))
        value = float(RNG.normal() * 1e5)
        data = serialize_message(_pressure(frame, t_ns, value))
        assert cdr.read_pressure(data) == (t_ns, frame, value)


def test_read_pressure_of_big_endian_cdr():
    """The same message as CDR_BE: every field byte-swapped, padding as little endian had it."""
    data = bytearray(serialize_message(_pressure("axle3", 1_230_000_000, 2.5e5)))
    data[1] = 0
    data[4:8], data[8:12], data[12:16] = data[7:3:-1], data[11:7:-1], data[15:11:-1]
    data[28:36], data[36:44] = data[35:27:-1], data[43:35:-1]
    assert cdr.read_pressure(bytes(data)) == (1_230_000_000, "axle3", 2.5e5)


@pytest.mark.parametrize("n_names", [0, 1, 4, 30])
def test_read_vector_equals_rclpy(n_names):
    for trial in range(10):
        names = [f"n{'x' * (trial + i) }{i}" for i in range(n_names)]
        fields = [RNG.normal(size=RNG.choice([0, n_names])) for _ in range(3)]
        t_ns = int(RNG.integers(0, 10**12))
        got = cdr.read_vector(serialize_message(_joint_state(names, t_ns, *fields)))
        assert got.stamp_ns == t_ns and got.name == tuple(names)
        for field, want in zip(("position", "velocity", "effort"), fields, strict=True):
            np.testing.assert_array_equal(getattr(got, field), want)


def test_vector_reader_equals_read_vector_when_the_layout_changes():
    """A stream of states, of runs and names that change (some of equal size), big-endian too:
    the reader that keeps the last layout reads each as read_vector does, and refuses the same
    bad bytes."""
    reader = cdr.VectorReader()
    axles = list(contract.AXLE_NAMES)
    layouts = [(axles, "run-a"), (axles, "run-a"), (axles, "run-b"), (axles[::-1], "run-b"),
               (["wx1", "wx2", "wx3", "wx4"], "run-b"), (axles[:3], "run-b"), (axles, "run-a")]
    for names, frame in layouts:
        for size in (len(names), 0):
            for _ in range(2):
                msg = _joint_state(names, int(RNG.integers(0, 10**12)),
                                   *(RNG.normal(size=size) for _ in range(3)))
                msg.header.frame_id = frame
                data = serialize_message(msg)
                got, want = reader(data), cdr.read_vector(data)
                assert (got.stamp_ns, got.name, got.frame_id) == (want.stamp_ns, want.name,
                                                                   want.frame_id)
                for field in ("position", "velocity", "effort"):
                    np.testing.assert_array_equal(getattr(got, field), getattr(want, field))
    good = serialize_message(_joint_state(axles, 5, [1.0] * 4, [2.0] * 4, []))
    reader(good)
    for bad in (good[:-9], good[:-8] + b"\xff" * 8):
        with pytest.raises(ValueError):
            reader(bad)


def test_malformed_bytes_raise_value_error():
    good = serialize_message(_joint_state(contract.AXLE_NAMES, 5, [1.0] * 4, [2.0] * 4, []))
    for bad in (good[:20], good[:-9], b"\x00\x01\x00\x00" + b"\xff" * 40):
        with pytest.raises(ValueError):
            cdr.read_vector(bad)
    with pytest.raises(ValueError):
        cdr.read_pressure(serialize_message(_pressure("axle1", 5, 1.0))[:30])


def test_templates_publish_what_rclpy_would():
    from rosbags.typesys import Stores, get_typestore
    strict = get_typestore(Stores.ROS2_HUMBLE)  # refuses a byte past the end of a message
    names = contract.diagnostic_channels()
    vec = cdr.Template(_joint_state(names, 0, np.zeros(len(names)), [], []))
    pressure = cdr.Template(_pressure("axle2", 0, 0.0))
    clock = cdr.Template(Clock())
    for template, type_name in ((vec, "sensor_msgs/msg/JointState"),
                                (pressure, "sensor_msgs/msg/FluidPressure"),
                                (clock, "rosgraph_msgs/msg/Clock")):
        strict.deserialize_cdr(template.data(), type_name)
    for _ in range(20):
        t_ns = int(RNG.integers(0, 10**12))
        values = RNG.normal(size=len(names))
        vec.set_stamp(t_ns)
        vec.view("position")[:] = values
        got = deserialize_message(vec.data(), JointState)
        assert (got.header.stamp.sec * 10**9 + got.header.stamp.nanosec) == t_ns
        assert list(got.name) == list(names)
        np.testing.assert_array_equal(got.position, values)
        assert len(got.velocity) == 0 and len(got.effort) == 0

        pressure.set_stamp(t_ns)
        pressure.view("fluid_pressure")[0] = values[0]
        assert (deserialize_message(pressure.data(), FluidPressure)
                == _pressure("axle2", t_ns, values[0]))
        clock.set_stamp(t_ns)
        c = deserialize_message(clock.data(), Clock).clock
        assert c.sec * 10**9 + c.nanosec == t_ns


@pytest.mark.parametrize("frame", FRAMES)
def test_frame_id_of_any_message_with_a_header_equals_rclpys(frame):
    pressure = _pressure(frame, 12_345_678_901, 2.0e5)
    state = _joint_state(("a", "b"), 3, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    state.header.frame_id = frame
    for msg in (pressure, state):
        assert cdr.frame_id(serialize_message(msg)) == msg.header.frame_id == frame
    assert cdr.frame_id(b"\x00\x01\x00\x00\x01") is None
    assert cdr.frame_id(b"\x07\x07\x00\x00" + bytes(20)) is None
