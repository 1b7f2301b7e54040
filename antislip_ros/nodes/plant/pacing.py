"""When the plant's steps happen: one pacing class per ``timing_mode`` (contract.TIMING_MODES).

``Lockstep`` waits for p_h(t_k) and for every expected command, within ``command_timeout`` of wall
time, so the run is deterministic. ``Realtime`` starts step k on the wall-clock tick ``k * dt``
and takes what has come by the next tick; its clock starts at a barrier, once the distributor
and the controllers have answered step 0 (p_h(t_1) and the commands, within ``command_timeout``).
Both spin the node's executor while they wait.

Both measure the plant's own stalls: a gap of more than :data:`STALL_S` between two points of its
progress (each wait, each step) beyond what it meant to wait is time its process did not run
(stopped, starved of CPU). :meth:`Lockstep.clock` leaves the stalls out, so a timeout or a
controller's silence never counts the plant's own stall; in real time the ticks pause for it.
A lock-step wait soon after a stall allows :data:`REPAIR_S` more, for the inputs the stall cost.
"""
from __future__ import annotations

import time

import numpy as np

from msg_defs import contract

from ..sources import WAIT_S

STALL_S = contract.PLANT_STALL_S
"""A gap in the plant's progress beyond its wait longer than this [s] is a stall of its process:
2.5 times its longest single wait (:data:`.sources.WAIT_S`)."""
REPAIR_S = 3.0
"""How much longer [s] than ``command_timeout`` a lock-step wait allows within ``command_timeout
+ REPAIR_S`` of the end of a stall: a sample sent to a process that stands still can be lost in
transport and come again with its writer's next heartbeat, every 3 s in Fast DDS
(``WriterTimes.heartbeat_period``); after a 2 s SIGSTOP of the plant, commands and p_h came up to
3.0 s after it resumed."""
SERVE_LEAD = 0.5
"""In real time the plant serves its node's events (a /diagnostics message costs up to 1 ms)
only in a wait with more than this part of the period left: never at a tick."""
STALLS_KEPT = 20
"""Stalls listed in the report (all are counted)."""


class Lockstep:
    """Deterministic pacing: a step waits for its inputs."""

    name = contract.LOCKSTEP
    zero_order_hold = False
    serve_lead = None
    """Wall time [s] a wait must have left for the plant to serve its node's events after it
    (None: when no input came, else at most every ``SERVE_PERIOD_S``: ``Plant._spin``)."""

    def __init__(self, spin, dt: float, steps: int, command_timeout: float):
        self._spin = spin
        self.dt = dt
        self.command_timeout = command_timeout
        self.wall0 = 0.0
        self.wall_s = 0.0
        self.step = -1
        self.mark: float | None = None
        """Wall time of the last point of progress; None outside the run."""
        self.allowed = 0.0
        """How long the plant meant to wait since then [s]."""
        self.stalled_s = 0.0
        self.stalls: list[tuple[int, float]] = []
        """(step, duration [s]) of each stall."""
        self.stall_end = -np.inf
        """:meth:`clock` at the end of the latest stall."""

    def start(self) -> None:
        self.wall0 = self.mark = time.monotonic()

    def stop(self) -> None:
        self.wall_s = time.monotonic() - self.wall0
        self.mark = None

    def clock(self) -> float:
        """Wall time [s] without the plant's stalls (a point of progress)."""
        self._progress()
        return time.monotonic() - self.stalled_s

    def _progress(self) -> None:
        """A point of progress: a stall if it comes more than ``STALL_S`` after the previous
        one and the wait meant since."""
        if self.mark is None:
            return
        now = time.monotonic()
        stall = now - self.mark - self.allowed
        self.mark, self.allowed = now, 0.0
        if stall > STALL_S:
            self.stalled_s += stall
            self.stall_end = now - self.stalled_s
            self.stalls.append((self.step, stall))
            self.stalled(stall)

    def stalled(self, seconds: float) -> None:
        """The plant's process did not run for ``seconds``."""

    def spin(self, timeout: float) -> None:
        self._progress()
        self.allowed = min(timeout, WAIT_S)
        self._spin(timeout, self.serve_lead)
        self._progress()

    def begin_step(self, k: int) -> None:
        """Step ``k`` starts at once."""
        self.step = k
        self._progress()

    def wait_for_p_h(self, ready) -> None:
        self.wait(ready, self.clock() + self.command_timeout, after_stall=True)

    def state_sent(self, k: int, wall: float) -> None:
        """Step ``k``'s state left at ``wall``."""

    def wait_for_commands(self, k: int, gate, p_h_next) -> None:
        """Until every expected command is in, at most ``command_timeout`` after the state went
        out (:meth:`clock`); ``p_h_next()``: whether p_h(t_{k+1}) is in."""
        self.wait(lambda: gate.complete, gate.sent_wall[k] + self.command_timeout,
                  after_stall=True)

    def wait(self, done, deadline: float, after_stall: bool = False) -> None:
        """Spin until ``done()`` or the :meth:`clock` passes ``deadline``; ``after_stall``: by
        :data:`REPAIR_S` later while a stall is recent."""
        while not done() and (rest := deadline + self._repair(after_stall) - self.clock()) > 0:
            self.spin(rest)

    def _repair(self, after_stall: bool) -> float:
        recent = self.clock() - self.stall_end < self.command_timeout + REPAIR_S
        return REPAIR_S if after_stall and recent else 0.0

    def sleep_until(self, wall: float) -> None:
        while (rest := wall - time.monotonic()) > 0:
            self.spin(rest)

    def stall_report(self) -> dict:
        """The plant's stalls: how many, their sum and the longest [s], the first ones."""
        longest = max(self.stalls, key=lambda s: s[1], default=None)
        return {"count": len(self.stalls), "total_s": self.stalled_s,
                "longest_s": longest[1] if longest else 0.0,
                "longest_t_s": max(longest[0], 0) * self.dt if longest else None,
                "threshold_s": STALL_S,
                "first": [{"step": k, "t_s": max(k, 0) * self.dt, "s": s}
                          for k, s in self.stalls[:STALLS_KEPT]]}

    def timing(self, steps: int, gate, executor: str) -> dict:
        """The timing part of the end-of-run report."""
        wall = self.wall_s
        return {"mode": self.name, "executor": executor, "wall_s": wall, "steps": steps,
                "ms_per_step": 1e3 * wall / steps if steps else None,
                "real_time_factor": steps * self.dt / wall if wall > 0 else None}


