"""``can_bridge``: the axle controllers of a wheel-slide protection unit on a CAN bus.

It serves the axles of its parameter ``axles`` (e.g. ``[2]``, run the graph with
``antislip run --external-controller 2``) for a unit on the bus ``interface``/``channel`` (any
interface python-can supports: ``socketcan``/``can0`` on a rig, ``virtual`` in the tests). The
frames are those of ``antislip_ros/can/antislip.dbc`` (doc/guide/can.md):

- on each /wheelsets/slip stamped t_k it sends ``WSP_State_AxleN`` of each of its axles
  (creepage, angular acceleration, p_h(t_k), StepCounter k mod 256); on each
  /wheelsets/joint_states ``WSP_Speed_AxleN`` (wheel speed) likewise;
- on a ``WSP_Command_AxleN`` whose length, checksum and values are right, whose Fault bit is
  clear and whose StepCounter is that of the axle's newest state not answered yet, it publishes
  the cylinder pressure on /axleN/cylinder_pressure_command stamped t_k of that state,
  frame_id 'axleN'. Every other command frame is rejected: counted per axle and reason
  (``antislip_ros.can.frames.REJECT_REASONS``), logged (throttled), never forwarded. A rejected
  frame does not consume the state: a valid answer may still come.

A unit that does not answer (or answers only with rejected frames) is not covered up: the plant's
``command_timeout`` sends the axle fail-safe, as for any silent controller. A command inside the
DBC's range (0..6 bar) but above the plant's p_max is forwarded, and the plant rejects it
(``over_range``). The counts are in the log line the bridge writes when it ends (on /run/end).

Needs the ``can`` extra: ``pip install 'antislip_ros[can]'`` (python-can, cantools).
"""
from __future__ import annotations

import sys
import threading

from rcl_interfaces.msg import ParameterType

from msg_defs import contract, convert

from . import cdr
from .common import GraphNode, StepOutput, descriptor, exit_process, message_class, run_node
from .scenario_params import declare_scenario

NAME = contract.CAN_BRIDGE
RECEIVE_POLL_S = 0.1
"""Wall time the receive thread waits for a frame before it looks whether it is to stop."""
SPEED_READER_QOS = contract.QoS("reliable", "volatile", "keep_last", 200)
"""How the bridge reads /wheelsets/joint_states: every wheel speed in turn (a unit that estimates
its reference speed needs each sample), none from before it matched. The state itself is read
with the contract's ``STATE_READER_QOS``: only the newest one is to be answered."""
MISSING_EXTRA = ("can_bridge needs python-can and cantools (the 'can' extra): "
                 "pip install 'antislip_ros[can]'")


def _string(node, name: str, default: str, text: str) -> str:
    return node.declare_parameter(name, default, descriptor(
        text, kind=ParameterType.PARAMETER_STRING)).value


