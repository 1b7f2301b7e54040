"""Topics, message types, units, QoS and the lock-step handshake of the node graph.

The only place where a topic name or a message type is spelled. Standard messages only
(std_msgs, sensor_msgs, rosgraph_msgs, diagnostic_msgs), SI units on the wire. Pressures are
gauge pressures (above atmosphere) in Pa, as brake pressures are quoted (3.8 bar);
sensor_msgs/FluidPressure's comment says "absolute", this contract overrides it for every
pressure topic below.

Simulation time is integer nanoseconds: the control step k starts at ``t_k = k * dt_ns`` with
``dt_ns = round(dt * 1e9)``. Every message a controller reads or writes carries
``header.stamp = t_k`` of the step it belongs to (see :data:`STEP_RULE`).

Topic names are relative: every node creates its endpoints with :meth:`Topic.endpoint` (no
leading '/'), which ROS resolves in the node's namespace, so a graph started under ``/rig1``
publishes ``/rig1/wheelsets/slip``. ``Topic.name`` is the default name, under the root namespace
``/``, as the manual documents it; :func:`resolve` and :func:`default_name` convert between the
two. ``/clock`` (the ROS time source), ``/rosout`` and ``/parameter_events`` stay absolute.
"""
from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

AXLES = (1, 2, 3, 4)
AXLE_NAMES = tuple(f"axle{n}" for n in AXLES)
"""``name`` entries of the per-axle vectors in this order; ``header.frame_id`` of axle commands."""

PLANT = "plant"
TRACK = "track_tribology"
DISTRIBUTOR = "distributor_valve"
CONTROLLER = "axle_controller_{axle}"
RECORDER = "mcap_recorder"
CAN_BRIDGE = "can_bridge"
"""Node names. ``CONTROLLER`` is templated by axle number 1..4; ``CAN_BRIDGE`` serves axles in
their controllers' place for a unit on a CAN bus."""

END_REASONS = ("standstill", "max_time", "aborted")
"""Why a run ended (``reason`` in the end-of-run message)."""

REJECT_REASONS = ("not_finite", "negative", "over_range", "wrong_axle", "stale", "future",
                  "off_grid", "unreadable", "foreign")
"""Why the plant rejects a cylinder-pressure command; counted per axle and reason. ``foreign``:
from a publisher other than the one the plant bound the topic to (see :data:`HANDSHAKE`)."""

RUN_ID_PARAMETER = "run_id"
"""Every node's parameter with the identity of its run ('' = none), which ``antislip run`` draws
at random: the plant stamps it as ``header.frame_id`` of its state and demand messages and puts it
into /run/end; a node with a run id acts only on messages of its own run."""


LOCKSTEP = "lockstep"
"""The ``timing_mode`` that steps when every expected command is in (deterministic), the
default."""
REALTIME = "realtime"
"""The ``timing_mode`` that steps on the wall clock at the control period, with zero-order hold of
the commands."""
TIMING_MODES = (LOCKSTEP, REALTIME)
"""The plant's ``timing_mode`` values, the default first."""

RT_PRIORITY_PARAMETER = "rt_priority"
RT_PRIORITY_DEFAULT = 50
"""SCHED_FIFO priority (1..99) of the plant in real-time mode, one less for the controllers and
the distributor, so that the plant's tick preempts them (``antislip run --rt-priority``, 0 =
normal scheduling): above every normal process, below the kernel's watchdog and migration
threads (99); the nodes sleep between steps, so they do not starve the machine."""
CPUS_PARAMETER = "cpus"
"""CPUs the real-time nodes (plant, controllers, distributor) pin every thread to, e.g. ``1`` or
``0-1`` (``antislip run --cpus``; '' = not pinned)."""


@dataclass(frozen=True)
class Setting:
    """One run setting of the plant (a ROS parameter and an ``antislip run`` option): ``default``
    in ``unit``, allowed closed range ``[lo, hi]``."""

    default: float
    lo: float
    hi: float
    unit: str
    description: str


PLANT_SETTINGS = {
    "command_timeout": Setting(1.0, 1e-3, 600.0, "s", "wall time a controller may stay silent "
                               "before its axle goes fail-safe"),
    "discovery_timeout": Setting(60.0, 0.1, 3600.0, "s", "wall time to wait for every "
                                 "participant before step 0; without the graph's own inputs "
                                 "(the track, p_h(t_0), a subscriber of /brake_demand) by then, "
                                 "the run does not start"),
    "controller_timeout": Setting(60.0, 0.1, 3600.0, "s", "wall time to wait before step 0 for "
                                  "each expected controller and the recorder (at most "
                                  "discovery_timeout); a controller not found by then starts "
                                  "its axle fail-safe"),
    "settle_time": Setting(0.5, 0.0, 10.0, "s", "wall time between discovery and step 0, for "
                           "every peer to match back"),
    "clock_period": Setting(0.1, 0.0, 10.0, "s", "simulated time between /clock messages (0 = "
                            "every control step); every clock message costs each node on "
                            "simulation time a callback"),
}
"""The plant's numeric run settings; ``timing_mode`` takes :data:`TIMING_MODES`."""


