"""``antislip run`` as a user starts it: recording, the report beside it, and bad output paths."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys

import pytest

import timeouts
from antislip_ros.analysis.report import load_run
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate
from graph_helpers import short_scenario

PNG = b"\x89PNG\r\n\x1a\n"


def _antislip(*args, env, timeout=timeouts.RUN):
    return subprocess.run([sys.executable, "-m", "antislip_ros.cli", *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_run_records_and_writes_the_report_beside_the_recording(ros_env, tmp_path):
    scenario = short_scenario(tmp_path)
    out = tmp_path / "runs"
    done = _antislip("run", str(scenario), "--output", str(out), "--bag-name", "stop", "--json",
                     "--discovery-timeout", str(timeouts.MATCH), "--command-timeout",
                     str(timeouts.SILENCE), env=ros_env)
    assert done.returncode == 0, done.stderr[-3000:]
    kpi = json.loads(done.stdout.strip().splitlines()[-1])
    bag = out / "stop"
    assert (bag / "metadata.yaml").is_file() and (bag / "stop.mcap").is_file()
    for name in ("speed_distance", "creepage", "pressures", "adhesion"):
        assert (bag / f"{name}.png").read_bytes()[:8] == PNG
    (reported,) = json.loads((bag / "report.json").read_text())
    in_process = simulate(load_scenario(scenario)).kpis[0]
    assert reported["stopping_distance_m"] == kpi["stopping_distance_m"]
    assert kpi["stopping_distance_m"] == pytest.approx(in_process["stopping_distance_m"], rel=1e-9)
    # the recording alone reproduces the run: its scenario is inside
    assert load_run(bag).scenario == load_scenario(scenario)
    # a second run into the same bag name is refused before anything starts
    again = _antislip("run", str(scenario), "--output", str(out), "--bag-name", "stop",
                      env=ros_env, timeout=timeouts.COMMAND)
    assert again.returncode == 2 and "not an empty directory" in again.stderr
    assert "Traceback" not in again.stderr


def test_run_refuses_an_output_it_cannot_write_before_starting(ros_env, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    done = _antislip("run", "--output", str(blocker / "runs"), env=ros_env,
                    timeout=timeouts.COMMAND)
    assert done.returncode == 2
    assert "cannot record into" in done.stderr and "Traceback" not in done.stderr
    assert "[plant]" not in done.stderr  # no node was started


def test_run_refuses_a_recorded_lockstep_run_under_sched_fifo(ros_env, tmp_path):
    """Lock-step under SCHED_FIFO starves the recorder: refused before anything starts."""
    out = tmp_path / "runs"
    done = _antislip("run", "--rt-priority", "50", "--output", str(out), env=ros_env,
                     timeout=timeouts.COMMAND)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "--rt-priority" in lines[0] and "--no-record" in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("cpus, says", [("x", "not a CPU number"), ("1-0", "not a CPU range"),
                                        ("4096", "CPU 4096 is not available here")])
def test_run_refuses_a_cpu_list_it_cannot_pin_to(ros_env, tmp_path, cpus, says):
    done = _antislip("run", "--mode", "realtime", "--no-record", "--cpus", cpus, env=ros_env,
                     timeout=timeouts.COMMAND)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("antislip: error: --cpus: ") and \
        says in lines[0], done.stderr
    assert "[plant]" not in done.stderr  # no node was started


@pytest.mark.parametrize("name", ["../../etc", "a/b", "..", "x..y", "/tmp/elsewhere"])
def test_run_refuses_a_bag_name_outside_the_output(ros_env, tmp_path, name):
    out = tmp_path / "runs"
    done = _antislip("run", "--output", str(out), "--bag-name", name, env=ros_env,
                     timeout=timeouts.COMMAND)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "--bag-name" in lines[0] and "plain directory name" in lines[0]
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == []


def test_nodes_discover_on_localhost_unless_the_range_is_set():
    from antislip_ros.graph import child_env
    assert child_env({})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    own = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DOMAIN_ID": "7",
           "FASTDDS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"}
    assert child_env(own) == own


@pytest.mark.parametrize("kind", ["missing", "binary", "not yaml", "not ros parameters",
                                  "another strategy", "another strategy's q"])
def test_a_bad_params_file_is_refused_before_any_node_starts(ros_env, tmp_path, kind):
    path = tmp_path / "params.yaml"
    if kind == "binary":
        path.write_bytes(bytes(range(256)) * 16)
    elif kind == "not yaml":
        path.write_text("/**: {ros__parameters: [1, 2\n")
    elif kind == "not ros parameters":
        path.write_text("run:\n  v0: 12.0\n")
    elif kind == "another strategy":  # it would run quadratic with root's q
        path.write_text("/**:\n  ros__parameters:\n    control:\n      strategy: quadratic\n")
    elif kind == "another strategy's q":  # root has no T_nu
        path.write_text("/**:\n  ros__parameters:\n    control.q.T_nu: 0.1\n")
    out = tmp_path / "runs"
    done = _antislip("run", "--params-file", str(path), "--output", str(out), env=ros_env,
                     timeout=timeouts.COMMAND)
    assert done.returncode == 2, done.stderr[-3000:]
    (line,) = done.stderr.splitlines()
    assert line.startswith("antislip: error: --params-file ") and str(path) in line, line
    assert not out.exists()
    if kind.startswith("another"):
        assert ("quadratic" if kind == "another strategy" else "control.q.T_nu") in line


def _refused(out, env, attempts: int = 3) -> bool:
    """Whether ``antislip run --output out`` is refused for the squatter of
    /distributor/pressure in one of ``attempts`` runs. Refused by antislip run's preflight or by
    the plant's own check, both exit 2; discovery may find the squatter only after step 0 (a
    lost announcement waits for the next, 3 s later), and then the run completes degraded,
    naming it."""
    bag = out / "b"
    created = [p for p in (bag, *bag.parents) if not p.exists()]
    for _ in range(attempts):
        done = _antislip("run", "--output", str(out), "--bag-name", "b", env=env,
                         timeout=timeouts.COMMAND)
        if done.returncode == 2:
            assert ("another antislip graph" in done.stderr
                    or "the plant refused to start" in done.stderr), done.stderr[-3000:]
            return True
        assert done.returncode == 3 and re.search(
            r"shared the graph's topics from t = \S+ s: 1 other publisher\(s\) of "
            r"/distributor/pressure \(/squatter\)", done.stderr), done.stderr[-3000:]
        shutil.rmtree(created[-1])  # what this run created, for the next to create again
    return False


def test_a_refused_run_leaves_no_empty_bag_directory(ros_env, tmp_path):
    """Refused because something publishes a topic of the graph: the bag directory and the
    --output it created are gone; an --output that was there stays."""
    import rclpy
    from sensor_msgs.msg import FluidPressure

    from msg_defs import contract
    rclpy.init()
    node = rclpy.create_node("squatter")
    pub = node.create_publisher(FluidPressure, contract.DISTRIBUTOR_PRESSURE.name, 10)
    try:
        kept = tmp_path / "kept"
        kept.mkdir()
        for out in (tmp_path / "runs" / "deeper", kept):
            assert _refused(out, ros_env), "the squatter was found only after step 0, thrice"
        assert sorted(p.name for p in tmp_path.iterdir()) == ["kept"] and not any(kept.iterdir())
    finally:
        node.destroy_publisher(pub)
        node.destroy_node()
        rclpy.try_shutdown()
