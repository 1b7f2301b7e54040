"""The start gate of the nodes ``antislip run`` starts (antislip_ros/nodes/gate.py): gated nodes
import but stay out of the ROS graph until the gate opens, then run the stop; cancelled before
it opens, they are gone and were never seen. Real node processes on a ROS domain of the test's
own (``antislip run`` itself, gated, is in test_graph.py and test_run_safety.py)."""
from __future__ import annotations

import time

import pytest

import timeouts
from antislip_ros import graph
from antislip_ros.core.scenario import load_scenario
from graph_helpers import short_scenario, spun_node, wait_graph_within

pytestmark = pytest.mark.slow

IMPORTS_S = 5.0
"""Long enough for every node to have imported (about a second of CPU each) and, ungated,
joined the ROS graph."""


def _names_seen(node, seconds: float) -> set[str]:
    seen: set[str] = set()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        seen |= set(node.get_node_names())
        time.sleep(0.1)
    return seen


def test_gated_nodes_join_only_once_the_gate_opens(ros_env, tmp_path):
    scenario = load_scenario(short_scenario(tmp_path))
    (tmp_path / "run").mkdir()
    run = graph.start_graph(scenario, tmp_path / "run", gated=True)
    names = {c.name for c in run.children}
    with spun_node("gate_watch") as node:
        before = _names_seen(node, IMPORTS_S)
        assert all(c.proc.poll() is None for c in run.children)
        run.open_gate()
        report = wait_graph_within(run, timeouts.RUN)
    assert not before & names, before
    assert report is not None and report["reason"] == "standstill", run.failure


def test_cancelled_before_the_gate_the_nodes_are_gone_and_never_seen(ros_env, tmp_path):
    scenario = load_scenario(short_scenario(tmp_path))
    (tmp_path / "run").mkdir()
    run = graph.start_graph(scenario, tmp_path / "run", gated=True)
    with spun_node("gate_watch") as node:
        seen = _names_seen(node, 2.0)
        run.cancel()
        seen |= _names_seen(node, 1.0)
    assert [c.proc.returncode for c in run.children] == [-9] * len(run.children)
    assert not seen & {c.name for c in run.children}, seen