@dataclass(frozen=True)
class QoS:
    """A QoS profile as plain data: ``reliability`` 'reliable' | 'best_effort', ``durability``
    'volatile' | 'transient_local', ``history`` 'keep_last', ``depth`` samples kept."""

    reliability: str
    durability: str
    history: str
    depth: int

    def text(self) -> str:
        return f"{self.reliability}, {self.durability}, {self.history} {self.depth}"

    def as_dict(self) -> dict:
        return {"reliability": self.reliability, "durability": self.durability,
                "history": self.history, "depth": self.depth}

    def profile(self):
        """The rclpy ``QoSProfile`` (rclpy is imported only here)."""
        from rclpy.qos import (
            QoSDurabilityPolicy,
            QoSHistoryPolicy,
            QoSProfile,
            QoSReliabilityPolicy,
        )
        return QoSProfile(
            reliability={"reliable": QoSReliabilityPolicy.RELIABLE,
                         "best_effort": QoSReliabilityPolicy.BEST_EFFORT}[self.reliability],
            durability={"volatile": QoSDurabilityPolicy.VOLATILE,
                        "transient_local": QoSDurabilityPolicy.TRANSIENT_LOCAL}[self.durability],
            history={"keep_last": QoSHistoryPolicy.KEEP_LAST}[self.history],
            depth=self.depth)


def qos_remedy(policy: str, qos: QoS, side: str) -> str:
    """What the other end must set when it is incompatible with an endpoint of ``side``
    ('subscription' or 'publisher') with ``qos`` in ``policy`` (rmw's name: RELIABILITY,
    DURABILITY, DEADLINE, LIVELINESS, ...)."""
    if side == "subscription":
        other, verb = "publisher", "offer"
        value = {"RELIABILITY": qos.reliability, "DURABILITY": qos.durability}.get(policy)
    else:
        other, verb = "subscription", "request"
        value = {"RELIABILITY": "best_effort" if qos.reliability == "best_effort" else None,
                 "DURABILITY": "volatile" if qos.durability == "volatile" else None}.get(policy)
    if value is not None:
        return f"the {other} must {verb} {value}"
    return f"the {other} must keep the default {policy.lower()} (this graph sets none)"


def qos_incompatible(topic: str, policy: str, qos: QoS, side: str) -> tuple[str, str]:
    """For a peer of a ``side`` endpoint of ``topic`` (full name) with ``qos`` that is
    incompatible in ``policy``: the cause in short (topic, policy, what the peer must set) and
    the log line."""
    other = "publisher" if side == "subscription" else "subscription"
    remedy = qos_remedy(policy, qos, side)
    return (f"{topic}: incompatible QoS ({policy}), {remedy}",
            f"{topic}: a {other} with incompatible QoS ({policy}) is not matched, no message "
            f"passes between them: {remedy} (this {side}: {qos.text()})")


STEP_QOS = QoS("reliable", "volatile", "keep_last", 1000)
"""Per-step topics: reliable; 1000 samples cover a subscriber lagging 1000 steps (the recorder,
when a loaded machine holds it up for a second or two)."""
PH_QOS = QoS("reliable", "transient_local", "keep_last", 1000)
"""Distributor pressure: as STEP_QOS, and kept for a late joiner. Its publisher is always the
graph's distributor_valve, which sends p_h(t_0) at its start, before any reader may have matched:
the plant and the recorder request transient_local to get it."""
STATE_QOS = QoS("reliable", "transient_local", "keep_last", 1000)
"""The state of a step: as STEP_QOS, and kept for a subscriber that matches late: a reader of
either durability matches."""
COMMAND_QOS = QoS("reliable", "transient_local", "keep_last", 1000)
"""What a controller offers for its commands: as STEP_QOS; transient_local, so that a reader of
either durability matches it. A controller may offer volatile as well (any depth): the plant and
the recorder request :data:`COMMAND_READER_QOS`."""
COMMAND_READER_QOS = QoS("reliable", "volatile", "keep_last", 1000)
"""What the plant and the recorder request for the commands: volatile, which matches a
controller's publisher of either durability (an outside controller written to an earlier
contract offers volatile, depth 200). Nothing is needed from before the match: the plant starts
step 0 only once its subscriptions have matched, and the graph's controllers send their first
command only once their publisher has matched every subscription the graph shows on the topic
(:data:`HANDSHAKE`, item 1)."""
STATE_READER_QOS = QoS("reliable", "transient_local", "keep_last", 1)
"""What a controller requests for its state: the latest state, also when it matches late (the
state of step 0 sent just before). Transient_local because the state's publisher is always the
graph's plant, which offers it so."""
BOUND_READER_QOS = QoS("reliable", "transient_local", "keep_last", 10)
"""What the graph's controllers request for their state inputs: as STATE_READER_QOS, and deeper,
so that a foreign publisher's message arriving with the plant's cannot push the plant's out of
the history before it is read (the controller rejects the foreign one by its publisher)."""
CYLINDER_READER_QOS = QoS("reliable", "transient_local", "keep_last", 10)
"""What a controller requests for its cylinder pressure (publisher: always the plant): deeper
than the state's reader, so that a message of an outside publisher arriving with the plant's
cannot push the plant's out of the history before it is read (the controller drops the
outsider's by its frame_id)."""
LATCHED_QOS = QoS("reliable", "transient_local", "keep_last", 1)
"""Published once per run, each by a node of the graph (track_tribology, the plant, the
recorder), possibly before a reader has matched: late joiners get it (readers request
transient_local)."""
DIAGNOSTICS_QOS = QoS("reliable", "volatile", "keep_last", 10)
"""/diagnostics as ROS tools publish and read it (rclcpp's default profile, depth 10)."""
FINAL_ACK_TIMEOUT_S = 2.0
"""Wall time a publisher waits for every subscriber to acknowledge its final messages when they
must arrive: the plant's last step and /run/end, the replay's last messages."""


