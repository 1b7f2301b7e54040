"""Scenario files: complete validation before anything runs, round trips, and the parameter tables.

Bad input (unknown key or section, value out of range, wrong type, NaN or infinity, bad YAML, a
missing file, a bad patch or coupler series, an unknown strategy or measurement, a bad ``q``) must
give a :class:`ParameterError` that names the key and its allowed range; ``antislip simulate`` then
exits with code 2, prints the error to stderr and runs nothing.
"""
from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from antislip_ros.core import control, estimator
from antislip_ros.core.params import ParameterError, check_all
from antislip_ros.core.scenario import (
    CHOICES,
    MEASUREMENTS,
    PATCH_SPECS,
    RUN_SPECS,
    SECTIONS,
    TRACK_SPECS,
    Scenario,
    load_scenario,
    shipped_scenarios,
)

REPO = Path(__file__).resolve().parents[1]
ROOT_Q = control.q_specs("root")


def load_text(tmp_path, text):
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    return load_scenario(path)


def error_of(tmp_path, text) -> str:
    with pytest.raises(ParameterError) as info:
        load_text(tmp_path, text)
    return str(info.value)


def rng(specs, key):
    return specs[key].range_text()


# (YAML text, substrings the message must contain)
BAD_FILES = {
    "unknown key in a section": ("run:\n  v00: 20\n", ["v00", "run", "allowed", "v0"]),
    "unknown section": ("runn:\n  v0: 20\n", ["runn", "allowed", "run", "vehicle"]),
    "unknown key in a patch": ("patches:\n  - start_m: 10\n    lenght_m: 2\n",
                               ["lenght_m", "patches[0]", "length_m"]),
    "unknown key in control": ("control:\n  stratgy: root\n", ["stratgy", "control", "strategy"]),
    "unknown key in the estimator": ("control:\n  estimator: {resolution: 0.1}\n",
                                     ["resolution", "estimator", "speed_resolution"]),
    "unknown key in the coupler": ("coupler: {time: [0, 1], force_N: [0, 1]}\n",
                                   ["time", "coupler", "time_s"]),
    "above the range": ("run:\n  v0: 100.0\n", ["run.v0", rng(RUN_SPECS, "v0")]),
    "below the range": ("vehicle:\n  m_body: 10.0\n",
                        ["vehicle.m_body", rng(SECTIONS["vehicle"], "m_body")]),
    "integer out of range": ("run:\n  substeps: 0\n",
                             ["run.substeps", rng(RUN_SPECS, "substeps")]),
    "not an integer": ("run:\n  substeps: 2.5\n",
                       ["run.substeps", "integer", rng(RUN_SPECS, "substeps")]),
    "string": ("run:\n  v0: fast\n", ["run.v0", "str", rng(RUN_SPECS, "v0")]),
    "numeric string": ("brake:\n  pad_friction: '0.3'\n",
                       ["brake.pad_friction", "str", rng(SECTIONS["brake"], "pad_friction")]),
    "bool": ("track:\n  sigma_mu_0: true\n",
             ["track.sigma_mu_0", "bool", rng(TRACK_SPECS, "sigma_mu_0")]),
    "list": ("cylinder:\n  volume: [0.001, 0.002]\n",
             ["cylinder.volume", "list", rng(SECTIONS["cylinder"], "volume")]),
    "mapping": ("distributor:\n  filling_time: {s: 4}\n",
                ["distributor.filling_time", rng(SECTIONS["distributor"], "filling_time")]),
    "null": ("run:\n  dt: ~\n", ["run.dt", rng(RUN_SPECS, "dt")]),
    "nan": ("run:\n  v0: .nan\n", ["run.v0", "not finite", rng(RUN_SPECS, "v0")]),
    "inf": ("adhesion:\n  v_min: .inf\n",
            ["adhesion.v_min", "not finite", rng(SECTIONS["adhesion"], "v_min")]),
    "-inf": ("track:\n  start_m: -.inf\n",
             ["track.start_m", "not finite", rng(TRACK_SPECS, "start_m")]),
    "nan in an integer key": ("run:\n  seed: .nan\n", ["run.seed", rng(RUN_SPECS, "seed")]),
    "inf in an integer key": ("run:\n  substeps: .inf\n",
                              ["run.substeps", rng(RUN_SPECS, "substeps")]),
    "section not a mapping": ("run: 5\n", ["run", "mapping"]),
    "top level not a mapping": ("- run\n- vehicle\n", ["scenario", "mapping"]),
    "patches not a list": ("patches:\n  start_m: 10\n", ["patches", "list"]),
    "patch not a mapping": ("patches:\n  - 10.0\n", ["patches[0]", "mapping"]),
    "patch value out of range": ("patches:\n  - start_m: 10\n    length_m: 0\n",
                                 ["patches[0].length_m", rng(PATCH_SPECS, "length_m")]),
    "patch value nan": ("patches:\n  - start_m: 10\n    mu_0: .nan\n",
                        ["patches[0].mu_0", "not finite", rng(PATCH_SPECS, "mu_0")]),
    "second patch bad": ("patches:\n  - {start_m: 10}\n  - {start_m: 50, B: -1}\n",
                         ["patches[1].B", rng(PATCH_SPECS, "B")]),
    "coupler unequal lengths": ("coupler:\n  time_s: [0, 1, 2]\n  force_N: [0, 1000]\n",
                                ["coupler", "time_s", "force_N", "equal length"]),
    "coupler not lists": ("coupler:\n  time_s: 0\n  force_N: 1000\n", ["coupler", "lists"]),
    "coupler times decrease": ("coupler:\n  time_s: [0, 2, 1]\n  force_N: [0, 1000, 0]\n",
                               ["coupler.time_s", "increase"]),
    "coupler times repeat": ("coupler:\n  time_s: [0, 1, 1]\n  force_N: [0, 1000, 0]\n",
                             ["coupler.time_s", "increase"]),
    "coupler force out of range": ("coupler:\n  time_s: [0, 1]\n  force_N: [0, 2.0e+6]\n",
                                   ["coupler.force_N[1]", "[-1e+06, 1e+06] N"]),
    "coupler time nan": ("coupler:\n  time_s: [0, .nan]\n  force_N: [0, 1]\n",
                         ["coupler.time_s[1]", "not finite"]),
    "unknown strategy": ("control:\n  strategy: sqrt\n",
                         ["control.strategy", "sqrt", *control.STRATEGIES]),
    "unknown measurement": ("control:\n  measurement: measured\n",
                            ["control.measurement", "measured", *MEASUREMENTS]),
    "bad q key": ("control:\n  strategy: root\n  q: {nu0: -0.04}\n",
                  ["nu0", "root", "nu_0", "lambda_nu"]),
    "q key of another strategy": ("control:\n  strategy: root\n  q: {c_1: 1.0}\n",
                                  ["c_1", "root"]),
    "q out of range": ("control:\n  strategy: root\n  q: {nu_0: 0.1}\n",
                       ["nu_0", rng(ROOT_Q, "nu_0")]),
    "q nan": ("control:\n  strategy: root\n  q: {eps_0: .nan}\n",
              ["eps_0", "not finite", rng(ROOT_Q, "eps_0")]),
    "q wrong type": ("control:\n  strategy: root\n  q: {n: two}\n",
                     ["n", "str", rng(ROOT_Q, "n")]),
    "q not a mapping": ("control:\n  strategy: root\n  q: [1, 2]\n", ["q", "mapping"]),
    "safety timer out of range": ("control:\n  safety_timer_s: 0\n",
                                  ["control.safety_timer_s",
                                   control.CONTROLLER_SPECS["safety_timer_s"].range_text()]),
    "estimator value out of range": ("control:\n  estimator: {max_ref_decel: 9}\n",
                                     ["estimator.max_ref_decel",
                                      estimator.ESTIMATOR_SPECS["max_ref_decel"].range_text()]),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_names_key_and_range(tmp_path, case):
    text, expected = BAD_FILES[case]
    message = error_of(tmp_path, text)
    for part in expected:
        assert part in message, f"{case}: {part!r} not in {message!r}"
    assert str(tmp_path / "scenario.yaml") in message


def test_bad_yaml_syntax(tmp_path):
    message = error_of(tmp_path, "run:\n  v0: [20\n")
    assert "not valid YAML" in message and "scenario.yaml" in message


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.yaml"
    with pytest.raises(ParameterError, match="nowhere.yaml"):
        load_scenario(path)


_CONSISTENT = {"run": {"dt": 1e-3, "substeps": 50, "v0": 1.0},
               "track": {"end_m": 20000.0},
               "vehicle": {"bogie_distance": 5.0, "axle_spacing": 1.5}}


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_every_bound_is_inclusive_and_enforced(section):
    """Each key accepts lo and hi; just outside them the message names the key and the range.

    The other keys are set so that the combination passes the consistency checks (a fine
    substep, a slow short vehicle on a long track); a demand at 0 Pa is refused by that check."""
    for key, spec in SECTIONS[section].items():
        step = 1 if spec.integer else max(abs(spec.hi), abs(spec.lo), 1.0) * 1e-6
        for ok in (spec.lo, spec.hi):
            value = int(ok) if spec.integer else ok
            data = copy.deepcopy(_CONSISTENT)
            data.setdefault(section, {})[key] = value
            if (section, key, ok) == ("run", "demand_pressure", 0.0):
                with pytest.raises(ParameterError, match="does not brake"):
                    Scenario.from_dict(data)
                continue
            assert Scenario.from_dict(data).to_dict()[section][key] == value
        for bad in (spec.lo - step, spec.hi + step):
            value = int(bad) if spec.integer else bad
            with pytest.raises(ParameterError) as info:
                Scenario.from_dict({section: {key: value}})
            assert f"{section}.{key}" in str(info.value) and spec.range_text() in str(info.value)


def test_flat_keys_are_validated():
    with pytest.raises(ParameterError, match="v00"):
        Scenario.from_flat({"run.v00": 10.0})
    with pytest.raises(ParameterError, match=r"patches\.<index>"):
        Scenario.from_flat({"patches.first.start_m": 10.0})
    with pytest.raises(ParameterError, match=r"run\.v0"):
        Scenario.from_flat({"run.v0": math.nan})


def test_replace_validates_and_leaves_the_original():
    base = load_scenario(None)
    with pytest.raises(ParameterError, match=r"run\.v0"):
        base.replace(run={"v0": -3.0})
    with pytest.raises(ParameterError, match="control.strategy"):
        base.replace(control={"strategy": "bang_bang"})
    assert base == load_scenario(None)


# ---- defaults and round trips -------------------------------------------------------------------

def test_cylinder_model_is_linear_or_solenoid_and_round_trips():
    solenoid = Scenario.from_dict({"cylinder": {"model": "solenoid"}})
    assert solenoid.cylinder["model"] == "solenoid"
    assert Scenario.from_flat(solenoid.flat()) == solenoid
    with pytest.raises(ParameterError, match=r"^cylinder.model: 'valve' is not one of linear, "
                                             r"solenoid$"):
        Scenario.from_dict({"cylinder": {"model": "valve"}})


def test_defaults_are_valid():
    empty = Scenario.from_dict({})
    for section, specs in SECTIONS.items():
        values = dict(getattr(empty, section))
        # the choices of CHOICES and track.dry_set, not numbers
        for (name, key), choices in CHOICES.items():
            if name == section:
                assert values.pop(key) == choices[0]
        assert values.pop("dry_set", None) in (None, "polach")
        assert values == check_all(section, {}, specs)
    assert empty.patches == () and empty.coupler == {"time_s": [], "force_N": []}
    assert empty.control["q"] == control.default_q(empty.strategy)
    builtin = load_scenario(None)
    assert len(builtin.patches) == 1 and builtin.patches[0]["length_m"] == pytest.approx(4.7)
    assert builtin.strategy == "root" and builtin.control["measurement"] == "true"


def sample_scenarios():
    builtin = load_scenario(None)
    busy = Scenario.from_dict({
        "run": {"v0": 30.0, "seed": 17, "substeps": 6},
        "vehicle": {"m_body": 40000.0},
        "track": {"sigma_A": 0.05},
        "patches": [{"name": "leaves", "start_m": 50.0, "length_m": 12.0, "mu_0": 0.1},
                    {"start_m": 300.0, "length_m": 4.7}],
        "coupler": {"time_s": [0.0, 1.5, 4.0], "force_N": [0.0, 2.0e4, -1.0e4]},
        "control": {"strategy": "three_tact", "measurement": "estimated", "safety_timer_s": 5.0,
                    "q": {"nu_1": -0.025, "c_3": 2.0}, "estimator": {"speed_resolution": 0.02}},
    })
    return {"builtin": builtin, "busy": busy,
            "none": builtin.replace(control={"strategy": "none", "q": {}}),
            "clean": builtin.replace(patches=[])}


@pytest.mark.parametrize("name", sorted(sample_scenarios()))
def test_round_trips(tmp_path, name):
    scenario = sample_scenarios()[name]
    assert Scenario.from_flat(scenario.flat()) == scenario
    assert Scenario.from_dict(scenario.to_dict()) == scenario
    path = tmp_path / "round.yaml"
    path.write_text(yaml.safe_dump(scenario.to_dict()))
    assert load_scenario(path) == scenario
    assert all(isinstance(k, str) and "." in k for k in scenario.flat())


def test_round_trip_keeps_the_non_defaults():
    busy = sample_scenarios()["busy"]
    flat = busy.flat()
    assert flat["run.seed"] == 17 and flat["control.q.c_3"] == 2.0
    assert flat["patches.0.name"] == "leaves" and flat["patches.1.start_m"] == 300.0
    assert flat["coupler.force_N"] == [0.0, 2.0e4, -1.0e4]
    assert flat["control.estimator.speed_resolution"] == 0.02


def all_spec_tables():
    tables = {f"SECTIONS[{name!r}]": specs for name, specs in SECTIONS.items()}
    tables["PATCH_SPECS"] = PATCH_SPECS
    tables["CONTROLLER_SPECS"] = control.CONTROLLER_SPECS
    tables["ESTIMATOR_SPECS"] = estimator.ESTIMATOR_SPECS
    tables.update({f"q_specs({s!r})": control.q_specs(s) for s in control.STRATEGIES})
    return tables


@pytest.mark.parametrize("table", sorted(all_spec_tables()))
def test_specs_are_documented_and_consistent(table):
    for key, spec in all_spec_tables()[table].items():
        where = f"{table}[{key!r}]"
        assert math.isfinite(spec.lo) and math.isfinite(spec.hi), where
        assert spec.lo <= spec.default <= spec.hi, where
        assert spec.unit.strip(), f"{where}: no unit"
        assert spec.source.strip(), f"{where}: no source"
        if spec.integer:
            assert float(spec.default) == int(spec.default), where


def test_shipped_scenarios_load_by_name_and_describe_their_case():
    shipped = shipped_scenarios()
    assert {"oil_spot", "oily_section", "low_adhesion_test", "uniform_oil",
            "random_contamination"} <= set(shipped)
    for name, path in shipped.items():
        assert load_scenario(name) == load_scenario(path) == load_scenario(str(path)), name
    assert load_scenario("oil_spot") == load_scenario(None)
    uniform = load_scenario("uniform_oil")
    (oil,) = uniform.patches
    assert oil["start_m"] <= uniform.track["start_m"]
    assert oil["start_m"] + oil["length_m"] >= uniform.track["end_m"]
    treated = load_scenario("low_adhesion_test")
    assert treated.recovery["enabled"] == 1 and treated.patches[0]["length_m"] >= 500.0
    assert "NOT a value taken from the\n# standard" in shipped["low_adhesion_test"].read_text()
    random = load_scenario("random_contamination")
    assert random.contamination["rate_per_km"] > 0 and random.recovery["enabled"] == 1
    assert random.patches == ()
    for paper in ("oil_spot", "oily_section"):
        assert load_scenario(paper).recovery["enabled"] == 0
        assert load_scenario(paper).contamination["rate_per_km"] == 0.0


def test_an_unknown_scenario_name_lists_the_shipped_ones(tmp_path, monkeypatch):
    with pytest.raises(ParameterError) as info:
        load_scenario("no_such_scenario")
    assert "no_such_scenario" in str(info.value) and "random_contamination" in str(info.value)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "oil_spot").write_text("run: {v0: 10.0}\n")  # a file of that name wins
    assert load_scenario("oil_spot").run["v0"] == 10.0


