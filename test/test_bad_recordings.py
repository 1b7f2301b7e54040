"""Bad recordings: ``antislip recover`` refuses a file that is not MCAP and leaves it as it is;
``antislip replay`` gives one line and a non-zero exit code for a recording it cannot read."""
from __future__ import annotations

import os
import random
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