class Realtime(Lockstep):
    """Wall-clock pacing at the control period, with the period jitter and tick lateness."""

    name = contract.REALTIME
    zero_order_hold = True

    def __init__(self, spin, dt: float, steps: int, command_timeout: float):
        super().__init__(spin, dt, steps, command_timeout)
        self.serve_lead = SERVE_LEAD * dt
        self.tick0 = 0.0
        """Wall time of tick 0 of the clock (moved by the start barrier and by stalls)."""
        self.barrier_s = None
        self.starts = np.full(steps + 1, np.nan)
        self.ticks = np.full(steps + 1, np.nan)
        self.wakes = np.full(steps + 1, np.nan)

    def start(self) -> None:
        super().start()
        self.tick0 = self.wall0

    def stalled(self, seconds: float) -> None:
        self.tick0 += seconds

    def sleep_until_tick(self, k: int) -> float:
        """Spin until tick ``k`` (once at least: a late plant still takes what has come); its
        wall time."""
        self._progress()  # a stall since the last point moves the tick first
        self.spin(max(0.0, self.tick0 + k * self.dt - time.monotonic()))
        while (rest := self.tick0 + k * self.dt - time.monotonic()) > 0:
            self.spin(rest)
        return self.tick0 + k * self.dt

    def begin_step(self, k: int) -> None:
        super().begin_step(k)
        self.ticks[k] = self.sleep_until_tick(k)

    def wait_for_p_h(self, ready) -> None:
        """The latest p_h is taken as it is."""

    def state_sent(self, k: int, wall: float) -> None:
        self.starts[k] = wall

    def wait_for_commands(self, k: int, gate, p_h_next) -> None:
        if k == 0:  # the start barrier: tick 1 comes once step 0 is answered
            begin = time.monotonic()
            self.wait(lambda: gate.complete and p_h_next(),
                      gate.sent_wall[0] + self.command_timeout)
            self.barrier_s = time.monotonic() - begin
            self.tick0 = time.monotonic() - self.dt
        self.sleep_until_tick(k + 1)
        self.wakes[k] = time.monotonic()

    def timing(self, steps: int, gate, executor: str) -> dict:
        out = super().timing(steps, gate, executor)
        out["start_barrier_s"] = self.barrier_s
        if steps < 3:
            return out
        starts, ticks = self.starts[1:steps], self.ticks[1:steps]  # the clock runs from tick 1
        period = np.diff(starts)
        tick_late = self.wakes[1:steps - 1] - ticks[1:]
        out["period_jitter_p99_ms"] = float(1e3 * np.percentile(np.abs(period - self.dt), 99))
        out["start_lateness_p99_ms"] = float(1e3 * np.percentile(starts - ticks, 99))
        out["tick_lateness_p99_ms"] = float(1e3 * np.percentile(tick_late, 99))
        out["missed_deadlines"] = {n: int(m) for n, m in zip(contract.AXLE_NAMES, gate.missed,
                                                              strict=True)}
        out["latency_ms"] = gate.latency_report()
        return out


PACINGS = {p.name: p for p in (Lockstep, Realtime)}
"""The pacing class of each ``timing_mode``."""
