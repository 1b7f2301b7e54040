"""The node executables' entry points (setup.py): each imports its node module and runs its
``main``. A stop signal that comes while the module is still importing (``ros2 launch`` stops
every node when one fails, some of them still starting) ends the process quietly with code 130,
as a running node ends on it, instead of a KeyboardInterrupt traceback from deep in an import
(or from the ROS teardown, once rclpy has let go of the signal); once imported, the default
handler is back for rclpy to take over."""
from __future__ import annotations

import importlib
import signal
import sys


def _stopped(signum, _frame):
    sys.exit(128 + signum)


def _run(node: str) -> None:
    signal.signal(signal.SIGINT, _stopped)
    module = importlib.import_module(f"antislip_ros.nodes.{node}")
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        module.main()
    except KeyboardInterrupt:  # a stop signal in the ROS teardown, after rclpy let go of it
        sys.exit(128 + signal.SIGINT)


def plant() -> None:
    _run("plant")


def track_tribology() -> None:
    _run("track_tribology")


def axle_controller() -> None:
    _run("axle_controller")


def distributor_valve() -> None:
    _run("distributor_valve")


def mcap_recorder() -> None:
    _run("mcap_recorder")


def can_bridge() -> None:
    _run("can_bridge")
