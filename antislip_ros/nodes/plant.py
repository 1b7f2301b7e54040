"""``plant``: the coach, its brake cylinders and the step coordinator of the graph.

It runs the same control period as ``antislip_ros.core.simulate`` over topics: observe the coach
at t_k and publish the state (``msg_defs.contract``), take p_h(t_k) from the distributor and one
command per axle, account the KPIs, advance the coach to t_{k+1}. ``timing_mode``:

- ``lockstep`` (default, deterministic): before step 0 it waits for every participant (see
  ``contract.HANDSHAKE``); each step waits for p_h and every expected command stamped t_k.
- ``realtime``: each step starts on a wall-clock tick of the control period; the latest valid
  command of each axle is held (zero-order hold); command latency, period jitter and missed
  deadlines are measured.

An axle whose controller is silent for ``command_timeout`` (wall time) brakes at p_h (fail-safe)
until a valid command of its controller arrives again. Invalid commands are rejected with a
warning, counted per axle and reason, and never applied. At standstill or ``run.max_time`` the
plant publishes /run/end with its report (KPIs, rejections, fail-safe events, timing), writes it to
``report_file`` and exits. The clean-rail reference distance of the KPIs is the core's in-process
run of the same scenario without patches.
"""
from __future__ import annotations

import json
import math
import sys
import time

import numpy as np
import yaml
from rcl_interfaces.msg import FloatingPointRange, ParameterType
from rclpy.duration import Duration

from msg_defs import contract, convert

from ..core import control
from ..core.kpi import KpiAccumulator
from ..core.simulate import TRACE_FIELDS, demand, simulate
from ..core.tribology import TribologyGrid
from ..core.vehicle import Coach
from . import cdr
from .common import GraphNode, StepOutput, descriptor, message_class, run_node
from .scenario_params import declare_scenario

MODES = ("lockstep", "realtime")
N_AXLES = len(contract.AXLES)


def _float_param(node, name, default, lo, hi, text):
    d = descriptor(text, kind=ParameterType.PARAMETER_DOUBLE)
    d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return node.declare_parameter(name, default, d).value


def _vector(names, fields):
    """A JointState used as named vector: ``names``, zeros in ``fields``, the others empty."""
    msg = message_class(contract.SLIP)()
    msg.name = list(names)
    for field in fields:
        setattr(msg, field, [0.0] * len(names))
    return msg


def _pressure(frame_id: str = ""):
    msg = message_class(contract.CYLINDER)()
    msg.header.frame_id = frame_id
    return msg


