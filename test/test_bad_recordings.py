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
