"""``antislip rig``: the shipped programme through the node graph, its junit.xml read by two
readers, a failing unit named with its criterion and measured value, and bad programmes."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

import timeouts
from antislip_ros.core.simulate import simulate
from antislip_ros.rig.programme import CRITERIA, DEFAULT_PROGRAMME, load_programme, measure, number

junitparser = pytest.importorskip("junitparser")

REPO = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"
PLANT = ["--discovery-timeout", str(timeouts.MATCH), "--command-timeout", str(timeouts.SILENCE)]
"""Plant settings for a loaded machine (the silent unit's case still waits its own 20 s)."""


def _rig(*args, env=None, timeout=timeouts.RUN):
    """``antislip rig ARGS`` in a process of its own (``env``: the ros_env fixture's, or this
    process's with the checkout importable for the runs that start no graph)."""
    env = env or {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "antislip_ros.cli", "rig", *args], env=env,
                          capture_output=True, text=True, timeout=timeout, cwd=REPO)


def _testcases(path):
    """(suite, testcase, kind of result or None, message) from junit.xml read by ElementTree."""
    out = []
    for suite in ET.parse(path).getroot().iter("testsuite"):
        for tc in suite.iter("testcase"):
            res = next((r for r in tc if r.tag in ("failure", "error", "skipped")), None)
            out.append((suite.get("name"), tc.get("name"), None if res is None else res.tag,
                        None if res is None else res.get("message")))
    return out


GRAPH_CASES = ("oil_spot_30kmh", "silent_unit")
"""The shipped cases the graph test runs: the shortest stop, and the one with a fault (every
case without a fault is checked on the core, which computes the graph's lock-step stop)."""


def test_shipped_limits_hold_for_the_reference_law():
    """Every shipped case but the silent unit's (which only the graph has), stopped by the core
    with strategy root, comes to a standstill within every limit: the limits the programme sets
    from root's figures. The lock-step graph computes the same stop bit for bit
    (test_conform_resim.py, and test_graph.py with faults), and the graph test below checks
    that the rig measures there what the core does. Without WSP the stuck valve's and the late
    state's cases fail on slide energy."""
    programme = load_programme()
    assert len(programme.cases) >= 8 and set(GRAPH_CASES) <= {c.name for c in programme.cases}
    injected = set()
    for case in programme.cases:
        if case.silent_axles:
            continue
        injected |= {f["kind"] for f in case.scenario.faults}
        for strategy in (("root", "none") if case.name in ("stuck_valve", "state_delay")
                         else ("root",)):
            result = simulate(case.scenario.with_strategy(strategy))
            kpi = result.kpis[0]
            assert kpi["stopped"], case.name
            measured = measure(case, kpi, {"faults": result.faults[0]})
            failures = [c.judge(measured[c.name]) for c in case.criteria]
            if strategy == "root":
                assert failures == [None] * len(case.criteria), (case.name, failures)
            else:
                assert failures[2].startswith("largest_slide_energy_kj = "), failures
    assert injected == {"speed_sensor_loss", "stuck_valve", "state_delay"}


