"""Shared fixtures and the suite's two speeds.

Every test that talks DDS gets a ROS domain of its own, on loopback only (``ros_env``).

The markers (registered in setup.cfg) say what a test needs beyond this process: ``dds`` (ROS
processes, or in-process rclpy on a domain), ``cluster`` (a Dask cluster), ``colcon`` (a colcon
build or the upstream ROS 2 tools) and ``slow`` (ten seconds or more). ``pytest --fast`` (``make
check``) runs the tests with none of them; ``make test`` runs every test. The rule for a new
test: mark what it needs, with a module-level ``pytestmark`` where a whole file is one kind.
``realtime`` marks a real-time run whose verdict hangs on timing: it waits for the machine's
one real-time slot, so that two workers' real-time graphs never compete for the cores. A
test that takes ``ros_env`` is marked ``dds`` here whether its file says so or not, so a test
that starts DDS never lands in the fast subset; any other unmarked test is in both (the full
suite is the gate, so a test is never lost, and a slow one shows in ``--durations``).
"""
from __future__ import annotations

import contextlib
import faulthandler
import os
import re
import time
from pathlib import Path

import pytest

import timeouts
from ros_domain import REPO, NoFreeDomain, realtime_slot, ros_environment

__all__ = ["REPO", "colcon_prefix", "ros_env"]

SLOW_MARKS = ("dds", "cluster", "colcon", "slow")
"""The markers that keep a test out of ``pytest --fast``."""


def pytest_addoption(parser) -> None:
    parser.addoption("--fast", action="store_true",
                     help=f"only the tests marked none of {', '.join(SLOW_MARKS)} (make check)")


def _slow(item) -> bool:
    return any(item.get_closest_marker(m) for m in SLOW_MARKS)


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        if "ros_env" in item.fixturenames and not item.get_closest_marker("dds"):
            item.add_marker(pytest.mark.dds)
    if config.getoption("fast"):
        config.hook.pytest_deselected(items=[i for i in items if _slow(i)])
        items[:] = [i for i in items if not _slow(i)]


def pytest_runtest_setup(item) -> None:
    """Before the first marked test of a process: the kernels in numba's on-disk cache, so
    that the processes such tests start (nodes, Dask workers) load them rather than compile
    them, each on its own, against the test's timeouts. ``make`` has warmed the cache when it
    installed the package; then this takes a second or two. The fast tests compile in this
    process, if at all, whatever they call."""
    global _warm
    if not _warm and _slow(item):
        from antislip_ros.core.warm import warm
        warm()
        _warm = True


_warm = False


HANGS = Path(os.environ.get("ANTISLIP_TEST_HANGS", "/tmp/antislip_ros_hangs"))
"""Where a hung test's stacks go (one file per process and test, named after them)."""


@contextlib.contextmanager
def _hang_watch(item):
    """Past :data:`timeouts.HANG` the process ends, its threads' stacks in :data:`HANGS`.
    faulthandler's watchdog is a C thread: it fires even when the test is stuck in C with the
    GIL held, as rclpy's teardown of a deadlocked Fast DDS participant is (eProsima/Fast-DDS
    #6502, seen in an in-process helper node). Under pytest-xdist the worker is replaced and
    ``--reruns`` runs the test again."""
    HANGS.mkdir(parents=True, exist_ok=True)
    name = re.sub(r"[^\w.-]+", "_", item.nodeid)[-150:]
    dump = HANGS / f"{os.getpid()}-{name}.txt"
    with open(dump, "w") as out:
        print(f"{item.nodeid}: no end within {timeouts.HANG:g} s; its process was ended",
              file=out, flush=True)
        faulthandler.dump_traceback_later(timeouts.HANG, exit=True, file=out)
        try:
            yield
        finally:  # a test that ends, passed or failed, did not hang
            faulthandler.cancel_dump_traceback_later()
            dump.unlink(missing_ok=True)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    """Each test under :func:`_hang_watch`; one marked ``realtime`` while it holds the machine's
    real-time slot."""
    with contextlib.ExitStack() as stack:
        stack.enter_context(_hang_watch(item))
        if item.get_closest_marker("realtime"):
            try:
                stack.enter_context(realtime_slot())
            except NoFreeDomain as exc:
                pytest.fail(str(exc), pytrace=False)
        return (yield)


@pytest.fixture
def ros_env() -> dict:
    """The environment of a test's ROS processes, also set in this process for in-process rclpy:
    a ROS_DOMAIN_ID held under a machine-wide lock for the test (see ros_domain.py),
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, no ROS_STATIC_PEERS, this checkout importable."""
    try:
        with ros_environment() as env:
            yield env
    except NoFreeDomain as exc:
        pytest.fail(str(exc), pytrace=False)


@pytest.fixture(scope="session")
def colcon_prefix(tmp_path_factory):
    """Install prefix of the package after ``colcon build`` in a fresh workspace, built once
    for every test that needs it, across pytest-xdist workers (ros2_tools.colcon_build_once)."""
    pytest.importorskip("colcon_core", reason="colcon is not installed")
    pytest.importorskip("colcon_ros", reason="colcon-ros (ament_python builds) is not installed")
    from ros2_tools import colcon_build_once

    base = tmp_path_factory.getbasetemp()
    return colcon_build_once(base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base)


STALE_AGE_S = 60.0
"""A segment this old that no living process maps belongs to a process that has ended."""


def _age(path: str) -> float:
    try:
        return time.time() - os.stat(path).st_mtime
    except OSError:
        return 0.0


_SEGMENTS_BEFORE = pytest.StashKey[set]()


def pytest_sessionstart(session) -> None:
    """Fast DDS leaves its shared-memory segments in /dev/shm when a process is killed, as some
    tests do on purpose, and a participant that later gets the same port opens such a segment
    again. At the session's start the segments that no living process maps and that are older
    than :data:`STALE_AGE_S` (debris of killed runs, of any clone) are removed; at its end the
    segments created during it that no living process maps, each with its lock file and port
    mutex. Those of other users' runs are mapped. The process that runs the session does this,
    not a pytest-xdist worker: a worker that ends first would take segments of another's test."""
    if hasattr(session.config, "workerinput"):
        return
    from antislip_ros import run_cleanup
    for path in run_cleanup.present() - run_cleanup.in_use():
        if _age(path) > STALE_AGE_S:
            run_cleanup.remove(path)
    session.config.stash[_SEGMENTS_BEFORE] = run_cleanup.present()


def pytest_sessionfinish(session) -> None:
    before = session.config.stash.get(_SEGMENTS_BEFORE, None)
    if before is None:
        return
    from antislip_ros import run_cleanup
    for path in run_cleanup.present() - before - run_cleanup.in_use():
        run_cleanup.remove(path)
