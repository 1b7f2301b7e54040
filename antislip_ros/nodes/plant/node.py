"""``plant``: the coach and its brake cylinders, and the step coordinator of the graph.

The plant is the topic transport of the core's lock-step order (``core.lockstep.run_lockstep``):
it publishes the state (:mod:`.topics`), takes p_h(t_k) from the distributor
(:mod:`.inputs`) and one command per axle through the command gate (:mod:`.command_gate`),
paced by its ``timing_mode`` (:mod:`.pacing`). Before step 0 it waits for its peers
(:mod:`.discovery`), refuses to start when another graph shares its topics and binds its inputs
to their publishers (:mod:`..sources`); at standstill or ``run.max_time`` it publishes /run/end
with its report (:mod:`.report`), writes it to ``report_file`` and exits. Its inputs
(p_h, the commands) are subscriptions of a second node, ``plant_inputs``, read with their
``MessageInfo``, which names the publisher (:class:`..sources.InputWait`). The clean-rail
reference of the KPIs is the core's run of the same stop without patches.
"""
from __future__ import annotations

import time

import numpy as np
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from msg_defs import contract, convert

from ...core import control
from ...core.faults import Faults
from ...core.lockstep import Trace, run_lockstep, step_count
from ...core.simulate import clean_rail_distance, kpi_accumulator, kpi_rows
from ...core.tribology import TribologyGrid
from ...core.vehicle import Coach
from .. import cdr
from ..common import (
    GraphNode,
    descriptor,
    exit_process,
    message_class,
    qos_events,
    run_node,
    setting_parameter,
)
from ..diagnostics import Diagnostics, axle_statuses, fault_statuses, plant_status
from ..scenario_params import declare_scenario
from ..sources import InputWait, Sources, node_of
from .command_gate import CommandGate
from .discovery import Discovery, Phase
from .inputs import DistributorPressures, TrackInputs
from .pacing import PACINGS
from .report import end_report, report_json, summary_line
from .topics import PlantTopics

INPUTS_NODE = contract.PLANT + "_inputs"
"""The node of the plant's input subscriptions, which no executor spins. Its own ``__node``
remap (rcl applies a node's own arguments before the process's) keeps its name when the process
is renamed (``-r __node:=NAME``, as ``ros2 launch`` does for ``name:``), which would otherwise
rename both nodes."""
JOINED_CHECK_S = 1.0
"""Wall time between two looks at the graph during the run for what shares the plant's topics
(a publisher the discovery missed before step 0, or one that started later): a timer of the
plant node, so in real time the look (a few ms) comes in a wait with half a period left, never
at a tick."""
SERVE_PERIOD_S = 0.1
"""Wall time between two turns of the plant node's own executor while inputs come (its timers,
the track, parameter services): a turn of rclpy's events executor costs more wall time than
the inputs of a lock-step step."""


