"""Make a cut recording (writer killed, disk full) complete again.

Reads the ``.mcap`` record by record with mcap's ``StreamReader`` up to the first damaged or
missing byte, then rewrites what was read (schemas, channels with their metadata, messages,
metadata records) as a complete MCAP file with summary and footer, and writes ``metadata.yaml``.
A file that does not start with the MCAP magic and header record is not an MCAP recording: it is
refused (:class:`NotMcapError`) and left untouched.

    antislip recover BAG_DIR_OR_MCAP    (or python -m antislip_ros.recording.recover ...)
"""
from __future__ import annotations

import argparse
import os
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import Profile
from mcap.writer import CompressionType, Writer

from . import metadata as md
from .bag_writer import DEFAULT_CHUNK_SIZE, LIBRARY

MAGIC = b"\x89MCAP0\r\n"
"""The eight bytes every MCAP file starts with."""


class NotMcapError(ValueError):
    """The file is not an MCAP recording (no magic, or no readable header record)."""


@dataclass
class Salvage:
    """What a streaming read of a (possibly cut) MCAP file yielded."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    complete: bool = False
    error: str = ""
    header: bool = False


def mcap_file(path: str | Path) -> Path:
    """The ``.mcap`` file of a bag directory (or the file itself)."""
    path = Path(path)
    if path.is_dir():
        found = sorted(path.glob("*.mcap"))
        if len(found) != 1:
            raise FileNotFoundError(f"{path}: expected exactly one .mcap file, found {len(found)}")
        return found[0]
    return path


def salvage(path: str | Path) -> Salvage:
    """Stream-read every intact record of the file at ``path``; a :class:`NotMcapError` if it
    does not start with the MCAP magic and a readable header record."""
    out = Salvage()
    src = mcap_file(path)
    with open(src, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise NotMcapError(f"{src}: not an MCAP file (no MCAP magic at its start); "
                               "left untouched")
        f.seek(0)
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Schema):
                    out.schemas[record.id] = record
                elif isinstance(record, Channel):
                    out.channels[record.id] = record
                elif isinstance(record, Message):
                    out.messages.append(record)
                elif isinstance(record, Metadata):
                    out.metadata.append(record)
                elif isinstance(record, Header):
                    out.header = True
                elif isinstance(record, Footer):
                    out.complete = True
        except (McapError, struct.error, ValueError, EOFError) as exc:
            out.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    if not out.header:
        raise NotMcapError(f"{src}: not a readable MCAP file (no header record after the magic"
                           f"{': ' + out.error if out.error else ''}); left untouched")
    return out


def _topics(found: Salvage) -> dict[int, md.TopicRecord]:
    topics = {}
    for cid, ch in found.channels.items():
        qos = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "") or "[]") or []
        topics[cid] = md.TopicRecord(name=ch.topic, type=found.schemas[ch.schema_id].name,
                                     offered_qos_profiles=qos,
                                     type_description_hash=ch.metadata.get("topic_type_hash", ""))
    return topics


def recover(path: str | Path) -> dict:
    """Rewrite the bag at ``path`` (directory or ``.mcap``) into a complete one; returns the new
    ``rosbag2_bagfile_information``. A file that is already complete is left as it is."""
    src = mcap_file(path)
    found = salvage(src)
    topics = _topics(found)
    stats = md.BagStats(file_name=src.name, topics=list(topics.values()))
    run_info: dict[str, str] = {}
    for rec in found.metadata:
        if rec.name == md.RUN_INFO_RECORD:
            run_info = dict(rec.metadata)
    for msg in found.messages:
        topics[msg.channel_id].message_count += 1
        t = msg.log_time
        stats.start_ns = t if stats.start_ns is None else min(stats.start_ns, t)
        stats.end_ns = t if stats.end_ns is None else max(stats.end_ns, t)
    info = md.bag_information(stats, run_info)
    if not found.complete:
        tmp = src.with_suffix(".mcap.recovering")
        with open(tmp, "wb") as f:
            w = Writer(f, chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.NONE)
            w.start(profile=Profile.ROS2, library=LIBRARY)
            if run_info:
                w.add_metadata(md.RUN_INFO_RECORD, run_info)
            schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data)
                          for sid, s in found.schemas.items()}
            channel_ids = {cid: w.register_channel(c.topic, c.message_encoding,
                                                   schema_ids[c.schema_id], dict(c.metadata))
                           for cid, c in found.channels.items()}
            for msg in found.messages:
                w.add_message(channel_ids[msg.channel_id], msg.log_time, msg.data,
                              msg.publish_time, msg.sequence)
            w.add_metadata(md.ROSBAG2_RECORD, {"serialized_metadata": md.dump_information(info)})
            w.finish()
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, src)
    md.write_metadata_yaml(src.parent, info)
    return info


def add_recover_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="bag directory or .mcap file")


def run_recover(args: argparse.Namespace) -> int:
    """Recover ``args.bag``; returns the exit code."""
    try:
        found = salvage(args.bag)
        info = recover(args.bag)
    except NotMcapError as exc:
        print(f"recover: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    except (OSError, KeyError) as exc:
        print(f"recover: {args.bag}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    state = "was complete" if found.complete else f"was cut ({found.error or 'no footer'})"
    print(f"{args.bag}: {state}; {info['message_count']} messages in "
          f"{len(info['topics_with_message_count'])} topics, metadata.yaml written")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_recover_arguments(parser)
    return run_recover(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
