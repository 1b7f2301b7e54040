"""``antislip run``: the node graph as separate processes, one per node.

Starts ``track_tribology``, ``distributor_valve``, four ``axle_controller`` (less those served
from outside, ``--external-controller N``), the ``mcap_recorder`` (unless ``--no-record``) and
the ``plant`` (:func:`graph_nodes`), each with ``--ros-args --params-file`` of a file generated
from the scenario and its own parameters as ``-p NAME:=VALUE``. It waits for the plant's end
of run, prints the KPIs (the object of ``antislip simulate --json``) and stops every process.
Each run has a random id (parameter ``run_id`` of every node, :func:`new_run_id`): its nodes act
only on its own messages and /run/end. Before anything starts, ``antislip run`` refuses (exit
code 2) to join a domain and namespace that already hold another graph's topics
(:func:`graph_conflicts`); the plant checks again at the end of its discovery. A run that
completes degraded (fail-safe events, rejected or foreign commands, missing p_h, a foreign
publisher on any node's input, which each node but the plant writes into a file of the run's
directory) exits with code 3 and one line naming why (:func:`degraded_reasons`); an essential
node that ends before the plant, with any exit code or signal, fails the run (1), except the
track tribology after step 0.
In real-time mode the plant, the controllers and the distributor run under SCHED_FIFO
(``--rt-priority``, :mod:`.nodes.realtime`); ``--cpus LIST`` pins them to those CPUs, and the
report's ``pinning`` gives the CPUs each of their processes' threads may run on, read from
/proc once step 0 has started (:func:`pinning`).
Each child runs in its own process group and is told to exit when this process dies; Ctrl-C or
SIGTERM stop them all (SIGINT, then SIGTERM, then SIGKILL). The ROS environment
(ROS_DOMAIN_ID, ...) is passed on unchanged, except that discovery stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and the nodes' ROS log files go into the run's
temporary directory (``ROS_LOG_DIR``), each unless the variable is set (:func:`child_env`).
``--namespace /NS`` starts every node under NS
(``-r __ns:=/NS``): the topic names are relative, so two graphs under two namespaces run side by
side in one ROS domain.
"""
from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from msg_defs import contract

from .core.params import ParameterError
from .core.scenario import Scenario, scenario_from_args
from .nodes.starter import LOST, NodeProcess, NodeStarter

RUN_SETTINGS = ("command_timeout", "discovery_timeout", "controller_timeout")
"""The plant's run settings (:data:`contract.PLANT_SETTINGS`) that are ``antislip run`` options."""
STOP_GRACE_S = (5.0, 3.0, 2.0)
"""Wall time given to a child after SIGINT, then after SIGTERM, before SIGKILL."""
PREFLIGHT_S = 2.0
"""Wall time ``antislip run`` listens to the domain for another graph before it starts one (less
when it finds one); DDS discovery on a loaded machine takes that long."""
PREFLIGHT_SETTLE_S = 0.5
"""... and once it has found one, for the rest of that graph."""
EXIT_FAILED, EXIT_REFUSED, EXIT_DEGRADED, EXIT_INTERRUPTED = 1, 2, 3, 130
"""Exit codes of ``antislip run`` besides 0: the run did not complete; refused before it
started (bad input, another graph in the domain); completed degraded; stopped by a signal."""
DDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
"""Fast DDS profile of the node processes: a reliable writer with samples not yet acknowledged
sends a heartbeat every 0.1 s (Fast DDS's default is 3 s), so that the wait for the last step's
acknowledgement ends within about that."""
PROFILE_VARIABLES = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")
"""The environment variables that name a Fast DDS profile file (the second, Fast DDS 2's)."""
STARTED_FILE = "started"
"""The plant creates this file in the run's directory when step 0 starts."""


def dds_profile_env(environ) -> dict:
    """``FASTDDS_DEFAULT_PROFILES_FILE`` naming :data:`DDS_PROFILE`, unless ``environ`` names a
    Fast DDS profile file of its own (then nothing)."""
    if any(environ.get(name) for name in PROFILE_VARIABLES):
        return {}
    return {PROFILE_VARIABLES[0]: str(DDS_PROFILE)}


