"""The process antislip run forks its nodes from (``antislip_ros.nodes.starter``): a forked node
ends, prints and shows itself as the executable it stands for would, and its end is reported as
``subprocess.Popen`` reports a child's."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from antislip_ros import graph
from antislip_ros.nodes.starter import LOST, NodeStarter

BAD_AXLE = ["--ros-args", "-p", "axle:=9"]
WAITING = ["--ros-args", "-p", "axle:=2", "-p", "discovery_timeout:=60.0"]


def _starter(env, out):
    return NodeStarter(["axle_controller"], env=env, output=out)


def _output(out) -> str:
    out.flush()
    out.seek(0)
    return out.read()


def _title(pid: int) -> list[str]:
    with open(f"/proc/{pid}/cmdline", "rb") as f:
        return f.read().replace(b"\0", b" ").decode().split()


def _wait_for(condition, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.05)
    return condition()


@pytest.mark.dds
def test_a_forked_node_ends_and_prints_as_its_executable(ros_env, tmp_path):
    with open(tmp_path / "exec.log", "w+") as out:
        alone = subprocess.run([sys.executable, "-m", "antislip_ros.nodes.axle_controller",
                                *BAD_AXLE], env=ros_env, stdout=out, stderr=out, timeout=60)
        expected = _output(out)
    with open(tmp_path / "fork.log", "w+") as out:
        starter = _starter(ros_env, out)
        node = starter.start(["axle_controller", *BAD_AXLE])
        starter.done()
        assert node.wait(timeout=60) == alone.returncode != 0
        starter.close()
        assert _output(out) == expected
    assert "Traceback" not in expected and "axle" in expected


@pytest.mark.dds
def test_a_signalled_node_shows_its_command_line_and_ends_as_popen_says(ros_env, tmp_path):
    with open(tmp_path / "fork.log", "w+") as out:
        starter = _starter(ros_env, out)
        nodes = [starter.start(["axle_controller", *WAITING]) for _ in range(2)]
        starter.done()
        expected = ["-m", "antislip_ros.nodes.axle_controller", *WAITING]
        assert _wait_for(lambda: _title(nodes[0].pid)[1:] == expected), _title(nodes[0].pid)
        assert os.getpgid(nodes[0].pid) == nodes[0].pid  # a session of its own
        assert nodes[0].poll() is None
        with pytest.raises(subprocess.TimeoutExpired):
            nodes[0].wait(timeout=0.2)
        nodes[0].kill()
        assert nodes[0].wait(timeout=30) == -signal.SIGKILL
        time.sleep(1.0)  # into its discovery wait
        nodes[1].send_signal(signal.SIGINT)
        assert nodes[1].wait(timeout=30) == 130
        starter.close()
        assert starter.proc.returncode == 0
        assert "Traceback" not in _output(out)


@pytest.mark.dds
def test_a_node_whose_starter_dies_ends_and_is_named_lost(ros_env, tmp_path):
    with open(tmp_path / "fork.log", "w+") as out:
        starter = _starter(ros_env, out)
        node = starter.start(["axle_controller", *WAITING])
        starter.done()
        starter.proc.kill()
        assert node.wait(timeout=30) is not None
        assert node.lost
        assert graph.Child("axle_controller_2", node).ended() == LOST
        assert _wait_for(lambda: not os.path.exists(f"/proc/{node.pid}"))


def test_a_starter_that_died_is_a_one_line_error_naming_how(tmp_path):
    with open(tmp_path / "fork.log", "w+") as out:
        starter = _starter(dict(os.environ), out)
        starter.proc.kill()
        with pytest.raises(RuntimeError, match=r"^the node starter was killed by signal 9 "
                                               r"before it started axle_controller$"):
            starter.start(["axle_controller", *WAITING])
        starter.close()
