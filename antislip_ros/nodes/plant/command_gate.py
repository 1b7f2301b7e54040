"""The plant's gate for the axle commands: validation, stamps, fail-safe, rejection counts.

A command passes when it is readable, for its own axle, finite, in ``0..p_max`` and stamped for
the current step (``msg_defs.contract.STEP_RULE``); every other one is rejected, counted per axle
and reason, and never applied. A command of a publisher other than the axle's bound one is
rejected as ``foreign``, and a second publisher on an axle's command topic keeps the axle
fail-safe, with an event that names it, until it has left the graph
(:meth:`CommandGate.intrusion`). Each axle is either controlled or fail-safe (braking at p_h); the
gate holds that state per axle and logs each change as an event. No ROS import: the plant feeds
it decoded commands and wall times (of its clock, which leaves out the plant's own stalls,
:meth:`.pacing.Lockstep.clock`).
"""
from __future__ import annotations

import math

import numpy as np

from msg_defs import contract, convert

N_AXLES = len(contract.AXLES)


class CommandGate:
    """The commands of the current step. ``hold``: real time, where an axle without a new command
    keeps its latest valid one (zero-order hold); otherwise lock-step, where it goes fail-safe."""

    def __init__(self, expected: np.ndarray, *, hold: bool, dt_ns: int, steps: int,
                 p_max: float, command_timeout: float, log):
        self.expected = np.asarray(expected, bool)
        self.hold = hold
        self.dt_ns = dt_ns
        self.p_max = p_max
        self.command_timeout = command_timeout
        self.log = log
        self.failsafe = ~self.expected
        """Per axle: braking at p_h, its controller absent or silent."""
        self.intruded = np.zeros(N_AXLES, bool)
        """Per axle: a second publisher is on its command topic (the axle stays fail-safe)."""
        self.intrusion_event: list[dict | None] = [None] * N_AXLES
        self.expect_ns = -1
        self.got = np.zeros(N_AXLES, bool)
        self.got_value = np.zeros(N_AXLES)
        self.waiting = np.zeros(N_AXLES, bool)
        self.withheld = np.zeros(N_AXLES, bool)
        """Per axle: its unit does not get this step's state (a dropped state)."""
        self.missing = 0
        self.last_ns = np.full(N_AXLES, -1, dtype=np.int64)
        self.last_value = np.zeros(N_AXLES)
        self.rejected: dict[str, dict[str, int]] = {name: {} for name in contract.AXLE_NAMES}
        self.events: list[dict] = []
        self.sent_wall = np.full(steps + 1, np.nan)
        """Per step: the wall time its state went out."""
        self.latency: list[list[float]] = [[] for _ in contract.AXLES]
        self.missed = np.zeros(N_AXLES, dtype=np.int64)

    @property
    def complete(self) -> bool:
        """Every axle waited for in this step has its command."""
        return self.missing == 0

    def open(self, t_ns: int) -> None:
        """Start the step stamped ``t_ns``."""
        self.expect_ns = t_ns
        self.got[:] = False
        self.withheld[:] = False
        self.waiting = self.expected & ~self.failsafe
        self.missing = int(self.waiting.sum())

    def withhold(self, axles: np.ndarray) -> None:
        """This step's state goes to none of the units of ``axles`` (bool per axle): they are
        not waited for, and in lock-step each holds its previous valid command (p_h before its
        first, or while fail-safe; a command stamped for this step is not applied); in real
        time the zero-order hold applies as to any axle."""
        self.withheld[:] = axles
        self.waiting &= ~self.withheld
        self.missing = int((self.waiting & ~self.got).sum())

    def state_sent(self, k: int, wall: float) -> None:
        """The state of step ``k`` left at wall time ``wall`` (for the command latency, and an
        axle's silence counts from it)."""
        self.sent_wall[k] = wall

    def mark_failsafe(self, axle: int, why: str) -> None:
        """Axle ``axle`` (1..4) brakes at p_h from now on."""
        self.failsafe[axle - 1] = True
        self._event(axle - 1, "failsafe", why)

    def receive(self, axle: int, decoded, now: float) -> None:
        """A command of ``axle``: ``decoded`` is ``(t_ns, frame_id, value)``, None: unreadable."""
        i = axle - 1
        t_ns, frame_id, value = decoded if decoded is not None else (-1, "?", math.nan)
        fault = self._fault(i, t_ns, frame_id, value) if decoded is not None else "unreadable"
        if fault is not None:
            self._reject(i, fault, t_ns, frame_id, value)
            return
        if self.withheld[i] and not self.hold and t_ns == self.expect_ns:
            self.log.warning(f"axle {i + 1}: a command for a step whose state its unit did not "
                             "get (a dropped state): not applied", throttle_duration_sec=1.0)
            return
        step = t_ns // self.dt_ns
        if step < self.sent_wall.size:
            self.latency[i].append(now - self.sent_wall[step])
        self.last_ns[i], self.last_value[i] = t_ns, value
        if t_ns == self.expect_ns and not self.got[i]:
            self.got[i] = True
            self.got_value[i] = value
            if self.waiting[i]:  # an axle fail-safe at the step's start is not waited for
                self.missing -= 1
        if self.failsafe[i] and not self.intruded[i]:
            self._restore(i, "valid command")

    def resolve(self, p_h: float, now: float) -> tuple[np.ndarray, np.ndarray]:
        """The step's command per axle [Pa] and whether each axle was fail-safe (1.0) or not."""
        command = np.zeros(N_AXLES)
        failsafe = np.zeros(N_AXLES)
        for i in range(N_AXLES):
            if self.withheld[i] and not self.hold:  # its unit had no state to answer
                held = self.last_ns[i] >= 0 and not self.failsafe[i]
                command[i] = self.last_value[i] if held else p_h
            elif self.got[i] and not self.intruded[i]:
                command[i] = self.got_value[i]
            elif self.hold:
                command[i] = self._held(i, p_h, now)
            else:
                if self.waiting[i] and not self.failsafe[i]:  # not since the step began
                    self.mark_failsafe(
                        i + 1, f"no valid command within {self.command_timeout:g} s")
                command[i] = p_h
            failsafe[i] = float(self.failsafe[i] or not self.expected[i])
        return command, failsafe

    def reject_foreign(self, axle: int, decoded) -> None:
        """A command of ``axle`` from a publisher the axle is not bound to: rejected."""
        t_ns, frame_id, value = decoded if decoded is not None else (-1, "?", math.nan)
        self._reject(axle - 1, "foreign", t_ns, frame_id, value)

    def intrusion(self, axle: int, others: list[str]) -> None:
        """``others`` publish on the command topic of ``axle`` besides its bound controller:
        fail-safe until :meth:`intrusion_over`; the event names the latest ``others`` (a node's
        name comes in after its publisher's GID)."""
        i = axle - 1
        why = "second publisher on its command topic: " + (", ".join(others) or "unknown")
        if not self.intruded[i]:
            self.intruded[i] = True
            self.mark_failsafe(axle, why)
            self.intrusion_event[i] = self.events[-1]
        elif others:
            self.intrusion_event[i]["reason"] = why

    def intrusion_over(self, axle: int) -> None:
        """The command topic of ``axle`` has one publisher again: a valid command restores it."""
        self.intruded[axle - 1] = False

    def _held(self, i: int, p_h: float, now: float) -> float:
        """Real time, no new command: the latest valid one, or p_h once the axle is fail-safe.
        The axle's silence counts from when the first state it has not answered went out."""
        if self.expected[i]:
            self.missed[i] += 1
            first = self.last_ns[i] // self.dt_ns + 1 if self.last_ns[i] >= 0 else 0
            since = self.sent_wall[first] if first < self.sent_wall.size else now
            if not self.failsafe[i] and now - since > self.command_timeout:
                self.mark_failsafe(i + 1, f"silent for more than {self.command_timeout:g} s")
        held = self.last_ns[i] >= 0 and not self.failsafe[i]
        return self.last_value[i] if held else p_h

    def _fault(self, i: int, t_ns: int, frame_id: str, value: float) -> str | None:
        if frame_id != contract.AXLE_NAMES[i]:
            return "wrong_axle"
        fault = convert.pressure_fault(value, self.p_max)
        if fault is not None:
            return fault
        if not self.hold:
            return convert.classify_stamp(t_ns, self.expect_ns, self.dt_ns)
        if convert.step_of(t_ns, self.dt_ns) is None:
            return "off_grid"
        if t_ns > self.expect_ns:
            return "future"
        if t_ns <= self.last_ns[i]:
            return "stale"
        return None

    def _reject(self, i: int, fault: str, t_ns: int, frame_id: str, value: float) -> None:
        counts = self.rejected[contract.AXLE_NAMES[i]]
        counts[fault] = counts.get(fault, 0) + 1
        text = (f"axle {i + 1}: command {value!r} stamped {t_ns} ns ({frame_id!r}) "
                f"rejected: {fault} ({counts[fault]} so far)")
        if counts[fault] == 1:  # the first of each reason always, then at most 2 per second
            self.log.warning(text)
        else:
            self.log.warning(text, throttle_duration_sec=0.5)
        if fault == "stale" and self.failsafe[i] and self.expected[i] and not self.intruded[i]:
            self._restore(i, "its controller answers again")

    def _restore(self, i: int, why: str) -> None:
        self.failsafe[i] = False
        self._event(i, "controlled", why)

    def _event(self, i: int, event: str, why: str) -> None:
        t = max(self.expect_ns, 0) / convert.NS_PER_S  # before step 0: at t_0
        self.events.append({"axle": i + 1, "event": event, "t_s": t, "reason": why})
        text = f"axle {i + 1}: {event} at t = {t:.3f} s ({why})"
        # rclpy's logger refuses another severity from the same call site
        if event == "failsafe":
            self.log.warning(text)
        else:
            self.log.info(text)

    def latency_report(self) -> dict:
        """Per axle: how many commands were timed, and their latency median, p99, max [ms]."""
        return {n: ({"n": len(lat), "median": float(1e3 * np.median(lat)),
                     "p99": float(1e3 * np.percentile(lat, 99)), "max": float(1e3 * np.max(lat))}
                    if lat else {"n": 0})
                for n, lat in zip(contract.AXLE_NAMES, self.latency, strict=True)}
