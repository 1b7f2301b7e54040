"""A signal while a node is still being built (``antislip run`` killed during start-up: its
nodes get SIGTERM) ends the node process with 130 and no traceback, though the node's start-up
then creates an entity on a context the signal has shut down."""
from __future__ import annotations

import subprocess
import sys

import pytest

import timeouts
from ros_domain import REPO

pytestmark = pytest.mark.dds

SIGNAL_IN_START_UP = """
import os, signal, sys, time
import rclpy
from antislip_ros.nodes.common import GraphNode, run_node

class Late(GraphNode):
    def __init__(self):
        super().__init__("late_node")
        os.kill(os.getpid(), signal.SIGTERM)  # rclpy's handler shuts the context down
        time.sleep(0.2)
        self.second = rclpy.create_node("second", context=self.context)

print("exit", run_node(Late), flush=True)
"""


def test_a_signal_during_a_nodes_start_up_ends_it_with_130_and_no_traceback(ros_env):
    done = subprocess.run([sys.executable, "-c", SIGNAL_IN_START_UP], env=ros_env, cwd=REPO,
                          capture_output=True, text=True, timeout=timeouts.COMMAND)
    assert "Traceback" not in done.stderr, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "exit 130", done.stdout + done.stderr
