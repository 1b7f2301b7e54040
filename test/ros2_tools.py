"""The upstream ``ros2`` command line (``ros2 launch``, ``run``, ``param``, ``topic``, ``node``)
against the package built with colcon, for tests:

    from ros2_tools import DIRECT, ros2, ros2_env, ros2_test

    @ros2_test
    def test_x(ros_env, colcon_prefix):
        done = ros2("node", "list", *DIRECT, env=ros2_env(ros_env, colcon_prefix))

The tools come from a ROS 2 installation or, in the venv, from the upstream wheels the Makefile
installs (``ROS_TOOL_WHEELS``); without them :data:`needs_ros2` skips, with the reason. They
find packages through ``AMENT_PREFIX_PATH``, which :func:`ros2_env` sets as ``source
install/setup.bash`` would, plus the venv, where the ``ros-*`` wheels keep their ament index.
``colcon_prefix`` (a session fixture of conftest.py) is the one colcon build of the suite,
:func:`colcon_build`. Pass :data:`DIRECT` to the verbs that look at the graph.
"""
from __future__ import annotations

import contextlib
import fcntl
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import timeouts

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "antislip_ros"
SOURCES = ("package.xml", "setup.py", "setup.cfg", "resource", "config", "foxglove", "launch",
           PACKAGE, "msg_defs")
"""What ``colcon build`` needs of the checkout."""
COLCON = "import sys; from colcon_core.command import main; sys.exit(main())"
TOOLS = ("ros2cli", "ros2launch", "launch", "ros2run", "ros2param", "ros2topic", "ros2node")
ROS2 = shutil.which("ros2", path=os.pathsep.join(
    filter(None, [str(Path(sys.executable).parent), os.environ.get("PATH")])))
MISSING = [m for m in TOOLS if importlib.util.find_spec(m) is None] + ([] if ROS2 else ["ros2"])
needs_ros2 = pytest.mark.skipif(
    bool(MISSING), reason=f"the upstream ROS 2 tools are not installed ({', '.join(MISSING)}): "
    "make ROS_TOOL_WHEELS=DIR (see ../shared/wheels/README.md) or a ROS 2 installation")
DIRECT = ("--no-daemon", "--spin-time", "5")
"""Options of the verbs that look at the graph (``ros2 node``, ``param``, ``topic list``): no
ROS 2 daemon, which would outlive the test's domain, and 5 s of discovery of their own (the
default 0.5 s may find nothing on a loaded machine)."""
ROS2_MARKS = (needs_ros2, pytest.mark.colcon, pytest.mark.dds)
"""The marks of a test that runs the ``ros2`` tools: ``pytestmark = list(ROS2_MARKS)``, or
:func:`ros2_test` on each."""


def ros2_test(func):
    """Mark a test function with :data:`ROS2_MARKS`."""
    for mark in ROS2_MARKS:
        func = mark(func)
    return func


def colcon_build(ws: Path) -> Path:
    """Copy the package into ``ws/src`` and ``colcon build`` it there; its install prefix."""
    src = ws / "src" / PACKAGE
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc")
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        elif path.is_file():
            shutil.copy2(path, src / name)
    env = {k: v for k, v in os.environ.items()
           if k not in ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "CMAKE_PREFIX_PATH")}
    env["COLCON_HOME"] = str(ws / "colcon_home")
    cmd = [sys.executable, "-c", COLCON, "--log-base", str(ws / "log"), "build",
           "--base-paths", str(ws / "src"), "--build-base", str(ws / "build"),
           "--install-base", str(ws / "install")]
    done = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True,
                          timeout=timeouts.BUILD)
    assert done.returncode == 0, f"colcon build failed:\n{done.stdout}\n{done.stderr}"
    return ws / "install" / PACKAGE


def colcon_build_once(shared: Path) -> Path:
    """:func:`colcon_build` into ``shared/colcon_ws`` unless a process of the same test session
    (a pytest-xdist worker, which shares ``shared``) has built it there already; its prefix."""
    ws = shared / "colcon_ws"
    with open(shared / "colcon_ws.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not (ws / "built").exists():
            shutil.rmtree(ws, ignore_errors=True)
            colcon_build(ws)
            (ws / "built").touch()
    return ws / "install" / PACKAGE


def ros2_env(env: dict, prefix: Path) -> dict:
    """``env`` (a test's ``ros_env``) for the ``ros2`` tools: ``AMENT_PREFIX_PATH`` with the
    install ``prefix`` and the venv, its ``site-packages`` on ``PYTHONPATH`` after the checkout
    (the same code, with the kernels compiled already), ROS log files beside the install."""
    venv = [sys.prefix] if (Path(sys.prefix) / "share" / "ament_index").is_dir() else []
    from colcon_core.python_install_path import get_python_install_path
    site = get_python_install_path("purelib", {"base": str(prefix)})
    return {**env,
            "AMENT_PREFIX_PATH": os.pathsep.join([str(prefix), *venv]),
            "PYTHONPATH": os.pathsep.join(filter(None, [env.get("PYTHONPATH"), str(site)])),
            "ROS_LOG_DIR": str(prefix.parent.parent / "ros_log")}


def ros2(*args: str, env: dict, timeout: float = timeouts.COMMAND,
         cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``ros2 ARGS`` to its end; output captured as text."""
    return subprocess.run([ROS2, *args], env=env, cwd=cwd, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=timeout)


def start_ros2(*args: str, env: dict, log: Path, cwd: Path | None = None) -> subprocess.Popen:
    """Start ``ros2 ARGS`` in a process group of its own (``ros2 run`` starts a child), its
    output into ``log``; end it with :func:`stop`."""
    with open(log, "w") as out:
        return subprocess.Popen([ROS2, *args], env=env, cwd=cwd, stdin=subprocess.DEVNULL,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)


def stop(proc: subprocess.Popen) -> int:
    """SIGINT to the process group of ``proc``, then (after :data:`timeouts.EXIT` at most)
    SIGKILL to what is left of the group; the exit code of ``proc``."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGINT)
    try:
        code = proc.wait(timeout=timeouts.EXIT)
    except subprocess.TimeoutExpired:
        code = None
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    return proc.wait() if code is None else code