def child_env(environ=None, log_dir: Path | None = None) -> dict:
    """The environment of the node processes: ``environ`` (default ``os.environ``) with
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_LOG_DIR=log_dir`` (if given) and the
    graph's Fast DDS profile (:func:`dds_profile_env`), each unless it sets that itself."""
    env = dict(os.environ if environ is None else environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.update(dds_profile_env(env))
    if log_dir is not None:
        env.setdefault("ROS_LOG_DIR", str(log_dir))
    return env


def new_run_id() -> str:
    """A random run id (64 bits, hex)."""
    return secrets.token_hex(8)


def check_bag_name(name: str) -> str:
    """``name`` if it is a plain directory name (or empty: a generated one); a ParameterError
    if it has a path separator or is ``.``/``..``, which would put the bag outside --output."""
    seps = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    if name and (any(sep in name for sep in seps) or ".." in name or name == "."
                 or "\0" in name):
        raise ParameterError(f"--bag-name: {name[:80]!r} must be a plain directory name "
                             "(no path separator, no '..'); the bag goes into --output")
    return name


def _option(name: str) -> str:
    return "--" + name.replace("_", "-")


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", nargs="?",
                        help="scenario YAML file (default: the paper's oil-spot stop)")
    parser.add_argument("--params-file", action="append", default=[],
                        help="ROS parameter file given to every node after the generated one")
    parser.add_argument("--strategy", default=None, help="controller strategy")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed of the track tribology realisation")
    parser.add_argument("--measurement", choices=("true", "estimated"), default=None,
                        help="controller inputs: true creepage, or estimated from wheel speeds")
    parser.add_argument("--mode", choices=contract.TIMING_MODES, default=contract.LOCKSTEP,
                        help="lockstep (deterministic, as fast as the graph goes) or realtime "
                             "(wall clock)")
    parser.add_argument("--json", action="store_true", help="print the KPI object as JSON")
    parser.add_argument("--external-controller", type=int, action="append", default=[],
                        metavar="N", choices=contract.AXLES,
                        help="do not start axle N's controller; an outside process serves it "
                             "(repeatable)")
    parser.add_argument("--output", default="runs", metavar="DIR",
                        help="directory the recording (a rosbag2 bag directory) goes into")
    parser.add_argument("--bag-name", default="", metavar="NAME",
                        help="name of the bag directory under --output (default: strategy, seed "
                             "and time)")
    parser.add_argument("--no-record", action="store_true", help="do not record the run")
    parser.add_argument("--namespace", default=contract.ROOT_NAMESPACE, metavar="NS",
                        help="start every node, the recorder included, in the ROS namespace NS "
                             "(e.g. /rig1); the topics are NS/wheelsets/slip ... (default: /)")
    for name in RUN_SETTINGS:
        s = contract.PLANT_SETTINGS[name]
        parser.add_argument(_option(name), type=float, default=s.default, metavar="S",
                            help=s.description)
    parser.add_argument("--executor", choices=("events", "single"), default="events",
                        help="rclpy executor of the nodes")
    parser.add_argument("--report", metavar="FILE", default=None,
                        help="also write the plant's full end-of-run report (JSON) here")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="N",
                        help="real-time mode: SCHED_FIFO priority 1..99 of the plant, the "
                             "controllers and the distributor, with locked memory (0 = normal "
                             f"scheduling; default {contract.RT_PRIORITY_DEFAULT}, a warning "
                             "where the system does not permit it)")
    parser.add_argument("--cpus", default="", metavar="LIST",
                        help="pin the plant, the controllers and the distributor to these CPUs, "
                             "e.g. 1 or 0-1,3 (default: not pinned)")


@dataclass
class Child:
    name: str
    proc: subprocess.Popen | NodeProcess
    essential: bool = True
    until_start: bool = False
    """Essential only until step 0 (the track tribology)."""
    pinned: bool = False
    """Given ``--cpus``."""

    def ended(self) -> str:
        """How the process ended, in words."""
        if getattr(self.proc, "lost", False):
            return LOST
        code = self.proc.returncode
        if code is not None and code < 0:
            try:
                return f"was killed by {signal.Signals(-code).name}"
            except ValueError:
                return f"was killed by signal {-code}"
        return f"exited with code {code}"


@dataclass
class GraphRun:
    """The processes of one run and where their files go."""

    children: list = field(default_factory=list)
    workdir: Path | None = None
    run_id: str = ""
    failure: str | None = None
    """Why the run did not complete, once :func:`wait_graph` knows."""
    cpus: str = ""
    """``--cpus`` ('' = not pinned)."""
    pinning: dict | None = None
    """Per pinned node, the CPUs its threads may run on (:func:`pinning`), from step 0."""
    starter: NodeStarter | None = None
    """What forked the nodes (:mod:`.nodes.starter`)."""

    def stop(self, names=None) -> None:
        """SIGINT, then SIGTERM, then SIGKILL to the process groups of the children in
        ``names``."""
        targets = [c for c in self.children if names is None or c.name in names]
        for sig, grace in zip((signal.SIGINT, signal.SIGTERM, signal.SIGKILL), STOP_GRACE_S,
                               strict=True):
            running = [c for c in targets if c.proc.poll() is None]
            if not running:
                break
            for c in running:
                _signal_group(c.proc, sig)
            _wait_all(running, grace)
        for c in targets:  # the group may hold a grandchild that outlived its leader
            _signal_group(c.proc, signal.SIGKILL)
        if self.starter is not None and all(c.proc.poll() is not None for c in self.children):
            self.starter.close()


