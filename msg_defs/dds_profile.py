"""The Fast DDS profile of the graph's own processes (``fastdds_writers.xml``).

A reliable writer learns that a reader has a sample, or resends one lost in transport, when the
reader answers the writer's heartbeat. Fast DDS sends one every 3 s by default (and with a
sample only now and then), so waiting for the acknowledgement of a run's last messages, or for a
sample lost while a process stood still, took up to 3 s. The graph's writers send one every
:data:`HEARTBEAT_PERIOD_S`. A heartbeat is its writer's own: an outside node keeps its setting.
"""
from __future__ import annotations

import os
from pathlib import Path

PROFILE = Path(__file__).with_name("fastdds_writers.xml")
HEARTBEAT_PERIOD_S = 0.1
"""The heartbeat period of :data:`PROFILE`'s writers [s] (Fast DDS's default: 3 s)."""
VARIABLES = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")
"""The variables Fast DDS reads its profile file from (the second, its older name)."""


def use_graph_profile(environ=os.environ) -> bool:
    """Point Fast DDS at :data:`PROFILE`, before ``rclpy.init``, unless ``environ`` names a
    profile file already (the user's is kept); whether it did."""
    if any(environ.get(name) for name in VARIABLES):
        return False
    environ[VARIABLES[0]] = str(PROFILE)
    return True
