"""``antislip sensitivity``: a short real Morris run through a LocalCluster whose indices SALib
recomputes from the written sample, an input the scenario does not use gets mu* 0, the shipped
inputs fit every shipped scenario, and bad input files and arguments are one line."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from SALib.analyze import morris

import timeouts
from antislip_ros.campaign import sensitivity
from antislip_ros.campaign.command import SHIPPED
from antislip_ros.core.params import ParameterError
from antislip_ros.core.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
SHORT_OIL = """\
# 12 m/s onto 60 m of oil: every wheel locks without the device; a stop of about 110 m
run: {v0: 12.0, seed: 1}
track: {end_m: 200.0}
patches: [{name: oil, start_m: 15.0, length_m: 60.0}]
control: {strategy: root}
"""
INPUTS = """\
inputs:
  - {name: refill_rate, key: cylinder.refill_rate, range: [200000.0, 800000.0], unit: Pa/s,
     source: test}
  - {name: patch_mu_0, key: patches.*.mu_0, range: [0.04, 0.09], source: test}
  - {name: unused_length, key: contamination.length_median_m, range: [5.0, 200.0],
     scale: log, source: "no drawn patches: rate_per_km is 0"}
not_modelled:
  - {name: sensor_noise, reason: test}
"""


def antislip(*args, timeout=timeouts.RUN) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env.pop("DASK_SCHEDULER_ADDRESS", None)
    return subprocess.run([sys.executable, "-m", "antislip_ros.cli", *map(str, args)],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=timeout)


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sensitivity")
    (tmp / "short_oil.yaml").write_text(SHORT_OIL)
    (tmp / "inputs.yaml").write_text(INPUTS)
    out = tmp / "out"
    proc = antislip("sensitivity", tmp / "short_oil.yaml", "--strategy", "root", "--reference",
                    "none", "--trajectories", 3, "--seeds", 2, "--inputs", tmp / "inputs.yaml",
                    "--workers", 2, "--output", out)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return json.loads((out / "sensitivity.json").read_text()), out, proc


@pytest.mark.cluster
def test_sensitivity_json_has_the_inputs_ranked_with_their_sources(analysed):
    result, out, proc = analysed
    s = result["settings"]
    assert (s["method"], s["strategy"], s["reference"]) == ("morris", "root", "none")
    assert s["measurement"] == "estimated"  # the default
    assert s["points"] == 3 * (3 + 1) and s["seeds"] == [1, 3]
    assert s["runs"] == (s["points"] + 1) * 2 * 2  # and the base scenario, both strategies
    assert result["output"] == "diff_m"
    names = [r["name"] for r in result["inputs"]]
    assert sorted(names) == ["patch_mu_0", "refill_rate", "unused_length"]
    mu = [r["mu_star"] for r in result["inputs"]]
    assert mu == sorted(mu, reverse=True)
    for r in result["inputs"]:
        assert {"name", "key", "range", "source", "mu_star", "sigma", "mu_star_conf"} <= set(r)
        assert set(r["outputs"]) == {"stop_m", "diff_m", "p_lock"}
    # on the estimated creepage the refill rate moves root's stop most (about 20 m over its range,
    # longer the faster; on the true creepage the oil's adhesion leads and the refill rate is
    # below 1 m)
    assert names[:2] == ["refill_rate", "patch_mu_0"]
    assert result["not_modelled"] == [{"name": "sensor_noise", "reason": "test"}]
    assert (out / "mu_star_sigma.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert proc.stdout == (out / "sensitivity.txt").read_text()
    assert "100%" in proc.stderr  # the progress bar


@pytest.mark.cluster
def test_mu_star_is_what_salib_gives_on_the_written_sample(analysed):
    result, out, _ = analysed
    with open(out / "samples.csv") as f:
        rows = list(csv.DictReader(f))
    prob = {k: v for k, v in result["settings"]["problem"].items() if k != "num_levels"}
    x = np.array([[float(r[f"u.{n}"]) for n in prob["names"]] for r in rows])
    for output in ("stop_m", "diff_m", "p_lock"):
        y = np.array([float(r[output]) for r in rows])
        res = morris.analyze(prob, x, y, num_levels=result["settings"]["problem"]["num_levels"])
        for j, name in enumerate(prob["names"]):
            row = next(r for r in result["inputs"] if r["name"] == name)["outputs"][output]
            assert row["mu_star"] == pytest.approx(res["mu_star"][j], rel=1e-9, abs=1e-12)
            assert row["sigma"] == pytest.approx(res["sigma"][j], rel=1e-9, abs=1e-12)
    # the values are the unit coordinates mapped onto each range (log for the length)
    u, v = float(rows[0]["u.unused_length"]), float(rows[0]["unused_length"])
    assert v == pytest.approx(5.0 * 40.0 ** u)


@pytest.mark.cluster
def test_an_input_the_scenario_does_not_use_has_no_effect(analysed):
    result, _, _ = analysed
    unused = next(r for r in result["inputs"] if r["name"] == "unused_length")
    for figures in unused["outputs"].values():
        assert figures["mu_star"] == pytest.approx(0.0, abs=1e-12)
    used = next(r for r in result["inputs"] if r["name"] == "patch_mu_0")
    assert used["mu_star"] > 0.1


@pytest.mark.cluster
def test_conclusions_are_the_sample_extremes(analysed):
    result, out, _ = analysed
    with open(out / "samples.csv") as f:
        rows = list(csv.DictReader(f))
    diff = [float(r["diff_m"]) for r in rows]
    c = next(c for c in result["conclusions"] if c["output"] == "diff_m")
    assert (c["min"], c["max"]) == (pytest.approx(min(diff)), pytest.approx(max(diff)))
    assert c["holds_everywhere"] == (max(diff) < 0 if c["base"] < 0 else min(diff) > 0)
    lock = next(c for c in result["conclusions"] if c["output"] == "p_lock_ref")
    assert lock["conclusion"] == "none locks a wheel (P(lock) > 0)"  # no device on 60 m of oil


@pytest.mark.parametrize("scenario", sorted(p.stem for p in SHIPPED.glob("*.yaml")))
def test_shipped_inputs_fit_every_shipped_scenario(scenario):
    inputs, absent = sensitivity.load_inputs(None, load_scenario(SHIPPED / f"{scenario}.yaml"))
    assert len(inputs) >= 15 and absent == []  # sensor noise among them, nothing left out
    assert {"sensor_noise", "speed_quantum"} <= {e["name"] for e in inputs}
    assert all(e["source"] for e in inputs)


def test_patch_inputs_set_every_fixed_patch():
    data = {"patches": [{"mu_0": 0.1}, {"mu_0": 0.2}], "run": {"v0": 3.0}}
    sensitivity.set_key(data, "patches.*.mu_0", 0.05)
    sensitivity.set_key(data, "run.v0", 9.0)
    assert data == {"patches": [{"mu_0": 0.05}, {"mu_0": 0.05}], "run": {"v0": 9.0}}


@pytest.mark.parametrize("text, says", [
    ("inputs: []\n", "non-empty list 'inputs'"),
    ("inputs: [{name: a, key: run.vzero, range: [1, 2], source: s}]\n", "is no number"),
    ("inputs: [{name: a, key: run.v0, range: [1, 200], source: s}]\n",
     "run.v0: 200 is outside the allowed range"),
    ("inputs: [{name: a, key: run.v0, range: [5, 2], source: s}]\n", "low < high"),
    ("inputs: [{name: a, key: run.v0, range: [5, 9]}]\n", "missing source"),
    ("inputs: [{name: a, key: run.v0, range: [5, 9], source: ' '}]\n", "typical, not verified"),
    ("inputs: [{name: a, key: run.v0, range: [5, 9], source: s, colour: red}]\n",
     "unknown colour"),
    ("inputs: [{name: a, key: run.demand_pressure, range: [0, 9], scale: log, source: s}]\n",
     "scale"),
    ("inputs: [{name: a, key: run.v0, range: [5, 9], source: s},"
     " {name: a, key: run.v0, range: [5, 9], source: s}]\n", "given twice"),
    ("inputs: [{name: a, key: run.v0, range: [5, 9], source: s}]\nextra: 1\n", "unknown key"),
    ("inputs: [\n", "not valid YAML"),
])
def test_bad_input_file_is_one_line(tmp_path, text, says):
    (tmp_path / "inputs.yaml").write_text(text)
    with pytest.raises(ParameterError, match="--inputs") as err:
        sensitivity.load_inputs(tmp_path / "inputs.yaml", load_scenario(None))
    assert says in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("args, says", [
    (["oil_spot", "--inputs", "{bad}"], "is no number"),
    (["oil_spot", "--inputs", "{missing}"], "cannot read"),
    (["oil_spot", "--strategy", "bogus"], "unknown strategy 'bogus'"),
    (["oil_spot", "--reference", "root"], "the strategy itself"),
    (["oil_spot", "--trajectories", "1"], "--trajectories: expected at least 2"),
    (["oil_spot", "--method", "sobol", "--samples", "6"], "power of 2"),
    (["no_such_scenario"], "no such file or shipped scenario"),
])
def test_bad_input_is_one_line(tmp_path, args, says):
    bad = tmp_path / "bad.yaml"
    bad.write_text("inputs: [{name: a, key: run.vzero, range: [1, 2], source: s}]\n")
    paths = {"bad": bad, "missing": tmp_path / "missing.yaml"}
    proc = antislip("sensitivity", *[a.format(**paths) for a in args],
                    "--output", tmp_path / "out", timeout=timeouts.COMMAND)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("antislip: error: "), proc.stderr
    assert says in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.cluster
def test_sobol_indices_are_what_salib_gives_on_the_written_sample(tmp_path):
    from SALib.analyze import sobol

    (tmp_path / "short_oil.yaml").write_text(SHORT_OIL)
    (tmp_path / "inputs.yaml").write_text(INPUTS)
    out = tmp_path / "out"
    proc = antislip("sensitivity", tmp_path / "short_oil.yaml", "--method", "sobol",
                    "--samples", 4, "--seeds", 2, "--inputs", tmp_path / "inputs.yaml",
                    "--workers", 2, "--output", out)
    assert proc.returncode == 0, proc.stderr
    result = json.loads((out / "sensitivity.json").read_text())
    assert result["settings"]["points"] == 4 * (3 + 2) and result["output"] == "stop_m"
    assert result["ranked_by"] == "ST" and (out / "sobol.png").is_file()
    with open(out / "samples.csv") as f:
        y = np.array([float(r["stop_m"]) for r in csv.DictReader(f)])
    prob = {k: v for k, v in result["settings"]["problem"].items() if k != "num_levels"}
    res = sobol.analyze(prob, y, calc_second_order=False)
    for j, name in enumerate(prob["names"]):
        row = next(r for r in result["inputs"] if r["name"] == name)
        assert row["ST"] == pytest.approx(res["ST"][j], rel=1e-9, abs=1e-12)
        assert row["S1"] == pytest.approx(res["S1"][j], rel=1e-9, abs=1e-12)
        assert row["mu_star"] is None and row["sigma"] is None
    unused = next(r for r in result["inputs"] if r["name"] == "unused_length")
    assert unused["ST"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.cluster
def test_a_failing_task_names_its_point():
    from antislip_ros.campaign.cluster import cluster

    with cluster(None, 1) as client, pytest.raises(sensitivity.TaskError) as err:
        sensitivity.evaluate(client, [{"root": "run: {v0: 1000.0}\n"}], [1])
    assert str(err.value).startswith("sample point 0 (root): ParameterError: run.v0")
