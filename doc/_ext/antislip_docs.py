"""The manual's generated sections: tables rendered from the code, afresh on every build.

A page marks a generated section with ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->``; the text
between is :data:`SECTIONS` ``[NAME]()``. As a Sphinx extension this module renders the sections
when Sphinx reads a page (``source-read``), so the built manual always shows what the code says;
``python doc/_ext/antislip_docs.py FILE ...`` writes the same into the files, so that they read
right unbuilt, and ``test/test_docs.py`` keeps the files equal to it.
"""
from __future__ import annotations

import sys
from pathlib import Path

from antislip_ros.core import (
    adhesion,
    control,
    estimator,
    faults,
    kpi,
    scenario,
    supply,
    valves,
    vehicle,
)
from antislip_ros.core.params import Spec
from msg_defs import contract


def _cell(text) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def spec_table(specs: dict[str, Spec], prefix: str = "") -> str:
    """A Markdown table of ``specs``: key, default, unit, range, meaning, source."""
    rows = ["| Key | Default | Unit | Range | Meaning | Source |", "|---|---|---|---|---|---|"]
    for name, s in specs.items():
        unit = "" if s.unit == "1" else s.unit
        num = (lambda x: str(int(x))) if s.integer else (lambda x: f"{x:g}")
        rows.append(f"| `{prefix}{name}` | {num(s.default)} | {_cell(unit)} | "
                    f"[{num(s.lo)}, {num(s.hi)}]{' (integer)' if s.integer else ''} | "
                    f"{_cell(s.description)} | {_cell(s.source)} |")
    return "\n".join(rows) + "\n"


def scenario_parameters() -> str:
    """Every section of a scenario file, with the Spec table of each key."""
    out = []
    for name, specs in scenario.SECTIONS.items():
        out += [f"### `{name}`\n"]
        if name == "cylinder":
            out += [f"- `cylinder.model`: {' or '.join(f'`{m}`' for m in valves.MODELS)} "
                    "(default `linear`): the rate-limited first-order cylinder, or solenoid "
                    "hold and vent valves with orifice flow (the `valves` section).\n"]
        if name == "supply":
            out += [f"- `supply.model`: {' or '.join(f'`{m}`' for m in supply.MODELS)} "
                    "(default `none`): the cylinders fill from an unlimited source at `p_h`, or "
                    "from the vehicle's auxiliary reservoir, recharged from the brake pipe "
                    "(the other keys of this section).\n"]
        if name == "brake":
            out += [f"- `brake.pad_model`: {' or '.join(f'`{m}`' for m in vehicle.PAD_MODELS)} "
                    "(default `constant`): one pad friction coefficient, `pad_friction`, a held "
                    "disc holding `static_hold` times its moment; or a friction falling "
                    "linearly with the wheel's circumferential speed from `pad_friction_low` at "
                    "standstill to `pad_friction_high` at `pad_speed`, a held disc holding with "
                    "`pad_friction_static`.\n"]
        if name == "adhesion":
            out += [f"- `adhesion.sliding_model`: "
                    f"{' or '.join(f'`{m}`' for m in adhesion.SLIDING_MODELS)} (default "
                    "`polach`): Polach's falling friction at any slip velocity (a locked "
                    "wheel's friction), or falling no lower than `sliding_floor` (nor than the "
                    "rail's `mu_0`).\n"]
        if name == "track":
            out += [f"- `track.dry_set`: {' or '.join(f'`{m}`' for m in adhesion.DRY_SETS)} "
                    "(default `polach`): the Polach set of the clean rail, the defaults of the "
                    "`base_*` keys below (a key given wins): Polach's dry set, or the set whose "
                    "peak follows Curtius-Kniffler:\n", spec_table(adhesion.CK_DRY_SPECS, "")]
        out += [spec_table(specs, f"{name}.")]
    out += ["### `patches`\n",
            "A list of fixed contaminated patches; each item takes these keys (and an optional "
            "`name`):\n", spec_table(scenario.PATCH_SPECS)]
    out += ["### `coupler`\n",
            "`time_s` and `force_N`, two lists of equal length (the times strictly increasing): "
            "the coupler force on the body over time, positive forward.\n",
            spec_table({"time_s[i]": scenario._COUPLER_TIME,
                        "force_N[i]": scenario._COUPLER_FORCE}, "coupler.")]
    timer = control.CONTROLLER_SPECS["safety_timer_s"]
    out += ["### `control`\n",
            f"- `control.strategy`: one of {', '.join(f'`{s}`' for s in control.STRATEGIES)} "
            f"(default `{control.DEFAULT_STRATEGY}`).",
            f"- `control.measurement`: {' or '.join(f'`{m}`' for m in scenario.MEASUREMENTS)} "
            "(default `true`): the plant's creepage, or the device's estimate from four wheel "
            "speeds.",
            "- `control.q`: the strategy's parameter vector; its keys are those of the "
            "strategy, below.\n",
            spec_table({"safety_timer_s": timer}, "control."),
            "#### `control.estimator`\n",
            spec_table(estimator.ESTIMATOR_SPECS, "control.estimator.")]
    out += ["### `faults`\n",
            "A list of faults the plant injects (default none), each `{kind: KIND, axle: N}` "
            "with its onset `t_s` or `x_m` (neither: from the start) and the keys of its kind "
            "(below), acting from the first control instant at or after it (see [the node "
            "graph](../guide/run.md#faults)); an axle takes at most one `state_*` fault:\n",
            *[f"- `{kind}`: {text}." for kind, text in faults.KINDS.items()], "",
            spec_table(faults.FAULT_SPECS, "faults[i].")]
    return "\n".join(out)


