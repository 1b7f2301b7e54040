"""One run cannot corrupt another, no stranger drives a brake, forges an input or ends a run (each
is named, and the run exits 3), outside messages do not fail the recording, real-time scheduling
where permitted. Real processes and DDS, each test in a ROS domain of its own (where two runs
share one, that is what the test is about)."""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import subprocess
import sys
import time

import pytest

import timeouts
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate
from graph_helpers import descendants, short_scenario, spun_node
from msg_defs import contract, convert

RUN_OPTIONS = ("--discovery-timeout", str(timeouts.MATCH),
               "--command-timeout", str(timeouts.SILENCE))


def _start(*args, env, tmp_path, name):
    err = open(tmp_path / f"{name}.err", "w")  # noqa: SIM115 (closed by _finish)
    proc = subprocess.Popen([sys.executable, "-m", "antislip_ros.cli", "run", *map(str, args)],
                            env=env, stdout=subprocess.PIPE, stderr=err, text=True)
    proc.err_file = err
    return proc


def _finish(proc, tmp_path, name):
    out, _ = proc.communicate(timeout=timeouts.RUN)
    proc.err_file.close()
    return proc.returncode, out, (tmp_path / f"{name}.err").read_text()


def _core_kpi(path):
    return simulate(load_scenario(path)).kpis[0]


def _latest_stamp(node):
    """A list whose element 0 follows the newest /wheelsets/slip stamp [ns]."""
    from sensor_msgs.msg import JointState

    latest = [-1]
    node.create_subscription(JointState, contract.SLIP.name,
                             lambda m: latest.__setitem__(0, convert.stamp_to_ns(m.header.stamp)),
                             contract.SLIP.qos.profile())
    return latest


def _reached(node, stamp_ns: float) -> list:
    """:func:`_latest_stamp`, once the run has reached ``stamp_ns``."""
    latest = _latest_stamp(node)
    assert _wait_for(lambda: latest[0] >= stamp_ns, timeouts.RUN), \
        f"the run never reached {stamp_ns / 1e9:g} s"
    return latest


def _wait_for(condition, timeout):
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.02)
    return condition()


def test_two_runs_at_once_in_one_domain_are_each_right_or_refused(ros_env, tmp_path):
    path = short_scenario(tmp_path)
    core = _core_kpi(path)
    runs = [_start(path, "--no-record", "--json", *RUN_OPTIONS, env=ros_env, tmp_path=tmp_path,
                   name=f"run{i}") for i in range(2)]
    results = [_finish(p, tmp_path, f"run{i}") for i, p in enumerate(runs)]
    for code, out, err in results:
        assert "Traceback" not in err
        if code == 2:
            (line,) = [x for x in err.splitlines() if x.startswith("antislip")]
            assert "ROS_DOMAIN_ID" in line and "--namespace" in line
        else:
            _assert_right_or_shared(code, out, err, core, disturbed=True)
    # a run started while another runs is refused before it starts a node; the first is right
    # (or, should the look miss it, says how the second graph's nodes disturbed it).
    # The first runs once its four controllers have logged their inputs: their command
    # publishers exist then (read from its log, not by a subscriber in this process, which
    # under load could miss the whole short run). It brakes from 30 m/s, about 3000 steps: on
    # a loaded machine a 2000-step stop (4 s) ended before the second run looked.
    (tmp_path / "long").mkdir()
    path = short_scenario(tmp_path / "long", v0=30.0)
    core = _core_kpi(path)
    first = _start(path, "--no-record", "--json", *RUN_OPTIONS, env=ros_env, tmp_path=tmp_path,
                   name="first")
    first_log = tmp_path / "first.err"
    _wait_for(lambda: first.poll() is not None
              or first_log.read_text().count(", inputs /wheelsets/slip") == 4, timeouts.RUN)
    assert first.poll() is None, "the first run ended early:\n" + first_log.read_text()[-3000:]
    second = _start(path, "--no-record", "--json", env=ros_env, tmp_path=tmp_path, name="second")
    code, out, err = _finish(second, tmp_path, "second")
    assert code == 2 and out == "", err[-3000:]
    refused_early = len(err.splitlines()) == 1
    if refused_early:
        assert err.startswith("antislip: error: another antislip graph is running in ROS domain ")
        assert re.search(r"it publishes /\S+ \(", err), err  # a topic and its node
    else:  # a loaded machine kept the first graph out of the 2 s look: the plant refused
        (line,) = [x for x in err.splitlines() if x.startswith("antislip")]
        assert "ROS_DOMAIN_ID" in line and "--namespace" in line, err[-3000:]
    code, out, err = _finish(first, tmp_path, "first")
    if refused_early:
        assert code == 0, err[-3000:]
    _assert_right_or_shared(code, out, err, core, disturbed=not refused_early)