@dataclass(frozen=True)
class Topic:
    """One topic of the contract. ``name`` may hold ``{axle}`` (1..4): one topic per axle."""

    name: str
    type: str
    fields: tuple[str, ...]
    qos: QoS
    publisher: str
    subscribers: tuple[str, ...]
    stamp: str
    description: str
    reader: QoS | None = None
    """What the graph's subscribers request when it differs from ``qos``: the durability and
    reliability matter, each subscriber picks its depth."""

    @property
    def reader_qos(self) -> QoS:
        """What the graph's subscribers request: ``reader``, else ``qos``."""
        return self.reader or self.qos

    @property
    def per_axle(self) -> bool:
        return "{axle}" in self.name

    def for_axle(self, axle: int) -> str:
        """The topic name for ``axle`` (1..4)."""
        if axle not in AXLES:
            raise ValueError(f"axle must be one of {AXLES}, got {axle!r}")
        return self.name.format(axle=axle)

    def names(self) -> tuple[str, ...]:
        """Every concrete topic name (four for a per-axle topic)."""
        return tuple(self.for_axle(a) for a in AXLES) if self.per_axle else (self.name,)

    @property
    def absolute(self) -> bool:
        """Whether the name stays absolute in every namespace (``/clock``)."""
        return self.name in ABSOLUTE_TOPICS

    def endpoint(self, axle: int | None = None) -> str:
        """The name a node creates its publisher or subscription with (``axle`` for a per-axle
        topic): relative, resolved in the node's namespace, unless the topic is absolute."""
        name = self.for_axle(axle) if self.per_axle else self.name
        return name if self.absolute else name[1:]

    def resolved(self, namespace: str, axle: int | None = None) -> str:
        """The full name of the topic (of ``axle``) for a node in ``namespace``."""
        return resolve(self.for_axle(axle) if self.per_axle else self.name, namespace)


ROOT_NAMESPACE = "/"
ABSOLUTE_TOPICS = ("/clock", "/rosout", "/parameter_events", "/diagnostics")
"""Names that no namespace moves: the ROS time source, the system topics and /diagnostics
(where ROS tools look; each status names its node in full)."""
NAMESPACE_MAX_LENGTH = 245
TOPIC_MAX_LENGTH = 247
"""The longest namespace and fully qualified topic name rmw accepts."""
_NAMESPACE = re.compile(r"/|(/[A-Za-z_][A-Za-z0-9_]*)+")


def check_namespace(namespace: str) -> str:
    """``namespace`` if the graph can run in it (a valid ROS namespace in which every topic name
    is valid), else a ValueError whose one-line message says why."""
    if not isinstance(namespace, str) or not namespace.startswith("/"):
        raise ValueError(f"namespace {namespace!r} must be absolute, e.g. '/rig1'")
    if not _NAMESPACE.fullmatch(namespace):
        raise ValueError(f"namespace {namespace!r} must be '/' or '/'-separated names of "
                         "letters, digits and '_', each not starting with a digit, without a "
                         "trailing '/'")
    longest = max((resolve(n, namespace) for t in TOPICS for n in t.names()), key=len)
    if len(namespace) > NAMESPACE_MAX_LENGTH or len(longest) > TOPIC_MAX_LENGTH:
        raise ValueError(f"namespace {namespace[:30]!r}... is too long: its topic names would "
                         f"have up to {len(longest)} characters, at most {TOPIC_MAX_LENGTH} are "
                         "allowed")
    return namespace


def resolve(name: str, namespace: str) -> str:
    """The full name of the default (root-namespace) topic name ``name`` in ``namespace``:
    ``/wheelsets/slip`` in ``/rig1`` is ``/rig1/wheelsets/slip``; absolute names stay."""
    if name in ABSOLUTE_TOPICS or namespace == ROOT_NAMESPACE:
        return name
    return namespace.rstrip("/") + name


