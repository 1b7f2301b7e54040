"""Stops the physics tests compare with closed forms."""
from __future__ import annotations

import numpy as np

from antislip_ros.core.tribology import realise
from antislip_ros.core.vehicle import Coach


def full_pressure_stop(s) -> Coach:
    """The coach of scenario ``s`` (seed 1) stopped with every cylinder at the distributor's
    ``p_max`` from the start, stepped by 0.01 s."""
    coach = Coach(s, realise(s.track, s.patches, [1]), [1])
    p_max = s.distributor["p_max"]
    coach.cylinders.p[:] = p_max
    command, p_h = np.full((1, 4), p_max), np.full(1, p_max)
    while not coach.stopped.all():
        coach.advance(command, p_h, 0.01)
    return coach