DISTURBED = re.compile(r"\d+ fail-safe event\(s\), first axle\d at \S+ s: second publisher on its "
                       r"command topic: /\S+ \(GID [0-9a-f]+\)|axle\d commands rejected: .*")


def _assert_right_or_shared(code, out, err, core, disturbed=False):
    """A run beside another graph in its domain: the core's stop, exit 0, or exit 3 that says
    another graph shared its topics (or names the foreign publishers it rejected). With
    ``disturbed``, the other graph's nodes ran until its plant refused to start: their command
    publishers may have sent axles fail-safe (a second publisher on a command topic), and then
    the stop is not the core's, the run says so and names the other graph."""
    assert code in (0, 3), err[-3000:]
    kpi = json.loads(out.strip().splitlines()[-1])
    if code == 3:
        reasons = kpi.pop("degraded_reasons")
        assert kpi.pop("degraded") is True
        failsafe = [r for r in reasons if disturbed and DISTURBED.fullmatch(r)]
        assert all("another graph or process" in r or r.startswith("foreign publisher ")
                   or r in failsafe for r in reasons), err[-3000:]
        if failsafe:
            assert any("another graph or process" in r for r in reasons), err[-3000:]
            return
    assert kpi == core


def test_a_rogue_command_publisher_is_rejected_and_its_axle_fails_safe(ros_env, tmp_path):
    from sensor_msgs.msg import FluidPressure

    path = short_scenario(tmp_path)
    report_file = tmp_path / "report.json"
    run = _start(path, "--no-record", "--json", "--report", report_file, *RUN_OPTIONS,
                 env=ros_env, tmp_path=tmp_path, name="run")
    with spun_node("rogue") as node:
        latest = _reached(node, 1e9)
        pub = node.create_publisher(FluidPressure, contract.COMMAND.for_axle(1),
                                    contract.COMMAND.qos.profile())
        sent = 0
        while run.poll() is None and sent < 200:  # 0 Pa, right frame_id, current stamp
            msg = FluidPressure(fluid_pressure=0.0)
            msg.header.frame_id = "axle1"
            convert.set_stamp(msg.header.stamp, latest[0])
            pub.publish(msg)
            sent += 1
            time.sleep(0.005)
        code, out, err = _finish(run, tmp_path, "run")
    assert code == 3, err[-3000:]
    report = json.loads(report_file.read_text())
    events = [e for e in report["failsafe_events"] if e["event"] == "failsafe"]
    assert events and {e["axle"] for e in events} == {1}, events
    assert re.fullmatch(r"second publisher on its command topic: /rogue \(GID [0-9a-f]{32}\)",
                        events[0]["reason"]), events[0]["reason"]
    # the rogue's publisher lives to the end: the axle stays fail-safe
    assert [e["event"] for e in report["failsafe_events"] if e["axle"] == 1] == ["failsafe"], \
        report["failsafe_events"]
    assert report["rejected"]["axle1"].get("foreign", 0) > 0
    assert all(not report["rejected"][a] for a in ("axle2", "axle3", "axle4"))
    (line,) = [x for x in err.splitlines() if x.startswith("antislip run: the run completed "
                                                            "degraded")]
    assert "fail-safe" in line and "foreign publisher /rogue (GID " in line
    assert f"on {contract.COMMAND.for_axle(1)}: " in line
    kpi = json.loads(out.strip().splitlines()[-1])
    assert kpi["degraded"] is True and kpi["degraded_reasons"]


FORGED = {  # the input, and the nodes whose subscriptions it reaches besides the forger's own
    "slip": (contract.SLIP, 4), "brake_demand": (contract.BRAKE_DEMAND, 1),
    "p_h": (contract.DISTRIBUTOR_PRESSURE, 1), "run_end": (contract.END_OF_RUN, 6)}
