"""The Foxglove layout is the one generated from the contract, and every path in it resolves.

No DDS: topic names and vector lengths come from the contract, field names and types from the
installed message definitions (rosidl's ``get_fields_and_field_types``).
"""
from __future__ import annotations

import importlib
import json
import re
from pathlib import Path

import pytest

from antislip_ros.analysis import foxglove_layout
from antislip_ros.core import strategies
from antislip_ros.core.scenario import load_scenario
from msg_defs import contract

REPO = Path(__file__).resolve().parents[1]
LAYOUT_FILE = REPO / "foxglove" / "antislip.json"

TOPIC_TYPES = {name: t.type for t in contract.TOPICS for name in t.names()}
"""Every topic of the contract, and ``/diagnostics``, which the layout may reference before the
contract has it (its DiagnosticArray topic is added to the contract separately)."""
TOPIC_TYPES.setdefault(foxglove_layout.DIAGNOSTICS_TOPIC, foxglove_layout.DIAGNOSTIC_ARRAY)

VECTOR_LENGTHS = {contract.DIAGNOSTICS.name: len(contract.diagnostic_channels())}
"""Length of the arrays of each JointState topic: the channels of the diagnostics, else one entry
per axle."""
for _t in contract.TOPICS:
    if _t.type == "sensor_msgs/msg/JointState":
        VECTOR_LENGTHS.setdefault(_t.name, len(contract.AXLE_NAMES))

NUMERIC = {"double", "float", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
           "uint64", "boolean", "octet"}
SEGMENT = re.compile(r"([A-Za-z_]\w*)(?:\[(\d+)\])?")
SEQUENCE = re.compile(r"sequence<([^,>]+)(?:,\s*\d+)?>|([^\[]+)\[\d+\]")


@pytest.fixture(scope="module")
def layout() -> dict:
    return json.loads(LAYOUT_FILE.read_text(encoding="utf-8"))


def _message_class(type_name: str):
    """``sensor_msgs/msg/JointState`` or ``std_msgs/Header`` -> the rosidl Python class."""
    parts = type_name.split("/")
    return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[-1])


def resolve(path: str) -> str:
    """The rosidl type of the value a Foxglove message path ``/topic.field[i].sub`` points at;
    fails the test where a topic, a field or an index does not exist."""
    topic, _, rest = path.partition(".")
    assert topic in TOPIC_TYPES, f"{path}: topic {topic} is not in the contract"
    assert rest, f"{path}: no field"
    current = TOPIC_TYPES[topic]
    for segment in rest.split("."):
        match = SEGMENT.fullmatch(segment)
        assert match, f"{path}: {segment!r} is not a field or an indexed field"
        field, index = match.group(1), match.group(2)
        fields = _message_class(current).get_fields_and_field_types()
        assert field in fields, f"{path}: {current} has no field {field!r} ({sorted(fields)})"
        current = fields[field]
        if index is not None:
            sequence = SEQUENCE.fullmatch(current)
            assert sequence, f"{path}: {field} is a {current}, not an array"
            length = VECTOR_LENGTHS.get(topic)
            assert length is not None, f"{path}: the contract gives no length for {topic}"
            assert int(index) < length, f"{path}: index {index} beyond the {length} entries"
            current = sequence.group(1) or sequence.group(2)
    return current


def _panels_in(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) >= {"first", "second", "direction"}, node
    assert node["direction"] in ("row", "column")
    assert 0 < node.get("splitPercentage", 50) < 100
    return _panels_in(node["first"]) + _panels_in(node["second"])


def _plot_series(layout: dict) -> list[tuple[str, dict]]:
    return [(panel_id, path) for panel_id, config in layout["configById"].items()
            if panel_id.startswith("Plot!") for path in config["paths"]]


def _is_reference_line(path: dict) -> bool:
    """As Foxglove's isReferenceLinePlotPathType: a value that parses as a number."""
    try:
        float(path["value"])
    except ValueError:
        return False
    return True


def test_the_layout_file_is_the_generated_one():
    assert LAYOUT_FILE.read_text(encoding="utf-8") == foxglove_layout.render(), \
        "regenerate: python -m antislip_ros.analysis.foxglove_layout > foxglove/antislip.json"


def test_the_layout_has_foxglove_layout_keys_and_every_panel_once(layout):
    assert set(layout) == {"configById", "layout", "globalVariables", "userNodes",
                           "playbackConfig"}
    panels = _panels_in(layout["layout"])
    assert len(panels) == len(set(panels))
    assert sorted(panels) == sorted(layout["configById"])
    types = {panel_id.split("!", 1)[0] for panel_id in panels}
    assert types == {"Plot", "DiagnosticSummary", "RawMessages"}


