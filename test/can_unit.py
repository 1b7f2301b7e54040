"""Helpers of the CAN bridge tests: an emulated wheel-slide protection unit on python-can's virtual
bus, the in-process stop with that unit's quantisation on one axle, and (run as a script) the
package's emulated unit ``can_unit`` in a process of its own, optionally flooding its bus.

python-can's ``virtual`` interface connects only the buses of one process, so the unit on it runs
as a thread of the test process, beside the bridge node (rclpy in a thread of the same process).
"""
from __future__ import annotations

import threading
import uuid

import numpy as np

from antislip_ros.can import frames
from antislip_ros.can.unit import Unit, UnitLaw
from antislip_ros.core import control
from antislip_ros.core.lockstep import run_lockstep
from antislip_ros.core.scenario import Scenario
from antislip_ros.core.simulate import (
    InProcess,
    Result,
    clean_rail_distance,
    kpi_accumulator,
    kpi_rows,
)
from antislip_ros.core.tribology import realise
from antislip_ros.core.vehicle import Coach

LAW = "root"
"""The unit's law: the paper's square-root strategy (section 3.1.3), the core's record of it."""


def virtual_channel() -> str:
    """A virtual-bus channel name no other test shares."""
    return f"antislip_test_{uuid.uuid4().hex[:12]}"


def unit_controller(scenario: Scenario) -> control.AxleController:
    """The core's controller with the scenario's square-root parameters, for one axle."""
    assert scenario.strategy == LAW, scenario.strategy
    return UnitLaw(scenario, frames.Codec(), 1).controller


class EmulatedUnit:
    """A unit serving ``axle`` on the virtual bus ``channel``: it answers each valid state frame
    of its axle with the core's law (:class:`UnitLaw`) and keeps what it received.
    ``bad_steps``: StepCounter -> 'checksum', the states it answers with a frame whose checksum
    is wrong (and with nothing else)."""

    def __init__(self, channel: str, axle: int, scenario: Scenario, codec: frames.Codec,
                 bad_steps: dict | None = None):
        import can

        self.can = can
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.codec = codec
        self.axle = axle
        self.law = UnitLaw(scenario, codec, axle)
        self.bad_steps = dict(bad_steps or {})
        self.state_id = codec.frame_id(frames.STATE, axle)
        self.speed_id = codec.frame_id(frames.SPEED, axle)
        self.command_id = codec.frame_id(frames.COMMAND, axle)
        self.states: list[frames.State] = []
        self.speeds: list[frames.Speed] = []
        self.bad_frames = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="emulated_unit", daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5.0)
        self.bus.shutdown()

    def _run(self) -> None:
        while not self.stop.is_set():
            frame = self.bus.recv(timeout=0.05)
            if frame is None:
                continue
            data = bytes(frame.data)
            try:
                if frame.arbitration_id == self.state_id:
                    state = self.codec.decode_state(self.axle, data)
                    self.states.append(state)
                    answer = bytearray(self.law.answer(state))
                    if self.bad_steps.get(state.counter) == "checksum":
                        answer[-1] ^= 0xFF
                    self.bus.send(self.can.Message(arbitration_id=self.command_id,
                                                   data=bytes(answer), is_extended_id=False))
                elif frame.arbitration_id == self.speed_id:
                    self.speeds.append(self.codec.decode_speed(self.axle, data))
            except frames.FrameError:
                self.bad_frames += 1


class QuantisedAxles(InProcess):
    """The in-process transport with ``axles`` served through the frames: their states encoded
    and decoded as the bridge and the unit do, the unit's law on that, its commands encoded and
    decoded. What the CAN bridge adds to the in-process stop, and nothing else."""

    def __init__(self, scenario: Scenario, codec: frames.Codec, axles):
        super().__init__(scenario, [scenario.run["seed"]], record=True)
        self.codec = codec
        self.laws = {a: UnitLaw(scenario, codec, a) for a in axles}

    def commands(self, k, obs, p_h):
        command = np.array(super().commands(k, obs, p_h), dtype=float)
        p_h = float(np.asarray(p_h).reshape(-1)[0])
        for axle, law in self.laws.items():
            i = axle - 1
            frame = self.codec.encode_state(axle, frames.counter_of(k), obs.creepage[0, i],
                                            obs.ang_acc[0, i], p_h)
            answer = law.answer(self.codec.decode_state(axle, frame))
            command[0, i] = self.codec.decode_command(axle, answer).pressure
        return command


def quantised_reference(scenario: Scenario, codec: frames.Codec, axles) -> Result:
    """The stop of ``scenario`` in process with ``axles`` quantised as on the CAN bus (KPIs as
    :func:`antislip_ros.core.simulate.simulate` gives them, clean-rail figures included)."""
    seeds = [scenario.run["seed"]]
    coach = Coach(scenario, realise(scenario.track, scenario.patches, seeds), seeds)
    transport = QuantisedAxles(scenario, codec, axles)
    acc = kpi_accumulator(scenario, 1)
    run_lockstep(coach, transport, scenario.run, acc)
    t, trace = transport.trace.arrays()
    kpis = kpi_rows(acc, scenario, seeds, clean_rail_distance(scenario, seeds))
    return Result(kpis, {}, t, trace)


class FloodingUnit(Unit):
    """The emulated unit, but before each answer it sends ``FLOOD`` garbage frames on the
    command id it answers on: random bytes whose checksum is made wrong (a frame that passes the
    CRC-8 by chance would be a different test), seeded."""

    FLOOD = 0

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.rng = np.random.default_rng(7)

    def answer(self, axle, state):
        frame_id, good = super().answer(axle, state)[0]
        garbage = []
        for _ in range(self.FLOOD):
            data = bytearray(self.rng.integers(0, 256, 8, dtype=np.uint8).tobytes())
            data[7] = self.codec.checksum(frame_id, data) ^ 0x5A
            garbage.append((frame_id, bytes(data)))
        return [*garbage, (frame_id, good)]


if __name__ == "__main__":  # the unit as a process of its own: can_unit.py [--flood N] ARGS
    import argparse

    from antislip_ros.can import unit as can_unit

    parser = argparse.ArgumentParser()
    parser.add_argument("--flood", type=int, default=0)
    known, rest = parser.parse_known_args()
    FloodingUnit.FLOOD = known.flood
    can_unit.main(rest, unit_class=FloodingUnit)
