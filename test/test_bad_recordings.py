"""Bad recordings: ``antislip recover`` refuses a file that is not MCAP and leaves it as it is;
``antislip replay`` gives one line and a non-zero exit code for a recording it cannot read."""
from __future__ import annotations

import json
import os
import random
import struct
import subprocess
import sys
from pathlib import Path

import pytest

import timeouts
from antislip_ros.recording import BagWriter
from antislip_ros.recording.recover import MAGIC, NotMcapError, recover

REPO = Path(__file__).resolve().parent.parent
QOS = {"history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile"}
FLOAT64 = b"\x00\x01\x00\x00" + b"\x00" * 8  # CDR of std_msgs/Float64 0.0


def _cli(*args, env=None) -> subprocess.CompletedProcess:
    env = dict(env or os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "antislip_ros.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=REPO, env=env,
                          timeout=timeouts.COMMAND)


def _bag(path: Path, n: int = 200) -> Path:
    """A complete bag of ``n`` Float64 messages on ``/a``, in chunks of 1 kB."""
    with BagWriter(path, chunk_size=1024) as w:
        c = w.add_topic("/a", "std_msgs/msg/Float64", [QOS])
        for i in range(n):
            w.write(c, 1_000_000 + i * 1_000_000, FLOAT64)
    return path


@pytest.mark.parametrize("kind", ["random bytes", "text", "magic only", "magic then garbage"])
def test_recover_refuses_a_file_that_is_not_mcap_and_leaves_it(tmp_path, kind):
    data = {"random bytes": random.Random(2).randbytes(1 << 20),
            "text": b"just some notes\n" * 1500,
            "magic only": MAGIC,
            "magic then garbage": MAGIC + random.Random(3).randbytes(4096)}[kind]
    path = tmp_path / "notes.mcap"
    path.write_bytes(data)
    with pytest.raises(NotMcapError):
        recover(path)
    proc = _cli("recover", path)
    assert proc.returncode == 1, proc
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "not" in lines[0] and "MCAP" in lines[0], proc.stderr
    assert path.read_bytes() == data
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.mcap"]