RECEIVERS = {"slip": {f"/{contract.CONTROLLER.format(axle=a)}" for a in contract.AXLES},
             "brake_demand": {f"/{contract.DISTRIBUTOR}"},
             "p_h": {f"/{contract.PLANT}"},
             "run_end": {f"/{n}" for n in (contract.DISTRIBUTOR, contract.TRACK)}
             | {f"/{contract.CONTROLLER.format(axle=a)}" for a in contract.AXLES}}


def _forger(node, forged: str, dt_ns: int, run_id: list):
    """A second publisher of the input ``forged`` that copies each of the graph's messages as
    a forgery for the next step (before the graph sends it), with the run id: creepage -0.5,
    a brake demand of 0 Pa, p_h of 0 Pa; or one /run/end of this run. Its publisher."""
    from sensor_msgs.msg import FluidPressure, JointState
    from std_msgs.msg import String

    topic, readers = FORGED[forged]
    kind = {"slip": JointState, "run_end": String}.get(forged, FluidPressure)
    pub = node.create_publisher(kind, topic.name, topic.qos.profile())
    assert _wait_for(lambda: pub.get_subscription_count() >= readers, timeouts.MATCH)
    if forged == "run_end":
        pub.publish(String(data=json.dumps({"run_id": run_id[0], "reason": "standstill"})))
        return pub

    def forge(msg):
        if (list(msg.position) == [-0.5] * 4 if forged == "slip" else msg.variance == 1.0):
            return  # a forgery of this node's
        convert.set_stamp(msg.header.stamp, convert.stamp_to_ns(msg.header.stamp) + dt_ns)
        if forged == "slip":
            msg.position = [-0.5] * 4
        else:
            msg.fluid_pressure, msg.variance = 0.0, 1.0
        pub.publish(msg)

    # volatile: the graph's messages from now on (a burst of the latched history, forged at
    # once, would push the graph's state out of a controller's history: a flood, not a forgery)
    live = contract.QoS("reliable", "volatile", "keep_last", 100).profile()
    node.create_subscription(kind, topic.name, forge, live)
    return pub


@pytest.mark.parametrize("forged", sorted(FORGED))
def test_a_forged_input_is_rejected_and_named_and_the_stop_stays_the_cores(ros_env, tmp_path,
                                                                           forged):
    from sensor_msgs.msg import JointState

    path = short_scenario(tmp_path, v0=12.0)  # about 16 s: time to match a new publisher
    scenario = load_scenario(path)
    report_file = tmp_path / "report.json"
    run = _start(path, "--no-record", "--json", "--report", report_file, *RUN_OPTIONS,
                 env=ros_env, tmp_path=tmp_path, name="run")
    with spun_node("forger") as node:
        run_id = [None]  # a stranger reads it off the state
        node.create_subscription(JointState, contract.SLIP.name,
                                 lambda m: run_id.__setitem__(0, m.header.frame_id),
                                 contract.SLIP.qos.profile())
        _reached(node, 0.5e9)
        _forger(node, forged, convert.dt_to_ns(scenario.run["dt"]), run_id)
        assert run.poll() is None, "the run ended before the forgery"
        code, out, err = _finish(run, tmp_path, "run")
    assert code == 3, err[-3000:]
    kpi = json.loads(out.strip().splitlines()[-1])
    assert kpi.pop("degraded") is True
    reasons = kpi.pop("degraded_reasons")
    assert kpi == simulate(scenario).kpis[0]
    topic = FORGED[forged][0].name
    assert [r for r in reasons if r.startswith("foreign publisher /forger (GID ")
            and f" on {topic}: " in r], reasons
    report = json.loads(report_file.read_text())
    receivers = {r for r, topics in report["foreign"].items() if topic in topics}
    assert receivers <= RECEIVERS[forged] and receivers, report["foreign"]
    assert not report["failsafe_events"] and not any(report["rejected"].values()), (
        report["failsafe_events"], report["rejected"],
        [x for x in err.splitlines() if "ignored" in x or "rejected" in x][-20:])


