"""When the plant's steps happen: one pacing class per ``timing_mode`` (contract.TIMING_MODES).

``Lockstep`` waits for p_h(t_k) and for every expected command, within ``command_timeout`` of wall
time, so the run is deterministic. ``Realtime`` starts step k on the wall-clock tick ``k * dt``
and takes what has come by the next tick. Both spin the node's executor while they wait.
"""
from __future__ import annotations

import time

import numpy as np

from msg_defs import contract


class Lockstep:
    """Deterministic pacing: a step waits for its inputs."""

    name = "lockstep"
    zero_order_hold = False

    def __init__(self, spin, dt: float, steps: int, command_timeout: float):
        self.spin = spin
        self.dt = dt
        self.command_timeout = command_timeout
        self.wall0 = 0.0
        self.wall_s = 0.0

    def start(self) -> None:
        self.wall0 = time.monotonic()

    def stop(self) -> None:
        self.wall_s = time.monotonic() - self.wall0

    def begin_step(self, k: int) -> None:
        """Step ``k`` starts at once."""

    def wait_for_p_h(self, ready) -> None:
        self.wait(ready, self.command_timeout)

    def state_sent(self, k: int, wall: float) -> None:
        """Step ``k``'s state left at ``wall``."""

    def wait_for_commands(self, k: int, gate) -> None:
        self.wait(lambda: gate.complete, self.command_timeout)

    def wait(self, done, timeout: float) -> None:
        """Spin until ``done()`` or ``timeout`` [s] of wall time has passed."""
        deadline = time.monotonic() + timeout
        while not done() and (rest := deadline - time.monotonic()) > 0:
            self.spin(rest)

    def sleep_until(self, wall: float) -> None:
        while (rest := wall - time.monotonic()) > 0:
            self.spin(rest)

    def timing(self, steps: int, gate, executor: str) -> dict:
        """The timing part of the end-of-run report."""
        wall = self.wall_s
        return {"mode": self.name, "executor": executor, "wall_s": wall, "steps": steps,
                "ms_per_step": 1e3 * wall / steps if steps else None,
                "real_time_factor": steps * self.dt / wall if wall > 0 else None}


class Realtime(Lockstep):
    """Wall-clock pacing at the control period, with the period jitter and tick lateness."""

    name = "realtime"
    zero_order_hold = True

    def __init__(self, spin, dt: float, steps: int, command_timeout: float):
        super().__init__(spin, dt, steps, command_timeout)
        self.starts = np.full(steps + 1, np.nan)
        self.wakes = np.full(steps + 1, np.nan)

    def begin_step(self, k: int) -> None:
        self.sleep_until(self.wall0 + k * self.dt)

    def wait_for_p_h(self, ready) -> None:
        """The latest p_h is taken as it is."""

    def state_sent(self, k: int, wall: float) -> None:
        self.starts[k] = wall

    def wait_for_commands(self, k: int, gate) -> None:
        self.sleep_until(self.wall0 + (k + 1) * self.dt)
        self.wakes[k] = time.monotonic()

    def timing(self, steps: int, gate, executor: str) -> dict:
        out = super().timing(steps, gate, executor)
        if steps < 2:
            return out
        ticks = self.wall0 + self.dt * np.arange(steps)
        starts = self.starts[:steps]
        period = np.diff(starts)
        tick_late = self.wakes[:steps - 1] - ticks[1:]
        out["period_jitter_p99_ms"] = float(1e3 * np.percentile(np.abs(period - self.dt), 99))
        out["start_lateness_p99_ms"] = float(1e3 * np.percentile(starts - ticks, 99))
        out["tick_lateness_p99_ms"] = float(1e3 * np.percentile(tick_late, 99))
        out["missed_deadlines"] = {n: int(m) for n, m in zip(contract.AXLE_NAMES, gate.missed,
                                                              strict=True)}
        out["latency_ms"] = gate.latency_report()
        return out


PACINGS = {p.name: p for p in (Lockstep, Realtime)}
"""The pacing class of each ``timing_mode``."""