def default_name(full: str, namespace: str) -> str:
    """The default name of the contract topic whose full name in ``namespace`` is ``full``
    (the inverse of :func:`resolve`); any other name unchanged."""
    prefix = namespace.rstrip("/")
    if prefix and full.startswith(prefix + "/") and full[len(prefix):] in _NAMESPACED:
        return full[len(prefix):]
    return full


def namespace_of(names: Iterable[str]) -> str:
    """The namespace of the graph whose full topic names include ``names`` (a recording's
    topics): the one under which the most contract topics appear; ``/`` when none does. A
    ValueError when two namespaces hold equally many."""
    counts: dict[str, int] = {}
    for full in set(names):
        for name in _NAMESPACED:
            prefix = full[:-len(name)]
            if full.endswith(name) and (not prefix or _NAMESPACE.fullmatch(prefix)):
                ns = prefix or ROOT_NAMESPACE
                counts[ns] = counts.get(ns, 0) + 1
    if not counts:
        return ROOT_NAMESPACE
    most = max(counts.values())
    best = sorted(ns for ns, n in counts.items() if n == most)
    if len(best) > 1:
        raise ValueError(f"topics of the graph under several namespaces: {', '.join(best)}")
    return best[0]


def axle_topic(topic: Topic, axle: int) -> str:
    """The concrete name of a per-axle ``topic`` for ``axle`` (1..4)."""
    return topic.for_axle(axle)


_CTRL = CONTROLLER.format(axle="N")
_ALL_CONTROLLERS = "axle_controller_1..4"

CLOCK = Topic(
    "/clock", "rosgraph_msgs/msg/Clock",
    ("clock = t_k [s, ns]",),
    STEP_QOS, PLANT, ("every node (use_sim_time)", RECORDER),
    "t_k of every step k that is a multiple of the plant's clock_period (default 0.1 s)",
    "Simulation time. Not part of the handshake: rclpy's time source subscribes best effort, "
    "depth 1, and may drop samples.")

SLIP = Topic(
    "/wheelsets/slip", "sensor_msgs/msg/JointState",
    ("name[i] = 'axle1'..'axle4'", "position[i] = creepage nu = (R omega - v)/v [1]",
     "velocity[i] = angular acceleration epsilon [rad/s^2], negative while decelerating",
     "effort[i] = distributor pressure p_h(t_k) [Pa, gauge] feeding the axle's cylinder"),
    STATE_QOS, PLANT, (_ALL_CONTROLLERS, RECORDER),
    "t_k of the state; header.frame_id = the run id",
    "The state a controller acts on: true creepage and angular acceleration of each wheelset "
    "at t_k (the paper's measured signals) and the distributor pressure the plant applies in "
    "step k. Used as a stamped named vector. NaN (no valid measurement) for an axle whose speed "
    "sensor is lost (scenario section faults).")

JOINT_STATES = Topic(
    "/wheelsets/joint_states", "sensor_msgs/msg/JointState",
    ("name[i] = 'axle1'..'axle4'", "velocity[i] = wheel angular speed omega [rad/s]",
     "effort[i] = distributor pressure p_h(t_k) [Pa, gauge]", "position = [] (unused)"),
    STATE_QOS, PLANT, (_ALL_CONTROLLERS + " (reference-speed estimation)", RECORDER),
    "t_k of the state; header.frame_id = the run id",
    "Wheel speeds as a speed sensor reports them, for a controller that estimates the "
    "vehicle's reference speed from the four wheels itself. Sent only while it has a "
    "subscriber. NaN for an axle whose speed sensor is lost (scenario section faults).")

COMMAND = Topic(
    "/axle{axle}/cylinder_pressure_command", "sensor_msgs/msg/FluidPressure",
    ("fluid_pressure = commanded cylinder pressure [Pa, gauge], 0 <= p <= p_max = the larger of "
     "distributor.p_max and 3.8 bar",
     "header.frame_id = 'axleN'", "variance = 0"),
    COMMAND_QOS, _CTRL, (PLANT, RECORDER),
    "t_k of the state it answers",
    "The controller's answer to the state of step k. The plant rejects and counts a command "
    "that is not finite, negative, above p_max, for another axle (frame_id), not stamped t_k, "
    "or from another publisher than the one it bound the topic to (foreign).",
    COMMAND_READER_QOS)

CYLINDER = Topic(
    "/axle{axle}/cylinder_pressure", "sensor_msgs/msg/FluidPressure",
    ("fluid_pressure = actual cylinder pressure [Pa, gauge]", "header.frame_id = 'axleN'"),
    STATE_QOS, PLANT, ("axle_controller_N (watchdog; adhesion observer of strategy adaptive)",
                       RECORDER),
    "t_k of the state",
    "Brake-cylinder pressure of the axle at t_k, as the device's pressure transducer measures "
    "it: part of the state, sent with it before the commands of step k.")