def test_a_publisher_that_joins_the_graphs_topics_during_the_run_is_named(ros_env, tmp_path):
    """An idle publisher of /distributor/pressure that starts after step 0, whose QoS cannot
    even match the plant's (volatile): the run keeps its own publishers and the core's stop, and
    ends degraded, naming it and when it was seen."""
    from sensor_msgs.msg import FluidPressure

    path = short_scenario(tmp_path, v0=12.0)  # about 16 s: time to discover a new publisher
    report_file = tmp_path / "report.json"
    run = _start(path, "--no-record", "--json", "--report", report_file, *RUN_OPTIONS,
                 env=ros_env, tmp_path=tmp_path, name="run")
    with spun_node("squatter") as node:
        _reached(node, 0.5e9)
        node.create_publisher(FluidPressure, contract.DISTRIBUTOR_PRESSURE.name, 10)
        assert run.poll() is None, "the run ended before the squatter"
        code, out, err = _finish(run, tmp_path, "run")
    assert code == 3, err[-3000:]
    kpi = json.loads(out.strip().splitlines()[-1])
    reasons, _ = kpi.pop("degraded_reasons"), kpi.pop("degraded")
    assert kpi == _core_kpi(path)
    (reason,) = reasons
    seen = float(re.match(r"another graph or process shared the graph's topics from t = (\S+) "
                          r"s: 1 other publisher\(s\) of /distributor/pressure \(/squatter\)$",
                          reason).group(1))
    (joined,) = json.loads(report_file.read_text())["joined"]
    assert joined["t_s"] == pytest.approx(seen, abs=1e-3) and seen >= 0.5


def test_a_fake_run_end_changes_nothing(ros_env, tmp_path):
    from std_msgs.msg import String

    path = short_scenario(tmp_path)
    with spun_node("faker") as node:
        # one left alive from an earlier run, latched, before the run starts
        old = node.create_publisher(String, contract.END_OF_RUN.name,
                                    contract.END_OF_RUN.qos.profile())
        old.publish(String(data=json.dumps({"run_id": "0123456789abcdef",
                                            "reason": "standstill"})))
        run = _start(path, "--no-record", "--json", *RUN_OPTIONS, env=ros_env,
                     tmp_path=tmp_path, name="run")
        _reached(node, 1e9)
        fakes = []
        for text in ('{"reason": "standstill"}', "not json", '{"run_id": null}'):
            fakes.append(node.create_publisher(String, contract.END_OF_RUN.name,
                                               contract.END_OF_RUN.qos.profile()))
            fakes[-1].publish(String(data=text))
        code, out, err = _finish(run, tmp_path, "run")
    assert code == 0, err[-3000:]
    assert json.loads(out.strip().splitlines()[-1]) == _core_kpi(path)
    assert "of another run" in err and "end of run (standstill)" in err


def test_an_outside_one_shot_message_does_not_fail_the_recording(ros_env, tmp_path):
    from rclpy.duration import Duration
    from sensor_msgs.msg import FluidPressure

    path = short_scenario(tmp_path, v0=12.0)  # about 16 s: time to match a new publisher
    out_dir = tmp_path / "runs"
    report_file = tmp_path / "report.json"
    run = _start(path, "--output", out_dir, "--bag-name", "bag", "--json", "--report",
                 report_file, *RUN_OPTIONS, env=ros_env, tmp_path=tmp_path, name="run")
    with spun_node("one_shot") as node:
        latest = _reached(node, 0)
        # as `ros2 topic pub --once -w N`: wait for the topic's N subscribers, publish, leave
        # once they have the message (its keep-alive; a loaded reader may take longer)
        for topic, readers in ((contract.DISTRIBUTOR_PRESSURE, 2), (contract.CYLINDER, 1)):
            name = topic.for_axle(1) if topic.per_axle else topic.name
            pub = node.create_publisher(FluidPressure, name, topic.qos.profile())
            assert _wait_for(lambda p=pub, n=readers: p.get_subscription_count() >= n,
                             timeouts.MATCH)
            assert run.poll() is None, "the run ended before the outside message"
            msg = FluidPressure(fluid_pressure=1.0e5)
            convert.set_stamp(msg.header.stamp, latest[0])
            pub.publish(msg)
            assert pub.wait_for_all_acked(Duration(seconds=timeouts.MATCH))
            node.destroy_publisher(pub)
        code, out, err = _finish(run, tmp_path, "run")
    assert code == 3, err[-3000:]  # degraded: foreign publishers, named
    kpi = json.loads(out.strip().splitlines()[-1])
    reasons, _ = kpi.pop("degraded_reasons"), kpi.pop("degraded")
    assert kpi == _core_kpi(path)
    # the foreign messages, and the publishers the plant saw during the run (not all: one
    # publisher may leave before it is discovered)
    assert [r for r in reasons if r.startswith("foreign publisher ")], reasons
    assert all(r.startswith("foreign publisher ") or re.fullmatch(
        r"another graph or process shared the graph's topics from t = \S+ s: 1 other "
        r"publisher\(s\) of \S+ \(/one_shot\)", r) for r in reasons), reasons
    assert "recording incomplete" not in err
    report = json.loads(report_file.read_text())
    topics = {t for node in report["foreign"].values() for t in node}
    assert topics <= {contract.DISTRIBUTOR_PRESSURE.name, contract.CYLINDER.for_axle(1)}, topics
    assert (out_dir / "bag" / "report.json").is_file()


