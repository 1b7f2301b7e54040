"""``axle_controller``: the anti-slip device of one wheelset (parameter ``axle``, 1..4).

For each step k it waits for its inputs stamped t_k: /wheelsets/slip (true creepage and angular
acceleration), or /wheelsets/joint_states when ``control.measurement`` is ``estimated`` (the
device estimates the reference speed from the four wheel speeds itself); its own
/axleN/cylinder_pressure (the watchdog and the adhesion observer); and /wheelsets/adhesion_peak
for a strategy that reads the true peak; the first of them carries p_h(t_k) (its ``effort``).
It then steps the core's controller once and publishes the commanded cylinder pressure stamped
t_k. Each input is bound to the plant's publisher (:mod:`.sources`): another publisher's
message is rejected, counted and named. A state of another run (its ``header.frame_id`` is not
the node's ``run_id``; a cylinder pressure's is its axle), or one older than the last one
answered, is ignored and counted; an input that cannot be read counts as an invalid measurement,
on which the core's controller commands p_h (full pressure when p_h itself is unreadable).
"""
from __future__ import annotations

import itertools
import sys
from typing import NamedTuple

import numpy as np
from rcl_interfaces.msg import IntegerRange, ParameterType
from rclpy.utilities import remove_ros_args

from msg_defs import contract, convert

from ..core import control
from ..core.simulate import estimates, make_controller, make_estimator
from . import cdr
from .common import GraphNode, StepOutput, descriptor, exit_process, message_class, run_node
from .diagnostics import OK, WARN, Diagnostics
from .scenario_params import declare_scenario


class AxleControllerNode(GraphNode):
    def __init__(self):
        axle = _axle_from_args()
        super().__init__(contract.CONTROLLER.format(axle=axle) if axle else "axle_controller",
                         realtime=True, below_plant=True)
        d = descriptor("wheelset this controller serves, 1..4 in the running direction",
                       kind=ParameterType.PARAMETER_INTEGER)
        d.integer_range = [IntegerRange(from_value=1, to_value=4, step=1)]
        self.axle = self.declare_parameter("axle", axle or 1, d).value
        if self.axle not in contract.AXLES:
            raise ValueError(f"axle: {self.axle} is not one of {contract.AXLES}")
        self.index = self.axle - 1
        self.diagnostics = Diagnostics(self, self._diagnostics, contract.AXLE_NAMES[self.index])
        scenario = declare_scenario(self, ("run.dt", "run.seed", "control."))
        self.strategy = scenario.strategy
        self.needs_peak = control.strategy(self.strategy).needs_peak
        self.dt_ns = convert.dt_to_ns(scenario.run["dt"])
        self.controller = make_controller(scenario, (1,))
        self.estimator = (make_estimator(scenario, [scenario.run["seed"]])
                          if estimates(scenario) else None)
        _warm(scenario, self.needs_peak)

        self.inputs = [contract.SLIP if self.estimator is None else contract.JOINT_STATES]
        self.inputs.append(contract.CYLINDER)
        if self.needs_peak:
            self.inputs.append(contract.ADHESION_PEAK)
        self.readers = {t.name: cdr.VectorReader() for t in self.inputs
                        if t is not contract.CYLINDER}
        """The reader of each named-vector input, which keeps its layout."""
        self.current_ns = -1
        self.answered_ns = -1
        self.held: dict[str, object] = {}
        self.ignored = 0
        self.foreign = 0
        self.answered = 0
        msg = message_class(contract.COMMAND)()
        msg.header.frame_id = contract.AXLE_NAMES[self.index]
        self.out = StepOutput(self, contract.COMMAND, msg, self.axle)
        self.command = self.out.view("fluid_pressure")
        for topic in self.inputs:
            self.subscribe_bound(topic, lambda m, key=topic.name: self._on_input(key, m),
                                 self.axle if topic is contract.CYLINDER else None, raw=True,
                                 qos=(contract.CYLINDER_READER_QOS if topic is contract.CYLINDER
                                      else contract.BOUND_READER_QOS))
        self.measurement = scenario.control["measurement"]
        self.get_logger().info(
            f"axle {self.axle}: strategy {self.strategy}, inputs "
            f"{', '.join(t.name for t in self.inputs)}")

    def _on_input(self, key: str, data: bytes) -> None:
        try:
            msg = (_Pressure(*cdr.read_pressure(data)) if key == contract.CYLINDER.name
                   else self.readers[key](data))
        except ValueError as exc:
            self.ignored += 1
            self._bad_input(f"{key}: {exc}")
            return
        cylinder = key == contract.CYLINDER.name
        if not (msg.frame_id == contract.AXLE_NAMES[self.index] if cylinder
                else self.own_run(msg.frame_id)):
            self.foreign += 1
            self.get_logger().warning(f"{key} of another run ({msg.frame_id[:40]!r}) ignored "
                                      f"({self.foreign} so far)", throttle_duration_sec=1.0)
            return
        self.start_realtime()
        t_ns = msg.stamp_ns
        if (t_ns <= self.answered_ns or t_ns < self.current_ns
                or (t_ns == self.current_ns and key in self.held)):
            self.ignored += 1
            self.get_logger().warning(
                f"{key} stamped {t_ns} ns ignored: step {self.current_ns} ns is current "
                f"({self.ignored} ignored)", throttle_duration_sec=1.0)
            return
        if t_ns > self.current_ns:
            self.current_ns = t_ns
            self.held.clear()
        self.held[key] = msg
        self._answer()

    def _answer(self) -> None:
        if len(self.held) < len(self.inputs) or self.answered_ns == self.current_ns:
            return
        if not self.out.confirmed():  # the recorder is to get the first command (HANDSHAKE)
            self.when_confirmed(self.out, self._answer)
            return
        nu, eps = self._measure()
        peak = {}
        if self.needs_peak:
            nu_peak, mu_peak = self._pair(contract.ADHESION_PEAK.name, "position", "velocity")
            peak = {"nu_peak": nu_peak, "mu_peak": mu_peak}
        p_cyl = np.array([self.held[contract.CYLINDER.name].value])
        self.command[0] = self.controller.step(nu, eps, self._p_h(), p_cyl=p_cyl, **peak)[0]
        self.out.set_stamp(self.current_ns)
        self.out.send()
        self.answered += 1
        self.answered_ns = self.current_ns
        self.held.clear()

    def _p_h(self) -> np.ndarray:
        """p_h(t_k) from the first input's effort, as a (1,) array (NaN if unreadable)."""
        msg = self.held[self.inputs[0].name]
        try:
            if msg.name != contract.AXLE_NAMES:
                return convert.vector(msg, "effort")[self.index:self.index + 1]
            return np.array([msg.effort[self.index]])
        except (ValueError, IndexError) as exc:
            self._bad_input(f"p_h: {exc}")
            return np.array([np.nan])

    def _measure(self):
        if self.estimator is None:
            return self._pair(contract.SLIP.name, "position", "velocity")
        try:
            omega = convert.wheel_speeds(self.held[contract.JOINT_STATES.name])
        except ValueError as exc:
            self._bad_input(exc)
            omega = np.full(len(contract.AXLES), np.nan)
        nu, eps, _ = self.estimator.step(omega[None, :])
        return nu[0, self.index:self.index + 1], eps[0, self.index:self.index + 1]

    def _pair(self, key: str, first: str, second: str):
        """Two fields of a named vector at this axle, as (1,) arrays (NaN if unreadable)."""
        msg = self.held[key]
        i = self.index
        try:
            if msg.name != contract.AXLE_NAMES:
                return convert.vector(msg, first)[i:i + 1], convert.vector(msg, second)[i:i + 1]
            return np.array([getattr(msg, first)[i]]), np.array([getattr(msg, second)[i]])
        except (ValueError, IndexError) as exc:
            self._bad_input(exc)
            return np.array([np.nan]), np.array([np.nan])

    def _diagnostics(self) -> list:
        invalid = int(self.controller.invalid_inputs[0])
        new_invalid = self.diagnostics.increase("invalid", invalid)
        last = self.answered_ns // self.dt_ns if self.answered_ns >= 0 else -1
        if new_invalid:
            level = WARN
            message = f"{new_invalid:g} invalid inputs since last report (commanded p_h)"
        else:
            level = OK
            message = f"answered step {last}" if last >= 0 else "waiting for the first state"
        return [self.diagnostics.status("control", level, message, {
            "axle": self.axle, "strategy": self.strategy, "measurement": self.measurement,
            "inputs": ", ".join(t.name for t in self.inputs), "last step answered": last,
            "last stamp answered (s)": self.answered_ns / convert.NS_PER_S if last >= 0 else None,
            "states answered": self.answered, "ignored inputs": self.ignored,
            "inputs of another run": self.foreign, "invalid inputs": invalid,
            **self.realtime_figures()})]

    def _bad_input(self, exc) -> None:
        self.get_logger().warning(f"unreadable input: {exc}", throttle_duration_sec=1.0)


