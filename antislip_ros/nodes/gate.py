"""The start gate of the nodes ``antislip run`` starts: a node imports its modules (about a
second of CPU each), then waits for the gate file before it joins the ROS graph, so that the
imports run while ``antislip run`` still listens for another graph in the domain (and a refused
start kills nodes that have touched nothing). A node started otherwise (``ros2 run``,
``ros2 launch``) has no gate and joins at once."""
from __future__ import annotations

import os
import time

START_GATE = "ANTISLIP_START_GATE"
"""The environment variable that names the gate file."""
POLL_S = 0.01


def wait_for_start_gate(environ=os.environ) -> None:
    """Return once the file :data:`START_GATE` names exists (at once without the variable)."""
    path = environ.pop(START_GATE, "")
    while path and not os.path.exists(path):
        time.sleep(POLL_S)