def _node_pids(root: int, module: str) -> list[int]:
    pids = []
    for pid in descendants(root):
        with contextlib.suppress(OSError):
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                if f"antislip_ros.nodes.{module}".encode() in f.read():
                    pids.append(pid)
    return pids


REALTIME_MODULES = ("plant", "axle_controller", "distributor_valve")


def _cpus_allowed(pid: int) -> str:
    """``Cpus_allowed_list`` of /proc/PID/status, as the kernel writes it."""
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        return next(x.split(":", 1)[1].strip() for x in f if x.startswith("Cpus_allowed_list:"))


def _realtime_run(tmp_path, env, prefix=(), extra=()):
    """A short real-time run; what each node module's processes were last seen with while they
    ran: its scheduling policy, and the ``Cpus_allowed_list`` of each of its processes."""
    path = short_scenario(tmp_path, max_time=3.0)
    report_file = tmp_path / "report.json"
    proc = subprocess.Popen([*prefix, sys.executable, "-m", "antislip_ros.cli", "run", str(path),
                             "--mode", "realtime", "--rt-priority", "20", "--no-record",
                             "--json", "--report", str(report_file), *RUN_OPTIONS, *extra],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    policies, cpus = {}, {}  # module -> policy; -> {pid: its CPU list}, last seen alive
    deadline = time.monotonic() + timeouts.RUN
    while proc.poll() is None and time.monotonic() < deadline:
        for module in (*REALTIME_MODULES, "track_tribology"):
            for pid in _node_pids(proc.pid, module):
                with contextlib.suppress(OSError, StopIteration):
                    policies[module] = os.sched_getscheduler(pid)
                    cpus.setdefault(module, {})[pid] = _cpus_allowed(pid)
        time.sleep(0.1)
    out, err = proc.communicate(timeout=timeouts.RUN)
    assert report_file.exists(), f"exit {proc.returncode} without a report\n{err[-3000:]}"
    return (proc.returncode, out, err, json.loads(report_file.read_text()), policies,
            {module: sorted(set(seen.values())) for module, seen in cpus.items()})


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("capsh") is None,
                    reason="needs root (SCHED_FIFO permitted) and capsh to withdraw it")
def test_realtime_nodes_run_sched_fifo_where_permitted_and_warn_where_not(ros_env, tmp_path):
    code, _, err, report, policies, _ = _realtime_run(tmp_path, ros_env)
    assert code in (0, 3), err[-3000:]
    assert policies == {**dict.fromkeys(REALTIME_MODULES, os.SCHED_FIFO),
                        "track_tribology": os.SCHED_OTHER}, err[-3000:]
    assert report["realtime"]["policy"] == "SCHED_FIFO" and report["realtime"]["priority"] == 20
    assert report["realtime"]["memory_locked"] and not report["realtime"]["warnings"]
    # without CAP_SYS_NICE and CAP_IPC_LOCK the system refuses: one warning line per node
    code, _, err, report, policies, _ = _realtime_run(
        tmp_path, ros_env, prefix=("capsh", "--drop=cap_sys_nice,cap_ipc_lock", "--", "-c",
                                   'exec "$@"', "sh"))
    assert code in (0, 3), err[-3000:]
    assert report["realtime"]["policy"] == "SCHED_OTHER"
    # the memory is locked at start-up, the priority raised at the first step: one refusal each
    locked, scheduled = report["realtime"]["warnings"]
    assert locked.startswith("memory not locked (")
    assert scheduled.startswith("SCHED_FIFO priority 20 not permitted (")
    warnings = [x for x in err.splitlines()
                if "real time: SCHED_FIFO priority" in x and "not permitted" in x]
    assert len(warnings) == 6, err[-3000:]  # plant, distributor, four controllers
    assert "Traceback" not in err


