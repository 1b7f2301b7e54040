"""The step messages as serialized CDR: read on raw subscriptions, patched for raw publishing.

rclpy turns every received message into Python objects and every published one back; for the few
stamped messages a node handles each control step that costs more than the node's own work.
:func:`read_pressure` and :func:`read_vector` read a sensor_msgs/FluidPressure and a
sensor_msgs/JointState from the bytes of a raw subscription (:class:`VectorReader` the latter once
per layout); :class:`Template` holds a message
serialized once by rclpy and overwrites its stamp and numbers in place, for ``publish(bytes)``.
Classic CDR (XCDR1) of either byte order is read directly, any other encapsulation through rclpy's
deserializer. Alignment is counted from the end of the 4-byte encapsulation header.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import FluidPressure, JointState

from msg_defs.convert import NS_PER_S

_ORDER = {0: ">", 1: "<"}
"""Byte order of the representation identifiers CDR_BE (0x0000) and CDR_LE (0x0001)."""
_VECTOR_FIELDS = ("position", "velocity", "effort")


def _order(data) -> str | None:
    return _ORDER.get(data[1]) if len(data) >= 4 and data[0] == 0 else None


def _aligned(offset: int, size: int) -> int:
    return offset + (4 - offset) % size


def _string_end(data, order: str, offset: int) -> tuple[str, int]:
    """The CDR string at ``offset`` (4-aligned length with its NUL, bytes) and the offset after
    it."""
    (n,) = struct.unpack_from(order + "I", data, offset)
    end = offset + 4 + n
    if n < 1 or end > len(data):
        raise ValueError("string runs past the end")
    return bytes(data[offset + 4:end - 1]).decode(), end


def _header(data, order: str) -> tuple[int, str, int]:
    """(stamp [ns], frame_id, offset after the header)."""
    sec, nanosec = struct.unpack_from(order + "iI", data, 4)
    frame_id, end = _string_end(data, order, 12)
    return sec * NS_PER_S + nanosec, frame_id, end


def frame_id(data) -> str | None:
    """The ``header.frame_id`` of a serialized message that begins with a std_msgs/Header
    (None when the bytes are not one)."""
    order = _order(data)
    try:
        return _header(data, order)[1] if order else None
    except (struct.error, UnicodeDecodeError, ValueError):
        return None


def _pressure_offset(data, order: str) -> tuple[int, str, int]:
    t_ns, frame_id, end = _header(data, order)
    return t_ns, frame_id, _aligned(end, 8)


def read_pressure(data) -> tuple[int, str, float]:
    """(stamp [ns], frame_id, fluid_pressure) of a serialized sensor_msgs/FluidPressure.
    Raises ValueError on bytes that are not one."""
    order = _order(data)
    try:
        if order is None:
            msg = deserialize_message(bytes(data), FluidPressure)
            stamp = msg.header.stamp
            return stamp.sec * NS_PER_S + stamp.nanosec, msg.header.frame_id, msg.fluid_pressure
        t_ns, frame_id, offset = _pressure_offset(data, order)
        return t_ns, frame_id, struct.unpack_from(order + "d", data, offset)[0]
    except (struct.error, UnicodeDecodeError, RuntimeError) as exc:
        raise ValueError(f"not a serialized FluidPressure: {exc}") from None


@dataclass(frozen=True)
class Vector:
    """A decoded sensor_msgs/JointState: ``stamp_ns``, ``name``, the three float64 arrays
    (read-only views of the received bytes) and ``header.frame_id``."""

    stamp_ns: int
    name: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    frame_id: str = ""


def _vector_layout(data, order: str):
    """(stamp [ns], names, {field: (offset, count)}, end offset, frame_id) of a serialized
    JointState."""
    t_ns, frame_id, offset = _header(data, order)
    offset = _aligned(offset, 4)
    (count,) = struct.unpack_from(order + "I", data, offset)
    offset += 4
    names = []
    for _ in range(count):
        name, offset = _string_end(data, order, _aligned(offset, 4))
        names.append(name)
    fields = {}
    for field in _VECTOR_FIELDS:
        offset = _aligned(offset, 4)
        (n,) = struct.unpack_from(order + "I", data, offset)
        offset = _aligned(offset + 4, 8) if n else offset + 4
        if offset + 8 * n > len(data):
            raise ValueError(f"{field} runs past the end")
        fields[field] = (offset, n)
        offset += 8 * n
    return t_ns, tuple(names), fields, offset, frame_id


def read_vector(data) -> Vector:
    """A serialized sensor_msgs/JointState as :class:`Vector`. Raises ValueError on bytes that
    are not one."""
    order = _order(data)
    try:
        if order is None:
            msg = deserialize_message(bytes(data), JointState)
            stamp = msg.header.stamp
            return Vector(stamp.sec * NS_PER_S + stamp.nanosec, tuple(msg.name),
                          *(np.asarray(getattr(msg, f), dtype=float) for f in _VECTOR_FIELDS),
                          msg.header.frame_id)
        t_ns, names, fields, _, frame_id = _vector_layout(data, order)
        dtype = np.dtype(order + "f8")
        return Vector(t_ns, names, *(np.frombuffer(data, dtype, n, offset)
                                     for offset, n in fields.values()), frame_id)
    except (struct.error, UnicodeDecodeError, RuntimeError) as exc:
        raise ValueError(f"not a serialized JointState: {exc}") from None


class VectorReader:
    """:func:`read_vector` for a stream of one topic's messages: one whose bytes besides the stamp
    and the numbers (encapsulation, frame_id, names, sizes) equal the previous message's is read
    with the previous layout, without parsing its strings again."""

    def __init__(self):
        self.size = -1
        self.skeleton: list[tuple[int, int, bytes]] = []
        self.fields: tuple[tuple[int, int], ...] = ()
        self.names: tuple[str, ...] = ()
        self.frame_id = ""
        self.order = "<"

    def __call__(self, data) -> Vector:
        if len(data) == self.size and all(data[a:b] == ref for a, b, ref in self.skeleton):
            sec, nanosec = struct.unpack_from(self.order + "iI", data, 4)
            dtype = np.dtype(self.order + "f8")
            return Vector(sec * NS_PER_S + nanosec, self.names,
                          *(np.frombuffer(data, dtype, n, offset) for offset, n in self.fields),
                          self.frame_id)
        vector = read_vector(data)
        order = _order(data)
        if order is not None:
            self._learn(data, order)
        return vector

    def _learn(self, data, order: str) -> None:
        _, self.names, fields, end, self.frame_id = _vector_layout(data, order)
        self.fields = tuple(fields.values())
        cuts = [(0, 4), (12, self.fields[0][0])]
        for (offset, n), (following, _) in zip(self.fields, [*self.fields[1:], (end, 0)],
                                                strict=True):
            cuts.append((offset + 8 * n, following))
        cuts.append((end, len(data)))
        self.skeleton = [(a, b, bytes(data[a:b])) for a, b in cuts if b > a]
        self.order, self.size = order, len(data)


class Template:
    """A FluidPressure, JointState or rosgraph_msgs/Clock serialized once; :meth:`set_stamp` and
    the writable float64 views of :meth:`view` change it in place, :meth:`data` is what to publish.
    The message's strings and sizes stay as they were when it was built. rclpy's serializer may
    leave bytes past the end of the message in its buffer; they are cut off (a strict reader such
    as rosbags refuses them)."""

    def __init__(self, msg):
        self.buf = bytearray(serialize_message(msg))
        order = _order(self.buf)
        if order is None:
            raise ValueError("rclpy serialized to an encapsulation other than classic CDR")
        self._stamp = struct.Struct(order + "iI")
        dtype = np.dtype(order + "f8")
        if isinstance(msg, JointState):
            _, _, fields, end, _ = _vector_layout(self.buf, order)
        elif isinstance(msg, FluidPressure):
            offset = _pressure_offset(self.buf, order)[2]
            fields, end = {"fluid_pressure": (offset, 1), "variance": (offset + 8, 1)}, offset + 16
        elif hasattr(msg, "clock"):
            fields, end = {}, 12
        else:
            raise TypeError(f"no template for {type(msg).__name__}")
        del self.buf[end:]
        self._views = {f: np.frombuffer(self.buf, dtype, n, offset)
                       for f, (offset, n) in fields.items()}

    def view(self, field: str) -> np.ndarray:
        """Writable float64 view of ``field`` (``fluid_pressure`` has one element)."""
        return self._views[field]

    def set_stamp(self, t_ns: int) -> None:
        """``header.stamp`` (or ``clock``) = ``t_ns`` integer nanoseconds."""
        self._stamp.pack_into(self.buf, 4, *divmod(t_ns, NS_PER_S))

    def data(self) -> bytes:
        return bytes(self.buf)