DISTRIBUTOR_PRESSURE = Topic(
    "/distributor/pressure", "sensor_msgs/msg/FluidPressure",
    ("fluid_pressure = distributor-valve pressure p_h [Pa, gauge]",),
    PH_QOS, DISTRIBUTOR, (PLANT, RECORDER),
    "t_{k+1}, published on receipt of the brake demand of step k; t_0 at start",
    "The common pressure p_h(t) that feeds the four axle cylinders. p_h(t_{k+1}) depends on the "
    "demand up to t_k only, so it is ready before the state of step k+1; the plant passes it "
    "on to the controllers in the state (effort).")

BRAKE_DEMAND = Topic(
    "/brake_demand", "sensor_msgs/msg/FluidPressure",
    ("fluid_pressure = demanded cylinder pressure [Pa, gauge]",),
    STEP_QOS, PLANT, (DISTRIBUTOR, RECORDER),
    "t_k, right after the state (the demand does not depend on the commands); "
    "header.frame_id = the run id",
    "The driver's (scenario's) brake demand at t_k, which the distributor valve follows.")

TRIBOLOGY = Topic(
    "/track/tribology", "std_msgs/msg/Float64MultiArray",
    ("data_offset = 2; data[0] = x0 [m], data[1] = dx [m]",
     "layout.dim[0]: label 'x', size n (grid points x0 + i dx), stride n*P",
     "layout.dim[1]: label = the P parameter names, comma-separated, size P, stride P",
     "data[2 + i*P + j] = parameter j at grid point i (row-major)"),
    LATCHED_QOS, TRACK, (PLANT, RECORDER),
    "unstamped; once per run",
    "The realised random part of the tribology field p(x) along the track (the adhesion "
    "parameters of the base rail condition, drawn for the run's seed), on a uniform grid, "
    "linearly interpolated.")

PATCHES = Topic(
    "/track/patches", "std_msgs/msg/Float64MultiArray",
    ("data_offset = 0", "layout.dim[0]: label 'patch', size m, stride m*C",
     "layout.dim[1]: label 'start_m,length_m,edge_m,' + the P parameter names, size C = 3 + P, "
     "stride C",
     "data[i*C + j] = column j of patch i: start [m], length [m], edge width [m], parameters",
     "rows in the order they are laid: the scenario's fixed patches, then those drawn for the "
     "run's seed"),
    LATCHED_QOS, TRACK, (PLANT, RECORDER),
    "unstamped; once per run",
    "Every contaminated patch of the run laid over the grid: the scenario's fixed ones (the oil "
    "spot) and those its contamination process drew for the seed, exactly as the core samples "
    "them. Inside a patch the parameters blend linearly over the edge width into the patch's "
    "values, one patch after the other; with adhesion recovery the plant scales each patch's "
    "weight by the share of the contaminant the wheels have not yet cleaned off.")

ADHESION_PEAK = Topic(
    "/wheelsets/adhesion_peak", "sensor_msgs/msg/JointState",
    ("name[i] = 'axle1'..'axle4'", "position[i] = creepage at the adhesion peak nu_peak [1]",
     "velocity[i] = peak adhesion mu_peak [1]", "effort = [] (unused)"),
    STATE_QOS, PLANT, (_ALL_CONTROLLERS + " (strategies adaptive_oracle, ideal)", RECORDER),
    "t_k of the state; header.frame_id = the run id",
    "The adhesion peak of the local tribology at each wheelset, from which the adaptive_oracle "
    "strategy takes its thresholds (paper, section 3) and the ideal strategy its target: no "
    "device can measure it, so both are upper bounds. Sent only while it has a subscriber.")

DIAGNOSTIC_SCALARS = (
    ("x", "m", "vehicle position"), ("v", "m/s", "vehicle speed"),
    ("p_h", "Pa", "distributor pressure applied in step k"),
    ("stopped", "1", "1 once the vehicle has stopped"),
    ("stop_time", "s", "time of standstill, NaN before"),
    ("stop_x", "m", "position of standstill, NaN before"))
DIAGNOSTIC_PER_AXLE = (
    ("axle_x", "m", "axle position along the track"),
    ("mu_used", "1", "adhesion used (creep force / wheel load)"),
    ("wheel_load", "N", "vertical wheel load of the wheelset"),
    ("locked", "1", "1 when the wheelset is locked, else 0"),
    ("p_cmd", "Pa", "cylinder-pressure command applied in step k"),
    ("failsafe", "1", "1 when the axle brakes at p_h because its controller failed"),
)


def diagnostic_channels() -> tuple[str, ...]:
    """The ``name`` entries of :data:`DIAGNOSTICS`: scalars, then each quantity for axles 1..4."""
    return (tuple(n for n, _, _ in DIAGNOSTIC_SCALARS)
            + tuple(f"{a}.{q}" for q, _, _ in DIAGNOSTIC_PER_AXLE for a in AXLE_NAMES))