def _warm(scenario, needs_peak: bool) -> None:
    """One step of a scratch controller (and estimator): the first call of a compiled kernel
    loads it from numba's cache (about a second on a loaded machine), which step 0 would wait
    for. Before the node's endpoints exist, so the plant's discovery waits for it."""
    one = np.ones(1)
    peak = {"nu_peak": one, "mu_peak": one} if needs_peak else {}
    make_controller(scenario, (1,)).step(0 * one, 0 * one, one, p_cyl=one, **peak)
    if estimates(scenario):
        make_estimator(scenario, [scenario.run["seed"]]).step(np.ones((1, len(contract.AXLES))))


class _Pressure(NamedTuple):
    """A read /axleN/cylinder_pressure: its stamp and value [Pa]."""

    stamp_ns: int
    frame_id: str
    value: float


def _axle_from_args(argv=None) -> int | None:
    """``-p axle:=N`` among the ROS arguments (those rclpy's ``remove_ros_args`` takes out of
    ``argv``, default ``sys.argv``; the last one wins, as for rclpy) names the node
    ``axle_controller_N``, as the name is needed before the node exists; otherwise the node is
    ``axle_controller`` (remap it with ``-r __node:=...``)."""
    argv = sys.argv if argv is None else argv
    own = iter(remove_ros_args(argv))
    mine = next(own, None)
    ros = []
    for arg in argv:
        if arg == mine:
            mine = next(own, None)
        else:
            ros.append(arg)
    axle = None
    for flag, value in itertools.pairwise(ros):
        if flag in ("-p", "--param") and value.startswith("axle:="):
            try:
                axle = int(value.split(":=", 1)[1])
            except ValueError:
                axle = None
    return axle


def main(args=None) -> None:
    exit_process(run_node(AxleControllerNode, args))


if __name__ == "__main__":
    main()
