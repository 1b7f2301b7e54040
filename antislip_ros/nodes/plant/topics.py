"""What the plant publishes each step, from prebuilt CDR templates (:class:`..common.StepOutput`).

The state (the cylinder pressures, the adhesion peak, /wheelsets/joint_states and
/wheelsets/slip with p_h(t_k) as effort) goes out first, then the brake demand; /clock and
/plant/diagnostics of step k follow while the controllers answer step k+1. A topic only the
recorder reads is sent after the topics a controller waits for; /wheelsets/joint_states,
/wheelsets/adhesion_peak and /plant/diagnostics go out only while somebody subscribes (the
recorder's subscriptions are matched before step 0), so a run nobody records does not pay for them.
"""
from __future__ import annotations

from msg_defs import contract, convert

from ..common import StepOutput, message_class


def _vector(names, fields, frame_id: str = ""):
    """A JointState used as named vector: ``names``, zeros in ``fields``, the others empty."""
    msg = message_class(contract.SLIP)()
    msg.header.frame_id = frame_id
    msg.name = list(names)
    for field in fields:
        setattr(msg, field, [0.0] * len(names))
    return msg


def _pressure(frame_id: str = ""):
    msg = message_class(contract.CYLINDER)()
    msg.header.frame_id = frame_id
    return msg


class PlantTopics:
    """The plant's step publishers; numbers are taken from run 0 of a batch observation. The
    state and the demand carry the node's run id as ``header.frame_id``."""

    def __init__(self, node, clock_every: int):
        names = contract.AXLE_NAMES
        run = node.run_id
        self.clock_every = clock_every
        self.slip = StepOutput(node, contract.SLIP,
                               _vector(names, ("position", "velocity", "effort"), run))
        self.joint = StepOutput(node, contract.JOINT_STATES,
                                _vector(names, ("velocity", "effort"), run))
        self.peak = StepOutput(node, contract.ADHESION_PEAK,
                               _vector(names, ("position", "velocity"), run))
        self.clock = StepOutput(node, contract.CLOCK, message_class(contract.CLOCK)())
        self.demand = StepOutput(node, contract.BRAKE_DEMAND, _pressure(run))
        self.cylinders = [StepOutput(node, contract.CYLINDER, _pressure(n), a)
                          for a, n in zip(contract.AXLES, names, strict=True)]
        self.diagnostics = StepOutput(node, contract.DIAGNOSTICS,
                                      _vector(contract.diagnostic_channels(), ("position",)))
        self.outputs = [self.slip, self.joint, self.peak, self.clock, self.demand,
                        *self.cylinders, self.diagnostics]
        self.recorder_readers: dict[str, int] = {}
        """Per output: how many of its subscriptions before step 0 were the recorder's."""
        self._late: list[StepOutput] = []

    def read_by_others(self, out: StepOutput) -> bool:
        """Whether ``out`` has a subscriber besides the recorder (a controller may wait for it)."""
        return out.pub.get_subscription_count() > self.recorder_readers.get(out.name, 0)

    def send_state(self, t_ns: int, obs, p_h, with_peak: bool, withheld=None) -> None:
        """The cylinder pressures (not those of the axles ``withheld`` marks: their units do not
        answer without theirs), the adhesion peak (``with_peak``), /wheelsets/joint_states
        where a controller may wait for it, and /wheelsets/slip last: each controller's last input
        is one of the topics it shares with the others, so that none of them computes (and takes
        a core from the plant) before the plant has sent the whole state. The others go out with
        :meth:`send_late`. ``p_h`` [Pa]: one, or one per axle (a late state)."""
        for i, out in enumerate(self.cylinders):
            if withheld is not None and withheld[i]:
                continue
            out.set_stamp(t_ns)
            out.view("fluid_pressure")[0] = obs.p_cyl[0, i]
            out.send()
        self._late = []
        if with_peak:
            self._set_peak(t_ns, obs)
            self.peak.send()
        else:
            self._late.append(self.peak)
        for out, fields, values in ((self.joint, ("velocity", "effort"), (obs.omega[0], p_h)),
                                    (self.slip, ("position", "velocity", "effort"),
                                     (obs.creepage[0], obs.ang_acc[0], p_h))):
            out.set_stamp(t_ns)
            for field, value in zip(fields, values, strict=True):
                out.view(field)[:] = value
        if self.read_by_others(self.joint):
            self.joint.send()
        else:
            self._late.append(self.joint)
        self.slip.send()

    def send_late(self, t_ns: int, obs) -> None:
        """What :meth:`send_state` held back and somebody reads (none: nothing to send); ``obs``
        now holds the adhesion peak."""
        for out in self._late:
            if _read(out):
                if out is self.peak:
                    self._set_peak(t_ns, obs)
                out.send()

    def _set_peak(self, t_ns: int, obs) -> None:
        self.peak.set_stamp(t_ns)
        self.peak.view("position")[:] = obs.nu_peak[0]
        self.peak.view("velocity")[:] = obs.mu_peak[0]

    def send_demand(self, t_ns: int, demand_pa: float) -> None:
        self.demand.set_stamp(t_ns)
        self.demand.view("fluid_pressure")[0] = demand_pa
        self.demand.send()

    def send_outputs(self, k: int, t_ns: int, obs, command, p_h: float, failsafe) -> None:
        """/clock (every ``clock_every`` steps) and the diagnostics of step k, if somebody
        reads them."""
        if k % self.clock_every == 0:
            self.clock.set_stamp(t_ns)
            self.clock.send()
        if not _read(self.diagnostics):
            return
        self.diagnostics.set_stamp(t_ns)
        self.diagnostics.view("position")[:] = convert.diagnostics_values(
            {"x": obs.x[0], "v": obs.v[0], "p_h": p_h, "stopped": float(obs.stopped[0]),
             "stop_time": obs.stop_time[0], "stop_x": obs.stop_x[0]},
            {"axle_x": obs.axle_x[0], "mu_used": obs.mu_used[0], "wheel_load": obs.wheel_load[0],
             "locked": obs.locked[0], "p_cmd": command, "failsafe": failsafe})
        self.diagnostics.send()

    def published(self) -> dict[str, int]:
        return {out.name: out.sent for out in self.outputs}


def _read(out: StepOutput) -> bool:
    """Whether ``out`` has a subscriber (the recorder's subscriptions match before step 0)."""
    return out.pub.get_subscription_count() > 0