DIAGNOSTICS = Topic(
    "/plant/diagnostics", "sensor_msgs/msg/JointState",
    ("name = " + ", ".join(n for n, _, _ in DIAGNOSTIC_SCALARS)
     + ", then axleN.Q for Q in " + ", ".join(q for q, _, _ in DIAGNOSTIC_PER_AXLE)
     + " and N = 1..4",
     "position[i] = value of name[i]: " + "; ".join(
         f"{n} [{u}]" for n, u, _ in DIAGNOSTIC_SCALARS + DIAGNOSTIC_PER_AXLE),
     "velocity = [], effort = []"),
    STEP_QOS, PLANT, (RECORDER,),
    "t_k, once the step's commands are in",
    "What the controllers do not need but an analysis does: with /wheelsets/slip, "
    "/wheelsets/joint_states, /wheelsets/adhesion_peak and /axleN/cylinder_pressure it gives "
    "every column of a run's trace. Sent only while it has a subscriber.")

DIAGNOSTIC_LEVELS = ("OK", "WARN", "ERROR", "STALE")
"""``DiagnosticStatus.level`` 0..3 (an octet: ``bytes`` of length 1 in rclpy)."""
DIAGNOSTICS_PERIOD_S = 1.0
"""Default wall time between two /diagnostics reports of a node (parameter
``diagnostic_updater.period``)."""

ROS_DIAGNOSTICS = Topic(
    "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray",
    ("status[i].name = '<node name>: <task>'; hardware_id = the axle ('axleN') or the node",
     "status[i].level = " + ", ".join(f"{i} {n}" for i, n in enumerate(DIAGNOSTIC_LEVELS))
     + "; message = the state in words",
     "status[i].values = KeyValue strings, numbers in SI units or the unit in the key",
     "plant: one status per axle (controlled or fail-safe, rejects by reason, missed "
     "deadlines, command latency) and 'plant: run' (step, timing mode, real-time factor)",
     "axle_controller_N: strategy, last step answered, ignored and invalid inputs; "
     "distributor_valve, track_tribology: key figures; mcap_recorder: messages and bytes "
     "written, lag, write errors"),
    DIAGNOSTICS_QOS, "every node", (RECORDER, "diagnostic tools (rqt_robot_monitor, "
                                    "diagnostic_aggregator, Foxglove)"),
    "the publisher's ROS time (simulated on use_sim_time nodes); every "
    f"{DIAGNOSTICS_PERIOD_S:g} s of wall time and once at the node's end",
    "The health of every node in the format of ROS's diagnostic_updater, so that ROS tools "
    "show it. Many publishers share it: not part of the plant's message counts nor of the "
    "recorder's completeness check.")

SCENARIO = Topic(
    "/run/scenario", "std_msgs/msg/String",
    ("data = the run's scenario as YAML (sections run, vehicle, brake, distributor, cylinder, "
     "adhesion, track, contamination, recovery, patches, coupler, control; seed and strategy "
     "included)",),
    LATCHED_QOS, PLANT, (RECORDER,),
    "unstamped; once, before step 0",
    "The complete configuration of the run, so a recording can reproduce it.")

END_OF_RUN = Topic(
    "/run/end", "std_msgs/msg/String",
    ("data = JSON object: run_id, reason (" + ", ".join(END_REASONS) + "), steps, t_s, kpi, "
     "rejected (per axle and reason), failsafe_events, timing, published and received "
     "(messages per full topic name, in the plant's namespace; received: from the bound "
     "publishers only), foreign (the plant's foreign publishers: node -> topic -> GID -> node "
     "and messages; antislip run's report adds the other nodes'), conflict (why an "
     "aborted run did not start), realtime (scheduling of the plant), recorder_match (per "
     "command topic whose publisher cannot confirm its match with the recorder: why the "
     "recording of it rests on the recorder's side of the match), joined (what came to share "
     "the plant's topics during the run: t_s first seen, publishers; the run is degraded)",),
    LATCHED_QOS, PLANT, (DISTRIBUTOR, _ALL_CONTROLLERS, TRACK, RECORDER),
    "unstamped; once, at the end",
    "The run is over (standstill or max time); every node of the run exits on it. A node with a "
    "run id ignores (and counts) a /run/end of another run_id, and rejects one of its run from "
    "another publisher (foreign): only its own plant ends it.")

RECORDER_READY = Topic(
    "/recorder/ready", "std_msgs/msg/String",
    ("data = JSON object: full topic name (in the recorder's namespace) -> publishers its "
     "subscription has matched",),
    LATCHED_QOS, RECORDER, (PLANT, RECORDER),
    "unstamped; once, before step 0",
    "The recorder's subscription to every other topic of this table has matched each publisher "
    "of it that its node has discovered (of those whose QoS can match: an incompatible one is "
    "logged), and at least one: from now on it receives every message. A plant that expects a "
    "recorder does not start step 0 before it.")

