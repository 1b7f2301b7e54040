"""``distributor_valve``: the common pressure p_h(t) that follows the brake demand.

Publishes p_h(t_0) at start (transient-local, so late joiners get it), once a scratch valve has
taken one step: the first call of a compiled kernel loads it from numba's cache (about a second,
more on a loaded machine), and p_h(t_0) tells the plant that this node can answer step 0. On
each /brake_demand stamped t_k it advances its valve
(``antislip_ros.core.pneumatics.DistributorValve``) by one control period and publishes
p_h(t_{k+1}) stamped t_{k+1}. Only the plant's demands count (a foreign publisher's are
rejected, counted and named, :mod:`.sources`). A demand stamped off the step grid, for a step
already answered, or not finite is rejected with a warning; one of another run (its
``header.frame_id`` is not the node's ``run_id``) is ignored and counted.
"""
from __future__ import annotations

import math

import numpy as np

from msg_defs import contract, convert

from ..core.pneumatics import DistributorValve as Valve
from . import cdr
from .common import GraphNode, StepOutput, exit_process, message_class, run_node
from .diagnostics import OK, WARN, Diagnostics
from .scenario_params import declare_scenario


class DistributorValve(GraphNode):
    def __init__(self):
        super().__init__(contract.DISTRIBUTOR, realtime=True, below_plant=True)
        self.diagnostics = Diagnostics(self, self._diagnostics)
        scenario = declare_scenario(self, ("run.dt", "distributor."))
        self.dt = scenario.run["dt"]
        self.dt_ns = convert.dt_to_ns(self.dt)
        self.valve = Valve(scenario.distributor, (1,))
        self.next_step = 0
        self.rejected = 0
        self.foreign = 0
        self.out = StepOutput(self, contract.DISTRIBUTOR_PRESSURE,
                              message_class(contract.DISTRIBUTOR_PRESSURE)())
        self.p_h = self.out.view("fluid_pressure")
        self.subscribe_bound(contract.BRAKE_DEMAND, self._on_demand, raw=True)
        Valve(scenario.distributor, (1,)).step(np.zeros(1), self.dt)  # warm: see the module
        self._publish(0, self.valve.p_h)

    def _diagnostics(self) -> list:
        new = self.diagnostics.increase("rejected", self.rejected)
        level, message = ((WARN, f"{new:g} brake demands rejected since last report") if new
                          else (OK, f"p_h of step {self.next_step} published"))
        return [self.diagnostics.status("valve", level, message, {
            "p_h (Pa)": float(self.p_h[0]), "last step published": self.next_step,
            "published": self.out.sent, "rejected demands": self.rejected,
            "demands of another run": self.foreign, **self.realtime_figures()})]

    def _publish(self, step: int, p_h: np.ndarray) -> None:
        self.out.set_stamp(step * self.dt_ns)
        self.p_h[0] = p_h[0]
        self.out.send()

    def _on_demand(self, data: bytes) -> None:
        try:
            t_ns, frame_id, demand = cdr.read_pressure(data)
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().warning(f"brake demand unreadable ({exc}); {self.rejected} rejected "
                                      "so far", throttle_duration_sec=1.0)
            return
        if not self.own_run(frame_id):
            self.foreign += 1
            self.get_logger().warning(f"brake demand of another run ({frame_id[:40]!r}) ignored "
                                      f"({self.foreign} so far)", throttle_duration_sec=1.0)
            return
        self.start_realtime()
        step = convert.step_of(t_ns, self.dt_ns)
        if step is None or step < self.next_step or not math.isfinite(demand):
            self.rejected += 1
            self.get_logger().warning(
                f"brake demand stamped {t_ns} ns rejected (expected step {self.next_step}, "
                f"value {demand!r}); {self.rejected} rejected so far", throttle_duration_sec=1.0)
            return
        if step > self.next_step:
            self.get_logger().warning(f"brake demand jumped from step {self.next_step} to {step}")
        p_h = self.valve.step(np.array([demand]), self.dt)
        self.next_step = step + 1
        self._publish(self.next_step, p_h)


def main(args=None) -> None:
    exit_process(run_node(DistributorValve, args))


if __name__ == "__main__":
    main()
