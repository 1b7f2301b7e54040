"""A rosbag2-compatible bag writer: ``<dir>/<name>.mcap`` plus ``<dir>/metadata.yaml``.

The MCAP file has profile ``ros2``, ``ros2msg`` schemas built from the installed ``.msg`` files,
``cdr`` messages, channel metadata ``offered_qos_profiles`` and ``topic_type_hash``, a metadata
record ``rosbag2``/``serialized_metadata`` and the run description (record ``antislip_ros``).
Messages go into small uncompressed chunks that are also closed at least every
``flush_period_s``, so a killed writer leaves at most that much unreadable (see :mod:`.recover`).
Every I/O failure raises :class:`RecordingError` at once.
"""
from __future__ import annotations

import os
import shutil
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer

from . import metadata as md
from . import schemas

LIBRARY = "antislip_ros recording (python mcap)"
DEFAULT_CHUNK_SIZE = 32 * 1024
DEFAULT_FLUSH_PERIOD_S = 0.25
MIN_FREE_BYTES = 16 * 1024 * 1024


class RecordingError(RuntimeError):
    """The recording cannot be started or continued (path unwritable, disk full, ...)."""


def prepare_bag_dir(bag_dir: str | Path, min_free_bytes: int = MIN_FREE_BYTES) -> Path:
    """Create the (new or empty) bag directory and prove it writable, or raise RecordingError."""
    bag_dir = Path(bag_dir)
    try:
        if bag_dir.exists() and (not bag_dir.is_dir() or any(bag_dir.iterdir())):
            raise RecordingError(f"{bag_dir} exists and is not an empty directory; "
                                 f"choose a new bag name")
        bag_dir.mkdir(parents=True, exist_ok=True)
        probe = bag_dir / ".write_probe"
        with open(probe, "wb") as f:
            f.write(b"\0" * 4096)
            f.flush()
        probe.unlink()
        free = shutil.disk_usage(bag_dir).free
    except RecordingError:
        raise
    except OSError as exc:
        raise RecordingError(f"cannot record into {bag_dir}: {exc.strerror or exc}") from exc
    if free < min_free_bytes:
        raise RecordingError(f"cannot record into {bag_dir}: only {free / 2**20:.1f} MiB free, "
                             f"at least {min_free_bytes / 2**20:.0f} MiB needed")
    return bag_dir


class BagWriter:
    """Write one bag. Use :meth:`add_topic`, then :meth:`write`; :meth:`close` finishes it."""

    def __init__(self, bag_dir: str | Path, *, run_info: Mapping[str, str] | None = None,
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_period_s: float = DEFAULT_FLUSH_PERIOD_S,
                 min_free_bytes: int = MIN_FREE_BYTES):
        self.bag_dir = prepare_bag_dir(bag_dir, min_free_bytes)
        self.path = self.bag_dir / f"{self.bag_dir.name}.mcap"
        self.run_info = dict(run_info or {})
        self._flush_period = float(flush_period_s)
        self._stats = md.BagStats(file_name=self.path.name)
        self._channels: dict[str, int] = {}
        self._topic_of: dict[int, md.TopicRecord] = {}
        self._schemas: dict[str, int] = {}
        self._closed = False
        try:
            self._file = open(self.path, "xb")
            self._mcap = Writer(self._file, chunk_size=chunk_size,
                                compression=CompressionType.NONE, enable_data_crcs=True)
            self._mcap.start(profile=Profile.ROS2, library=LIBRARY)
            if self.run_info:
                self._mcap.add_metadata(md.RUN_INFO_RECORD, self.run_info)
            self._file.flush()
        except OSError as exc:
            raise RecordingError(f"cannot write {self.path}: {exc.strerror or exc}") from exc
        self._last_flush = time.monotonic()
        self._pending_since: float | None = None
        """Monotonic time of the oldest message written since the last flush."""

    # ---- topics ------------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, offered_qos: Iterable[Any]) -> int:
        """Register a topic (once) with its type and the publishers' offered QoS profiles."""
        if name in self._channels:
            raise ValueError(f"topic {name} is already registered")
        full = schemas.full_type_name(type_name)
        if full not in self._schemas:
            text = schemas.message_definition(full)
            self._schemas[full] = self._guard(
                self._mcap.register_schema, full, SchemaEncoding.ROS2, text.encode())
        record = md.TopicRecord(name=name, type=full,
                                offered_qos_profiles=[md.qos_entry(q) for q in offered_qos],
                                type_description_hash=schemas.type_hash(full))
        channel = self._guard(
            self._mcap.register_channel, name, MessageEncoding.CDR, self._schemas[full],
            {"offered_qos_profiles": md.qos_yaml(record.offered_qos_profiles),
             "topic_type_hash": record.type_description_hash})
        self._channels[name] = channel
        self._topic_of[channel] = record
        self._stats.topics.append(record)
        return channel

    def channel(self, name: str) -> int:
        return self._channels[name]

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return {t.name: t.message_count for t in self._stats.topics}

    # ---- messages ----------------------------------------------------------------------------
    def write(self, channel: int, log_time_ns: int, data: bytes,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized message; closes the open chunk if it is older than the period."""
        if self._closed:
            raise RecordingError(f"{self.path} is closed")
        record = self._topic_of[channel]
        self._guard(self._mcap.add_message, channel, log_time_ns, data,
                    log_time_ns if publish_time_ns is None else publish_time_ns)
        record.message_count += 1
        if self._pending_since is None:
            self._pending_since = time.monotonic()
        stats = self._stats
        if stats.start_ns is None:
            stats.start_ns = stats.end_ns = log_time_ns
        else:
            stats.start_ns = min(stats.start_ns, log_time_ns)
            stats.end_ns = max(stats.end_ns, log_time_ns)
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Flush if the last flush is older than ``flush_period_s`` (call it from a timer too)."""
        if time.monotonic() - self._last_flush >= self._flush_period:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and hand everything written to the operating system."""
        if self._closed:
            return
        self._guard(self._mcap.flush)
        self._last_flush = time.monotonic()
        self._pending_since = None

    @property
    def lag_s(self) -> float:
        """Wall time the oldest message not yet handed to the file has waited [s]; 0 if none."""
        since = self._pending_since
        return 0.0 if since is None or self._closed else time.monotonic() - since

    @property
    def bytes_written(self) -> int:
        """Bytes of the file handed to the operating system or buffered for it so far."""
        try:
            return self.path.stat().st_size if self._closed else self._file.tell()
        except (OSError, ValueError):
            return 0

    # ---- end ---------------------------------------------------------------------------------
    def information(self) -> dict:
        """The ``rosbag2_bagfile_information`` of what has been written so far."""
        return md.bag_information(self._stats, self.run_info)

    def close(self) -> dict:
        """Finish the MCAP file (summary, footer), write ``metadata.yaml``; returns its content."""
        if self._closed:
            return self.information()
        info = self.information()
        try:
            self._mcap.add_metadata(md.ROSBAG2_RECORD,
                                    {"serialized_metadata": md.dump_information(info)})
            self._mcap.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            md.write_metadata_yaml(self.bag_dir, info)
        except OSError as exc:
            raise RecordingError(f"cannot finish {self.path}: {exc.strerror or exc}") from exc
        finally:
            self._closed = True
        return info

    def _guard(self, fn, *args):
        try:
            return fn(*args)
        except OSError as exc:
            self._closed = True
            raise RecordingError(f"writing {self.path} failed: {exc.strerror or exc}; the "
                                 f"recording stops here; `antislip recover {self.bag_dir}` "
                                 f"makes the part written so far readable"
                                 ) from exc

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