@pytest.mark.dds
def test_shipped_cases_pass_through_the_graph_with_the_reference_controller(ros_env, tmp_path):
    """The shipped programme's cases of :data:`GRAPH_CASES` through the node graph: each passes,
    junit.xml read by two readers names every case and criterion, each case leaves its recording
    and plots, and the reports show the figures the core computes for the same stop."""
    cases = [c for c in load_programme().cases if c.name in GRAPH_CASES]
    out = tmp_path / "rig"
    chosen = [a for name in GRAPH_CASES for a in ("--case", name)]
    done = _rig("--strategy", "root", *chosen, "--output", str(out), *PLANT, env=ros_env)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [ln for ln in done.stderr.splitlines() if ln.startswith("[")]
    assert len(lines) == len(cases) and all(" PASS (" in ln for ln in lines), lines
    expected = {(c.name, n) for c in cases for n in ("run", *(k.name for k in c.criteria))}
    # junitparser, the writer's own library, and ElementTree, an independent reader
    xml = junitparser.JUnitXml.fromfile(str(out / "junit.xml"))
    read = {(s.name, tc.name) for s in xml for tc in s}
    assert read == expected and all(tc.is_passed for s in xml for tc in s)
    assert {(s, t) for s, t, _, _ in _testcases(out / "junit.xml")} == expected
    assert all(kind is None for _, _, kind, _ in _testcases(out / "junit.xml"))
    for case in cases:
        bag = out / case.name / "recording"
        assert (bag / "recording.mcap").stat().st_size > 0
        assert (bag / "speed_distance.png").read_bytes()[:8] == PNG
    report = (out / "report.md").read_text()
    assert all(f"| {c.name} | pass |" in report for c in cases)
    clean = next(c for c in cases if not c.faults)
    kpi = simulate(clean.scenario.with_strategy("root")).kpis[0]
    section = report.split(f"\n## {clean.name}\n")[1].split("\n## ")[0]
    for c in clean.criteria:
        unit = "" if c.unit == "1" else f" {c.unit}"
        assert f"| {c.name} | {number(kpi[c.name])}{unit} | " in section, (c.name, section)
    page = (out / "report.html").read_text()
    assert page.count("<img ") >= 4 * len(cases)
    assert "oil_spot_30kmh/recording/speed_distance.png" in page


@pytest.mark.dds
def test_unit_that_locks_fails_and_junit_says_why(ros_env, tmp_path):
    """Without WSP (strategy none) the 30 km/h oil spot locks a wheelset: exit 1, and the failing
    testcase names the criterion, its measured value and the limit."""
    out = tmp_path / "rig"
    done = _rig("--strategy", "none", "--case", "oil_spot_30kmh", "--output", str(out), *PLANT,
                env=ros_env)
    assert done.returncode == 1, done.stderr[-3000:]
    assert "oil_spot_30kmh ... FAIL" in done.stderr and "moving_locks = " in done.stderr
    failed = {t: m for s, t, kind, m in _testcases(out / "junit.xml") if kind == "failure"}
    assert "run" not in failed
    assert failed["moving_locks"].startswith("moving_locks = ")
    assert failed["moving_locks"].endswith("> max 0"), failed
    measured = float(failed["moving_locks"].split()[2])
    assert measured >= 1
    energy = failed["largest_slide_energy_kj"]
    assert float(energy.split()[2]) > 3.5 and energy.endswith("> max 3.5 kJ")
    xml = junitparser.JUnitXml.fromfile(str(out / "junit.xml"))
    assert {tc.name for s in xml for tc in s if not tc.is_passed} == set(failed)
    assert "| oil_spot_30kmh | fail |" in (out / "report.md").read_text()


def _case(**changes):
    case = {"name": "c", "scenario": "oil_spot",
            "criteria": {"moving_locks": {"max": 0, "unit": "1", "source": "test"}}}
    case.update(changes)
    return case


