"""Message definitions and type hashes of installed ROS 2 interfaces, as rosbag2 stores them.

A schema is the type's ``.msg`` text followed, for every type it depends on (recursively, each
once), by a line of 80 ``=``, a line ``MSG: <pkg>/<Type>`` and that type's ``.msg`` text
(rosbag2_cpp ``LocalMessageDefinitionSource``, the ``ros2msg`` schema encoding of the MCAP
ros2 profile). The type hash ``RIHS01_...`` comes from the installed ``<Type>.json`` type
description (REP 2011).
"""
from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

DELIMITER = "=" * 80 + "\n"

# Field types in a .msg text ("foo_msgs/Bar" in "foo_msgs/Bar[] bar"), the pattern rosbag2 uses.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring"})
_TYPE_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$")


class DefinitionNotFoundError(LookupError):
    """An interface's installed definition file could not be found."""


def split_type(type_name: str) -> tuple[str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'Type')``."""
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise ValueError(f"not a ROS 2 message type name: {type_name!r} (expected pkg/msg/Type)")
    return match.group(1), match.group(3)


def _share_dirs(package: str) -> list[Path]:
    """Candidate ``share/<package>`` directories: the ament index first, then this prefix."""
    dirs = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share" / package)
    dirs.append(Path(sys.prefix) / "share" / package)
    return dirs


def interface_file(type_name: str, suffix: str) -> Path:
    """The installed ``share/<pkg>/msg/<Type><suffix>`` of ``type_name``."""
    package, name = split_type(type_name)
    for share in _share_dirs(package):
        path = share / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    searched = ", ".join(str(d / "msg") for d in _share_dirs(package))
    raise DefinitionNotFoundError(f"{package}/msg/{name}{suffix} not found in {searched}")


def _dependencies(text: str, package: str) -> list[str]:
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(found)


@functools.cache
def _msg_text(type_name: str) -> str:
    return interface_file(type_name, ".msg").read_text(encoding="utf-8")


@functools.cache
def message_definition(type_name: str) -> str:
    """The rosbag2 ``ros2msg`` schema text of ``type_name`` with every dependency appended."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"definition of {type_name} nests too deeply")
        text = _msg_text(name)
        out = text
        for dep in _dependencies(text, split_type(name)[0]):
            key = "/".join(split_type(dep))
            if key not in seen:
                seen.add(key)
                out += "\n" + DELIMITER + f"MSG: {dep}\n" + append(dep, depth - 1)
        return out

    return append(type_name, 50)


@functools.cache
def type_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type description hash of ``type_name`` from its installed ``.json``."""
    package, name = split_type(type_name)
    full = f"{package}/msg/{name}"
    data = json.loads(interface_file(type_name, ".json").read_text(encoding="utf-8"))
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return entry["hash_string"]
    raise DefinitionNotFoundError(
        f"no type hash for {full} in {interface_file(type_name, '.json')}")


def full_type_name(type_name: str) -> str:
    """``'pkg/Type'`` or ``'pkg/msg/Type'`` -> ``'pkg/msg/Type'``."""
    package, name = split_type(type_name)
    return f"{package}/msg/{name}"