class CanBridge(GraphNode):
    def __init__(self, **kwargs):
        import can  # python-can; imported here, so that the package works without it

        from ..can import frames
        super().__init__(NAME, **kwargs)
        self.bus = None  # until it is open
        self.receiver = None  # the thread that reads the bus, once it runs
        self.stop = threading.Event()
        self.frames = frames
        d = descriptor("axles (1..4) this bridge serves for the unit on the bus",
                       kind=ParameterType.PARAMETER_INTEGER_ARRAY)
        axles = [int(a) for a in self.declare_parameter("axles", [2], d).value]
        if not axles or len(set(axles)) != len(axles) or not set(axles) <= set(contract.AXLES):
            raise ValueError(f"axles: {axles} must be distinct axles of {contract.AXLES}")
        self.axles = tuple(sorted(axles))
        interface = _string(self, "interface", "socketcan",
                            "python-can interface: socketcan, virtual, pcan, kvaser, ...")
        channel = _string(self, "channel", "can0", "python-can channel, e.g. can0")
        bitrate = self.declare_parameter("bitrate", 500000, descriptor(
            "bit rate [bit/s] for interfaces that set it (socketcan takes it from "
            "'ip link set')", kind=ParameterType.PARAMETER_INTEGER, lo=10000, hi=1000000)).value
        dbc_file = _string(self, "dbc_file", "",
                           "DBC file of the frames; '' = the shipped antislip.dbc")
        scenario = declare_scenario(self, ("run.dt",))
        self.dt_ns = convert.dt_to_ns(scenario.run["dt"])
        self.codec = frames.Codec(dbc_file or None)
        self.command_ids = {self.codec.frame_id(frames.COMMAND, a): a for a in self.axles}

        self.lock = threading.Lock()
        self.pending: dict[int, tuple[int, int]] = {}
        """axle -> (StepCounter, stamp [ns]) of its newest state not answered yet."""
        self.last_state_ns = -1
        self.last_speed_ns = -1
        self.sent = {a: 0 for a in self.axles}
        self.speeds_sent = 0
        self.forwarded = {a: 0 for a in self.axles}
        self.unanswered = {a: 0 for a in self.axles}
        self.rejected: dict[int, dict[str, int]] = {a: {} for a in self.axles}
        self.status = {a: {"Reducing": 0, "FailSafe": 0} for a in self.axles}
        self.problems: dict[str, int] = {}
        """Bus errors and unusable states: reason -> count."""
        self.outputs = {}
        for axle in self.axles:
            msg = message_class(contract.COMMAND)()
            msg.header.frame_id = contract.AXLE_NAMES[axle - 1]
            self.outputs[axle] = StepOutput(self, contract.COMMAND, msg, axle)
        self.Message = can.Message
        self.CanError = can.CanError
        try:
            self.bus = can.Bus(interface=interface, channel=channel, bitrate=bitrate,
                               can_filters=[{"can_id": i, "can_mask": 0x7FF, "extended": False}
                                            for i in self.command_ids])
        except (can.CanError, OSError, ImportError, ValueError, TypeError) as exc:
            raise ValueError(f"cannot open CAN interface {interface!r} channel {channel!r}: "
                             f"{exc}") from None
        self.subscribe_bound(contract.SLIP, self._on_slip, raw=True,
                             qos=contract.STATE_READER_QOS)
        self.subscribe_bound(contract.JOINT_STATES, self._on_speeds, raw=True,
                             qos=SPEED_READER_QOS)
        self.receiver = threading.Thread(target=self._receive, name="can_receive", daemon=True)
        self.receiver.start()
        self.get_logger().info(
            f"serving axle(s) {', '.join(map(str, self.axles))} on {interface} {channel} "
            f"with {self.codec.path.name}")

    # -- states to the unit -----------------------------------------------------------------

    def _read(self, data: bytes, what: str):
        """The state message, or None (counted and logged) when it cannot be read."""
        try:
            return cdr.read_vector(data)
        except ValueError as exc:
            self._problem(f"unreadable {what}", str(exc))
            return None

    def _step(self, t_ns: int) -> int:
        step, rest = divmod(t_ns, self.dt_ns)
        if rest:
            self._problem("off-grid state", f"stamp {t_ns} ns is not a multiple of run.dt = "
                                             f"{self.dt_ns} ns (is run.dt the plant's?)")
        return step

    def _on_slip(self, data: bytes) -> None:
        waiting = next((o for o in self.outputs.values() if not o.confirmed()), None)
        if waiting is not None:  # the recorder is to get the first command (HANDSHAKE)
            self.when_confirmed(waiting, lambda: self._on_slip(data))
            return
        msg = self._read(data, contract.SLIP.name)
        if msg is None or msg.stamp_ns <= self.last_state_ns:
            return  # unreadable, or a state already sent
        self.last_state_ns = t_ns = msg.stamp_ns
        counter = self.frames.counter_of(self._step(t_ns))
        for axle in self.axles:
            nu, eps, p_h = (_entry(msg, f, axle) for f in ("position", "velocity", "effort"))
            payload = self.codec.encode_state(axle, counter, nu, eps, p_h)
            with self.lock:
                if axle in self.pending:
                    self.unanswered[axle] += 1
                self.pending[axle] = (counter, t_ns)
            if self._send(self.codec.frame_id(self.frames.STATE, axle), payload):
                self.sent[axle] += 1

    def _on_speeds(self, data: bytes) -> None:
        msg = self._read(data, contract.JOINT_STATES.name)
        if msg is None or msg.stamp_ns <= self.last_speed_ns:
            return
        self.last_speed_ns = msg.stamp_ns
        counter = self.frames.counter_of(self._step(msg.stamp_ns))
        for axle in self.axles:
            payload = self.codec.encode_speed(axle, counter, _entry(msg, "velocity", axle))
            if self._send(self.codec.frame_id(self.frames.SPEED, axle), payload):
                self.speeds_sent += 1

    def _send(self, frame_id: int, payload: bytes) -> bool:
        try:
            self.bus.send(self.Message(arbitration_id=frame_id, data=payload,
                                       is_extended_id=False))
        except self.CanError as exc:
            self._problem("send error", str(exc))
            return False
        return True

    # -- commands from the unit -------------------------------------------------------------

    def _receive(self) -> None:
        while not self.stop.is_set():
            try:
                frame = self.bus.recv(timeout=RECEIVE_POLL_S)
            except self.CanError as exc:
                self._problem("receive error", str(exc))
                self.stop.wait(RECEIVE_POLL_S)
                continue
            if frame is not None:
                self.on_frame(frame.arbitration_id, bytes(frame.data), frame.is_extended_id
                              or frame.is_remote_frame or frame.is_error_frame)

    def on_frame(self, frame_id: int, data: bytes, other: bool = False) -> None:
        """A frame from the bus: forward it when it is a valid command of one of the axles."""
        axle = self.command_ids.get(frame_id)
        if axle is None or other:
            return  # another node's traffic
        try:
            command = self.codec.decode_command(axle, data)
        except self.frames.FrameError as exc:
            self._reject(axle, exc.reason, str(exc))
            return
        if command.fault:
            self._reject(axle, "unit_fault", f"Fault bit set (StepCounter {command.counter})")
            return
        with self.lock:
            counter, t_ns = self.pending.get(axle, (None, None))
            if command.counter != counter:
                stale = True
            else:
                stale = False
                del self.pending[axle]
        if stale:
            self._reject(axle, "stale_counter", f"StepCounter {command.counter}, the newest "
                         f"unanswered state has {counter}")
            return
        self.status[axle]["Reducing"] += command.reducing
        self.status[axle]["FailSafe"] += command.failsafe
        out = self.outputs[axle]
        out.view("fluid_pressure")[0] = command.pressure
        out.set_stamp(t_ns)
        out.send()
        self.forwarded[axle] += 1

    # -- counts -----------------------------------------------------------------------------

    def _reject(self, axle: int, reason: str, detail: str) -> None:
        with self.lock:
            counts = self.rejected[axle]
            counts[reason] = counts.get(reason, 0) + 1
            n = counts[reason]
        self.get_logger().warning(f"axle {axle}: command frame rejected: {detail} ({n} {reason} "
                                  "so far)", throttle_duration_sec=1.0)

    def _problem(self, what: str, detail: str) -> None:
        with self.lock:
            self.problems[what] = self.problems.get(what, 0) + 1
            n = self.problems[what]
        self.get_logger().warning(f"{what}: {detail} ({n} so far)", throttle_duration_sec=1.0)

    def summary(self) -> dict:
        """What the bridge did, per axle: states sent, commands forwarded, states left
        unanswered, rejected command frames by reason, status bits seen; and its problems."""
        with self.lock:
            unanswered = {a: self.unanswered[a] + (a in self.pending) for a in self.axles}
            return {"axles": {contract.AXLE_NAMES[a - 1]: {
                        "states_sent": self.sent[a], "forwarded": self.forwarded[a],
                        "unanswered": unanswered[a], "rejected": dict(self.rejected[a]),
                        "status": dict(self.status[a])} for a in self.axles},
                    "speeds_sent": self.speeds_sent, "problems": dict(self.problems)}

    def summary_line(self) -> str:
        s = self.summary()
        parts = []
        for name, a in s["axles"].items():
            rejected = ", ".join(f"{r} {n}" for r, n in sorted(a["rejected"].items())) or "none"
            status = ", ".join(f"{bit} {n}" for bit, n in a["status"].items())
            parts.append(f"{name}: {a['states_sent']} states sent, {a['forwarded']} commands "
                         f"forwarded ({status}), {a['unanswered']} unanswered, "
                         f"rejected: {rejected}")
        if s["problems"]:
            parts.append("problems: " + ", ".join(f"{w} {n}" for w, n in s["problems"].items()))
        return "; ".join(parts)

    def destroy_node(self):
        """Stop reading the bus, log what the bridge did, close the bus, destroy the node."""
        self.stop.set()
        if self.receiver is not None:
            self.receiver.join(timeout=5 * RECEIVE_POLL_S)
            self.get_logger().info(f"end: {self.summary_line()}")
            self.receiver = None
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None
        return super().destroy_node()


def _entry(msg, field: str, axle: int) -> float:
    """``field`` of ``axle`` in a state read with :func:`cdr.read_vector`; NaN when absent."""
    name = contract.AXLE_NAMES[axle - 1]
    values = getattr(msg, field)
    try:
        i = msg.name.index(name)
        return float(values[i]) if len(values) == len(msg.name) else float("nan")
    except (ValueError, IndexError):
        return float("nan")


def main(args=None) -> None:
    try:
        import can  # noqa: F401
        import cantools  # noqa: F401
    except ImportError:
        print(f"{NAME}: error: {MISSING_EXTRA}", file=sys.stderr)
        sys.exit(2)
    exit_process(run_node(CanBridge, args))


if __name__ == "__main__":
    main()
