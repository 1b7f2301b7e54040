"""The wire contract: topic table, the manual's agreement, conversions and command validation."""
from __future__ import annotations

import math
import pathlib
import sys
from types import SimpleNamespace as NS

import numpy as np
import pytest

from msg_defs import contract, convert

ROOT = pathlib.Path(__file__).resolve().parents[1]
ALLOWED_PACKAGES = {"std_msgs", "sensor_msgs", "rosgraph_msgs", "diagnostic_msgs"}


def test_topic_names_are_unique_and_types_standard():
    names = [n for t in contract.TOPICS for n in t.names()]
    assert len(names) == len(set(names))
    assert len(names) == len(contract.TOPICS) + 3 * sum(t.per_axle for t in contract.TOPICS)
    for t in contract.TOPICS:
        pkg, kind, typ = t.type.split("/")
        assert pkg in ALLOWED_PACKAGES and kind == "msg" and typ[0].isupper()


def test_types_exist_in_the_installed_interfaces():
    for t in contract.TOPICS:
        pkg, _, typ = t.type.split("/")
        assert (pathlib.Path(sys.prefix) / "share" / pkg / "msg" / f"{typ}.msg").is_file(), t.type


def test_per_axle_topics_expand_for_axles_1_to_4_only():
    assert contract.axle_topic(contract.COMMAND, 3) == "/axle3/cylinder_pressure_command"
    assert contract.CYLINDER.names()[0] == "/axle1/cylinder_pressure"
    with pytest.raises(ValueError):
        contract.axle_topic(contract.COMMAND, 5)


def test_qos_profiles_build_with_rclpy():
    from rclpy.qos import QoSDurabilityPolicy, QoSReliabilityPolicy
    prof = contract.DISTRIBUTOR_PRESSURE.qos.profile()
    assert prof.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL
    assert prof.reliability == QoSReliabilityPolicy.RELIABLE
    assert prof.depth == contract.DISTRIBUTOR_PRESSURE.qos.depth
    assert contract.CLOCK.qos.profile().durability == QoSDurabilityPolicy.VOLATILE


def test_contract_page_interface_section_is_the_rendered_contract():
    text = (ROOT / "doc" / "reference" / "contract.md").read_text(encoding="utf-8")
    begin, end = "<!-- interface:begin -->", "<!-- interface:end -->"
    assert begin in text and end in text, "doc/reference/contract.md lacks the interface markers"
    section = text.split(begin, 1)[1].split(end, 1)[0]
    assert section.strip() == contract.markdown_table().strip()


def test_markdown_table_has_one_row_per_topic_and_no_stray_pipes():
    lines = contract.markdown_table().strip().splitlines()
    assert len(lines) == 2 + len(contract.TOPICS)
    assert all(line.count("|") == 8 for line in lines)


def test_stamps_and_steps():
    dt = convert.dt_to_ns(0.01)
    assert dt == 10_000_000
    stamp = NS(sec=0, nanosec=0)
    convert.set_stamp(stamp, 123 * dt)
    assert (stamp.sec, stamp.nanosec) == (1, 230_000_000)
    assert convert.stamp_to_ns(stamp) == 123 * dt
    assert convert.step_of(123 * dt, dt) == 123
    assert convert.step_of(123 * dt + 1, dt) is None
    assert convert.classify_stamp(5 * dt, 5 * dt, dt) is None
    assert convert.classify_stamp(4 * dt, 5 * dt, dt) == "stale"
    assert convert.classify_stamp(6 * dt, 5 * dt, dt) == "future"
    assert convert.classify_stamp(5 * dt + 7, 5 * dt, dt) == "off_grid"
    for bad in (0.0, -0.01, math.nan, math.inf, 1e-12):
        with pytest.raises(ValueError):
            convert.dt_to_ns(bad)


def _command(value, frame="axle2", t_ns=50_000_000):
    msg = NS(header=NS(stamp=NS(sec=0, nanosec=0), frame_id=frame), fluid_pressure=value)
    convert.set_stamp(msg.header.stamp, t_ns)
    return msg


@pytest.mark.parametrize("value,frame,t_ns,reason", [
    (2.0e5, "axle2", 50_000_000, None),
    (0.0, "axle2", 50_000_000, None),
    (3.8e5, "axle2", 50_000_000, None),
    (math.nan, "axle2", 50_000_000, "not_finite"),
    (math.inf, "axle2", 50_000_000, "not_finite"),
    (-1.0, "axle2", 50_000_000, "negative"),
    (3.8e5 + 1.0, "axle2", 50_000_000, "over_range"),
    (2.0e5, "axle3", 50_000_000, "wrong_axle"),
    (2.0e5, "axle2", 40_000_000, "stale"),
    (2.0e5, "axle2", 60_000_000, "future"),
    (2.0e5, "axle2", 50_000_001, "off_grid"),
])
def test_command_fault(value, frame, t_ns, reason):
    fault = convert.command_fault(_command(value, frame, t_ns), 2, 50_000_000, 10_000_000, 3.8e5)
    assert fault == reason
    assert fault is None or fault in contract.REJECT_REASONS


