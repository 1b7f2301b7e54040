"""``antislip replay`` republishes a recording's bytes with its timing and its /clock."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap

import pytest
from rosbags.typesys import Stores, get_typestore

import timeouts
from antislip_ros.analysis.replay import schedule
from antislip_ros.recording import BagWriter
from recording_helpers import REPO, wait_for_line

STORE = get_typestore(Stores.ROS2_KILTED)
T = STORE.types
RELIABLE = {"history": "keep_last", "depth": 100, "reliability": "reliable",
            "durability": "volatile"}
LATCHED = dict(RELIABLE, depth=1, durability="transient_local")
N = 100
LOG_STEP_NS = 10_000_000   # receive-time spacing of the recording
SIM_STEP_NS = 40_000_000   # simulation-time spacing (/clock)


def _cdr(msg) -> bytes:
    return bytes(STORE.serialize_cdr(msg, msg.__msgtype__))


def _clock(ns: int):
    return T["rosgraph_msgs/msg/Clock"](clock=T["builtin_interfaces/msg/Time"](
        sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000))


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "rec"
    with BagWriter(path) as w:
        clock = w.add_topic("/clock", "rosgraph_msgs/msg/Clock", [RELIABLE])
        a = w.add_topic("/a", "std_msgs/msg/Float64", [RELIABLE])
        latched = w.add_topic("/latched", "std_msgs/msg/String", [LATCHED])
        log = w.add_topic("/rosout", "rcl_interfaces/msg/Log", [RELIABLE])
        t0 = 1_800_000_000_000_000_000
        w.write(latched, t0, _cdr(T["std_msgs/msg/String"](data="field")))
        for i in range(N):
            w.write(clock, t0 + i * LOG_STEP_NS, _cdr(_clock(5_000_000_000 + i * SIM_STEP_NS)))
            w.write(a, t0 + i * LOG_STEP_NS + 1000,
                    _cdr(T["std_msgs/msg/Float64"](data=1.5 * i)))
        w.write(log, t0 + 5, _cdr(T["rcl_interfaces/msg/Log"](
            stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), level=20, name="n",
            msg="m", file="f", function="g", line=1)))
    return path


def test_schedule_follows_log_or_sim_time():
    msgs = [("/clock", 100, _cdr(_clock(7_000_000_000))), ("/a", 100 + 10**9, b"x"),
            ("/clock", 100 + 2 * 10**9, _cdr(_clock(7_500_000_000))),
            ("/a", 100 + 3 * 10**9, b"y")]
    log = [(round(t, 9), tp) for t, tp, _ in schedule(msgs, 2.0, "log", STORE)]
    assert log == [(0.0, "/clock"), (0.5, "/a"), (1.0, "/clock"), (1.5, "/a")]
    sim = [(round(t, 9), tp) for t, tp, _ in schedule(msgs, 1.0, "sim", STORE)]
    assert sim == [(0.0, "/clock"), (0.0, "/a"), (0.5, "/clock"), (0.5, "/a")]


LISTENER = textwrap.dedent("""
    import json, sys, time
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64, String
    from rcl_interfaces.msg import Log
    n = int(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node("listener")
    got = {"/a": [], "/clock": [], "/latched": [], "/rosout_replayed": []}
    # the time the player wrote the message (its DDS source timestamp), not when this process,
    # which a loaded machine may hold up, took it
    node.create_subscription(Float64, "/a",
        lambda m, info: got["/a"].append((m.data, info["source_timestamp"] * 1e-9)),
        QoSProfile(depth=100))
    node.create_subscription(Clock, "/clock",
        lambda m: got["/clock"].append(m.clock.sec * 10**9 + m.clock.nanosec),
        QoSProfile(depth=100))
    node.create_subscription(String, "/latched", lambda m: got["/latched"].append(m.data),
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    node.create_subscription(Log, "/rosout",
        lambda m: got["/rosout_replayed"].append(m.msg) if m.name == "n" else None,
        QoSProfile(depth=100))
    print("listening", flush=True)
    end = time.monotonic() + float(sys.argv[2])
    while len(got["/a"]) < n and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    t_end = time.monotonic() + 0.3
    while time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps(got), flush=True)
""")

REPLAY = textwrap.dedent("""
    import argparse, sys
    from antislip_ros.analysis.replay import add_replay_arguments, run_replay
    parser = argparse.ArgumentParser()
    add_replay_arguments(parser)
    sys.exit(run_replay(parser.parse_args(sys.argv[1:])))
""")


def _replay(bag, env, *options):
    listener = subprocess.Popen([sys.executable, "-c", LISTENER, str(N), str(timeouts.RUN)],
                                env=env, cwd=REPO,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for_line(listener, "listening")
        player = subprocess.run([sys.executable, "-c", REPLAY, str(bag), "--delay", "1.0",
                                 "--wait-subscribers", str(timeouts.MATCH), *options], env=env,
                                cwd=REPO, capture_output=True, text=True, timeout=timeouts.RUN)
        out, _ = listener.communicate(timeout=timeouts.RUN)
    finally:
        listener.kill()
    assert player.returncode == 0, player.stdout + player.stderr
    assert "no subscriber" not in player.stdout
    return json.loads(out.strip().splitlines()[-1]), player.stdout


def _interval(out: str) -> float:
    """Mean spacing [s] of the N /a messages as the replay paced them, from its closing line
    (what a loaded listener receives may arrive in bursts)."""
    elapsed = float(re.search(r" in ([0-9.]+) s:", out).group(1))
    return elapsed / (N - 1)


def test_replay_in_log_timing_republishes_values_and_clock(bag, ros_env):
    got, out = _replay(bag, ros_env, "--rate", "2")
    assert [v for v, _ in got["/a"]] == [1.5 * i for i in range(N)]
    assert got["/clock"] == [5_000_000_000 + i * SIM_STEP_NS for i in range(N)]
    assert got["/latched"] == ["field"]
    assert got["/rosout_replayed"] == []  # not replayed unless asked for
    expected = LOG_STEP_NS / 1e9 / 2
    assert abs(_interval(out) - expected) < 0.25 * expected, out
    assert "replayed 201 messages of 3 topics" in out


def test_replay_in_sim_timing_paces_by_the_recorded_clock(bag, ros_env):
    got, out = _replay(bag, ros_env, "--timing", "sim", "--rate", "4", "--topics", "/a")
    assert [v for v, _ in got["/a"]] == [1.5 * i for i in range(N)]
    assert got["/clock"] == []  # only the named topics are published
    expected = SIM_STEP_NS / 1e9 / 4
    assert abs(_interval(out) - expected) < 0.25 * expected, out


def test_replay_of_an_unknown_topic_is_refused(bag, ros_env):
    proc = subprocess.run([sys.executable, "-c", REPLAY, str(bag), "--topics", "/nope"],
                          env=ros_env, cwd=REPO, capture_output=True, text=True,
                          timeout=timeouts.COMMAND)
    assert proc.returncode == 1 and "not in" in proc.stdout and "/nope" in proc.stdout
