"""Read a recording with the ``rosbags`` library alone (no rclpy): decoded messages per topic and
the run description stored in it."""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from antislip_ros.recording.metadata import RUN_INFO_RECORD, decode_run_info
from antislip_ros.recording.recover import mcap_file


class BagError(RuntimeError):
    """A recording cannot be read."""


@dataclass
class Recording:
    """Messages of a bag, decoded, in log-time order per topic: ``(log_time_ns, message)``."""

    path: Path
    run_info: dict[str, Any]
    types: dict[str, str]
    messages: dict[str, list[tuple[int, Any]]] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.path.name

    def topic(self, name: str) -> list[Any]:
        """The messages of topic ``name`` (empty if it was not recorded)."""
        return [m for _, m in self.messages.get(name, [])]


def bag_dir(path: str | Path) -> Path:
    """The bag directory of ``path`` (a bag directory, its ``.mcap`` or ``metadata.yaml``)."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such recording")
    directory = path if path.is_dir() else path.parent
    if not (directory / "metadata.yaml").is_file():
        raise BagError(f"{directory}: no metadata.yaml; if the recording was cut, run "
                       f"`python -m antislip_ros.recording.recover {directory}` first")
    return directory


def read_run_info(path: str | Path) -> dict[str, Any]:
    """The run description (scenario flat dict, strategy, seed, ...) stored in the bag."""
    with open(mcap_file(bag_dir(path)), "rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == RUN_INFO_RECORD:
                return decode_run_info(record.metadata)
    return {}


def read(path: str | Path, topics: Iterable[str] | None = None) -> Recording:
    """Decode the bag at ``path`` (only ``topics`` if given) with its stored definitions."""
    directory = bag_dir(path)
    wanted = None if topics is None else set(topics)
    try:
        with AnyReader([directory]) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            rec = Recording(directory, read_run_info(directory), types)
            for conn, stamp, raw in reader.messages(connections=conns):
                rec.messages.setdefault(conn.topic, []).append(
                    (stamp, reader.deserialize(raw, conn.msgtype)))
    except Exception as exc:  # rosbags raises several unrelated types for a damaged bag
        raise BagError(f"{directory}: cannot read: {exc}") from exc
    return rec
