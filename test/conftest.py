"""Shared fixtures: every test that talks DDS gets a ROS domain of its own, on loopback only."""
from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_counter = itertools.count()


def next_domain_id() -> int:
    """A domain id in 1..100, different for successive tests of this process and, very likely,
    from tests of other processes (derived from the pid)."""
    return 1 + (os.getpid() * 31 + next(_counter)) % 100


@pytest.fixture
def ros_env(monkeypatch) -> dict:
    """The environment of a test's ROS processes (also set in this process for in-process rclpy):
    its own ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, this checkout importable."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    monkeypatch.setenv("PYTHONUNBUFFERED", "1")
    return dict(os.environ)
