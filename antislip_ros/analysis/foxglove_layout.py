"""A Foxglove layout for the recordings of ``antislip run``, generated from the wire contract.

    python -m antislip_ros.analysis.foxglove_layout > foxglove/antislip.json

writes the layout that setup.py installs as ``share/antislip_ros/foxglove/antislip.json``; a test
keeps that file equal to :func:`layout`. Every topic name comes from :mod:`msg_defs.contract`, the
index of each ``/plant/diagnostics`` channel from :func:`~msg_defs.contract.diagnostic_channels`
(a Foxglove message path indexes an array by position, ``.position[1]``, not by the parallel
``name`` entry), and the creepage reference lines from the default scenario's strategy.

The format is the layout JSON Foxglove Studio imports and exports (``configById``, ``layout`` as
a react-mosaic tree of panel ids ``"<PanelType>!<id>"``, ``globalVariables``, ``userNodes``,
``playbackConfig``), with the panel configs as foxglove/studio defines them:
``panels/Plot/config.ts`` (``PlotConfig``, ``PlotPath``; a path whose value is a number is a
reference line, ``isReferenceLinePlotPathType``), ``panels/diagnostics/util.ts``
(``DiagnosticSummaryConfig``), ``panels/RawMessages/types.ts`` (``RawMessagesPanelConfig``),
``context/CurrentLayoutContext/actions.ts`` (``LayoutData``) and ``util/layout.ts``
(``foxglovePanelTitle``; Lichtblick, the open-source fork, reads ``lichtblickPanelTitle``: both
are written).

The plots use ``timestampMethod: receiveTime``: their x axis is the recording's log time (the
recorder's receive time) since the start of the recording. Plotting by ``headerStamp`` would put
the points at simulation time minus the wall-clock start of the recording, far off the axis.
"""
from __future__ import annotations

import json

from antislip_ros.core import strategies
from antislip_ros.core.scenario import load_scenario
from msg_defs import contract

DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
DIAGNOSTICS_TOPIC = "/diagnostics"
"""The ROS 2 diagnostics topic, used when the contract has no DiagnosticArray topic of its own."""

AXLE_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")
"""Per axle, as the report's plots (matplotlib tab:blue, tab:orange, tab:green, tab:red)."""
COMMAND_COLOURS = ("#aec7e8", "#ffbb78", "#98df8a", "#ff9896")
"""The lighter shade of each axle's colour, for its commanded pressure."""
NEUTRAL = "#7f7f7f"

PANEL_TITLES = ("foxglovePanelTitle", "lichtblickPanelTitle")
"""The panel title keys of Foxglove and of its open-source fork Lichtblick; each reads its own."""


def _titled(title: str) -> dict[str, str]:
    return dict.fromkeys(PANEL_TITLES, title)


def diagnostics_topic() -> str:
    """The contract's DiagnosticArray topic, else the ROS 2 convention ``/diagnostics``."""
    for topic in contract.TOPICS:
        if topic.type == DIAGNOSTIC_ARRAY:
            return topic.name
    return DIAGNOSTICS_TOPIC


def diagnostic_path(channel: str) -> str:
    """The message path of one ``/plant/diagnostics`` channel: ``position[<its index>]``."""
    return f"{contract.DIAGNOSTICS.name}.position[{contract.diagnostic_channels().index(channel)}]"


def creepage_thresholds() -> tuple[str, dict[str, float]]:
    """The default scenario's strategy and its constant creepage thresholds; none when the
    strategy takes them from the local adhesion peak, which changes along the track."""
    scenario = load_scenario()
    record = strategies.strategy(scenario.strategy)
    if record.needs_peak:
        return record.name, {}
    return record.name, {name: float(value)
                         for name, value in record.thresholds(scenario.control["q"]).items()}


def _series(value: str, label: str, color: str) -> dict:
    return {"value": value, "enabled": True, "timestampMethod": "receiveTime", "label": label,
            "color": color}


def _plot(title: str, paths: list[dict]) -> dict:
    return {**_titled(title), "paths": paths, "showLegend": True, "legendDisplay": "floating",
            "showPlotValuesInLegend": False, "showXAxisLabels": True, "showYAxisLabels": True,
            "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240}


def _split(direction: str, first, second, percentage: float) -> dict:
    return {"first": first, "second": second, "direction": direction,
            "splitPercentage": percentage}


def panels() -> dict[str, dict]:
    """The config of every panel, by panel id."""
    axles = range(len(contract.AXLE_NAMES))
    creepage = [_series(f"{contract.SLIP.name}.position[{i}]",
                        f"{contract.AXLE_NAMES[i]} creepage [1]", AXLE_COLOURS[i]) for i in axles]
    strategy, thresholds = creepage_thresholds()
    creepage += [_series(f"{value:g}", f"{name} ({strategy}, default scenario)", NEUTRAL)
                 for name, value in thresholds.items()]
    pressures = []
    for i, axle in enumerate(contract.AXLES):
        name = contract.AXLE_NAMES[i]
        pressures.append(_series(f"{contract.COMMAND.for_axle(axle)}.fluid_pressure",
                                 f"{name} commanded [Pa]", COMMAND_COLOURS[i]))
        pressures.append(_series(f"{contract.CYLINDER.for_axle(axle)}.fluid_pressure",
                                 f"{name} actual [Pa]", AXLE_COLOURS[i]))
    pressures.append(_series(f"{contract.DISTRIBUTOR_PRESSURE.name}.fluid_pressure",
                             "p_h distributor [Pa]", NEUTRAL))
    return {
        "Plot!speed": _plot("Speed", [_series(diagnostic_path("v"), "v [m/s]", AXLE_COLOURS[0])]),
        "Plot!distance": _plot("Distance", [_series(diagnostic_path("x"), "x [m]",
                                                    AXLE_COLOURS[0])]),
        "Plot!creepage": _plot("Creepage per axle", creepage),
        "Plot!pressures": _plot("Cylinder pressures: commanded, actual, distributor", pressures),
        "DiagnosticSummary!diagnostics": {
            **_titled("Diagnostics"), "minLevel": 0, "pinnedIds": [], "hardwareIdFilter": "",
            "topicToRender": diagnostics_topic(), "sortByLevel": True},
        "RawMessages!run_end": {
            **_titled("End of run"), "topicPath": contract.END_OF_RUN.name,
            "diffEnabled": False, "diffMethod": "custom", "diffTopicPath": "",
            "showFullMessageForDiff": False, "autoExpandMode": "auto"},
    }


def layout() -> dict:
    """The Foxglove layout: plots on the left, diagnostics and the end of run on the right."""
    plots = _split("column", _split("row", "Plot!speed", "Plot!distance", 50),
                   _split("column", "Plot!creepage", "Plot!pressures", 50), 30)
    side = _split("column", "DiagnosticSummary!diagnostics", "RawMessages!run_end", 50)
    return {"configById": panels(), "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1}, "layout": _split("row", plots, side, 70)}


def render() -> str:
    """The layout file's text."""
    return json.dumps(layout(), indent=2) + "\n"


def main() -> None:
    print(render(), end="")


if __name__ == "__main__":
    main()
