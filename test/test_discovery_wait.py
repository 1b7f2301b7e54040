"""The plant's wait before step 0 (:mod:`antislip_ros.nodes.plant.discovery`): for the graph's own
inputs up to ``discovery_timeout``, for a controller up to ``controller_timeout``."""
from __future__ import annotations

import re
import time

from antislip_ros.nodes.plant.discovery import Discovery, Missing, Phase


class _Log:
    def __init__(self):
        self.lines = []

    def error(self, text):
        self.lines.append(text)


class _Node:
    def __init__(self):
        self.log = _Log()

    def get_logger(self):
        return self.log


class _Scripted(Discovery):
    """A discovery whose p_h(t_0) comes ``p_h_after`` s after the start (never: None) and whose
    controller of axle 4 never comes."""

    def __init__(self, p_h_after):
        super().__init__(_Node(), None, None, None, {}, wait_recorder=False)
        self.start = time.monotonic()
        self.p_h_after = p_h_after

    def missing(self) -> Missing:
        out = Missing(controllers=[4])
        if self.p_h_after is None or time.monotonic() - self.start < self.p_h_after:
            out.essential.append("p_h(t_0)")
        return out


def _run(discovery, timeout, controller_timeout):
    start = time.monotonic()
    missing = discovery.run(lambda s: time.sleep(min(s, 0.01)), timeout, controller_timeout, 0.0)
    return missing, time.monotonic() - start


def test_a_late_distributor_is_waited_for_beyond_the_controller_timeout():
    discovery = _Scripted(p_h_after=0.6)
    missing, waited = _run(discovery, timeout=5.0, controller_timeout=0.2)
    assert discovery.phase is Phase.READY and not missing.essential
    assert missing.controllers == [4]
    assert 0.6 <= waited < 3.0  # not ended at the controller timeout, nor at 5 s
    (line,) = discovery.node.log.lines
    said = re.fullmatch(r"after ([0-9.]+) s still missing: the controller of axle 4; its axle "
                        r"starts fail-safe", line)
    assert said and 0.59 <= float(said[1]) <= waited + 0.01, line  # the plant's own clock


def test_a_missing_controller_costs_the_controller_timeout_only():
    discovery = _Scripted(p_h_after=0.0)
    missing, waited = _run(discovery, timeout=5.0, controller_timeout=0.4)
    assert discovery.phase is Phase.READY and missing.controllers == [4]
    assert 0.4 <= waited < 3.0


def test_without_the_graphs_own_inputs_the_run_aborts_at_the_discovery_timeout():
    discovery = _Scripted(p_h_after=None)
    missing, waited = _run(discovery, timeout=0.5, controller_timeout=0.1)
    assert discovery.phase is Phase.ABORTED and missing.essential == ["p_h(t_0)"]
    assert 0.5 <= waited < 3.0


def test_the_controller_wait_is_at_most_the_discovery_timeout():
    discovery = _Scripted(p_h_after=0.0)
    _, waited = _run(discovery, timeout=0.3, controller_timeout=60.0)
    assert 0.3 <= waited < 3.0
