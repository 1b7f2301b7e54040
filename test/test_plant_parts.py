"""The plant's parts without DDS: the core's step order over a transport, the command gate."""
from __future__ import annotations

import math

import numpy as np
import pytest

from antislip_ros.core import lockstep
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import InProcess, kpi_accumulator, simulate
from antislip_ros.core.tribology import realise
from antislip_ros.core.vehicle import Coach
from antislip_ros.nodes.plant.command_gate import CommandGate

DT_NS = 10_000_000
P_MAX = 3.8e5


class Log:
    def __init__(self):
        self.lines = []

    def warning(self, text, **_):
        self.lines.append(("warning", text))

    def info(self, text, **_):
        self.lines.append(("info", text))


class Calls(InProcess):
    """The in-process transport, noting the order of the calls the core makes."""

    def __init__(self, *args, peak=True, **kwargs):
        super().__init__(*args, **kwargs)
        self.peak = peak
        self.calls = []

    def wants_peak(self, k):
        self.calls.append(("wants_peak", k))
        return self.peak

    def send_state(self, k, obs, p_h):
        self.calls.append(("send_state", k, bool(np.isfinite(obs.nu_peak).all())))

    def send_late(self, k, obs):
        self.calls.append(("send_late", k, bool(np.isfinite(obs.nu_peak).all())))

    def send_demand(self, k, demand):
        self.calls.append(("send_demand", k))
        super().send_demand(k, demand)

    def outputs(self, k, obs, command, p_h):
        self.calls.append(("outputs", k))
        super().outputs(k, obs, command, p_h)


def _stop(peak):
    scenario = load_scenario(None).replace(run={"v0": 3.0})
    coach = Coach(scenario, realise(scenario.track, scenario.patches, [1]), [1])
    transport = Calls(scenario, [1], record=True, peak=peak)
    acc = kpi_accumulator(scenario, 1)
    return scenario, lockstep.run_lockstep(coach, transport, scenario.run, acc), transport, acc


@pytest.mark.parametrize("peak", [True, False])
def test_the_core_owns_the_step_order_and_accounts_a_step_while_the_next_is_answered(peak):
    scenario, finish, transport, acc = _stop(peak)
    assert finish.reason == "standstill"
    steps = finish.steps
    calls = transport.calls
    for k in range(1, steps):
        step = [c for c in calls if c[1] == k]
        assert [c[0] for c in step] == ["wants_peak", "send_state", "send_demand", "send_late",
                                        "outputs"]
        assert step[1][2] is peak  # the state carries the peak only when asked for
        assert step[3][2] is True  # what follows it always does
        # the demand follows the state; step k-1 is accounted before step k's commands
        i = calls.index(("send_state", k, peak))
        assert calls[i + 1:i + 3] == [("send_demand", k), ("outputs", k - 1)]
    assert calls[-1] == ("outputs", steps - 1)
    reference = simulate(scenario, clean_rail=False, record=True)
    _, trace = transport.trace.arrays()
    for name, values in reference.trace.items():
        np.testing.assert_array_equal(trace[name], values, err_msg=name)
    assert acc.result()[0]["stopping_distance_m"] == reference.kpis[0]["stopping_distance_m"]


def _gate(hold=False, expected=(True, True, True, True)):
    log = Log()
    gate = CommandGate(np.array(expected), hold=hold, dt_ns=DT_NS, steps=100, p_max=P_MAX,
                       command_timeout=0.5, log=log)
    return gate, log


def test_the_gate_waits_for_every_expected_axle_and_applies_their_commands():
    gate, _ = _gate(expected=(True, True, False, True))
    gate.open(3 * DT_NS)
    assert gate.missing == 3
    for axle, value in ((1, 1e5), (2, 2e5), (4, 3e5)):
        assert not gate.complete
        gate.receive(axle, (3 * DT_NS, f"axle{axle}", value), now=1.0)
    assert gate.complete
    command, failsafe = gate.resolve(3.8e5, now=1.0)
    np.testing.assert_array_equal(command, [1e5, 2e5, 3.8e5, 3e5])
    np.testing.assert_array_equal(failsafe, [0, 0, 1, 0])


@pytest.mark.parametrize("decoded, reason", [
    ((3 * DT_NS, "axle1", math.nan), "not_finite"),
    ((3 * DT_NS, "axle1", -1.0), "negative"),
    ((3 * DT_NS, "axle1", 1e7), "over_range"),
    ((3 * DT_NS, "axle2", 1e5), "wrong_axle"),
    ((2 * DT_NS, "axle1", 1e5), "stale"),
    ((4 * DT_NS, "axle1", 1e5), "future"),
    ((3 * DT_NS + 1, "axle1", 1e5), "off_grid"),
    (None, "unreadable"),
])
def test_the_gate_rejects_counts_and_never_applies_a_bad_command(decoded, reason):
    gate, log = _gate()
    gate.open(3 * DT_NS)
    gate.receive(1, decoded, now=1.0)
    gate.receive(1, decoded, now=1.0)
    assert gate.rejected["axle1"] == {reason: 2}
    assert not gate.got[0] and gate.missing == 4
    assert sum(reason in text for _, text in log.lines) == 2


