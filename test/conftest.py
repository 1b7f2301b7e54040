"""Shared fixtures: every test that talks DDS gets a ROS domain of its own, on loopback only."""
from __future__ import annotations

import os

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


@pytest.fixture(scope="session", autouse=True)
def no_segments_left_behind():
    """Fast DDS leaves its shared-memory segments in /dev/shm when a process is killed, as some
    tests do on purpose. At the session's end the segments created during it that no living
    process maps are removed, with their lock files and port mutexes; those of other users'
    runs are mapped, and older ones are not this session's."""
    from antislip_ros import run_cleanup

    def segments() -> set[str]:
        shm = run_cleanup.SHM
        return {shm + f for f in os.listdir(shm) if (shm + f).startswith(run_cleanup.SEGMENT)
                and not f.endswith("_el")}

    before = segments()
    yield
    for path in segments() - before - run_cleanup.in_use():
        run_cleanup.remove(path)
