"""The node executables' entry points (setup.py): each imports its node module and runs its
``main``. A stop signal that comes while the module is still importing (``ros2 launch`` stops
every node when one fails, some of them still starting) ends the process quietly with code 130,
as a running node ends on it, instead of a KeyboardInterrupt traceback from deep in an import
(or from the ROS teardown, once rclpy has let go of the signal); once imported, the default
handler is back for rclpy to take over."""
from __future__ import annotations

import functools
import importlib
import signal
import sys

EXECUTABLES = ("plant", "track_tribology", "axle_controller", "distributor_valve", "mcap_recorder",
               "can_bridge")
"""The node executables, each ``antislip_ros.nodes.NAME``'s ``main``."""
NODE_MODULE = __package__ + ".{}"
"""The module of a node executable."""


def _stopped(signum, _frame):
    sys.exit(128 + signum)


def run(node: str) -> None:
    """Import the node module ``node`` and run its ``main``."""
    signal.signal(signal.SIGINT, _stopped)
    module = importlib.import_module(NODE_MODULE.format(node))
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        module.main()
    except KeyboardInterrupt:  # a stop signal in the ROS teardown, after rclpy let go of it
        sys.exit(128 + signal.SIGINT)


def __getattr__(name: str):
    """``start.NAME``, the entry point of the node executable ``NAME`` (setup.py)."""
    if name not in EXECUTABLES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return functools.partial(run, name)