def test_lockstep_gate_puts_a_silent_axle_fail_safe_and_restores_it_on_its_next_command():
    gate, log = _gate()
    gate.open(5 * DT_NS)
    for axle in (1, 3, 4):
        gate.receive(axle, (5 * DT_NS, f"axle{axle}", 1e5), now=1.0)
    command, failsafe = gate.resolve(3e5, now=2.0)
    assert command[1] == 3e5 and failsafe[1] == 1.0 and gate.failsafe[1]
    gate.open(6 * DT_NS)
    assert gate.missing == 3  # a fail-safe axle is not waited for
    for axle in (1, 3, 4, 2):
        gate.receive(axle, (6 * DT_NS, f"axle{axle}", 2e5), now=2.1)
    assert gate.complete
    command, failsafe = gate.resolve(3e5, now=2.1)
    assert command[1] == 2e5 and failsafe[1] == 0.0
    assert [(e["axle"], e["event"], e["t_s"]) for e in gate.events] == [
        (2, "failsafe", 0.05), (2, "controlled", 0.06)]
    assert ("warning", "axle 2: failsafe at t = 0.050 s (no valid command within 0.5 s)") \
        in log.lines


def test_lockstep_gate_holds_a_withheld_axle_without_waiting_or_going_fail_safe():
    """A dropped state (core.faults): the axle is not waited for and keeps its previous command
    (p_h before its first), even if something comes stamped for that step."""
    gate, _ = _gate()
    gate.open(0)
    gate.withhold(np.array([False, True, False, True]))
    for axle in (1, 3):
        gate.receive(axle, (0, f"axle{axle}", 1e5), now=0.0)
    assert gate.complete
    gate.receive(4, (0, "axle4", 0.5e5), now=0.0)
    command, _ = gate.resolve(3e5, now=9.0)
    np.testing.assert_array_equal(command, [1e5, 3e5, 1e5, 3e5])
    gate.open(DT_NS)
    for axle in (1, 2, 3, 4):
        gate.receive(axle, (DT_NS, f"axle{axle}", 2e5), now=9.1)
    gate.resolve(3e5, now=9.1)
    gate.open(2 * DT_NS)
    gate.withhold(np.array([False, True, False, False]))
    assert gate.missing == 3
    for axle in (1, 3, 4):
        gate.receive(axle, (2 * DT_NS, f"axle{axle}", 1.5e5), now=9.2)
    command, failsafe = gate.resolve(3e5, now=9.9)
    np.testing.assert_array_equal(command, [1.5e5, 2e5, 1.5e5, 1.5e5])
    assert not failsafe.any() and not gate.events


def test_realtime_gate_holds_the_latest_command_until_the_axle_is_silent_too_long():
    gate, _ = _gate(hold=True)
    gate.open(0)
    gate.state_sent(0, 0.0)
    gate.receive(1, (0, "axle1", 1.5e5), now=0.001)
    for k, sent, now in ((1, 0.05, 0.2), (2, 0.3, 0.4)):
        gate.open(k * DT_NS)
        gate.state_sent(k, sent)
        command, failsafe = gate.resolve(3e5, now=now)
        assert command[0] == 1.5e5 and failsafe[0] == 0.0  # zero-order hold
    gate.open(3 * DT_NS)
    gate.state_sent(3, 0.5)
    gate.receive(1, (0, "axle1", 1e5), now=0.45)  # not newer than the held one
    assert gate.rejected["axle1"] == {"stale": 1}
    command, failsafe = gate.resolve(3e5, now=0.54)  # 0.49 s since the state of step 1
    assert command[0] == 1.5e5 and failsafe[0] == 0.0
    command, failsafe = gate.resolve(3e5, now=0.6)  # silent for more than 0.5 s
    assert command[0] == 3e5 and failsafe[0] == 1.0
    gate.open(4 * DT_NS)
    gate.state_sent(4, 0.605)
    gate.receive(1, (2 * DT_NS, "axle1", 0.5e5), now=0.61)  # a late command is held
    command, failsafe = gate.resolve(3e5, now=0.62)
    assert command[0] == 0.5e5 and failsafe[0] == 0.0
    assert np.all(gate.missed == 5)  # one per step without a new command