TOPICS = (CLOCK, SLIP, JOINT_STATES, ADHESION_PEAK, COMMAND, CYLINDER, DISTRIBUTOR_PRESSURE,
          BRAKE_DEMAND, TRIBOLOGY, PATCHES, DIAGNOSTICS, SCENARIO, RECORDER_READY, END_OF_RUN,
          ROS_DIAGNOSTICS)
"""Every topic of the graph."""
_NAMESPACED = frozenset(n for t in TOPICS if not t.absolute for n in t.names())
"""The default names of every topic a namespace moves."""
SHARED_TOPICS = (ROS_DIAGNOSTICS,)
"""Topics every node publishes on: outside the plant's message counts (/run/end) and the
recorder's completeness check, since a report sent before the recorder matched its publisher
is not expected in the recording."""

STEP_RULE = (
    "A stamp identifies its step: k = stamp_ns / dt_ns with stamp_ns = sec * 10^9 + nanosec; a "
    "stamp that is not a whole multiple of dt_ns is off the grid. A command stamped for a later "
    "step than the plant's current one is future; in lock-step one for an earlier step is stale, "
    "in real time one not newer than the axle's last accepted command (a late command is held). "
    "Such commands are rejected and counted; "
    "a controller ignores a state it has already answered.")

CONFIRM_TIMEOUT_S = 0.5
"""Longest wall time a controller of the graph holds its first command until its publisher has
matched every subscription the graph shows on the topic (:data:`HANDSHAKE`, item 1): below the
plant's default command_timeout, so that a subscription that never matches costs no fail-safe."""

PLANT_STALL_S = 0.25
"""A gap in the plant's progress beyond its waits longer than this [s] is a stall of its process
(stopped, starved of CPU): 2.5 times its longest single wait (``nodes.sources.WAIT_S``)."""

HANDSHAKE = (
    "Before step 0 the plant waits until every expected participant is matched (the controllers' "
    "command publishers, the subscribers of its state and demand topics, each of its step "
    "publishers and command subscriptions matched with every peer it has discovered) and it "
    "holds the tribology grid, the patches and p_h(t_0) (the distributor sends it once it can "
    "answer step 0). When it expects a recorder, it also "
    "waits for /recorder/ready and for the recorder's subscription on each of its step topics. "
    "Every publishing node confirms the recorder's match on its own writer before a message the "
    "recorder could miss: the plant before step 0 (each step publisher matched with every "
    "subscriber it has discovered); the graph's controllers (and the CAN bridge) before their "
    "first command (held, the bridge's first state to its unit, until the command publisher has "
    "matched every subscription the graph shows on the topic that can match it, at most "
    f"{CONFIRM_TIMEOUT_S:g} s); the distributor, the track and the plant's latched "
    "topics publish transient_local, which the recorder requests there. An outside command "
    "publisher cannot confirm: the recording of its topic rests on the recorder's side of the "
    "match, as /run/end says (recorder_match). Command subscriptions request volatile and so "
    "match publishers of either durability. An endpoint that meets an incompatible QoS logs it "
    "in one line (topic, policy, what to set); a controller whose command publisher cannot match "
    "the plant's counts as not found, and its axle starts fail-safe naming that cause.",
    "Step k, lock-step: the plant, once it holds p_h(t_k) (it waits for it as for the commands; "
    "after the wall-time timeout it holds the latest p_h, and the run is degraded: p_h missing), "
    "publishes /axleN/cylinder_pressure, "
    "/wheelsets/adhesion_peak, /wheelsets/joint_states and /wheelsets/slip (both with p_h(t_k) "
    "as effort) stamped t_k, then /brake_demand stamped t_k (a topic only the recorder reads "
    "after the outputs of step k-1).",
    "Each axle controller, once it holds its inputs stamped t_k (/wheelsets/slip, or "
    "/wheelsets/joint_states when it estimates the reference speed itself; its "
    "/axleN/cylinder_pressure; /wheelsets/adhesion_peak for the adaptive_oracle and ideal "
    "strategies), "
    "publishes its command stamped t_k on "
    "/axleN/cylinder_pressure_command (reliable, of either durability). It subscribes to its "
    "inputs transient_local, so that it gets the current state even when it matches the plant "
    "after it was sent, with depth 10, so that a foreign message cannot push the plant's out of "
    "its history before it is read.",
    "The plant, once it holds a valid command stamped t_k from every axle not in fail-safe, "
    "advances to t_{k+1}; /clock and "
    "/plant/diagnostics stamped t_k follow while it waits for the "
    "commands of step k+1 (at the end, before /run/end). An axle whose command has not come "
    "within the wall-time timeout brakes at p_h (fail-safe) until a valid command from its "
    "controller arrives again. The timeout counts from when the state went out, and leaves out "
    f"the plant's own stalls (a gap of more than {PLANT_STALL_S:g} s in its progress beyond its "
    "waits: its process did not run), which the report names.",
    "The distributor valve, on /brake_demand stamped t_k, publishes p_h(t_{k+1}) stamped t_{k+1} "
    "(while the controllers answer and the plant advances).",
    "Real-time: the plant steps on a wall-clock timer at the control period, which starts at a "
    "barrier (step 0 waits, within the timeout, for p_h(t_1) and the commands of step 0; tick 1 "
    "is when they are in) and pauses for the plant's own stalls; it takes the latest p_h it "
    "holds, publishes the state and /brake_demand as in lock-step, applies the latest valid "
    "command of each axle (zero-order hold) and measures each command's age; an axle silent "
    "for longer than the timeout (since the first state it has not answered went out) goes "
    "fail-safe the same way.",
    "At standstill or max time the plant publishes /run/end with the run id and exits; "
    "the other nodes of the run exit on it.",
    "Run identity and source binding: every node gets the run id (parameter run_id). The plant "
    "stamps it as header.frame_id of the state and of /brake_demand; a controller answers, and "
    "the distributor follows, only messages of its run. At the end of discovery the plant "
    "refuses to start (reason aborted, with the conflict) when another publisher shares one of "
    "its own topics, or a command topic or /distributor/pressure has more than one publisher. "
    "Every input is bound to one publisher, by the GID each message carries (MessageInfo): the "
    "plant binds each command topic and /distributor/pressure at step 0 to the one publisher it "
    "matched; each other input of a node (the state topics, /brake_demand, /run/end, the "
    "recorder's /run/end and /run/scenario, the plant's /track/tribology, /track/patches and "
    "/recorder/ready) is bound to the publisher whose first message it gets from the node this "
    "table names as the topic's publisher (its name in the node's namespace, from the graph). "
    "A message of any other publisher is rejected (foreign), counted and named (node and "
    "GID) and makes the run degraded; a /run/end of this run from another publisher ends "
    "nothing, one of another run is ignored. A second publisher on a command topic puts that "
    "axle in fail-safe, with an event naming it, until it has left the graph; a rejoining "
    "controller is bound once the old publisher has left.",
)


