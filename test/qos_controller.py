"""The controller of examples/external_controller.py with another command QoS, as a controller
written to another version of the contract offers it:

    python qos_controller.py RELIABILITY DURABILITY DEPTH --ros-args -p axle:=2

e.g. ``reliable volatile 200`` (an earlier README's) or ``best_effort volatile 10``."""
import importlib.util
import sys
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "external_controller.py"

if __name__ == "__main__":
    reliability, durability, depth = sys.argv[1:4]
    del sys.argv[1:4]
    spec = importlib.util.spec_from_file_location("external_controller", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    example.COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                                     reliability=ReliabilityPolicy[reliability.upper()],
                                     durability=DurabilityPolicy[durability.upper()])
    sys.exit(example.main())