def test_plot_series_have_the_plot_path_keys(layout):
    series = _plot_series(layout)
    assert series
    for panel_id, path in series:
        assert {"value", "enabled", "timestampMethod"} <= set(path), panel_id
        assert path["timestampMethod"] in ("receiveTime", "headerStamp")
        assert re.fullmatch(r"#[0-9a-f]{6}", path["color"]), path
    for panel_id, config in layout["configById"].items():
        if panel_id.startswith("Plot!"):
            assert config["xAxisVal"] == "timestamp"
            assert config["foxglovePanelTitle"]


def test_every_plotted_path_resolves_to_a_number_of_the_contract(layout):
    for panel_id, path in _plot_series(layout):
        if not _is_reference_line(path):
            assert resolve(path["value"]) in NUMERIC, f"{panel_id}: {path['value']}"


def test_every_topic_panel_names_a_topic_of_the_contract(layout):
    for panel_id, config in layout["configById"].items():
        if panel_id.startswith("RawMessages!"):
            assert config["topicPath"] in TOPIC_TYPES, config["topicPath"]
        if panel_id.startswith("DiagnosticSummary!"):
            assert TOPIC_TYPES[config["topicToRender"]] == foxglove_layout.DIAGNOSTIC_ARRAY


def test_the_resolver_rejects_what_does_not_exist():
    assert resolve(f"{contract.SLIP.name}.position[3]") == "double"
    assert resolve(f"{contract.SLIP.name}.header.stamp.sec") == "int32"
    for bad in (f"{contract.SLIP.name}.position[4]", f"{contract.SLIP.name}.pressure",
                f"{contract.CYLINDER.for_axle(1)}.fluid_pressure[0]", "/nowhere.data",
                f"{contract.DIAGNOSTICS.name}.position[{len(contract.diagnostic_channels())}]"):
        with pytest.raises(AssertionError):
            resolve(bad)


def test_speed_and_distance_index_their_diagnostic_channels(layout):
    channels = contract.diagnostic_channels()
    for panel_id, channel in (("Plot!speed", "v"), ("Plot!distance", "x")):
        (path,) = layout["configById"][panel_id]["paths"]
        topic, index = re.fullmatch(r"(.+)\.position\[(\d+)\]", path["value"]).groups()
        assert topic == contract.DIAGNOSTICS.name
        assert channels[int(index)] == channel


def test_creepage_plots_every_axle_and_the_default_strategys_thresholds(layout):
    paths = layout["configById"]["Plot!creepage"]["paths"]
    assert [p["value"] for p in paths if not _is_reference_line(p)] == [
        f"{contract.SLIP.name}.position[{i}]" for i in range(len(contract.AXLE_NAMES))]
    scenario = load_scenario()
    record = strategies.strategy(scenario.strategy)
    expected = {} if record.needs_peak else record.thresholds(scenario.control["q"])
    lines = [float(p["value"]) for p in paths if _is_reference_line(p)]
    assert lines == pytest.approx([float(v) for v in expected.values()])


def test_pressures_plot_command_and_actual_of_every_axle_and_p_h(layout):
    values = {p["value"] for p in layout["configById"]["Plot!pressures"]["paths"]}
    assert values == {f"{name}.fluid_pressure" for name in (
        *contract.COMMAND.names(), *contract.CYLINDER.names(),
        contract.DISTRIBUTOR_PRESSURE.name)}


def test_every_panel_has_its_title_for_foxglove_and_for_lichtblick(layout):
    for panel_id, config in layout["configById"].items():
        titles = {config.get(k) for k in ("foxglovePanelTitle", "lichtblickPanelTitle")}
        assert len(titles) == 1 and all(titles), (panel_id, titles)


def test_recordings_guide_states_the_layouts_reference_line():
    strategy, thresholds = foxglove_layout.creepage_thresholds()
    page = Path(__file__).resolve().parents[1] / "doc" / "guide" / "recordings.md"
    text = " ".join(page.read_text().split())
    stated = re.search(r"default scenario's strategy \((\w+): `(\w+) = (-?[\d.]+)`\)", text)
    assert stated, "the manual's Foxglove section no longer names the reference line"
    assert (stated[1], {stated[2]: float(stated[3])}) == (strategy, thresholds)