BAD = {
    "unknown scenario": ({"cases": [_case(scenario="no_such_scenario")]}, "unknown scenario"),
    "unknown criterion": ({"cases": [_case(criteria={"wheel_flats": {
        "max": 0, "unit": "1", "source": "x"}})]}, "unknown criterion 'wheel_flats'"),
    "limit without unit": ({"cases": [_case(criteria={"air_consumption_l": {
        "max": 3, "source": "x"}})]}, "limit without unit"),
    "wrong unit": ({"cases": [_case(criteria={"air_consumption_l": {
        "max": 3, "unit": "kg", "source": "x"}})]}, "expected 'l'"),
    "no source": ({"cases": [_case(criteria={"moving_locks": {"max": 0, "unit": "1"}})]},
                  "'source' must say"),
    "bad change": ({"cases": [_case(changes={"run": {"v0": -3}})]}, "run.v0"),
    "unknown fault": ({"cases": [_case(faults=[{"kind": "gremlin", "axle": 1}])]},
                      "unknown fault kind"),
    "fault on axle 0": ({"cases": [_case(faults=[{"kind": "stuck_valve", "axle": 0}])]},
                        "fault axle must be one of [1, 2, 3, 4]"),
    "fault before the start": ({"cases": [_case(faults=[
        {"kind": "stuck_valve", "axle": 1, "t_s": -2}])]}, "faults[0].t_s: -2 is outside"),
    "delay beyond its range": ({"cases": [_case(faults=[
        {"kind": "state_delay", "axle": 1, "periods": 500}])]},
        "faults[0].periods: 500 is outside the allowed range [1, 100]"),
    "silent unit with a setting": ({"cases": [_case(faults=[
        {"kind": "silent_unit", "axle": 1, "every": 2}])]}, "unknown key(s) every for "
        "silent_unit"),
    "late silent unit": ({"cases": [_case(faults=[
        {"kind": "silent_unit", "axle": 1, "t_s": 2}])]}, "silent from the start"),
    "reaction without its fault": ({"cases": [_case(
        faults=[{"kind": "stuck_valve", "axle": 1}],
        criteria={"sensor_loss_reaction_s": {"max": 0.01, "unit": "s", "source": "x"}})]},
        "sensor_loss_reaction_s needs a fault speed_sensor_loss"),
    "no cases": ({"cases": []}, "non-empty list"),
    "twice": ({"cases": [_case(), _case()]}, "a second case of that name"),
}


@pytest.mark.parametrize("what", sorted(BAD))
def test_bad_programme_is_refused_in_one_line(what, tmp_path):
    doc, text = BAD[what]
    path = tmp_path / "programme.yaml"
    path.write_text(yaml.safe_dump(doc))
    done = _rig(str(path), "--output", str(tmp_path / "out"),
                timeout=timeouts.COMMAND)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert len(done.stderr.splitlines()) == 1 and text in done.stderr, done.stderr
    assert done.stderr.startswith(f"antislip: error: programme {path}: ")
    assert not (tmp_path / "out").exists()


def test_not_yaml_and_unknown_case_are_refused(tmp_path):
    path = tmp_path / "programme.yaml"
    path.write_text("cases: [unclosed\n")
    done = _rig(str(path), "--output", str(tmp_path / "out"), timeout=timeouts.COMMAND)
    assert done.returncode == 2 and "not YAML" in done.stderr
    assert len(done.stderr.splitlines()) == 1
    done = _rig("--case", "nowhere", "--output", str(tmp_path / "out"),
                timeout=timeouts.COMMAND)
    assert done.returncode == 2 and "no case nowhere" in done.stderr


def test_shipped_limits_say_where_they_come_from():
    text = DEFAULT_PROGRAMME.read_text()
    programme = load_programme()
    names = {c.name for c in programme.cases}
    assert {"dry", "wet", "leaves", "oil_spot", "long_oil", "random_contamination",
            "silent_unit", "speed_sensor_loss", "stuck_valve", "state_delay"} <= names
    for case in programme.cases:
        for c in case.criteria:
            assert c.name in CRITERIA and c.source
            # none claims a standard's figure: EN 15595's limits were not available
            assert c.source.startswith("not from a standard"), (case.name, c.name)
    assert "EN 15595" in text
    speeds = {c.scenario.run["v0"] for c in programme.cases}
    assert len(speeds) >= 3


@pytest.mark.dds
def test_outside_unit_started_per_case_serves_its_axle(ros_env, tmp_path):
    """``--unit-command`` starts the example's outside controller for axle 2 in each case and
    stops it after; in lock-step its commands are the built-in law's, so the case passes as
    with ``--strategy root``. (A real-time run depends on the machine's load: a step whose p_h
    comes late degrades it, and the rig then fails the case.)"""
    out = tmp_path / "rig"
    unit = f"{sys.executable} {REPO / 'examples' / 'external_controller.py'} --ros-args -p axle:=2"
    done = _rig("--external-controller", "2", "--unit-command", unit, "--case", "oil_spot_30kmh",
                "--case", "dry", "--output", str(out), *PLANT, env=ros_env)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "[1/2] dry ... PASS" in done.stderr and "[2/2] oil_spot_30kmh ... PASS" in done.stderr
    for case in ("dry", "oil_spot_30kmh"):
        log = (out / case / "unit.log").read_text()
        assert "square-root controller for axle2" in log and "end of run" in log


