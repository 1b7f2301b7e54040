"""Shared fixtures: every test that talks DDS gets a ROS domain of its own, on loopback only."""
from __future__ import annotations

import os
import time

import pytest

from ros_domain import REPO, NoFreeDomain, ros_environment

__all__ = ["REPO", "ros_env"]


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


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels() -> None:
    """The core's kernels compiled into their on-disk cache once, before any test starts a
    process (a node, a Dask worker) that would otherwise compile them itself."""
    from antislip_ros.core.scenario import load_scenario
    from antislip_ros.core.simulate import simulate
    from antislip_ros.core.strategies import STRATEGIES

    short = load_scenario("random_contamination").replace(run={"max_time": 1.0})
    for strategy in STRATEGIES:
        for measurement in ("true", "estimated"):
            simulate(short.replace(control={"strategy": strategy, "q": {},
                                            "measurement": measurement}), record=True)


STALE_AGE_S = 60.0
"""A segment this old that no living process maps belongs to a process that has ended."""


@pytest.fixture(scope="session", autouse=True)
def no_segments_left_behind():
    """Fast DDS leaves its shared-memory segments in /dev/shm when a process is killed, as some
    tests do on purpose, and a participant that later gets the same port opens such a segment
    again. At the session's start the segments that no living process maps and that are older
    than :data:`STALE_AGE_S` (debris of killed runs, of any clone) are removed; at its end the
    segments created during it that no living process maps, each with its lock file and port
    mutex. Those of other users' runs are mapped."""
    from antislip_ros import run_cleanup

    def segments() -> set[str]:
        shm = run_cleanup.SHM
        return {shm + f for f in os.listdir(shm) if (shm + f).startswith(run_cleanup.SEGMENT)
                and not f.endswith("_el")}

    def age(path: str) -> float:
        try:
            return time.time() - os.stat(path).st_mtime
        except OSError:
            return 0.0

    for path in segments() - run_cleanup.in_use():
        if age(path) > STALE_AGE_S:
            run_cleanup.remove(path)
    before = segments()
    yield
    for path in segments() - before - run_cleanup.in_use():
        run_cleanup.remove(path)