def test_vector_reorders_by_name_and_rejects_malformed():
    msg = NS(name=["axle3", "axle1", "axle4", "axle2"], position=[3.0, 1.0, 4.0, 2.0],
             velocity=np.array([-3.0, -1.0, -4.0, -2.0]))
    nu, eps = convert.slip_arrays(msg)
    np.testing.assert_array_equal(nu, [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(eps, [-1.0, -2.0, -3.0, -4.0])
    with pytest.raises(ValueError):
        convert.vector(NS(name=["axle1", "axle2", "axle3"], velocity=[1.0, 2.0, 3.0]), "velocity")
    with pytest.raises(ValueError):
        convert.wheel_speeds(NS(name=list(contract.AXLE_NAMES), velocity=[1.0, 2.0]))


def test_vector_on_a_real_message():
    from sensor_msgs.msg import JointState
    msg = JointState(name=list(contract.AXLE_NAMES), velocity=[10.0, 11.0, 12.0, 13.0])
    np.testing.assert_array_equal(convert.wheel_speeds(msg), [10.0, 11.0, 12.0, 13.0])


def test_diagnostics_roundtrip():
    rng = np.random.default_rng(1)
    scalars = {n: rng.normal() for n, _, _ in contract.DIAGNOSTIC_SCALARS}
    per_axle = {q: rng.normal(size=4) for q, _, _ in contract.DIAGNOSTIC_PER_AXLE}
    values = convert.diagnostics_values(scalars, per_axle)
    assert values.shape == (len(contract.diagnostic_channels()),)
    row = convert.diagnostics_row(NS(name=list(contract.diagnostic_channels()), position=values))
    assert row["x"] == scalars["x"] and row["p_h"] == scalars["p_h"]
    np.testing.assert_array_equal(row["wheel_load"], per_axle["wheel_load"])
    np.testing.assert_array_equal(row["failsafe"], per_axle["failsafe"])


def _grid_msg(dims, offset, data):
    return NS(layout=NS(dim=[NS(label=label, size=s, stride=st) for label, s, st in dims],
                        data_offset=offset), data=list(data))


def test_grid_roundtrip_exact():
    values = np.random.default_rng(2).random((7, 3))
    dims, offset, data = convert.grid_layout(-12.5, 0.25, ("mu_s", "k_a", "b"), values)
    x0, dx, names, back = convert.grid_from_msg(_grid_msg(dims, offset, data))
    assert (x0, dx, names) == (-12.5, 0.25, ("mu_s", "k_a", "b"))
    np.testing.assert_array_equal(back, values)


def test_grid_rejects_bad_layout_and_values():
    values = np.ones((4, 2))
    dims, offset, data = convert.grid_layout(0.0, 1.0, ("a", "b"), values)
    with pytest.raises(ValueError):
        convert.grid_from_msg(_grid_msg(dims, offset, data[:-1]))
    bad = data.copy()
    bad[5] = math.nan
    with pytest.raises(ValueError):
        convert.grid_from_msg(_grid_msg(dims, offset, bad))
    with pytest.raises(ValueError):
        convert.grid_from_msg(_grid_msg(dims, 0, data))
    with pytest.raises(ValueError):
        convert.grid_layout(0.0, 1.0, ("a,b", "c"), values)


def test_patches_roundtrip_and_bad_columns():
    names = ("mu_0", "k_A")
    patches = [{"start_m": 245.0, "length_m": 4.7, "edge_m": 0.1, "mu_0": 0.06, "k_A": 0.3},
               {"start_m": 300.0, "length_m": 1.0, "edge_m": 0.0, "mu_0": 0.1, "k_A": 0.2}]
    dims, offset, data = convert.patches_layout(patches, names)
    back = convert.patches_from_msg(_grid_msg(dims, offset, data))
    assert list(back) == patches
    dims, offset, data = convert.patches_layout([], names)
    assert convert.patches_from_msg(_grid_msg(dims, offset, data)) == ()
    dims, offset, data = convert.patches_layout(patches, names)
    dims[1] = ("length_m,start_m,edge_m,mu_0,k_A", 5, 5)
    with pytest.raises(ValueError):
        convert.patches_from_msg(_grid_msg(dims, offset, data))
