"""The nodes' reports on /diagnostics (``contract.ROS_DIAGNOSTICS``), in the manner of ROS's
``diagnostic_updater``: one ``DiagnosticArray`` of ``DiagnosticStatus`` per report, each named
``"<node name>: <task>"`` with a ``hardware_id`` (the axle, or the node), a level (OK, WARN,
ERROR, STALE) and its figures as ``KeyValue`` strings; the header is stamped with the node's ROS
time.

A node reports every ``diagnostic_updater.period`` seconds of wall time (steady clock, default
``contract.DIAGNOSTICS_PERIOD_S``), whatever its clock: a node on ``use_sim_time`` still reports
while simulated time stands still (before step 0, a stalled plant), and the rate does not follow
the real-time factor of a lock-step run. :meth:`Diagnostics.publish` sends a report at once; every
node sends one at its end, so a short run has one too. Levels tell the state since the previous
report (a reject in that window is WARN); counts are totals of the run.
"""
from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterType
from rclpy.clock import Clock, ClockType

from msg_defs import contract

from .common import GraphNode, descriptor, message_class

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)
"""The levels: octets, ``bytes`` of length 1 (b'\\x00'..b'\\x03') in rclpy's message."""
PERIOD_PARAMETER = "diagnostic_updater.period"


def text(value) -> str:
    """A figure as a ``KeyValue`` string: booleans 'true'/'false', floats to 6 digits."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6g}" if math.isfinite(value) else str(float(value))
    if value is None:
        return ""
    return str(value)


def status(name: str, level: bytes, message: str, hardware_id: str,
           values: dict) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=text(v)) for k, v in values.items()])


class Diagnostics:
    """A node's /diagnostics publisher: ``report()`` returns its statuses (built with
    :meth:`status`), sent every period and on :meth:`publish`.

    A node creates it first, right after its ``Node`` constructor: so its participant knows the
    message type before it discovers the other nodes' /diagnostics publishers. A participant
    that does not know a remote endpoint's type asks the peers for it (Fast DDS 3's type
    lookup service), for each of the many publishers of this topic at once, and Fast DDS 3.2's
    handling of those concurrent replies is not free of races.
    """

    def __init__(self, node, report, hardware_id: str | None = None):
        self.node = node
        self.report = report
        self.hardware_id = hardware_id or node.get_name()
        period = node.declare_parameter(
            PERIOD_PARAMETER, contract.DIAGNOSTICS_PERIOD_S, descriptor(
                f"wall time between two reports on {contract.ROS_DIAGNOSTICS.name} [s]",
                kind=ParameterType.PARAMETER_DOUBLE, lo=0.01, hi=3600.0)).value
        topic = contract.ROS_DIAGNOSTICS
        self.pub = (node.publisher(topic) if isinstance(node, GraphNode) else
                    node.create_publisher(message_class(topic), topic.name, topic.qos.profile()))
        self.timer = node.create_timer(period, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.sent = 0
        self._seen: dict[str, float] = {}

    def status(self, task: str, level: bytes, message: str, values: dict,
               hardware_id: str | None = None) -> DiagnosticStatus:
        """A status named ``"<node name>: <task>"``, with the namespace (``rig1/plant``)."""
        name = self.node.get_fully_qualified_name().lstrip("/")
        return status(f"{name}: {task}", level, message, hardware_id or self.hardware_id, values)

    def increase(self, key: str, total: float) -> float:
        """How much the count ``key`` grew since the previous report (the level's window)."""
        before = self._seen.get(key, 0)
        self._seen[key] = total
        return total - before

    def message(self) -> DiagnosticArray:
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = list(self.report())
        return msg

    def publish(self) -> DiagnosticArray:
        msg = self.message()
        self.pub.publish(msg)
        self.sent += 1
        return msg


# --- the plant's statuses ------------------------------------------------------------------------
def axle_statuses(diag: Diagnostics, gate, started: bool) -> list[DiagnosticStatus]:
    """One status per axle from the plant's command gate: controlled (OK; WARN after rejects or
    missed deadlines in the window) or fail-safe (ERROR; WARN when no controller is expected)."""
    out = []
    for i, axle in enumerate(contract.AXLE_NAMES):
        rejected = gate.rejected[axle]
        total = sum(rejected.values())
        latency = gate.latency[i]
        window = latency[len(latency) - int(diag.increase(f"{axle}.timed", len(latency))):]
        new_rejects = diag.increase(f"{axle}.rejected", total)
        new_missed = diag.increase(f"{axle}.missed", int(gate.missed[i]))
        failsafe_events = [e for e in gate.events if e["axle"] == i + 1
                           and e["event"] == "failsafe"]
        if not gate.expected[i]:
            level, state, message = WARN, "fail-safe", "no controller expected: brakes at p_h"
        elif gate.failsafe[i]:
            why = failsafe_events[-1]["reason"] if failsafe_events else "controller silent"
            level, state, message = ERROR, "fail-safe", f"fail-safe, brakes at p_h: {why}"
        elif not started:
            level, state, message = OK, "controlled", "waiting for step 0"
        else:
            level, state, message = OK, "controlled", "controlled"
            faults = [f"{n:g} {what}" for n, what in ((new_rejects, "commands rejected"),
                                                      (new_missed, "deadlines missed")) if n]
            if faults:
                level, message = WARN, "controlled; " + ", ".join(faults) + " since last report"
        values = {"state": state, "controller expected": bool(gate.expected[i]),
                  "commands timed": len(latency), "rejected": total}
        values.update({f"rejected {r}": rejected.get(r, 0) for r in contract.REJECT_REASONS})
        values.update({
            "fail-safe events": len(failsafe_events),
            "missed deadlines": int(gate.missed[i]),
            "latency last (ms)": 1e3 * latency[-1] if latency else None,
            "latency median (ms)": 1e3 * float(np.median(window)) if window else None,
            "latency max (ms)": 1e3 * max(window) if window else None,
        })
        out.append(diag.status(f"{axle} control", level, message, values, hardware_id=axle))
    return out


def plant_status(diag: Diagnostics, *, phase: str, step: int, dt: float, mode: str,
                 executor: str, wall_s: float, figures: dict,
                 warning: str = "") -> DiagnosticStatus:
    """The plant's own status: ``phase`` (discovering, settling, running, ended: <reason>,
    aborted), the current step, the timing and ``figures`` (speed, position, ...); WARN with
    ``warning`` (its own stalls in the window)."""
    level = ERROR if phase == "aborted" else WARN if warning else OK
    sim_s = max(step, 0) * dt
    values = {"phase": phase, "step": step, "simulated time (s)": sim_s, "timing mode": mode,
              "executor": executor, "wall time (s)": wall_s,
              "real-time factor": sim_s / wall_s if wall_s > 0 and step >= 0 else None,
              "ms per step": 1e3 * wall_s / step if step > 0 else None, **figures}
    return diag.status("run", level, f"{phase}; {warning}" if warning else phase, values)


def fault_statuses(diag: Diagnostics, faults: list[dict]) -> list[DiagnosticStatus]:
    """One status per fault the plant injects (:meth:`antislip_ros.core.faults.Faults.report`):
    WARN once it acts, with its onset (simulated time and position); OK before."""
    out = []
    for i, fault in enumerate(faults):
        axle = contract.AXLE_NAMES[fault["axle"] - 1]
        if fault["active"]:
            level = WARN
            message = (f"{fault['kind']} on {axle} since t = {fault['onset_t_s']:.3f} s "
                       f"(x = {fault['onset_x_m']:.2f} m)")
        else:
            level, message = OK, f"{fault['kind']} on {axle} from {fault['from']}, not yet"
        values = {"kind": fault["kind"], "axle": fault["axle"], "from": fault["from"],
                  "active": fault["active"], "onset (s)": fault["onset_t_s"],
                  "onset position (m)": fault["onset_x_m"]}
        for key, label in (("reaction_s", "reaction (s)"), ("periods", "late by (periods)"),
                           ("every", "dropped: every"), ("duration_s", "drop lasts (s)"),
                           ("dropped", "states dropped")):
            if key in fault:
                values[label] = fault[key]
        out.append(diag.status(f"fault {i + 1}", level, message, values, hardware_id=axle))
    return out