def _qos_cell(t: Topic) -> str:
    if t.reader is None:
        return t.qos.text()
    return (f"{t.qos.text()}<br>subscribers request {t.reader.reliability}, "
            f"{t.reader.durability}: publishers may offer either durability")


def markdown_table() -> str:
    """The interface table of the manual, rendered from :data:`TOPICS`."""
    rows = ["| Topic | Type | Fields and units | QoS | Publisher | Subscribers | Stamp |",
            "|---|---|---|---|---|---|---|"]
    for t in TOPICS:
        name = t.name.replace("{axle}", "N")
        rows.append("| " + " | ".join((
            f"`{name}`", f"`{t.type}`", "<br>".join(t.fields), _qos_cell(t), t.publisher,
            ", ".join(t.subscribers), t.stamp)).replace("\n", " ") + " |")
    return "\n".join(rows) + "\n"


def markdown_handshake() -> str:
    """The handshake and the step rule as a Markdown list."""
    return "".join(f"{i}. {s}\n" for i, s in enumerate(HANDSHAKE, 1)) + "\n" + STEP_RULE + "\n"


def markdown_settings() -> str:
    """The plant's run settings as a Markdown table."""
    rows = ["| Parameter | Default | Range | Meaning |", "|---|---|---|---|",
            f"| `timing_mode` | `{LOCKSTEP}` | {', '.join(TIMING_MODES)} | "
            "lock-step or wall-clock pacing |"]
    rows += [f"| `{name}` | {s.default:g} {s.unit} | [{s.lo:g}, {s.hi:g}] {s.unit} | "
             f"{s.description} |" for name, s in PLANT_SETTINGS.items()]
    return "\n".join(rows) + "\n"


README_SECTIONS = {"interface": markdown_table, "handshake": markdown_handshake,
                   "settings": markdown_settings}
"""The manual's sections rendered from this module (doc/reference/contract.md), between
``<!-- NAME:begin/end -->`` markers."""


def render_sections(text: str, sections: Mapping[str, Callable[[], str]]) -> str:
    """``text`` with every section of ``sections`` (name -> its renderer) that it marks between
    ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->`` rendered afresh."""
    for name, render in sections.items():
        begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
        if begin in text and end in text:
            head, rest = text.split(begin, 1)
            text = head + begin + "\n" + render() + end + rest.split(end, 1)[1]
    return text


def render_readme(text: str) -> str:
    """``text`` with every section of :data:`README_SECTIONS` it marks rendered afresh."""
    return render_sections(text, README_SECTIONS)


if __name__ == "__main__":
    import sys
    from pathlib import Path

    if len(sys.argv) != 2:
        sys.exit("usage: python -m msg_defs.contract FILE.md  (renders its contract sections)")
    readme = Path(sys.argv[1])
    readme.write_text(render_readme(readme.read_text(encoding="utf-8")), encoding="utf-8")