def _signal_group(proc, sig) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _wait_all(children, timeout: float) -> None:
    end = time.monotonic() + timeout
    for c in children:
        try:
            c.proc.wait(timeout=max(0.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass


def write_params(workdir: Path, scenario: Scenario, *, executor: str, run_id: str = "",
                 rt_priority: int = 0) -> Path:
    """The generated parameter file: the scenario (``scenario_file``), the executor, the run id
    and the real-time priority (read by the nodes that declare it), for every node under
    ``/**``. Nothing in it is node-specific: a node's own section in a parameter file would beat
    ``-p`` (rclpy), and it would not match a node in a namespace."""
    scenario_file = workdir / "scenario.yaml"
    scenario_file.write_text(yaml.safe_dump(scenario.to_dict(), sort_keys=False))
    params = {"/**": {"ros__parameters": {
        "scenario_file": str(scenario_file), "executor": executor,
        contract.RUN_ID_PARAMETER: run_id, contract.RT_PRIORITY_PARAMETER: int(rt_priority)}}}
    path = workdir / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph as ``ros2 run``, a launch file or ``antislip run`` starts it."""

    executable: str
    """Executable of the package (setup.py); the module ``antislip_ros.nodes.<executable>``."""
    name: str
    """The node's name (the node names itself so; a launch file passes it as ``name``)."""
    namespace: str = ""
    """Absolute namespace, '' for the root namespace."""
    parameters: dict = field(default_factory=dict)
    """The node's own parameters, given as ``-p NAME:=VALUE`` (after every parameter file, so
    they win over its ``/**`` entries)."""
    remaps: tuple = ()
    """Remapping rules (from, to), given as ``-r FROM:=TO``."""
    essential: bool = True
    """The run fails when this node exits before the plant."""
    until_start: bool = False
    """... only before step 0."""

    def ros_arguments(self) -> list[str]:
        """``-r`` and ``-p`` arguments of the node (after ``--ros-args``)."""
        args = ["-r", f"__ns:={self.namespace}"] if self.namespace else []
        for old, new in self.remaps:
            args += ["-r", f"{old}:={new}"]
        for name, value in self.parameters.items():
            args += ["-p", f"{name}:={parameter_text(value)}"]
        return args


def parameter_text(value) -> str:
    """``value`` as the YAML scalar of a ``-p NAME:=VALUE`` argument; a string stays a string
    (quoted), whatever it looks like."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    raise TypeError(f"no ROS parameter text for {value!r}")


def absolute_namespace(namespace: str) -> str:
    """``rig1`` or ``/rig1/`` -> ``/rig1``; '' or '/' -> '' (the root namespace)."""
    namespace = namespace.strip("/")
    return f"/{namespace}" if namespace else ""


def graph_nodes(*, mode: str = contract.LOCKSTEP, external=(),
                record_dir: str | None = None, bag_name: str = "", namespace: str = "",
                command_timeout: float = contract.PLANT_SETTINGS["command_timeout"].default,
                discovery_timeout: float = contract.PLANT_SETTINGS["discovery_timeout"].default,
                controller_timeout: float = contract.PLANT_SETTINGS["controller_timeout"].default,
                report_file: str = "", run_info_file: str = "", cpus: str = "") -> list[NodeSpec]:
    """The nodes of the graph in start order, with their own parameters (the scenario comes
    from a parameter file for every node, or the built-in default).

    ``external``: axles whose controller is served from outside (left out; the plant still
    expects their commands). ``record_dir``: the recorder writes its bag there (None: no
    recorder, and the plant does not wait for one). ``cpus``: the real-time nodes' ``cpus``
    parameter ('' = not pinned). ``launch/antislip.launch.py`` starts the nodes this lists.
    """
    ns = absolute_namespace(namespace)
    sim_time = {"use_sim_time": True}
    pin = {contract.CPUS_PARAMETER: cpus} if cpus else {}
    nodes = [NodeSpec("track_tribology", contract.TRACK, ns, dict(sim_time), until_start=True),
             NodeSpec("distributor_valve", contract.DISTRIBUTOR, ns, {**sim_time, **pin})]
    nodes += [NodeSpec("axle_controller", contract.CONTROLLER.format(axle=a), ns,
                       {**sim_time, "axle": a, **pin}, essential=False)
              for a in contract.AXLES if a not in external]
    if record_dir is not None:
        recorder = {"output_dir": str(record_dir), "bag_name": bag_name or ""}
        if run_info_file:
            recorder["run_info_file"] = str(run_info_file)
        nodes.append(NodeSpec("mcap_recorder", contract.RECORDER, ns, recorder))
    plant = {"use_sim_time": False, "timing_mode": mode, "recorder": record_dir is not None,
             "command_timeout": float(command_timeout),
             "discovery_timeout": float(discovery_timeout),
             "controller_timeout": float(controller_timeout), **pin}
    if report_file:
        plant["report_file"] = str(report_file)
    nodes.append(NodeSpec("plant", contract.PLANT, ns, plant))
    return nodes


def start_graph(scenario: Scenario, workdir: Path, *, mode: str = contract.LOCKSTEP,
                external=(), record_dir: str | None = None, bag_name: str = "", params_files=(),
                command_timeout: float = contract.PLANT_SETTINGS["command_timeout"].default,
                discovery_timeout: float = contract.PLANT_SETTINGS["discovery_timeout"].default,
                controller_timeout: float = contract.PLANT_SETTINGS["controller_timeout"].default,
                executor: str = "events", namespace: str = contract.ROOT_NAMESPACE,
                output=None, run_id: str | None = None, rt_priority: int = 0,
                cpus: str = "", watch: bool = False,
                starter: NodeStarter | None = None) -> GraphRun:
    """Start every node of :func:`graph_nodes` as a child process; ``output`` receives their
    output.

    Each node gets ``--ros-args``, the generated parameter file, ``params_files``, then its own
    arguments (:meth:`NodeSpec.ros_arguments`). With ``record_dir`` the recorder writes the bag
    ``record_dir/bag_name`` (a fresh name when ``bag_name`` is empty); a recorder that fails
    ends the run. Every node runs in ``namespace`` (a ValueError if it is not valid,
    :func:`contract.check_namespace`). ``run_id``: the run's identity (None: a new one);
    ``rt_priority``, ``cpus``: see ``--rt-priority``, ``--cpus``. ``watch``: start
    :mod:`.run_cleanup` first, which stops the nodes and removes ``workdir`` should this process
    die without doing so. ``starter``: the :func:`node_starter` of ``workdir`` to fork the nodes
    from (None: a new one).
    """
    contract.check_namespace(namespace)
    run_id = new_run_id() if run_id is None else run_id
    params = write_params(workdir, scenario, executor=executor, run_id=run_id,
                          rt_priority=rt_priority)
    ros_args = ["--ros-args", "--params-file", str(params)]
    for extra in params_files:
        ros_args += ["--params-file", str(extra)]
    info = None
    if record_dir is not None:
        info = workdir / "run_info.json"
        info.write_text(json.dumps({"scenario": scenario.flat(), "strategy": scenario.strategy,
                                    "seed": scenario.run["seed"], "mode": mode}))
    nodes = graph_nodes(mode=mode, external=external, record_dir=record_dir, bag_name=bag_name,
                        namespace=namespace, command_timeout=command_timeout,
                        discovery_timeout=discovery_timeout,
                        controller_timeout=controller_timeout,
                        report_file=str(workdir / "report.json"),
                        run_info_file=str(info) if info else "", cpus=cpus)
    for node in nodes:
        if node.name == contract.PLANT:
            node.parameters["started_file"] = str(workdir / STARTED_FILE)
        else:
            node.parameters["foreign_file"] = str(workdir / FOREIGN_FILE.format(node.name))
    run = GraphRun(workdir=workdir, run_id=run_id, cpus=cpus)
    stdout = output if output is not None else sys.stderr
    env = child_env(log_dir=workdir / "ros_log")
    if watch:
        subprocess.Popen([sys.executable, "-m", "antislip_ros.run_cleanup", str(workdir),
                          str(os.getpid())], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True, env=env)
    run.starter = starter or node_starter(workdir, nodes, stdout)
    try:
        for node in nodes:
            proc = run.starter.start([node.executable, *ros_args, *node.ros_arguments()])
            run.children.append(Child(node.name, proc, node.essential, node.until_start,
                                      contract.CPUS_PARAMETER in node.parameters))
            with open(workdir / "children", "a", encoding="utf-8") as f:
                f.write(f"{proc.pid}\n")
    except RuntimeError:
        run.stop()
        raise
    run.starter.done()
    return run


def node_starter(workdir: Path, nodes: list[NodeSpec], output) -> NodeStarter:
    """A node starter for ``nodes`` (:func:`graph_nodes`) of a run in ``workdir``; it imports the
    node modules while the caller goes on, and ``output`` receives the nodes' output."""
    return NodeStarter(sorted({node.executable for node in nodes}),
                       env=child_env(log_dir=workdir / "ros_log"), output=output)


def wait_graph(run: GraphRun, stop_requested=lambda: False, poll_s: float = 0.1) -> dict | None:
    """Wait for the plant to end; then let the nodes exit on /run/end, stop the recorder last.

    Returns the plant's report, or None if the run was interrupted or failed before its end
    (``run.failure`` says why): an essential node ended before the plant (the track tribology
    may end after step 0), the plant ended without a report, or the recorder failed. The report's
    ``foreign`` holds the foreign publishers every node rejected (their foreign files).
    """
    plant = next(c for c in run.children if c.name == contract.PLANT)
    started, report_file = run.workdir / STARTED_FILE, run.workdir / "report.json"
    try:
        while plant.proc.poll() is None:
            if stop_requested():
                return None
            if run.cpus and run.pinning is None and started.exists():
                run.pinning = pinning(run)
            ending = report_file.exists()  # /run/end is out: the others may exit
            dead = [c for c in run.children if c.essential and c is not plant and not ending
                    and c.proc.poll() is not None
                    and not (c.until_start and started.exists())]
            if dead:
                run.failure = f"{dead[0].name} {dead[0].ended()} before the end of the run"
                return None
            time.sleep(poll_s)
        others = [c for c in run.children if c.name != contract.RECORDER]
        _wait_all(others, STOP_GRACE_S[0])
        report = json.loads(report_file.read_text()) if report_file.is_file() else None
        if report is None:
            run.failure = f"{contract.PLANT} {plant.ended()} before the end of the run"
    finally:
        run.stop([c.name for c in run.children if c.name != contract.RECORDER])
        run.stop([contract.RECORDER])
    if report is not None:
        _add_foreign(report, run.workdir)
        report["pinning"] = ({"requested": run.cpus, "nodes": run.pinning or {}} if run.cpus
                             else None)
    recorder = next((c for c in run.children if c.name == contract.RECORDER), None)
    if report is not None and recorder is not None and recorder.proc.returncode != 0:
        run.failure = (f"{contract.RECORDER} {recorder.ended()}: the recording is incomplete "
                       "(see its log)")
        return None
    return report


def pinning(run: GraphRun) -> dict:
    """Per running pinned node, the ``Cpus_allowed_list`` of its threads (/proc/PID/task),
    '0-1' when they all agree, else each list and how many threads have it."""
    out = {}
    for c in (c for c in run.children if c.pinned):
        lists: dict[str, int] = {}
        try:
            for tid in os.listdir(f"/proc/{c.proc.pid}/task"):
                with open(f"/proc/{c.proc.pid}/task/{tid}/status", encoding="ascii") as f:
                    cpus = next(x.split(":", 1)[1].strip() for x in f
                                if x.startswith("Cpus_allowed_list:"))
                lists[cpus] = lists.get(cpus, 0) + 1
        except (OSError, StopIteration):
            continue  # it has ended
        out[c.name] = (next(iter(lists)) if len(lists) == 1
                       else ", ".join(f"{k} ({n} threads)" for k, n in lists.items()))
    return out


def launch(scenario: Scenario, **options) -> dict | None:
    """Run the graph once (options of :func:`start_graph`); the plant's report or None."""
    with tempfile.TemporaryDirectory(prefix="antislip_run_") as tmp:
        run = start_graph(scenario, Path(tmp), **options)
        return wait_graph(run)


def graph_conflicts(namespace: str, external=(), wait_s: float = PREFLIGHT_S) -> list[str]:
    """Publishers that another graph (or an outside process) has on the topics this graph's
    nodes would publish in ``namespace``, after listening ``wait_s`` seconds to the domain; one
    text per topic. A controller's command topic of ``external`` axles is left out, and so is
    /run/end (the nodes take only their own run's)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from .nodes.sources import node_of

    own = [t for t in contract.TOPICS if t.publisher in (contract.PLANT, contract.TRACK,
                                                         contract.DISTRIBUTOR, contract.RECORDER)
           and not t.absolute and t is not contract.END_OF_RUN]
    names = [t.resolved(namespace, a) for t in own for a in (contract.AXLES if t.per_axle
                                                              else (None,))]
    names += [contract.COMMAND.resolved(namespace, a) for a in contract.AXLES
              if a not in external]
    context = Context()
    os.environ.update(child_env())  # discover as the nodes will
    rclpy.init(context=context, args=["--ros-args", "--disable-external-lib-logs"],
               signal_handler_options=SignalHandlerOptions.NO)  # this process keeps its own
    try:
        node = rclpy.create_node("antislip_run_preflight", context=context,
                                 start_parameter_services=False,
                                 enable_rosout=False)
        deadline = time.monotonic() + wait_s
        while True:
            out = []
            for name in names:
                infos = node.get_publishers_info_by_topic(name)
                if infos:
                    who = sorted({node_of(e) for e in infos})
                    out.append(f"{name} ({', '.join(who)})")
            if time.monotonic() >= deadline:
                break
            if out:  # the rest of that graph, and its node names, follow shortly
                deadline = min(deadline, time.monotonic() + PREFLIGHT_SETTLE_S)
            time.sleep(0.1)
        node.destroy_node()
        return out
    finally:
        rclpy.try_shutdown(context=context)


def stall_text(report: dict) -> str | None:
    """The plant's own stalls in words (None: none)."""
    stalls = report.get("plant_stalls") or {}
    if not stalls.get("count"):
        return None
    return (f"the plant stalled {stalls['count']} time(s), {stalls['total_s']:.2f} s in all, "
            f"longest {stalls['longest_s']:.2f} s at t = {stalls['longest_t_s']:.3f} s (its "
            "own process did not run; a wait or a controller's silence leaves it out)")


FOREIGN_FILE = "{}.foreign.json"
"""The file (in the run's directory) each node but the plant writes its foreign publishers into
(parameter ``foreign_file``); the plant's are in its report."""


def foreign_reasons(foreign: dict) -> list[str]:
    """One text per foreign publisher in a report's ``foreign`` (receiving node -> topic -> GID
    -> the publisher's node and messages): who published on which topic, who rejected how many."""
    receivers: dict[tuple[str, str], dict[str, int]] = {}
    names: dict[str, str] = {}
    for receiver, topics in sorted(foreign.items()):
        for topic, publishers in topics.items():
            for gid, entry in publishers.items():
                if entry.get("node"):
                    names[gid] = entry["node"]
                receivers.setdefault((topic, gid), {})[receiver] = entry["messages"]
    out = []
    for (topic, gid), by in sorted(receivers.items()):
        who = (f"{names[gid]} (GID {gid})" if gid in names
               else f"GID {gid} (its node not known, or gone)")
        out.append(f"foreign publisher {who} on {topic}: "
                   + ", ".join(f"{n} message(s) rejected by {r}" for r, n in by.items()))
    return out


def _add_foreign(report: dict, workdir: Path) -> None:
    """Add to ``report["foreign"]`` what the other nodes wrote into their foreign files."""
    foreign = report.setdefault("foreign", {})
    for path in sorted(workdir.glob(FOREIGN_FILE.format("*"))):
        try:
            written = json.loads(path.read_text())
            foreign[written["node"]] = written["topics"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            foreign[path.name] = {f"unreadable ({exc})": {}}


def degraded_reasons(report: dict) -> list[str]:
    """Why a completed run is not a clean one: fail-safe events, rejected (or foreign)
    commands, missing p_h, in real time a stall of the plant (its ticks paused), a publisher
    that came to share the plant's topics during the run, foreign publishers of any node's
    inputs; one text each."""
    out = []
    stall = stall_text(report)
    if stall and report["timing"]["mode"] == contract.REALTIME:
        out.append(stall)
    events = [e for e in report["failsafe_events"] if e["event"] == "failsafe"]
    if events:
        out.append(f"{len(events)} fail-safe event(s), first axle{events[0]['axle']} at "
                   f"{events[0]['t_s']:.3f} s: {events[0]['reason']}")
    for axle, counts in report["rejected"].items():
        if counts:
            out.append(f"{axle} commands rejected: "
                       + ", ".join(f"{r} {n}" for r, n in sorted(counts.items())))
    if report.get("distributor_pressure_missing"):
        out.append(f"p_h missing in {report['distributor_pressure_missing']} step(s): no p_h "
                   f"from the distributor {report.get('distributor_pressure_deadline', '')}, "
                   f"first at t = {report['distributor_pressure_first_missing_t_s']:.3f} s")
    for entry in report.get("joined", []):
        out.append(f"another graph or process shared the graph's topics from t = "
                   f"{entry['t_s']:.3f} s: {entry['publishers']}")
    return out + foreign_reasons(report.get("foreign", {}))


def check_params_file(path: str, strategy: str) -> None:
    """A ParameterError, in one line, unless ``path`` is a readable ROS parameter file (YAML, a
    mapping of node names to ``ros__parameters``) that keeps the run's ``strategy`` and gives
    only its ``control.q``, so that no node starts to fail on it."""
    import yaml

    from .nodes.scenario_params import check_q_names

    try:
        doc = yaml.safe_load(Path(path).read_bytes().decode("utf-8"))
    except OSError as exc:
        raise ParameterError(f"--params-file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ParameterError(f"--params-file {path}: not a text file (UTF-8)") from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"--params-file {path}: not YAML: "
                             f"{' '.join(str(exc).split())}") from None
    names: dict = {}

    def flat(tree, prefix: str = "") -> None:
        for k, v in tree.items():
            if isinstance(v, dict):
                flat(v, f"{prefix}{k}.")
            else:
                names[f"{prefix}{k}"] = v

    def params(node) -> bool:
        if not isinstance(node, dict) or not node:
            return False
        for k, v in node.items():
            if k == "ros__parameters" and isinstance(v, dict):
                flat(v)
            elif k == "ros__parameters" or not params(v):
                return False
        return True
    if not params(doc):
        raise ParameterError(f"--params-file {path}: not a ROS parameter file (node name: "
                             "ros__parameters: {name: value})")
    given = names.get("control.strategy", strategy)
    if given != strategy:
        raise ParameterError(f"--params-file {path}: control.strategy {given} would override "
                             f"the run's {strategy} but not its q; leave it out of the file, "
                             f"or give --strategy {given}")
    try:
        check_q_names(names, strategy)
    except ParameterError as exc:
        raise ParameterError(f"--params-file {path}: {exc}") from None


def check_cpus(text: str) -> str:
    """``--cpus``: the list as /proc writes it ('' for none); a ParameterError for a list that
    is malformed or names a CPU this process may not run on."""
    from .nodes.realtime import cpus_text, parse_cpus
    try:
        cpus = parse_cpus(text)
    except ValueError as exc:
        raise ParameterError(f"--cpus: {exc}") from None
    allowed = os.sched_getaffinity(0)
    outside = [c for c in cpus if c not in allowed]
    if outside:
        raise ParameterError(f"--cpus: CPU {cpus_text(outside)} is not available here (this "
                             f"process may run on CPUs {cpus_text(allowed)})")
    return cpus_text(cpus)


def run_graph(args) -> int:
    """``antislip run``: exit code 0 when the run reached its end cleanly, else one of
    :data:`EXIT_FAILED` ... (one line on stderr says why). A bag directory (and --output)
    it created and left empty is removed, and so is the bag of a start the plant refused."""
    created: list[Path] = []
    try:
        return _run_graph(args, created)
    finally:
        for path in created:  # the deepest first
            if not path.exists():
                continue
            if not path.is_dir() or any(path.iterdir()):
                break
            path.rmdir()


def _run_graph(args, created: list[Path]) -> int:
    scenario = scenario_from_args(args, args.strategy)
    check_bag_name(args.bag_name)
    for path in args.params_file:
        check_params_file(path, scenario.strategy)
    rt_priority = (args.rt_priority if args.rt_priority is not None
                   else contract.RT_PRIORITY_DEFAULT if args.mode == contract.REALTIME else 0)
    if not 0 <= rt_priority <= 99:
        raise ParameterError(f"--rt-priority must be in [0, 99], got {rt_priority}")
    cpus = check_cpus(args.cpus)
    if rt_priority and args.mode == contract.LOCKSTEP and not args.no_record:
        raise ParameterError(
            "--rt-priority in lock-step mode leaves the recorder too little CPU (the graph's "
            "SCHED_FIFO processes run back to back, and the recording loses messages): add "
            "--no-record, or use --mode realtime")
    try:
        contract.check_namespace(args.namespace)
    except ValueError as exc:
        raise ParameterError(f"--namespace: {exc}") from None
    for name in RUN_SETTINGS:
        s = contract.PLANT_SETTINGS[name]
        if not s.lo <= getattr(args, name) <= s.hi:
            raise ParameterError(f"{_option(name)} must be in [{s.lo:g}, {s.hi:g}] {s.unit}")
    record_dir, bag = None, None
    if not args.no_record:
        from .recording import RecordingError, prepare_bag_dir
        record_dir = Path(args.output).resolve()
        bag = record_dir / (args.bag_name or f"{scenario.strategy}_seed{scenario.run['seed']}_"
                            f"{time.strftime('%Y%m%d_%H%M%S')}")
        created += [p for p in (bag, *bag.parents) if not p.exists()]
        try:
            prepare_bag_dir(bag)  # writable, with space, before anything starts
        except RecordingError as exc:
            raise ParameterError(f"--output: {exc}") from None
    signals = []
    with tempfile.TemporaryDirectory(prefix="antislip_run_") as tmp:
        # the node starter imports the node modules while the domain is looked at
        starter = node_starter(Path(tmp), graph_nodes(
            mode=args.mode, external=args.external_controller, record_dir=record_dir),
            sys.stderr)
        try:
            conflicts = graph_conflicts(args.namespace, args.external_controller)
        except BaseException:
            starter.close(0.0)
            raise
        if conflicts:
            starter.close(0.0)
            raise ParameterError(
                f"another antislip graph is running in ROS domain "
                f"{os.environ.get('ROS_DOMAIN_ID', '0')}, namespace {args.namespace}: it "
                f"publishes {'; '.join(conflicts[:3])}{' ...' if len(conflicts) > 3 else ''}; "
                "set another ROS_DOMAIN_ID or --namespace")
        previous = {s: signal.signal(s, lambda n, _f: signals.append(n))
                    for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            try:
                run = start_graph(
                    scenario, Path(tmp), mode=args.mode, external=args.external_controller,
                    record_dir=record_dir and str(record_dir), bag_name=bag and bag.name,
                    params_files=args.params_file, command_timeout=args.command_timeout,
                    discovery_timeout=args.discovery_timeout,
                    controller_timeout=args.controller_timeout, executor=args.executor,
                    namespace=args.namespace, rt_priority=rt_priority, cpus=cpus, watch=True,
                    starter=starter)
            except RuntimeError as exc:  # the node starter failed
                print(f"antislip run: the graph did not start: {exc}", file=sys.stderr)
                return EXIT_FAILED
            report = wait_graph(run, lambda: bool(signals))
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)
    if signals:
        print("antislip run: interrupted; every node stopped", file=sys.stderr)
        return EXIT_INTERRUPTED
    if report is not None and report.get("conflict"):
        parts = report["conflict"].split("; ")
        print(f"antislip run: error: the plant refused to start: another graph or process "
              f"shares its topics ({'; '.join(parts[:3])}{' ...' if len(parts) > 3 else ''}); "
              "set another ROS_DOMAIN_ID or --namespace", file=sys.stderr)
        if bag in created:  # it holds only the refused start: no run to keep
            shutil.rmtree(bag, ignore_errors=True)
        return EXIT_REFUSED
    if report is None or report.get("kpi") is None:
        print("antislip run: the graph did not complete the run: "
              + (run.failure or "the plant aborted it (see its log)"), file=sys.stderr)
        return EXIT_FAILED
    if args.report:
        Path(args.report).write_text(json.dumps(report, indent=1) + "\n")
    degraded = degraded_reasons(report)
    kpi = report["kpi"]
    if args.json:
        print(json.dumps({**kpi, "degraded": True, "degraded_reasons": degraded} if degraded
                         else kpi))
    else:
        from .analysis.summary import print_summary
        print_summary([kpi], per_axle=True)
        print(graph_summary(report))
    code = _report_beside(bag, kpi, quiet=args.json) if bag is not None else 0
    if degraded:
        print("antislip run: the run completed degraded: " + "; ".join(degraded),
              file=sys.stderr)
    return code or (EXIT_DEGRADED if degraded else 0)


def _report_beside(bag: Path, kpi: dict, quiet: bool) -> int:
    """Write the report's JSON and plots into the bag directory, from the recording alone."""
    from .analysis.bag_reader import BagError
    from .analysis.bag_trace import TraceError
    from .analysis.report import load_run, write_report
    try:
        run = load_run(bag)
    except (BagError, TraceError, ValueError) as exc:
        print(f"antislip run: the recording {bag} cannot be read back: {exc}", file=sys.stderr)
        return 1
    written = write_report([run], bag)
    if run.kpis["stopping_distance_m"] != kpi["stopping_distance_m"]:
        print(f"antislip run: the recording's stopping distance "
              f"{run.kpis['stopping_distance_m']} m differs from the plant's "
              f"{kpi['stopping_distance_m']} m", file=sys.stderr)
        return 1
    if not quiet:
        print(f"recording: {bag}")
        print("plots:     " + "\n           ".join(str(p) for p in written))
    return 0


def graph_summary(report: dict) -> str:
    """Rejected commands, fail-safe events, timing and what the recording of a graph run rests on,
    as text."""
    t = report["timing"]
    lines = [f"{report['reason']} after {report['steps']} steps; {t['mode']} mode: "
             f"{t['ms_per_step']:.3f} ms per step, real-time factor {t['real_time_factor']:.1f}"]
    if t["mode"] == contract.REALTIME:
        lines.append(f"period jitter p99 {t['period_jitter_p99_ms']:.3f} ms; missed deadlines "
                     + ", ".join(f"{k} {v}" for k, v in t["missed_deadlines"].items()))
        for axle, lat in t["latency_ms"].items():
            if lat["n"]:
                lines.append(f"{axle} command latency: median {lat['median']:.3f} ms, "
                             f"p99 {lat['p99']:.3f} ms, max {lat['max']:.3f} ms")
    for axle, counts in report["rejected"].items():
        if counts:
            lines.append(f"{axle} rejected commands: "
                         + ", ".join(f"{reason} {n}" for reason, n in sorted(counts.items())))
    for e in report["failsafe_events"]:
        lines.append(f"axle{e['axle']} {e['event']} at {e['t_s']:.3f} s: {e['reason']}")
    for f in report.get("faults", []):
        lines.append(f"fault {f['kind']} on axle{f['axle']} from {f['from']}: "
                     + (f"acting since t = {f['onset_t_s']:.3f} s (x = {f['onset_x_m']:.2f} m)"
                        if f["active"] else "never reached")
                     + (f", {f['dropped']} states dropped" if "dropped" in f else ""))
    lines += foreign_reasons(report.get("foreign", {}))
    stall = stall_text(report)
    if stall:
        lines.append(stall + ("" if t["mode"] == contract.REALTIME else
                              "; lock-step: the trajectory does not depend on wall time"))
    for text in report.get("realtime", {}).get("warnings", []):
        lines.append(f"plant real time: {text}")
    if report.get("pinning"):
        by_cpus: dict[str, list[str]] = {}
        for name, cpus in report["pinning"]["nodes"].items():
            by_cpus.setdefault(cpus, []).append(name)
        lines += [f"pinned to CPUs {cpus}: {', '.join(names)}" for cpus, names in by_cpus.items()]
    for topic, text in report.get("recorder_match", {}).items():
        lines.append(f"recording of {topic}: {text}")
    return "\n".join(lines)