def test_recover_refuses_a_bag_directory_whose_mcap_is_not_mcap(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag.mcap").write_bytes(b"hello\n" * 4000)
    proc = _cli("recover", bag)
    assert proc.returncode == 1 and len(proc.stderr.splitlines()) == 1, proc
    assert (bag / "bag.mcap").read_bytes() == b"hello\n" * 4000
    assert not (bag / "metadata.yaml").exists()


def test_recover_still_repairs_a_cut_bag(tmp_path):
    bag = _bag(tmp_path / "cut")
    path = bag / "cut.mcap"
    path.write_bytes(path.read_bytes()[:len(path.read_bytes()) // 2])
    (bag / "metadata.yaml").unlink()
    assert 0 < recover(bag)["message_count"] < 200


def _damaged(tmp_path: Path, kind: str) -> Path:
    bag = _bag(tmp_path / kind)
    mcap, meta = bag / f"{kind}.mcap", bag / "metadata.yaml"
    if kind == "truncated":
        mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size // 2])
    elif kind == "random_bytes":
        mcap.write_bytes(random.Random(4).randbytes(mcap.stat().st_size))
    elif kind == "binary_metadata":
        meta.write_bytes(b"\xff\xfe\x00 not yaml")
    elif kind == "broken_metadata":
        meta.write_text("[1, 2\n")
    elif kind == "metadata_missing_keys":
        meta.write_text("rosbag2_bagfile_information: {version: 9}\n")
    elif kind == "no_metadata":
        meta.unlink()
    elif kind == "foreign_type":
        _foreign_bag(bag)
    return bag


def _foreign_bag(bag: Path) -> None:
    """Rewrite ``bag`` with one topic of a type no installed package defines."""
    import shutil

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    shutil.rmtree(bag)
    store = get_typestore(Stores.ROS2_KILTED)
    store.register(get_types_from_msg("float64 value\n", "acme_msgs/msg/Widget"))
    widget = store.types["acme_msgs/msg/Widget"]
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/widget", "acme_msgs/msg/Widget", typestore=store)
        for i in range(5):
            w.write(c, 1000 + i, store.serialize_cdr(widget(value=float(i)),
                                                     "acme_msgs/msg/Widget"))


DAMAGED = {"truncated": "File end magic", "random_bytes": "magic", "binary_metadata": "utf-8",
           "broken_metadata": "YAML", "metadata_missing_keys": "relative_file_paths",
           "no_metadata": "antislip recover", "foreign_type": "acme_msgs/msg/Widget"}


@pytest.mark.parametrize("kind", sorted(DAMAGED))
def test_replay_of_a_bad_recording_is_one_line_and_exit_code_1(tmp_path, kind):
    bag = _damaged(tmp_path, kind)
    proc = _cli("replay", bag, "--delay", "0")
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("replay: ") and DAMAGED[kind] in lines[0], \
        proc.stderr[-2000:]
    assert "Traceback" not in proc.stdout + proc.stderr


@pytest.mark.parametrize("kind", ["truncated", "random_bytes", "binary_metadata"])
def test_report_of_a_bad_recording_is_one_line_too(tmp_path, kind):
    bag = _damaged(tmp_path, kind)
    proc = _cli("report", bag, "--no-plots")
    assert proc.returncode == 1 and len(proc.stderr.splitlines()) == 1, proc.stderr[-2000:]


# ---- recover verifies: a bag of a real run, cut or with bytes flipped -------------------------

@pytest.fixture(scope="module")
def real_bag(tmp_path_factory) -> Path:
    """The bag (and report.json) of a short recorded run of the node graph (its tests: dds)."""
    from graph_helpers import short_scenario
    from ros_domain import ros_environment

    base = tmp_path_factory.mktemp("real")
    with ros_environment() as env:
        done = subprocess.run(
            [sys.executable, "-m", "antislip_ros.cli", "run", str(short_scenario(base)),
             "--output", str(base / "runs"), "--bag-name", "real", "--discovery-timeout",
             str(timeouts.MATCH), "--command-timeout", str(timeouts.SILENCE)],
            env=env, capture_output=True, text=True, timeout=timeouts.RUN)
    assert done.returncode == 0, done.stderr[-3000:]
    return base / "runs" / "real"


def _copy(real_bag: Path, tmp_path: Path) -> Path:
    import shutil
    bag = tmp_path / "real"
    shutil.copytree(real_bag, bag)
    return bag


def _verified_count(bag: Path) -> int:
    """The messages of ``bag`` read by rosbags and by mcap's seeking reader with every chunk's
    CRC checked; both must agree."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    with Reader(bag) as r:
        n = sum(1 for _ in r.messages())
        assert n == r.message_count
    with open(bag / "real.mcap", "rb") as f:
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) == n
    return n


def _stop(bag: Path) -> float:
    proc = _cli("report", bag, "--no-plots", "--json", "-o", bag / "again")
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)[0]["stopping_distance_m"]


def _chunks(path: Path) -> list:
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes


@pytest.mark.dds
def test_recover_leaves_a_whole_recording_as_it_is(real_bag, tmp_path):
    bag = _copy(real_bag, tmp_path)
    before = (bag / "real.mcap").read_bytes()
    proc = _cli("recover", bag)
    assert proc.returncode == 0, proc.stderr
    assert "whole" in proc.stdout and f"{len(_chunks(bag / 'real.mcap'))} chunks" in proc.stdout
    assert (bag / "real.mcap").read_bytes() == before


@pytest.mark.dds
def test_a_bag_cut_by_one_byte_is_rewritten_whole(real_bag, tmp_path):
    bag = _copy(real_bag, tmp_path)
    path = bag / "real.mcap"
    n = _verified_count(bag)
    path.write_bytes(path.read_bytes()[:-1])
    proc = _cli("recover", bag)
    assert proc.returncode == 0, proc.stderr
    assert "rewritten and verified" in proc.stdout and f"{n} messages" in proc.stdout
    assert _verified_count(bag) == n
    assert _stop(bag) == json.loads((real_bag / "report.json").read_text())[0][
        "stopping_distance_m"]
    assert "whole" in _cli("recover", bag).stdout


def _flip(path: Path, start: int, count: int = 20) -> None:
    data = bytearray(path.read_bytes())
    for i in range(start, start + count):
        data[i] ^= 0xFF
    path.write_bytes(data)


@pytest.mark.dds
def test_bytes_flipped_in_a_chunk_cannot_be_made_whole(real_bag, tmp_path):
    bag = _copy(real_bag, tmp_path)
    path = bag / "real.mcap"
    chunk = _chunks(path)[len(_chunks(path)) // 2]
    _flip(path, chunk.chunk_start_offset + chunk.chunk_length // 2)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    proc = _cli("recover", bag)
    assert proc.returncode == 1, proc
    (line,) = proc.stderr.splitlines()
    assert f"chunk at byte {chunk.chunk_start_offset} fails its CRC" in line, line
    assert "cannot be made whole" in line and "readable: " in line
    assert f"{len(_chunks(path)) - 1} of {len(_chunks(path))} chunks" in line
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before
    for command in (("report", bag, "--no-plots"), ("replay", bag, "--delay", "0")):
        proc = _cli(*command)  # neither reads the damaged chunk as if it were data
        assert proc.returncode == 1, proc
        (line,) = proc.stderr.splitlines()
        assert "checksum mismatch" in line, line  # rosbags checks each chunk's CRC too


@pytest.mark.dds
def test_bytes_flipped_in_the_summary_are_repaired(real_bag, tmp_path):
    bag = _copy(real_bag, tmp_path)
    path = bag / "real.mcap"
    n = _verified_count(bag)
    footer = path.read_bytes()[-8 - 29:-8]  # opcode, length, summary_start, ...
    assert footer[0] == 0x02
    (summary_start,) = struct.unpack("<Q", footer[9:17])
    _flip(path, summary_start + 200)
    proc = _cli("recover", bag)
    assert proc.returncode == 0, proc.stderr
    assert "summary" in proc.stdout and "rewritten and verified" in proc.stdout
    assert _verified_count(bag) == n


@pytest.mark.dds
@pytest.mark.parametrize("seed", range(6))
def test_a_recording_with_20_random_bytes_flipped_is_whole_or_refused(real_bag, tmp_path, seed):
    """Whatever recover says is true: exit 0 and the file reads back whole with both readers,
    or one line, exit 1, and the file as it was."""
    bag = _copy(real_bag, tmp_path)
    path = bag / "real.mcap"
    data = bytearray(path.read_bytes())
    for i in random.Random(seed).sample(range(len(data)), 20):
        data[i] ^= 0xFF
    path.write_bytes(data)
    proc = _cli("recover", bag)
    assert "Traceback" not in proc.stderr
    if proc.returncode == 0:
        assert _verified_count(bag) > 0
        assert _cli("report", bag, "--no-plots", "-o", bag / "again").returncode == 0
    else:
        assert proc.returncode == 1 and len(proc.stderr.splitlines()) == 1, proc.stderr
        assert "cannot be made whole" in proc.stderr and path.read_bytes() == data
