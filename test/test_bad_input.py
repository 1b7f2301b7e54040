"""Bad scenario files: ``antislip simulate`` and ``antislip run`` stop with exit code 2 and one
line on stderr naming the problem, quickly, never with a traceback or an absurd run."""
from __future__ import annotations

import os
import random
import subprocess
import sys
import time
from pathlib import Path

import pytest

from antislip_ros import cli
from antislip_ros.core.scenario import MAX_FILE_BYTES, load_scenario
from timeouts import COMMAND

REPO = Path(__file__).resolve().parent.parent


def _bomb() -> str:
    lines = ['a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for prev, name in zip("abcdefgh", "bcdefghi", strict=True):
        lines.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    return "run:\n  v0:\n" + "".join(f"    {line}\n" for line in lines)


BAD = {
    # name: (file content, words the one error line must contain)
    "400-digit integer": ("run:\n  v0: " + "9" * 400 + "\n", ["run.v0", "[1, 70]"]),
    "5000-digit integer": ("run:\n  v0: " + "9" * 5000 + "\n", ["not valid YAML", "digits"]),
    "random bytes": (random.Random(1).randbytes(4096), ["not UTF-8"]),
    "latin-1 text": ("run:\n  v0: 22  # café\n".encode("latin-1"), ["not UTF-8", "byte 20"]),
    "NUL character": (b"run:\n  v0: 1\x00\n", ["not valid YAML", "#x0000"]),
    "integer key": ("run: {1: 2}\n", ["run: unknown key(s) 1", "v0"]),
    "integer section": ("1: 2\n", ["unknown section(s) 1"]),
    "deep list": ("run: " + "[" * 20000 + "]" * 20000 + "\n", ["nested deeper than"]),
    "deep mapping": ("run: " + "{a: " * 20000 + "1" + "}" * 20000 + "\n",
                     ["nested deeper than"]),
    "billion laughs": (_bomb(), ["alias *a refused", "line 4"]),
    "alias": ("x: &x 3\nrun:\n  v0: *x\n", ["alias *x refused"]),
    "over 1 MiB": ("# " + "x" * MAX_FILE_BYTES + "\n", ["larger than", str(MAX_FILE_BYTES)]),
    "unstable substep": ("run:\n  dt: 0.1\n  substeps: 1\n",
                         ["run.substeps", "h*omega", "stable below 2", "at least 9 substeps"]),
    "track too short": ("run:\n  v0: 40\ntrack:\n  end_m: 300\n",
                        ["track.end_m", "0.6 m/s^2", "track.end_m >= 1345"]),
    "empty file": ("", ["empty document"]),
    "only comments": ("# nothing here\n", ["empty document"]),
    "duplicate key": ("run:\n  v0: 10\n  v0: 20\n", ["duplicate key 'v0'", "line 3"]),
    "no brake demand": ("run:\n  demand_pressure: 0\n  max_time: 1200\n  dt: 0.001\n",
                        ["run.demand_pressure", "does not brake"]),
    "demand after the end": ("run:\n  max_time: 5\n  demand_start: 8\n",
                             ["run.demand_start", "8 s", "run.max_time = 5 s"]),
    "long strategy name": ("control: {strategy: " + "x" * 10000 + "}\n",
                           ["control.strategy", "..."]),
    "two documents": ("run: {}\n---\nrun: {}\n", ["another document", "line 2"]),
    "unhashable key": ("run: {[1]: 2}\n", ["unhashable key", "line 1"]),
    "unknown fault": ("faults: [{kind: brake_fire, axle: 1}]\n",
                      ["faults[0].kind", "brake_fire", "speed_sensor_loss"]),
    "fault axle 5": ("faults: [{kind: stuck_valve, axle: 5}]\n",
                     ["faults[0].axle", "[1, 4]"]),
    "fault before t = 0": ("faults: [{kind: stuck_valve, axle: 1, t_s: -1}]\n",
                           ["faults[0].t_s", "[0, 1200] s"]),
    "fault at a time and a place": ("faults: [{kind: stuck_valve, axle: 1, t_s: 1, x_m: 2}]\n",
                                    ["faults[0]", "t_s or x_m, not both"]),
}


def _write(directory: Path, name: str, content) -> Path:
    path = directory / (name.replace(" ", "_") + ".yaml")
    if isinstance(content, str):
        content = content.encode()
    path.write_bytes(content)
    return path


def _start(command: str, path: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen([sys.executable, "-m", "antislip_ros.cli", command, str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=REPO, env=env)


def _check(proc: subprocess.Popen, path: Path, words, started: float):
    out, err = proc.communicate(timeout=COMMAND)
    assert proc.returncode == 2, (path.name, proc.returncode, err[-2000:])
    _check_line(err, path, words)
    assert out == ""
    assert time.monotonic() - started < COMMAND


def _check_line(err: str, path: Path, words) -> None:
    lines = err.splitlines()
    assert len(lines) == 1, (path.name, err[-2000:])
    assert lines[0].startswith(f"antislip: error: scenario file {path}: "), lines[0]
    assert len(lines[0]) < 500, lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])


def test_bad_scenario_files_give_one_line_and_exit_code_2(tmp_path, capsys):
    for name, (content, words) in BAD.items():
        path = _write(tmp_path, name, content)
        started = time.monotonic()
        assert cli.main(["simulate", str(path)]) == 2, name
        out, err = capsys.readouterr()
        _check_line(err, path, words)
        assert out == "" and time.monotonic() - started < COMMAND, name


# the files that try the interpreter (its stack, memory, decoding) also in a process of their own
IN_A_PROCESS = ("random bytes", "deep list", "deep mapping", "billion laughs", "over 1 MiB")


def test_a_process_of_its_own_gives_the_same_line(tmp_path):
    started = time.monotonic()
    procs = []
    for name in IN_A_PROCESS:
        content, words = BAD[name]
        path = _write(tmp_path, name, content)
        procs.append((_start("simulate", path), path, words))
    for proc, path, words in procs:
        _check(proc, path, words, started)


@pytest.mark.parametrize("name", ["unstable substep", "no brake demand", "billion laughs",
                                  "demand after the end"])
def test_run_refuses_them_too_before_starting_nodes(tmp_path, name):
    content, words = BAD[name]
    path = _write(tmp_path, name, content)
    _check(_start("run", path), path, words, time.monotonic())


def test_load_scenario_raises_only_parameter_errors(tmp_path):
    """The same files through the library call: a ParameterError, nothing else."""
    from antislip_ros.core.params import ParameterError
    for name, (content, words) in BAD.items():
        path = _write(tmp_path, name, content)
        with pytest.raises(ParameterError) as info:
            load_scenario(path)
        assert "\n" not in str(info.value) and all(w in str(info.value) for w in words), name


def test_explicit_empty_mapping_is_the_default_scenario(tmp_path):
    path = _write(tmp_path, "braces", "{}\n")
    assert load_scenario(path).run == load_scenario(None).replace(patches=[]).run