class Plant(GraphNode):
    def __init__(self):
        super().__init__(contract.PLANT, listen_for_end=False)
        self.mode = self.declare_parameter("timing_mode", "lockstep", descriptor(
            "'lockstep': step when every expected command is in (deterministic); 'realtime': "
            "step on the wall clock at the control period, zero-order hold of commands",
            kind=ParameterType.PARAMETER_STRING, choices=MODES)).value
        if self.mode not in MODES:
            raise ValueError(f"timing_mode: {self.mode!r} is not one of {', '.join(MODES)}")
        self.command_timeout = _float_param(
            self, "command_timeout", 1.0, 1e-3, 600.0,
            "wall time [s] a controller may stay silent before its axle goes fail-safe")
        self.discovery_timeout = _float_param(
            self, "discovery_timeout", 30.0, 0.1, 3600.0,
            "wall time [s] to wait for every participant before step 0")
        self.settle_time = _float_param(
            self, "settle_time", 0.5, 0.0, 10.0,
            "wall time [s] between discovery and step 0, for every peer to match back")
        d = descriptor("axles whose controllers are expected; the others brake at p_h "
                       "from the start", kind=ParameterType.PARAMETER_INTEGER_ARRAY)
        axles = list(self.declare_parameter("controller_axles", list(contract.AXLES), d).value)
        if any(a not in contract.AXLES for a in axles) or len(set(axles)) != len(axles):
            raise ValueError(f"controller_axles: {axles} must be distinct axles of {contract.AXLES}")
        self.expected = np.array([a in axles for a in contract.AXLES])
        self.wait_recorder = self.declare_parameter("recorder", False, descriptor(
            f"wait for {contract.RECORDER_READY.name} and the {contract.RECORDER} node's "
            "subscriptions before step 0", kind=ParameterType.PARAMETER_BOOL)).value
        self.clock_period = _float_param(
            self, "clock_period", 0.1, 0.0, 10.0,
            "simulated time [s] between /clock messages (0 = every control step); every clock "
            "message costs each node on simulation time a callback")
        self.report_file = self.declare_parameter("report_file", "", descriptor(
            "JSON file for the end-of-run report; '' = none",
            kind=ParameterType.PARAMETER_STRING)).value
        self.trace_file = self.declare_parameter("trace_file", "", descriptor(
            "NPZ file for the time series at the control period; '' = none",
            kind=ParameterType.PARAMETER_STRING)).value
        self.scenario = declare_scenario(self)

        run = self.scenario.run
        self.dt = run["dt"]
        self.dt_ns = convert.dt_to_ns(self.dt)
        self.steps = int(np.ceil(run["max_time"] / self.dt))
        self.p_max = max(self.scenario.distributor["p_max"], control.P_FULL)
        self.seed = run["seed"]
        self.clock_every = max(1, round(self.clock_period / self.dt))

        self.grid = None
        self.patches = None
        self.p_h_by_ns: dict[int, float] = {}
        self.failsafe = ~self.expected
        self.got = np.zeros(N_AXLES, bool)
        self.got_value = np.zeros(N_AXLES)
        self.last_ns = np.full(N_AXLES, -1, dtype=np.int64)
        self.last_value = np.zeros(N_AXLES)
        self.last_wall = np.zeros(N_AXLES)
        self.missing = 0
        self.waiting = np.zeros(N_AXLES, bool)
        self.expect_ns = -1
        self.rejected = {name: {} for name in contract.AXLE_NAMES}
        self.events: list[dict] = []
        self.p_h_missing = 0
        self.publish_wall = np.full(self.steps + 1, np.nan)
        self.latency: list[list[float]] = [[] for _ in contract.AXLES]
        self.missed = np.zeros(N_AXLES, dtype=np.int64)

        names = contract.AXLE_NAMES
        self.out_slip = StepOutput(self, contract.SLIP, _vector(names, ("position", "velocity", "effort")))
        self.out_joint = StepOutput(self, contract.JOINT_STATES, _vector(names, ("velocity", "effort")))
        self.out_peak = StepOutput(self, contract.ADHESION_PEAK, _vector(names, ("position", "velocity")))
        self.out_clock = StepOutput(self, contract.CLOCK, message_class(contract.CLOCK)())
        self.out_demand = StepOutput(self, contract.BRAKE_DEMAND, _pressure())
        self.out_cyl = [StepOutput(self, contract.CYLINDER, _pressure(n), a) for a, n in zip(contract.AXLES, names)]
        self.out_diag = StepOutput(self, contract.DIAGNOSTICS,
                                   _vector(contract.diagnostic_channels(), ("position",)))
        self.outputs = [self.out_slip, self.out_joint, self.out_peak, self.out_clock, self.out_demand,
                        *self.out_cyl, self.out_diag]
        self.recorder_readers: dict[str, int] = {}
        """Per output: how many of its subscriptions before step 0 were the recorder's."""
        self.pub_scenario = self.publisher(contract.SCENARIO)
        self.pub_end = self.publisher(contract.END_OF_RUN)
        self.recorder_ready = None
        if self.wait_recorder:
            self.subscribe(contract.RECORDER_READY, self._on_recorder_ready)
        self.subscribe(contract.TRIBOLOGY, self._on_grid)
        self.subscribe(contract.PATCHES, self._on_patches)
        self.subscribe(contract.DISTRIBUTOR_PRESSURE, self._on_p_h, raw=True)
        self.received = {name: 0 for name in (contract.DISTRIBUTOR_PRESSURE.name, *contract.COMMAND.names())}
        self.command_subs = {a: self.subscribe(contract.COMMAND, lambda m, a=a: self._on_command(a, m), a, raw=True)
                             for a in contract.AXLES if self.expected[a - 1]}

    def _state_messages(self, t_ns: int, obs, p_h: float) -> None:
        """/wheelsets/slip and /wheelsets/joint_states of step k, ready to send."""
        for out, fields, values in ((self.out_slip, ("position", "velocity", "effort"),
                                     (obs.creepage[0], obs.ang_acc[0], p_h)),
                                    (self.out_joint, ("velocity", "effort"), (obs.omega[0], p_h))):
            out.set_stamp(t_ns)
            for field, value in zip(fields, values):
                out.view(field)[:] = value

    def _peak_message(self, t_ns: int, obs) -> None:
        """/wheelsets/adhesion_peak of step k, ready to send."""
        self.out_peak.set_stamp(t_ns)
        self.out_peak.view("position")[:] = obs.nu_peak[0]
        self.out_peak.view("velocity")[:] = obs.mu_peak[0]

    def _send_state(self, t_ns: int, obs, with_peak: bool) -> list[StepOutput]:
        """Send what a controller may wait for: /wheelsets/slip, and /wheelsets/joint_states and
        /wheelsets/adhesion_peak (``with_peak``) when more than the recorder reads them; the
        others are returned, to be sent once the work nobody waits for is done."""
        self.out_slip.send()
        later = []
        if self._read_by_others(self.out_joint):
            self.out_joint.send()
        else:
            later.append(self.out_joint)
        if with_peak:
            self._peak_message(t_ns, obs)
            self.out_peak.send()
        else:
            later.append(self.out_peak)
        return later

    def _read_by_others(self, out: StepOutput) -> bool:
        """Whether ``out`` has a subscriber besides the recorder (a controller may wait for it)."""
        return out.pub.get_subscription_count() > self.recorder_readers.get(out.name, 0)

    def _send_demand(self, t_ns: int, demand_pa: float) -> None:
        """The brake demand of step k, from which the distributor computes p_h(t_{k+1})."""
        self.out_demand.set_stamp(t_ns)
        self.out_demand.view("fluid_pressure")[0] = demand_pa
        self.out_demand.send()

    def _send_outputs(self, k: int, t_ns: int, obs, command, p_h, failsafe) -> None:
        """The rest of step k, which nobody waits for: /clock, cylinder pressures, diagnostics."""
        if k % self.clock_every == 0:
            self.out_clock.set_stamp(t_ns)
            self.out_clock.send()
        for i, out in enumerate(self.out_cyl):
            out.set_stamp(t_ns)
            out.view("fluid_pressure")[0] = obs.p_cyl[0, i]
            out.send()
        self.out_diag.set_stamp(t_ns)
        self.out_diag.view("position")[:] = convert.diagnostics_values(
            {"x": obs.x[0], "v": obs.v[0], "p_h": p_h, "stopped": float(obs.stopped[0]),
             "stop_time": obs.stop_time[0], "stop_x": obs.stop_x[0]},
            {"axle_x": obs.axle_x[0], "mu_used": obs.mu_used[0], "wheel_load": obs.wheel_load[0],
             "locked": obs.locked[0], "p_cmd": command, "failsafe": failsafe})
        self.out_diag.send()

    # --- inputs ---------------------------------------------------------------------------
    def _on_grid(self, msg) -> None:
        try:
            self.grid = convert.grid_from_msg(msg)
        except ValueError as exc:
            self.get_logger().error(f"tribology grid rejected: {exc}")

    def _on_patches(self, msg) -> None:
        try:
            self.patches = convert.patches_from_msg(msg)
        except ValueError as exc:
            self.get_logger().error(f"patches rejected: {exc}")

    def _on_recorder_ready(self, msg) -> None:
        self.recorder_ready = msg.data

    def _on_p_h(self, data: bytes) -> None:
        self.received[contract.DISTRIBUTOR_PRESSURE.name] += 1
        try:
            t_ns, _, value = cdr.read_pressure(data)
        except ValueError as exc:
            self.get_logger().warning(f"distributor pressure unreadable: {exc}", throttle_duration_sec=1.0)
            return
        if convert.pressure_fault(value, self.p_max) or convert.step_of(t_ns, self.dt_ns) is None:
            self.get_logger().warning(f"distributor pressure {value!r} stamped {t_ns} ns rejected",
                                      throttle_duration_sec=1.0)
            return
        self.p_h_by_ns[t_ns] = value

    def _on_command(self, axle: int, data: bytes) -> None:
        i = axle - 1
        self.received[contract.COMMAND.for_axle(axle)] += 1
        try:
            t_ns, frame_id, value = cdr.read_pressure(data)
            fault = (("wrong_axle" if frame_id != contract.AXLE_NAMES[i] else None)
                     or convert.pressure_fault(value, self.p_max))
        except ValueError:
            t_ns, frame_id, value, fault = -1, "?", math.nan, "unreadable"
        if fault is None:
            if self.mode == "lockstep":
                fault = convert.classify_stamp(t_ns, self.expect_ns, self.dt_ns)
            elif convert.step_of(t_ns, self.dt_ns) is None:
                fault = "off_grid"
            elif t_ns > self.expect_ns:
                fault = "future"
            elif t_ns <= self.last_ns[i]:
                fault = "stale"
        if fault is not None:
            counts = self.rejected[contract.AXLE_NAMES[i]]
            counts[fault] = counts.get(fault, 0) + 1
            text = (f"axle {axle}: command {value!r} stamped {t_ns} ns ({frame_id!r}) "
                    f"rejected: {fault} ({counts[fault]} so far)")
            if counts[fault] == 1:  # the first of each reason always, then at most 2 per second
                self.get_logger().warning(text)
            else:
                self.get_logger().warning(text, throttle_duration_sec=0.5)
            if fault == "stale" and self.failsafe[i] and self.expected[i]:
                self._restore(i, "its controller answers again")
            return
        now = time.monotonic()
        step = t_ns // self.dt_ns
        if step < self.publish_wall.size:
            self.latency[i].append(now - self.publish_wall[step])
        self.last_ns[i], self.last_value[i], self.last_wall[i] = t_ns, value, now
        if t_ns == self.expect_ns and not self.got[i]:
            self.got[i] = True
            self.got_value[i] = value
            if self.waiting[i]:  # an axle fail-safe at the step's start is not waited for
                self.missing -= 1
        if self.failsafe[i]:
            self._restore(i, "valid command")

    def _restore(self, i: int, why: str) -> None:
        self.failsafe[i] = False
        self._event(i, "controlled", why)

    def _event(self, i: int, event: str, why: str) -> None:
        t = self.expect_ns / convert.NS_PER_S
        self.events.append({"axle": i + 1, "event": event, "t_s": t, "reason": why})
        text = f"axle {i + 1}: {event} at t = {t:.3f} s ({why})"
        # rclpy's logger refuses another severity from the same call site
        if event == "failsafe":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    # --- discovery ------------------------------------------------------------------------
    def _participants_missing(self) -> list[tuple[str, str]]:
        """What step 0 still waits for, as (kind, text): kind 'essential' (the run cannot
        start without it), 'controller' (its axle starts fail-safe), 'match' or 'recorder'
        (the run starts, but a subscriber may miss the first messages)."""
        missing = []
        if self.grid is None:
            missing.append(("essential", contract.TRIBOLOGY.name))
        if self.patches is None:
            missing.append(("essential", contract.PATCHES.name))
        if 0 not in self.p_h_by_ns:
            missing.append(("essential", "p_h(t_0)"))
        if self.out_demand.pub.get_subscription_count() < 1:
            missing.append(("essential", "a subscriber of " + contract.BRAKE_DEMAND.name))
        readers = set()
        for topic in (contract.SLIP, contract.JOINT_STATES):
            readers |= {(e.node_namespace, e.node_name)
                        for e in self.get_subscriptions_info_by_topic(topic.name)}
        for axle, sub in self.command_subs.items():
            name = contract.COMMAND.for_axle(axle)
            publishers = self.get_publishers_info_by_topic(name)
            if not {(e.node_namespace, e.node_name) for e in publishers} & readers:
                missing.append(("controller", f"the controller of axle {axle}"))
            elif sub.get_publisher_count() < len(publishers):  # else its first commands are lost
                missing.append(("match", f"a match with every publisher of {name}"))
        for out in self.outputs:
            # a volatile sample reaches only the subscribers its publisher has matched
            subscribers = self.get_subscriptions_info_by_topic(out.name)
            if out.pub.get_subscription_count() < len(subscribers):
                missing.append(("match", f"a match with every subscriber of {out.name}"))
            recorders = sum(e.node_name == contract.RECORDER for e in subscribers)
            self.recorder_readers[out.name] = recorders
            if self.wait_recorder and not recorders:
                missing.append(("recorder", f"{contract.RECORDER} on {out.name}"))
        if self.wait_recorder and self.recorder_ready is None:
            missing.append(("recorder", contract.RECORDER_READY.name))
        return missing

    def _discover(self, executor) -> bool:
        deadline = time.monotonic() + self.discovery_timeout
        missing = self._participants_missing()
        while missing and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            missing = self._participants_missing()
        for kind, text in missing:
            consequence = {"essential": "", "controller": "; its axle starts fail-safe",
                           "match": "; a subscriber may miss the first messages",
                           "recorder": "; the recording may miss the first messages"}[kind]
            self.get_logger().error(
                f"after {self.discovery_timeout:g} s still missing: {text}{consequence}")
        if any(kind == "essential" for kind, _ in missing):
            return False
        for axle in self.command_subs:
            if ("controller", f"the controller of axle {axle}") in missing:
                self.failsafe[axle - 1] = True
                self.expect_ns = 0
                self._event(axle - 1, "failsafe", "controller not found before step 0")
        settle_end = time.monotonic() + self.settle_time
        while (rest := settle_end - time.monotonic()) > 0:
            executor.spin_once(timeout_sec=rest)
        return True

    # --- the run --------------------------------------------------------------------------
    def run(self, executor) -> None:
        scenario = self.scenario
        self.clean_distance = simulate(scenario.replace(patches=[]), clean_rail=False).kpis[0][
            "stopping_distance_m"]
        self.pub_scenario.publish(message_class(contract.SCENARIO)(
            data=yaml.safe_dump(scenario.to_dict(), sort_keys=False)))
        if not self._discover(executor):
            self._end(executor, "aborted", None, 0, 0.0)
            self.finish(2)
            return
        x0, dx, names, values = self.grid
        coach = Coach(scenario, TribologyGrid(x0, dx, names, values[None], self.patches), [self.seed])
        acc = KpiAccumulator(1, self.dt, scenario.cylinder["volume"], scenario.run["demand_start"])
        self.rows = [] if self.trace_file else None
        pending = None
        p_h = 0.0
        command = np.zeros(N_AXLES)
        failsafe_now = np.zeros(N_AXLES)
        self.wall0 = time.monotonic()
        self.starts = np.full(self.steps + 1, np.nan)
        self.wakes = np.full(self.steps + 1, np.nan)
        k = 0
        for k in range(self.steps + 1):
            t_ns = k * self.dt_ns
            # the adhesion peak costs most of an observation: it comes first only for a
            # controller that needs it (adaptive)
            peak_first = self._read_by_others(self.out_peak)
            obs = coach.observe(with_peak=peak_first)
            if self.mode == "realtime":
                self._sleep_until(executor, self.wall0 + k * self.dt)
            self.expect_ns = t_ns
            self.got[:] = False
            self.waiting = waiting = self.expected & ~self.failsafe
            self.missing = int(waiting.sum())
            if self.mode == "lockstep":
                self._wait(executor, lambda: t_ns in self.p_h_by_ns)
            p_h = self._p_h_at(t_ns, p_h)
            self._state_messages(t_ns, obs, p_h)
            self.starts[k] = self.publish_wall[k] = time.monotonic()
            later = self._send_state(t_ns, obs, peak_first)
            demand_pa = demand(scenario, k * self.dt)
            if self.mode == "realtime":  # the distributor has the period for p_h(t_{k+1})
                self._send_demand(t_ns, demand_pa)
            # while the controllers answer: the previous step's KPIs and outputs, then what
            # only the recorder reads
            if pending is not None:
                self._account(acc, *pending)
            if not peak_first:
                obs = coach.observe()  # the same instant, now with the adhesion peak
                self._peak_message(t_ns, obs)
            for out in later:
                out.send()
            if self.mode == "lockstep":
                self._wait(executor, lambda: self.missing == 0)
            else:
                self._sleep_until(executor, self.wall0 + (k + 1) * self.dt)
                self.wakes[k] = time.monotonic()
            self._commands(waiting, p_h, t_ns, command, failsafe_now)
            if self.mode == "lockstep":  # p_h(t_{k+1}) comes while the coach advances
                self._send_demand(t_ns, demand_pa)
            pending = (k, t_ns, obs, command.copy(), p_h, failsafe_now.copy())
            if obs.stopped.all() or k == self.steps:
                break
            coach.advance(command[None, :], np.array([p_h]), self.dt)
        self._account(acc, *pending)
        self.wall_s = time.monotonic() - self.wall0
        reason = "standstill" if obs.stopped.all() else "max_time"
        kpi = acc.result({"strategy": scenario.strategy,
                          "measurement": scenario.control["measurement"]}, [self.clean_distance])[0]
        kpi["seed"] = self.seed
        if self.rows is not None:
            self._write_trace(self.rows)
        self._end(executor, reason, kpi, k + 1, obs.t)
        self.finish(0)

    def _account(self, acc, k, t_ns, obs, command, p_h, failsafe) -> None:
        """Step k's KPIs, outputs and trace row, once its commands are in."""
        acc.update(obs, command[None, :], np.array([p_h]))
        self._send_outputs(k, t_ns, obs, command, p_h, failsafe)
        if self.rows is not None:
            self.rows.append((obs, command, p_h))

    def _sleep_until(self, executor, wall: float) -> None:
        while (rest := wall - time.monotonic()) > 0:
            executor.spin_once(timeout_sec=rest)

    def _wait(self, executor, done) -> None:
        """Spin until ``done()`` or ``command_timeout`` (wall time) has passed."""
        deadline = time.monotonic() + self.command_timeout
        while not done() and (rest := deadline - time.monotonic()) > 0:
            executor.spin_once(timeout_sec=rest)

    def _p_h_at(self, t_ns: int, held: float) -> float:
        """p_h(t_k): the distributor's value stamped t_k, else its latest one before (held)."""
        value = self.p_h_by_ns.get(t_ns)
        if value is None:
            self.p_h_missing += 1
            earlier = [t for t in self.p_h_by_ns if t < t_ns]
            value = self.p_h_by_ns[max(earlier)] if earlier else held
            self.get_logger().warning(f"no distributor pressure for t = {t_ns * 1e-9:.3f} s; "
                                      f"holding {value:.0f} Pa", throttle_duration_sec=1.0)
        for t in [t for t in self.p_h_by_ns if t < t_ns]:
            del self.p_h_by_ns[t]
        return value

    def _commands(self, waiting, p_h, t_ns, command, failsafe_now) -> None:
        """This step's command per axle into ``command``; fail-safe axles brake at p_h."""
        now = time.monotonic()
        for i in range(N_AXLES):
            if self.got[i]:
                command[i] = self.got_value[i]
            elif self.mode == "lockstep":
                if waiting[i]:
                    self.failsafe[i] = True
                    self._event(i, "failsafe", f"no valid command within {self.command_timeout:g} s")
                command[i] = p_h
            else:
                if self.expected[i]:
                    self.missed[i] += 1
                heard = max(self.last_wall[i], self.wall0)
                if self.expected[i] and not self.failsafe[i] and now - heard > self.command_timeout:
                    self.failsafe[i] = True
                    self._event(i, "failsafe", f"silent for more than {self.command_timeout:g} s")
                held = self.last_ns[i] >= 0 and not self.failsafe[i]
                command[i] = self.last_value[i] if held else p_h
            failsafe_now[i] = float(self.failsafe[i] or not self.expected[i])

    # --- the end --------------------------------------------------------------------------
    def _write_trace(self, rows) -> None:
        data = {"t": np.array([obs.t for obs, _, _ in rows])}
        for f in TRACE_FIELDS:
            data[f] = np.stack([getattr(obs, f) for obs, _, _ in rows], axis=1)
        data["p_cmd"] = np.stack([c for _, c, _ in rows])[None]
        data["p_h"] = np.array([p for _, _, p in rows])[None]
        np.savez(self.trace_file, **data)

    def _timing(self, steps: int) -> dict:
        wall = getattr(self, "wall_s", 0.0)
        out = {"mode": self.mode, "executor": self.executor_kind, "wall_s": wall,
               "steps": steps, "ms_per_step": 1e3 * wall / steps if steps else None,
               "real_time_factor": steps * self.dt / wall if wall > 0 else None}
        if self.mode == "realtime" and steps > 1:
            starts = self.starts[:steps]
            period = np.diff(starts)
            late = starts - (self.wall0 + self.dt * np.arange(steps))
            tick_late = self.wakes[:steps - 1] - (self.wall0 + self.dt * np.arange(1, steps))
            out["period_jitter_p99_ms"] = float(1e3 * np.percentile(np.abs(period - self.dt), 99))
            out["start_lateness_p99_ms"] = float(1e3 * np.percentile(late, 99))
            out["tick_lateness_p99_ms"] = float(1e3 * np.percentile(tick_late, 99))
            out["missed_deadlines"] = {n: int(m) for n, m in zip(contract.AXLE_NAMES, self.missed)}
            out["latency_ms"] = {
                n: ({"n": len(lat), "median": float(1e3 * np.median(lat)),
                     "p99": float(1e3 * np.percentile(lat, 99)), "max": float(1e3 * np.max(lat))}
                    if lat else {"n": 0})
                for n, lat in zip(contract.AXLE_NAMES, self.latency)}
        return out

    def _end(self, executor, reason, kpi, steps, t_s) -> None:
        report = {"reason": reason, "steps": steps, "t_s": t_s, "kpi": kpi,
                  "rejected": self.rejected, "failsafe_events": self.events,
                  "distributor_pressure_missing": self.p_h_missing, "timing": self._timing(steps),
                  "published": {out.name: out.sent for out in self.outputs},
                  "received": self.received}
        for out in self.outputs:  # a message not yet acknowledged dies with its publisher
            out.pub.wait_for_all_acked(Duration(seconds=2.0))
        text = json.dumps(_finite(report), allow_nan=False)
        if self.report_file:
            with open(self.report_file, "w", encoding="utf-8") as f:
                f.write(text + "\n")
        self.pub_end.publish(message_class(contract.END_OF_RUN)(data=text))
        if kpi is not None:
            self.get_logger().info(
                f"{reason} after {steps} steps: stopping distance {kpi['stopping_distance_m']:.3f} m, "
                f"braking time {kpi['braking_time_s']:.2f} s; "
                f"{report['timing']['ms_per_step']:.3f} ms per step")
        self.pub_end.wait_for_all_acked(Duration(seconds=2.0))
        end = time.monotonic() + 0.1
        while (rest := end - time.monotonic()) > 0:
            executor.spin_once(timeout_sec=rest)


def _finite(value):
    """``value`` with numpy scalars as Python numbers and non-finite floats as None (JSON)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def main(args=None) -> None:
    sys.exit(run_node(Plant, args))


if __name__ == "__main__":
    main()
