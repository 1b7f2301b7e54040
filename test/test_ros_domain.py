"""The ROS domain of a test is held under a file lock: never shared, freed at the end, waited for
when every one is taken."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

import ros_domain


@pytest.fixture
def locks(tmp_path, monkeypatch):
    monkeypatch.setattr(ros_domain, "LOCK_DIR", tmp_path / "domains")
    monkeypatch.setattr(ros_domain, "DOMAIN_IDS", range(5, 8))
    monkeypatch.setattr(ros_domain, "POLL_S", 0.01)
    return tmp_path / "domains"


def test_held_domains_are_never_shared_and_are_freed_on_exit(locks):
    with ros_domain.domain_lock() as a, ros_domain.domain_lock() as b:
        with ros_domain.domain_lock() as c:
            assert sorted((a, b, c)) == [5, 6, 7]
        with ros_domain.domain_lock() as again:
            assert again == c  # the only free one
    assert oct(locks.stat().st_mode & 0o777) == "0o777"
    assert oct((locks / f"{a}.lock").stat().st_mode & 0o777) == "0o666"


def test_the_domain_freed_longest_ago_comes_first(locks):
    for domain in (7, 5, 6):
        (locks / f"{domain}.lock").parent.mkdir(exist_ok=True)
        (locks / f"{domain}.lock").touch()
        os.utime(locks / f"{domain}.lock", (0, {7: 100, 5: 200, 6: 300}[domain]))
    with ros_domain.domain_lock() as first:
        assert first == 7
    with ros_domain.domain_lock() as second:
        assert second == 5  # 7 was used just now


def test_a_domain_held_by_another_process_is_skipped(locks):
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import fcntl, os, sys
        os.makedirs({str(locks)!r}, exist_ok=True)
        fd = os.open({str(locks / '6.lock')!r}, os.O_RDONLY | os.O_CREAT, 0o666)
        fcntl.flock(fd, fcntl.LOCK_EX)
        print("held", flush=True)
        sys.stdin.readline()
    """)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        for _ in range(5):
            with ros_domain.domain_lock() as domain:
                assert domain != 6
    finally:
        holder.communicate("\n", timeout=30)


def test_no_free_domain_fails_after_the_wait_with_one_line(locks, capsys):
    with ros_domain.domain_lock(), ros_domain.domain_lock(), ros_domain.domain_lock():
        with pytest.raises(ros_domain.NoFreeDomain, match="no free ROS domain in 5..7") as err:
            with ros_domain.domain_lock(wait_s=0.1):
                pass
    assert "\n" not in str(err.value)
    assert "waiting up to" in capsys.readouterr().err


def test_ros_environment_sets_and_restores_the_process_environment(locks, monkeypatch):
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.0.2.1")
    monkeypatch.setenv("ROS_DOMAIN_ID", "0")
    with ros_domain.ros_environment() as env:
        assert env["ROS_DOMAIN_ID"] == os.environ["ROS_DOMAIN_ID"] in ("5", "6", "7")
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert "ROS_STATIC_PEERS" not in env and "ROS_STATIC_PEERS" not in os.environ
        assert str(ros_domain.REPO) in env["PYTHONPATH"].split(os.pathsep)
    assert os.environ["ROS_DOMAIN_ID"] == "0" and os.environ["ROS_STATIC_PEERS"] == "192.0.2.1"