def test_unit_command_needs_the_axles_it_serves(tmp_path):
    done = _rig("--unit-command", "true", "--output", str(tmp_path / "out"),
                timeout=timeouts.COMMAND)
    assert done.returncode == 2 and "--external-controller" in done.stderr
    assert len(done.stderr.splitlines()) == 1


@pytest.mark.dds
def test_can_runs_the_emulated_unit_through_can_bridge(ros_env, tmp_path):
    """``--can``: for each case the rig starts the emulated unit (the case's law on the DBC's
    frames, a process of its own) on SLCAN over a pseudo-terminal and can_bridge for every axle;
    in lock-step the quantised law meets the limits set from root's figures, every state of
    every axle is answered and forwarded, and the bridge and the unit end with the case."""
    pytest.importorskip("can")
    pytest.importorskip("serial")
    out = tmp_path / "rig"
    done = _rig("--can", "--case", "oil_spot_30kmh", "--output", str(out), *PLANT, env=ros_env)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "the emulated unit on CAN (emulated) for axle(s) 1, 2, 3, 4" in done.stderr
    assert "[1/1] oil_spot_30kmh ... PASS" in done.stderr
    case = out / "oil_spot_30kmh"
    bridge = json.loads((case / "can_bridge.json").read_text())
    unit = json.loads((case / "unit.json").read_text())
    steps = json.loads((case / "plant_report.json").read_text())["steps"]
    for name, counts in bridge["axles"].items():
        assert counts["states_sent"] == counts["forwarded"] == steps, (name, counts)
        assert counts["rejected"] == {} and counts["dropped"] == 0
        assert len(unit["axles"][name]["states"]) == steps
    assert not (case / "slcan").exists()  # the unit removed its link
    assert len(_testcases(out / "junit.xml")) >= 2  # the run and the case's criteria


def test_can_refuses_a_strategy_and_a_bad_bus(tmp_path):
    for args, text in ((["--can", "--strategy", "root"], "--can"),
                       (["--can", "--can-bus", "socketcan"], "--can-bus")):
        done = _rig(*args, "--output", str(tmp_path / "out"), timeout=timeouts.COMMAND)
        assert done.returncode == 2 and text in done.stderr, done.stderr
        assert len(done.stderr.splitlines()) == 1


@pytest.mark.dds
def test_an_interrupted_programme_still_writes_its_verdicts(ros_env, tmp_path):
    """SIGINT during the second of two cases: exit 130, and junit.xml and report.md hold the
    first case's verdict and the second as not run."""
    out = tmp_path / "rig"
    proc = subprocess.Popen([sys.executable, "-m", "antislip_ros.cli", "rig", "--strategy", "root",
                             "--case", "oil_spot_30kmh", "--case", "dry", "--output", str(out),
                             *PLANT], env=ros_env, cwd=REPO, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stderr:
            if line.startswith("[1/2]"):
                break
        assert " PASS (" in line, line
        proc.send_signal(signal.SIGINT)
        rest = proc.stderr.read()
        assert proc.wait(timeout=timeouts.COMMAND) == 130, rest
    finally:
        proc.kill()
    assert "interrupted" in rest and "1 of 2 case(s) passed" in rest, rest
    cases = {s: kind for s, t, kind, _ in _testcases(out / "junit.xml") if t == "run"}
    assert cases == {"dry": None, "oil_spot_30kmh": "error"}, cases
    assert "not run: the programme was interrupted at case oil_spot_30kmh" in (
        out / "report.md").read_text()