@pytest.mark.realtime
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two CPUs to pin to one")
def test_cpus_pins_the_realtime_nodes_and_the_report_says_what_was_pinned(ros_env, tmp_path):
    """``--cpus N``: every process of the plant, the controllers and the distributor runs on
    CPU N only, as /proc shows while they run, and the report names each; the track tribology
    is left as it was."""
    allowed = os.sched_getaffinity(0)
    cpu = str(max(allowed))
    code, out, err, report, _, cpus = _realtime_run(tmp_path, ros_env, extra=("--cpus", cpu))
    assert code == 0, err[-3000:]
    assert cpus == {**dict.fromkeys(REALTIME_MODULES, [cpu]),
                    "track_tribology": [_cpus_allowed(os.getpid())]}, err[-3000:]
    nodes = [contract.PLANT, contract.DISTRIBUTOR,
             *(contract.CONTROLLER.format(axle=a) for a in contract.AXLES)]
    assert report["pinning"] == {"requested": cpu, "nodes": dict.fromkeys(nodes, cpu)}
    assert report["realtime"]["cpus"] == cpu and not report["realtime"]["warnings"]
    assert f"pinned to CPUs {cpu}" in err  # each node's log line
    assert json.loads(out.strip().splitlines()[-1])["stopping_distance_m"] > 0


def test_tribology_may_end_after_step_0_and_a_killed_plant_is_named(ros_env, tmp_path):
    import signal

    from antislip_ros import graph
    from graph_helpers import wait_graph_within

    scenario = load_scenario(short_scenario(tmp_path))
    for victim, sig in ((contract.TRACK, signal.SIGTERM), (contract.PLANT, signal.SIGKILL)):
        work = tmp_path / victim
        work.mkdir()
        with open(tmp_path / f"{victim}.log", "w") as log:
            run = graph.start_graph(scenario, work, output=log, discovery_timeout=timeouts.MATCH,
                                    command_timeout=timeouts.SILENCE)
            assert _wait_for((work / graph.STARTED_FILE).exists, timeouts.RUN), "no step 0"
            next(c for c in run.children if c.name == victim).proc.send_signal(sig)
            report = wait_graph_within(run, timeouts.RUN, tmp_path / f"{victim}.log")
        if victim == contract.TRACK:
            assert report is not None and report["kpi"] == simulate(scenario).kpis[0]
        else:
            assert report is None
            assert run.failure == "plant was killed by SIGKILL before the end of the run"


def test_sigkill_of_antislip_run_leaves_no_traceback_directory_or_segment(ros_env, tmp_path):
    import signal

    from antislip_ros import run_cleanup
    from graph_helpers import alive

    path = short_scenario(tmp_path, max_time=60.0)
    # a segment another process left behind before this run (a participant of the same port
    # may map it again) is not this run's to remove
    earlier = {os.path.join("/dev/shm", f) for f in os.listdir("/dev/shm")}
    proc = subprocess.Popen([sys.executable, "-m", "antislip_ros.cli", "run", str(path),
                             "--mode", "realtime", "--no-record"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        plants = []
        assert _wait_for(lambda: plants.extend(_node_pids(proc.pid, "plant")) or plants,
                         timeouts.MATCH), "no plant started"
        with open(f"/proc/{plants[0]}/cmdline", "rb") as f:  # the node's title, or its argv
            args = f.read().replace(b"\0", b" ").decode().split()
        workdir = os.path.dirname(args[args.index("--params-file") + 1])
        time.sleep(3.0)  # stepping
        segments: set[str] = set()
        # a loaded machine may take longer before the nodes' participants map their segments
        assert _wait_for(lambda: segments.update(
            *(run_cleanup.mapped(p) for p in descendants(proc.pid))) or segments,
            timeouts.MATCH), "the nodes map no shared memory"
        kids = descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=timeouts.EXIT)
        assert _wait_for(lambda: not any(alive(p) for p in kids), timeouts.EXIT)
        _, err = proc.communicate(timeout=timeouts.EXIT)  # the nodes' output, to their end
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in err, err[-3000:]
    assert not os.path.exists(workdir)
    left = segments - run_cleanup.in_use() - earlier
    companions = {f"{s}_el" for s in left} | {f"/dev/shm/sem.{os.path.basename(s)}_mutex"
                                               for s in left}
    assert not {s for s in left | companions if os.path.exists(s)}
