"""``antislip simulate``: the JSON rows, every strategy on one realisation, default oil-spot stop.

The default scenario has to make the oil spot matter (issue 2, section 3): without the device a
wheel locks and the stop is longer than on clean rail; with the square-root controller, measuring
either the true or the estimated creepage, no wheel locks. The full default stop of every strategy
runs once per module; the table and the plots use a one-second scenario to stay cheap.
"""
from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest

import timeouts
from antislip_ros.core import control

REPO = Path(__file__).resolve().parents[1]
ROW_KEYS = {"strategy", "seed", "stopped", "stopping_distance_m", "braking_time_s",
            "clean_rail_stopping_distance_m", "stopping_distance_extension_m", "axles"}
AXLE_KEYS = {"axle", "locked_time_s", "max_abs_creepage", "air_consumption_l"}
MEASURABLY_LONGER_M = 0.5
"""Stop extension [m] that counts as measurable: about ten substeps of travel at 80 km/h."""
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SHORT = "run: {max_time: 1.0}\npatches: [{name: oil spot, start_m: 5.0, length_m: 4.7}]\n"


def antislip(*args) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-m", "antislip_ros.cli", "simulate", *map(str, args)],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc


def json_rows(proc) -> list[dict]:
    return [json.loads(line) for line in proc.stdout.splitlines()]


@pytest.fixture(scope="module")
def every_strategy() -> dict[str, dict]:
    rows = json_rows(antislip("--strategy", "all", "--json"))
    assert [r["strategy"] for r in rows] == list(control.STRATEGIES)
    return {r["strategy"]: r for r in rows}


@pytest.fixture(scope="module")
def estimated_root() -> dict:
    rows = json_rows(antislip("--strategy", "root", "--measurement", "estimated", "--json"))
    assert len(rows) == 1
    return rows[0]


def test_json_rows_have_the_documented_fields(every_strategy):
    for name, row in every_strategy.items():
        assert ROW_KEYS <= set(row), name
        assert row["stopped"] is True, name
        for key in ("stopping_distance_m", "braking_time_s", "clean_rail_stopping_distance_m"):
            assert (isinstance(row[key], float) and math.isfinite(row[key])
                    and row[key] > 0), (name, key)
        assert row["stopping_distance_extension_m"] == pytest.approx(
            row["stopping_distance_m"] - row["clean_rail_stopping_distance_m"], abs=1e-9)
        assert [a["axle"] for a in row["axles"]] == [1, 2, 3, 4], name
        for axle in row["axles"]:
            assert AXLE_KEYS <= set(axle), name
            assert 0.0 <= axle["locked_time_s"] <= row["braking_time_s"], name
            assert axle["max_abs_creepage"] >= 0.0 and axle["air_consumption_l"] >= 0.0, name
        assert row["air_consumption_l"] == pytest.approx(
            sum(a["air_consumption_l"] for a in row["axles"]))


def test_all_strategies_share_one_realisation(every_strategy):
    rows = list(every_strategy.values())
    assert {r["seed"] for r in rows} == {1}
    assert len({r["clean_rail_stopping_distance_m"] for r in rows}) == 1
    assert {r["measurement"] for r in rows} == {"true"}


def test_strategy_rows_do_not_depend_on_the_batch(every_strategy):
    """``none`` run alone gives bit for bit the row it has beside the other strategies."""
    alone = json_rows(antislip("--strategy", "none", "--json"))
    assert alone == [every_strategy["none"]]


def test_without_the_device_the_oil_spot_locks_a_wheel_and_lengthens_the_stop(every_strategy):
    none = every_strategy["none"]
    assert max(a["locked_time_s"] for a in none["axles"]) > 0.0
    assert (none["stopping_distance_m"]
            > none["clean_rail_stopping_distance_m"] + MEASURABLY_LONGER_M)
    assert none["air_consumption_l"] == 0.0


def test_root_controller_keeps_every_wheel_rolling(every_strategy):
    root = every_strategy["root"]
    assert [a["locked_time_s"] for a in root["axles"]] == [0.0] * 4
    assert root["air_consumption_l"] > 0.0
    assert max(a["max_abs_creepage"] for a in root["axles"]) < 0.5


def test_root_with_estimated_creepage_keeps_every_wheel_rolling(estimated_root, every_strategy):
    assert estimated_root["strategy"] == "root" and estimated_root["measurement"] == "estimated"
    assert [a["locked_time_s"] for a in estimated_root["axles"]] == [0.0] * 4
    assert estimated_root["air_consumption_l"] > 0.0
    true_root = every_strategy["root"]
    assert estimated_root["clean_rail_stopping_distance_m"] > 0.0
    assert ([a["max_abs_creepage"] for a in estimated_root["axles"]]
            != [a["max_abs_creepage"] for a in true_root["axles"]])


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    assert data[12:16] == b"IHDR", path
    return struct.unpack(">II", data[16:24])


PLOTS = ("speed_distance.png", "creepage.png", "pressures.png")


@pytest.mark.slow
def test_table_names_every_strategy_and_plots_are_pngs(tmp_path):
    scenario = tmp_path / "short.yaml"
    scenario.write_text(SHORT)
    out = tmp_path / "plots"
    proc = antislip(scenario, "--strategy", "all", "--plot", out)
    lines = proc.stdout.splitlines()
    assert "stop [m]" in lines[0] and "clean [m]" in lines[0]
    for strategy in control.STRATEGIES:
        assert any(line.split()[:1] == [strategy] for line in lines), strategy
    for name in PLOTS:
        width, height = png_size(out / name)
        assert width > 100 and height > 100
        assert str(out / name) in proc.stderr


def test_json_with_plots_and_runs_keeps_stdout_json(tmp_path):
    scenario = tmp_path / "short.yaml"
    scenario.write_text(SHORT)
    out = tmp_path / "nested" / "plots"
    rows = json_rows(antislip(scenario, "--strategy", "root", "--runs", "2", "--seed", "7",
                              "--json", "--plot", out))
    assert [(r["strategy"], r["seed"]) for r in rows] == [("root", 7), ("root", 8)]
    for name in PLOTS:
        png_size(out / name)


def test_a_reader_that_goes_away_ends_the_output_quietly(tmp_path):
    """``antislip simulate --json | head -1``: the first row arrives, then no traceback (110
    rows, more than a pipe holds)."""
    scenario = tmp_path / "short.yaml"
    scenario.write_text(SHORT)
    proc = subprocess.Popen([sys.executable, "-m", "antislip_ros.cli", "simulate", str(scenario),
                             "--json", "--strategy", "all", "--runs", "10"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=REPO,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    first = json.loads(proc.stdout.readline())
    proc.stdout.close()
    _, err = proc.communicate(timeout=timeouts.COMMAND)
    assert first["strategy"] and err == b"", err.decode()[-2000:]
    assert proc.returncode == 128 + 13  # as a writer killed by SIGPIPE
