"""The outside controller of examples/ keeps to the wire contract it spells out itself: topics,
types, QoS, stamps and inputs as in msg_defs/contract.py, and the graph's square-root law.
No DDS: the example is imported and parsed, its answers are computed in this process."""
from __future__ import annotations

import ast
import importlib.util
import math
import types

import numpy as np
import pytest

from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import make_controller
from graph_helpers import EXAMPLE, short_scenario
from msg_defs import contract

ALLOWED_IMPORTS = {"math", "sys", "rclpy", "sensor_msgs", "std_msgs"}


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("external_controller_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _imports(tree) -> set[str]:
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            found.add(node.module.split(".")[0])
    return found


def _endpoints(tree) -> list[tuple[str, str, str, str]]:
    """(call, message class, topic constant, QoS constant) of every create_publisher and
    create_subscription call of the example."""
    out = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr in ("create_publisher", "create_subscription")):
            args = node.args
            topic = args[1].func.value if isinstance(args[1], ast.Call) else args[1]
            out.append((node.func.attr, args[0].id, topic.id, args[-1].id))
    return out


def _type_name(cls) -> str:
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def _qos(profile) -> dict:
    return {"reliability": profile.reliability.name.lower(),
            "durability": profile.durability.name.lower(),
            "history": profile.history.name.lower(), "depth": profile.depth}


def test_example_imports_only_rclpy_and_standard_messages():
    tree = ast.parse(EXAMPLE.read_text())
    assert _imports(tree) <= ALLOWED_IMPORTS, _imports(tree) - ALLOWED_IMPORTS


def test_example_topics_types_and_qos_are_the_contracts(example):
    assert example.STATE_TOPIC == contract.SLIP.endpoint()  # relative, as the graph's nodes
    assert example.END_TOPIC == contract.END_OF_RUN.endpoint()
    for axle in contract.AXLES:
        assert example.COMMAND_TOPIC.format(axle=axle) == contract.COMMAND.endpoint(axle)
    # what a controller requests for its state (transient_local, depth 1), the command and
    # end-of-run topics as the contract offers them
    assert _qos(example.STATE_QOS) == contract.STATE_READER_QOS.as_dict()
    assert _qos(example.COMMAND_QOS) == contract.COMMAND.qos.as_dict()
    assert _qos(example.END_QOS) == contract.END_OF_RUN.qos.as_dict()

    # each endpoint: the contract's type, and the QoS a controller uses on that topic
    expected = {"STATE_TOPIC": (contract.SLIP, contract.STATE_READER_QOS),
                "COMMAND_TOPIC": (contract.COMMAND, contract.COMMAND.qos),
                "END_TOPIC": (contract.END_OF_RUN, contract.END_OF_RUN.qos)}
    used = _endpoints(ast.parse(EXAMPLE.read_text()))
    assert sorted((call, topic) for call, _, topic, _ in used) == [
        ("create_publisher", "COMMAND_TOPIC"), ("create_subscription", "END_TOPIC"),
        ("create_subscription", "STATE_TOPIC")]
    for call, cls, name, profile in used:
        topic, qos = expected[name]
        assert _type_name(getattr(example, cls)) == topic.type, name
        assert _qos(getattr(example, profile)) == qos.as_dict(), (name, profile)
        if call == "create_publisher":
            assert topic.publisher == contract.CONTROLLER.format(axle="N")
        else:
            assert any(s.startswith("axle_controller_1..4") for s in topic.subscribers), name
    # its one input per step is the state that carries p_h(t_k), as the handshake says
    assert "/wheelsets/slip" in contract.HANDSHAKE[2]
    assert any("p_h(t_k)" in f and f.startswith("effort") for f in contract.SLIP.fields)


def _state(t_ns: int, creepage, ang_acc, p_h, names=contract.AXLE_NAMES):
    from sensor_msgs.msg import JointState
    msg = JointState(name=list(names), position=list(creepage), velocity=list(ang_acc),
                     effort=list(p_h))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.header.frame_id = ""
    return msg


def test_example_answers_with_the_states_stamp_its_axle_and_the_graphs_law(example, tmp_path):
    law = example.SquareRootLaw()
    core_scenario = load_scenario(short_scenario(tmp_path))
    rng = np.random.default_rng(5)
    for k in range(200):
        nu = rng.uniform(-0.2, 0.01, 4)
        eps = rng.uniform(-60.0, 5.0, 4)
        p_h = rng.uniform(0.0, 3.8e5, 4)
        t_ns = 1_234_567_890 * 10 + k * 10_000_000
        state = _state(t_ns, nu, eps, p_h)
        for axle in contract.AXLES:
            cmd = example.answer(state, axle, law)
            i = axle - 1
            assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == divmod(t_ns, 10**9)
            assert cmd.header.frame_id == contract.AXLE_NAMES[i]
            assert cmd.variance == 0.0
            core = make_controller(core_scenario, (1,))  # fresh: no history of earlier steps
            expected = core.step(nu[i:i + 1], eps[i:i + 1], p_h[i:i + 1])[0]
            assert cmd.fluid_pressure == pytest.approx(expected, rel=1e-12, abs=1e-6), (k, axle)


def test_example_reads_its_axle_by_name_and_fails_safe_on_unreadable_inputs(example):
    law = example.SquareRootLaw()
    names = list(reversed(contract.AXLE_NAMES))
    state = _state(0, [-0.3, 0.0, 0.0, 0.0], [0.0] * 4, [1e5, 2e5, 3e5, 3.5e5], names=names)
    assert example.answer(state, 4, law).fluid_pressure < 1e5  # axle4 is first here: reduced
    assert example.answer(state, 1, law).fluid_pressure == 3.5e5
    bad = _state(0, [math.nan] * 4, [0.0] * 4, [2e5, 2e5, math.nan, 2e5])
    assert example.answer(bad, 1, law).fluid_pressure == 2e5  # p_h on a bad measurement
    assert example.answer(bad, 3, law).fluid_pressure == example.P_FULL  # p_h unreadable
    assert example.answer(_state(0, [0.0] * 3, [0.0] * 3, [2e5] * 3, names=names[:3]),
                          1, law).fluid_pressure == example.P_FULL  # its axle is missing


def test_example_answers_each_state_once_and_ignores_older_ones(example):
    sent = []
    node = types.SimpleNamespace(answered=-1, axle=2, law=example.SquareRootLaw(),
                                 pub=types.SimpleNamespace(publish=sent.append))
    on_state = example.ExternalController.on_state
    for k in (0, 1, 1, 3, 2, 4):
        on_state(node, _state(k * 10_000_000, [0.0] * 4, [0.0] * 4, [1e5 + k] * 4))
    assert [(m.header.stamp.nanosec, m.fluid_pressure) for m in sent] == [
        (k * 10_000_000, 1e5 + k) for k in (0, 1, 3, 4)]