# ---- the command line ---------------------------------------------------------------------------

def test_simulate_takes_a_shipped_scenario_by_name():
    proc = antislip("simulate", "random_contamination", "--strategy", "none", "--json")
    assert proc.returncode == 0, proc.stderr
    assert '"strategy": "none"' in proc.stdout

def antislip(*args):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "antislip_ros.cli", *map(str, args)],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=120)


CLI_BAD = {
    "out of range": ("run:\n  v0: 100.0\n", ["run.v0", rng(RUN_SPECS, "v0")]),
    "unknown section": ("vehicel:\n  m_body: 30000\n", ["vehicel", "allowed"]),
    "bad yaml": ("run: {v0: 20\n", ["not valid YAML"]),
    "inf in an integer key": ("run:\n  seed: .inf\n", ["run.seed", rng(RUN_SPECS, "seed")]),
    "bad q": ("control:\n  q: {lambda_nu: -1}\n", ["lambda_nu", rng(ROOT_Q, "lambda_nu")]),
}


@pytest.mark.parametrize("case", sorted(CLI_BAD))
def test_simulate_bad_file_exits_2_without_traceback(tmp_path, case):
    text, expected = CLI_BAD[case]
    bad = tmp_path / "BAD.yaml"
    bad.write_text(text)
    proc = antislip("simulate", bad, "--strategy", "all", "--json")
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    for part in expected:
        assert part in proc.stderr, f"{part!r} not in {proc.stderr!r}"


@pytest.mark.parametrize("args, expected", [
    (("missing.yaml",), "missing.yaml"),
    (("--strategy", "sqrt"), "sqrt"),
    (("--seed", "-1"), "run.seed"),
    (("--runs", "0"), "--runs"),
])
def test_simulate_bad_arguments_exit_2(tmp_path, args, expected):
    proc = antislip("simulate", *[tmp_path / a if a.endswith(".yaml") else a for a in args],
                    "--json")
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert expected in proc.stderr