def strategy_parameters() -> str:
    """The ``q`` table of every strategy, with its paper section."""
    out = []
    for name in control.STRATEGIES:
        record = control.strategy(name)
        out += [f"### `{name}` (paper section {record.section})\n",
                spec_table(record.q_specs, "control.q.") if record.q_specs
                else "No parameters.\n"]
    return "\n".join(out)


def other_parameters() -> str:
    """The Specs outside a scenario file: the figures of merit and the controller period."""
    return "\n".join(["### Figures of merit (`KPI_SPECS`)\n", spec_table(kpi.KPI_SPECS),
                      "### Axle controller (`CONTROLLER_SPECS`)\n",
                      spec_table({"dt": control.CONTROLLER_SPECS["dt"]})])


def kpi_axle_figures() -> str:
    """The per-axle figures of a row, and those a row also gives as their worst axle."""
    worst = ", ".join(f"`{k}`" for k in kpi.WORST_AXLE)
    return (", ".join(f"`{k}`" for k in ("axle", *kpi.AXLE_FIGURES)) + f"; of these {worst} "
            "also per run, as the largest over the axles.\n")


def kpi_definitions() -> str:
    """The per-axle figures' definitions (``kpi.DEFINITIONS``) with EN 15595's terms."""
    rows = ["| key | definition | EN 15595 |", "|---|---|---|"]
    rows += [f"| `{key}` | {_cell(text)} | {_cell(en) or '-'} |"
             for key, (text, en) in kpi.DEFINITIONS.items()]
    return "\n".join(rows) + "\n"


def kpi_supply() -> str:
    """The per-run figures of the brake-air supply (``kpi.SUPPLY_FIGURES``)."""
    rows = ["| key | definition | EN 15595 |", "|---|---|---|"]
    rows += [f"| `{key}` | {_cell(text)} | {_cell(en) or '-'} |"
             for key, (text, en) in kpi.SUPPLY_FIGURES.items()]
    return "\n".join(rows) + "\n"


def can_table() -> str:
    from antislip_ros.can.frames import Codec
    return Codec().markdown_table()


SECTIONS = {
    **contract.README_SECTIONS,
    "can": can_table,
    "scenario-parameters": scenario_parameters,
    "strategy-parameters": strategy_parameters,
    "other-parameters": other_parameters,
    "kpi-axle-figures": kpi_axle_figures,
    "kpi-definitions": kpi_definitions,
    "kpi-supply": kpi_supply,
}
"""Generated section name -> its renderer (Markdown text)."""


def render(text: str) -> str:
    """``text`` with every section of :data:`SECTIONS` it marks rendered afresh."""
    return contract.render_sections(text, SECTIONS)


def parser():
    """The ``antislip`` command line with every sub-command's arguments (for sphinx-argparse)."""
    from antislip_ros.cli import build_parser
    return build_parser("*")


def _source_read(app, docname, source):
    source[0] = render(source[0])


def setup(app):
    app.connect("source-read", _source_read)
    return {"parallel_read_safe": True, "parallel_write_safe": True}


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: python doc/_ext/antislip_docs.py FILE.md ...  (renders its sections)")
    for path in map(Path, sys.argv[1:]):
        path.write_text(render(path.read_text(encoding="utf-8")), encoding="utf-8")
