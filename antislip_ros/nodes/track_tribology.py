"""``track_tribology``: realise the scenario's stochastic tribology field and publish it once.

The field of the run's seed (``antislip_ros.core.tribology.realise``) goes out on /track/tribology
(the random grid) and /track/patches (the contaminated patches: the scenario's fixed ones, then
those drawn for the seed, exactly as the core samples them), both transient-local so that a node
joining later still gets them. The node stays up until /run/end.
"""
from __future__ import annotations

import array

from std_msgs.msg import MultiArrayDimension

from msg_defs import contract, convert

from ..core.tribology import realise
from .common import GraphNode, exit_process, message_class, run_node
from .diagnostics import OK, Diagnostics
from .scenario_params import declare_scenario


def _array_message(topic, dims, offset, data):
    msg = message_class(topic)()
    msg.layout.dim = [MultiArrayDimension(label=label, size=s, stride=st)
                      for label, s, st in dims]
    msg.layout.data_offset = offset
    msg.data = array.array("d", data.tobytes())
    return msg


class TrackTribology(GraphNode):
    def __init__(self):
        super().__init__(contract.TRACK)
        self.figures: dict = {}
        self.diagnostics = Diagnostics(self, lambda: [self.diagnostics.status(
            "tribology field", OK, "published", self.figures)])
        scenario = declare_scenario(self, ("run.seed", "track.", "patches.", "contamination."))
        grid = realise(scenario.track, list(scenario.patches), [scenario.run["seed"]],
                       scenario.contamination)
        patches = grid.run_patches(0)
        self.grid_pub = self.publisher(contract.TRIBOLOGY)
        self.patch_pub = self.publisher(contract.PATCHES)
        layout = convert.grid_layout(grid.x0, grid.dx, grid.names, grid.values[0])
        self.grid_pub.publish(_array_message(contract.TRIBOLOGY, *layout))
        self.patch_pub.publish(_array_message(
            contract.PATCHES, *convert.patches_layout(patches, grid.names)))
        drawn = len(patches) - len(grid.patches)
        self.figures = {"seed": scenario.run["seed"], "grid points": grid.values.shape[1],
                        "x0 (m)": grid.x0, "dx (m)": grid.dx,
                        "parameters": ", ".join(grid.names), "patches": len(patches),
                        "drawn patches": drawn}
        self.get_logger().info(
            f"published the tribology field of seed {scenario.run['seed']}: "
            f"{grid.values.shape[1]} points from {grid.x0:g} m every {grid.dx:g} m, "
            f"{len(patches)} patch(es), {drawn} of them drawn")


def main(args=None) -> None:
    exit_process(run_node(TrackTribology, args))


if __name__ == "__main__":
    main()