class Plant(GraphNode):
    def __init__(self):
        super().__init__(contract.PLANT, listen_for_end=False, realtime=True)
        self.inputs = Node(INPUTS_NODE, context=self.context, start_parameter_services=False,
                           enable_rosout=False,
                           cli_args=["--ros-args", "-r", f"__node:={INPUTS_NODE}"])
        self.diagnostics = Diagnostics(self, self._diagnostics)  # first: see Diagnostics
        pacing = self._pacing_class()
        self.settings = {name: setting_parameter(self, name) for name in contract.PLANT_SETTINGS}
        expected = self._controller_axles()
        wait_recorder = self.declare_parameter("recorder", False, descriptor(
            f"wait for {contract.RECORDER_READY.name} and the {contract.RECORDER} node's "
            "subscriptions before step 0", kind=ParameterType.PARAMETER_BOOL)).value
        self.report_file = self._path_parameter("report_file",
                                                "JSON file for the end-of-run report")
        self.trace_file = self._path_parameter(
            "trace_file", "NPZ file for the time series at the control period")
        self.started_file = self._path_parameter(
            "started_file", "file created when step 0 starts (the run no longer needs the track)")
        self.scenario = declare_scenario(self)

        run = self.scenario.run
        self.dt_ns = convert.dt_to_ns(run["dt"])
        p_max = max(self.scenario.distributor["p_max"], control.P_FULL)
        timeout = self.settings["command_timeout"]
        log = self.get_logger()
        self.pacing = pacing(self._spin, run["dt"], step_count(run), timeout)
        self.gate = CommandGate(expected, hold=pacing.zero_order_hold, dt_ns=self.dt_ns,
                                steps=step_count(run), p_max=p_max, command_timeout=timeout,
                                log=log)
        self.topics = PlantTopics(self, max(1, round(self.settings["clock_period"] / run["dt"])))
        self.pub_scenario = self.publisher(contract.SCENARIO)
        self.pub_end = self.publisher(contract.END_OF_RUN)
        self.track = TrackInputs(self, wait_recorder)
        self.p_h = DistributorPressures(p_max, self.dt_ns, log, "by its tick"
                                        if pacing.zero_order_hold else f"within {timeout:g} s")
        p_h_sub = self._input(contract.DISTRIBUTOR_PRESSURE, self._on_p_h)
        command_subs = {a: self._input(
            contract.COMMAND, lambda m, info, a=a: self._on_command(a, m, info), a)
            for a in contract.AXLES if expected[a - 1]}
        self.sources = Sources(self, self.foreign_log, p_h_sub, command_subs)
        self.input_wait = InputWait(self.context, [p_h_sub, *command_subs.values()])
        self.command_topics = {a: self.resolve_topic_name(contract.COMMAND.endpoint(a))
                               for a in contract.AXLES}
        self.conflicts: list[str] = []
        self.discovery = Discovery(self, self.topics, self.track, self.p_h, command_subs,
                                   wait_recorder)
        self.executor = None
        self.served = 0.0
        self.trace = Trace() if self.trace_file else None
        self.with_peak = False
        """Whether the current step's state carries the adhesion peak."""
        self.p_h_now = 0.0
        self.failsafe_of_step: dict[int, np.ndarray] = {}
        """Per step not yet accounted: which axles braked fail-safe."""
        self.step = -1
        self.phase: str | None = None
        """'running', 'ended: <reason>' or 'aborted'; None during discovery."""
        self.last_obs = None
        self.coach = None
        self.recorder_match: dict[str, str] = {}
        """Command topics whose recording rests on the recorder's side of the match only."""
        self.joined: dict[str, float] = {}
        """What came to share the plant's topics during the run (:meth:`Sources.joined`): its
        text -> the simulated time it was first seen."""

    def _pacing_class(self):
        mode = self.declare_parameter("timing_mode", contract.LOCKSTEP, descriptor(
            "'lockstep': step when every expected command is in (deterministic); 'realtime': "
            "step on the wall clock at the control period, zero-order hold of commands",
            kind=ParameterType.PARAMETER_STRING, choices=contract.TIMING_MODES)).value
        if mode not in PACINGS:
            raise ValueError(f"timing_mode: {mode!r} is not one of "
                             f"{', '.join(contract.TIMING_MODES)}")
        return PACINGS[mode]

    def _controller_axles(self) -> np.ndarray:
        d = descriptor("axles whose controllers are expected; the others brake at p_h "
                       "from the start", kind=ParameterType.PARAMETER_INTEGER_ARRAY)
        axles = list(self.declare_parameter("controller_axles", list(contract.AXLES), d).value)
        if any(a not in contract.AXLES for a in axles) or len(set(axles)) != len(axles):
            raise ValueError(f"controller_axles: {axles} must be distinct axles of "
                             f"{contract.AXLES}")
        return np.array([a in axles for a in contract.AXLES])

    def _path_parameter(self, name: str, text: str) -> str:
        return self.declare_parameter(name, "", descriptor(
            f"{text}; '' = none", kind=ParameterType.PARAMETER_STRING)).value

    def _input(self, topic: contract.Topic, callback, axle: int | None = None):
        """A raw subscription of the inputs node, with the QoS the topic's subscribers request;
        ``callback(data, message_info)``. Its QoS events are served by this node's executor."""
        name, qos = topic.endpoint(axle), topic.reader_qos
        sub = self.inputs.create_subscription(
            message_class(topic), name, callback, qos.profile(), raw=True,
            event_callbacks=qos_events(self, self.resolve_topic_name(name), qos, "subscription",
                                       self.incompatible))
        for handler in sub.event_handlers:
            self.add_waitable(handler)
        return sub

    def _spin(self, timeout: float, lead: float | None = None) -> None:
        """Wait for an input up to ``timeout`` s; then serve one event of the plant node (timers,
        the track, services): when no input came, else at most every ``SERVE_PERIOD_S``; with
        ``lead`` (real time) whenever more than ``lead`` s of ``timeout`` remain, so that serving
        never delays a tick."""
        end = time.monotonic() + timeout
        handled = self.input_wait.spin_once(timeout)
        now = time.monotonic()
        if (end - now > lead if lead is not None
                else not handled or now - self.served >= SERVE_PERIOD_S):
            self.served = now
            self.executor.spin_once(timeout_sec=0.0)

    def destroy_node(self) -> None:
        if hasattr(self, "input_wait"):  # not when __init__ refused a parameter before it
            self.input_wait.close()
            for sub in self.inputs.subscriptions:
                for handler in sub.event_handlers:
                    self.remove_waitable(handler)
        self.inputs.destroy_node()
        super().destroy_node()

    # --- inputs -----------------------------------------------------------------------------
    def _on_p_h(self, data: bytes, info) -> None:
        if self.sources.p_h.accept(info):
            self.p_h.receive(data)

    def _on_command(self, axle: int, data: bytes, info) -> None:
        try:
            decoded = cdr.read_pressure(data)
        except ValueError:
            decoded = None
        source = self.sources.commands[axle]
        if source.accept(info):
            self.gate.receive(axle, decoded, self.pacing.clock())
            return
        self.gate.reject_foreign(axle, decoded)
        source.check_intruders()
        self.gate.intrusion(axle, source.intruders
                            or [source.text(info["publisher_gid"]["data"])])

    def received(self) -> dict[str, int]:
        """Messages of the bound publishers per full topic name (in this node's namespace)."""
        return {self.sources.p_h.topic: 0, **{t: 0 for t in self.command_topics.values()},
                **self.sources.received()}

    def _unconfirmed(self, at_start: dict | None = None) -> dict[str, str]:
        """Per command topic whose publisher is not one of the graph's controllers or its CAN
        bridge (which hold their first command until their publisher has matched every
        subscription, see ``contract.HANDSHAKE``): why its recording rests on the recorder's side
        of the match. At the end (``at_start``: the texts of step 0) the node names the graph
        did not know at step 0 are known; a topic whose bound publisher has left keeps its text."""
        out = {}
        for axle, source in self.sources.commands.items():
            own = (contract.CONTROLLER.format(axle=axle), contract.CAN_BRIDGE)
            infos = [e for e in source.publishers()  # the bound publisher, once bound
                     if source.bound is None or bytes(e.endpoint_gid) == source.bound]
            if not infos and at_start and source.topic in at_start:
                out[source.topic] = at_start[source.topic]
                continue
            others = sorted(node_of(e) for e in infos
                            if e.node_name not in own or not self.is_peer(e))
            if others:
                out[source.topic] = (f"{', '.join(others)}: not one of the graph's controllers, "
                                  "which confirm that their publisher has matched "
                                  f"{contract.RECORDER}'s subscription; the recording rests on "
                                  "the recorder's side of the match")
        return out

    def _own_topics(self) -> list[str]:
        own = [*self.topics.published(), self.pub_scenario.topic_name]
        return [t for t in own if t not in contract.ABSOLUTE_TOPICS]

    def _check_joined(self) -> None:
        """Note what has come to share the plant's topics since step 0 (a publisher the discovery
        had not seen yet, or one that started later) with the simulated time of the step; the
        run goes on, bound to its own publishers, and ends degraded."""
        t_s = max(self.step, 0) * self.dt_ns / convert.NS_PER_S
        for text in self.sources.joined(self._own_topics()):
            if text not in self.joined:
                self.joined[text] = t_s
                self.get_logger().error(f"at t = {t_s:.3f} s another graph or process shares "
                                        f"this graph's topics: {text}")

    def _check_intruders(self) -> None:
        for axle, source in self.sources.commands.items():
            if source.check_intruders():
                self.gate.intrusion(axle, source.intruders)
            elif self.gate.intruded[axle - 1]:
                self.gate.intrusion_over(axle)

    # --- the run ----------------------------------------------------------------------------
    def run(self, executor) -> None:
        self.executor = executor
        scenario, seed = self.scenario, self.scenario.run["seed"]
        clean = clean_rail_distance(scenario, [seed], compiled=False)
        self.pub_scenario.publish(message_class(contract.SCENARIO)(
            data=yaml.safe_dump(scenario.to_dict(), sort_keys=False)))
        missing = self.discovery.run(self._spin, self.settings["discovery_timeout"],
                                     self.settings["controller_timeout"],
                                     self.settings["settle_time"])
        if self.discovery.phase is not Phase.ABORTED:
            self.conflicts = self.sources.conflicts(self._own_topics())
        if self.discovery.phase is Phase.ABORTED or self.conflicts:
            if self.conflicts:
                self.get_logger().error(
                    "refusing to start: another graph or process shares this graph's topics ("
                    + "; ".join(self.conflicts) + "); run it in another ROS_DOMAIN_ID or "
                    "namespace")
            self.phase = "aborted"
            self._end(self._report("aborted", 0, 0.0, None))
            self.finish(2)
            return
        self.sources.bind()
        self.create_timer(JOINED_CHECK_S, self._check_joined,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self.discovery.wait_recorder:
            self.recorder_match = self._unconfirmed()
        if self.started_file:
            with open(self.started_file, "w", encoding="utf-8") as f:
                f.write("step 0\n")
        for axle in missing.controllers:
            self.gate.mark_failsafe(axle, "controller not found before step 0"
                                    + missing.cause(axle))
        x0, dx, names, values = self.track.grid
        grid = TribologyGrid(x0, dx, names, values[None], self.track.patches)
        acc = kpi_accumulator(scenario, 1)
        coach = self.coach = Coach(scenario, grid, [seed])
        self.start_realtime()
        self.pacing.start()
        self.phase = "running"
        finish = run_lockstep(coach, self, scenario.run, acc)
        self.pacing.stop()
        self.phase = f"ended: {finish.reason}"
        if self.trace is not None:
            t, fields = self.trace.arrays()
            np.savez(self.trace_file, t=t, **fields)
        kpi = kpi_rows(acc, scenario, [seed], clean)[0]
        if self.discovery.wait_recorder:
            self.recorder_match = self._unconfirmed(self.recorder_match)
        self._end(self._report(finish.reason, finish.steps, finish.obs.t, kpi))
        self.finish(0)

    def _report(self, reason: str, steps: int, t_s: float, kpi: dict | None) -> dict:
        return end_report(reason, steps, t_s, kpi, self.gate, self.p_h, self._timing(steps),
                          self.pacing.stall_report(), self.topics.published(), self.received(),
                          run_id=self.run_id, foreign=self._foreign(),
                          conflict="; ".join(self.conflicts) or None,
                          realtime=self.realtime.as_dict(), recorder_match=self.recorder_match,
                          joined=self.joined, faults=self._faults())

    def _faults(self) -> list[dict]:
        """The faults injected (:meth:`core.faults.Faults.report`); before step 0 as given."""
        if self.coach is None:
            return Faults(self.scenario.faults, 1, np.zeros((1, 4))).report()
        return self.coach.faults.report()

    def _foreign(self) -> dict:
        """The foreign publishers this node rejected, under its full name (the shape of
        ``antislip run``'s report, which adds the other nodes')."""
        log = self.foreign_log.topics
        return {self.get_fully_qualified_name(): log} if log else {}

    # --- the transport of core.lockstep ------------------------------------------------------
    def wants_peak(self, k: int) -> bool:
        """The adhesion peak costs most of an observation: only for a controller that needs it."""
        self.with_peak = self.topics.read_by_others(self.topics.peak)
        return self.with_peak

    def distributor_pressure(self, k: int) -> np.ndarray:
        t_ns = k * self.dt_ns
        self.step = k
        self._check_intruders()
        self.pacing.begin_step(k)
        self.gate.open(t_ns)
        self.pacing.wait_for_p_h(lambda: self.p_h.has(t_ns))
        self.p_h_now = self.p_h.take(t_ns, self.p_h_now)
        return np.array([self.p_h_now])

    def send_state(self, k: int, obs, p_h: np.ndarray) -> None:
        t_ns = k * self.dt_ns
        withheld = None if obs.withheld is None else obs.withheld[0]
        if withheld is not None:
            self.gate.withhold(withheld)
        self.gate.state_sent(k, self.pacing.clock())
        self.pacing.state_sent(k, time.monotonic())
        self.topics.send_state(t_ns, obs, p_h[0], self.with_peak, withheld)

    def send_late(self, k: int, obs) -> None:
        self.topics.send_late(k * self.dt_ns, obs)

    def commands(self, k: int, obs, p_h: np.ndarray) -> np.ndarray:
        self.pacing.wait_for_commands(k, self.gate, lambda: self.p_h.has((k + 1) * self.dt_ns))
        command, failsafe = self.gate.resolve(self.p_h_now, self.pacing.clock())
        self.failsafe_of_step[k] = failsafe
        return command[None, :]

    def send_demand(self, k: int, demand: float) -> None:
        self.topics.send_demand(k * self.dt_ns, demand)

    def outputs(self, k: int, obs, command: np.ndarray, p_h: np.ndarray) -> None:
        self.topics.send_outputs(k, k * self.dt_ns, obs, command[0], p_h[0],
                                 self.failsafe_of_step.pop(k))
        self.last_obs = obs
        if self.trace is not None:
            self.trace.append(obs, command, p_h)

    # --- diagnostics ------------------------------------------------------------------------
    def _diagnostics(self) -> list:
        running = self.phase == "running"
        wall = (time.monotonic() - self.pacing.wall0 if running
                else self.pacing.wall_s if self.phase else 0.0)
        obs = self.last_obs
        figures = {"speed (m/s)": obs.v[0] if obs is not None else None,
                   "position (m)": obs.x[0] if obs is not None else None,
                   "p_h (Pa)": self.p_h_now, "p_h missing": self.p_h.missing,
                   "fail-safe axles": int(self.gate.failsafe.sum()),
                   "foreign messages": self.foreign_log.total(),
                   "stalls": len(self.pacing.stalls), "stalled (s)": self.pacing.stalled_s,
                   **self._supply_figures(), **self.realtime_figures()}
        new = self.diagnostics.increase("stalls", len(self.pacing.stalls))
        return [*axle_statuses(self.diagnostics, self.gate, self.phase is not None),
                *fault_statuses(self.diagnostics, self._faults()),
                plant_status(self.diagnostics, phase=self.phase or self.discovery.phase.value,
                             step=self.step, dt=self.scenario.run["dt"], mode=self.pacing.name,
                             executor=self.executor_kind, wall_s=wall, figures=figures,
                             warning=f"the plant stalled {new:g} time(s) since last report"
                             if new else "")]

    def _supply_figures(self) -> dict:
        """The auxiliary reservoir's pressure and its least so far (``supply.model:
        reservoir``; nothing without it)."""
        coach = self.coach
        if coach is None or not coach.reservoir:
            return {}
        return {"supply (Pa)": coach.p_supply[0], "supply min (Pa)": coach.supply_min[0],
                "supply short (s)": coach.supply_short_s[0]}

    # --- the end ----------------------------------------------------------------------------
    def _timing(self, steps: int) -> dict:
        return self.pacing.timing(steps, self.gate, self.executor_kind)

    def _end(self, report: dict) -> None:
        for out in self.topics.outputs:  # a message not yet acknowledged dies with its publisher
            out.pub.wait_for_all_acked(Duration(seconds=contract.FINAL_ACK_TIMEOUT_S))
        text = report_json(report)
        if self.report_file:
            with open(self.report_file, "w", encoding="utf-8") as f:
                f.write(text + "\n")
        self.pub_end.publish(message_class(contract.END_OF_RUN)(data=text))
        line = summary_line(report)
        if line is not None:
            self.get_logger().info(line)
        self.pub_end.wait_for_all_acked(Duration(seconds=contract.FINAL_ACK_TIMEOUT_S))
        self.pacing.sleep_until(time.monotonic() + 0.1)


def main(args=None) -> None:
    exit_process(run_node(Plant, args))

