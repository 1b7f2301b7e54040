"""Adhesion recovery: the energy the wheels dissipate in the contact cleans the rail.

After Allotta, Meli, Ridolfi and Rindi (Tribology International 69 (2014) 128-140) and Meli,
Ridolfi and Rindi (Meccanica 49 (2014) 919-937): large sliding on a contaminated rail dissipates
much energy in the contact, which removes the contaminant, so that adhesion recovers and the
trailing wheelsets find better adhesion than the leading ones. Their equations and constants could
not be verified here (only the abstracts were available), so the form below is this model's own,
in their spirit: the rail remembers, per cell of ``cell_m`` and per wheelset, the creep energy per
metre of rail that the wheelset has dissipated over it, ``|F_creep * (v - R*omega)| * h`` per
substep. At a wheelset the energy ``E`` of the wheelsets ahead of it (that have passed there
before; a wheel's contact always meets rail it has not yet cleaned itself) counts, and the
contaminated patches there act with their weight times

    remaining(E) = 1 - max_cleaned * (1 - exp(-E / cleaning_energy))

(the base rail condition under them is not changed). A locked wheel sliding on oil dissipates
its sliding creep force per metre, about 3 kJ/m; a wheel the device holds near the adhesion peak
dissipates |creepage| times that, a few hundred J/m (on the oily section, seed 1: 12.4 kJ/m from
four locked wheels, 1.1 kJ/m from four wheels under the root strategy).
"""
from __future__ import annotations

import numpy as np

from .kernel import jit
from .params import Spec

RECOVERY_SPECS = {
    "enabled": Spec("1", 0, 0, 1,
                    "off by default: the paper's model has none, and the paper's scenarios keep "
                    "their results; random_contamination and low_adhesion_test switch it on",
                    "1: the dissipated energy cleans the rail (adhesion recovery), 0: no recovery",
                    integer=True),
    "cleaning_energy": Spec("J/m", 20000.0, 1.0, 1.0e6,
                            "typical (not verified): one locked wheel sliding on oil (about "
                            "3 kJ/m) removes 4 % of the oil, raising the next axle's peak "
                            "adhesion from 0.055 to about 0.075; three of them about 0.1",
                            "creep energy per metre of rail that removes 1 - 1/e of the "
                            "removable contaminant"),
    "max_cleaned": Spec("1", 0.3, 0.0, 1.0,
                        "typical (not verified): sliding does not restore dry rail; at most "
                        "about wet-rail adhesion on an oily rail",
                        "share of the contaminant that dissipated energy can remove"),
    "cell_m": Spec("m", 0.25, 0.01, 5.0,
                   "about two substeps of travel at 80 km/h, far below a patch length",
                   "length of the rail cells that accumulate the dissipated energy"),
}


class RailCleaning:
    """The creep energy per metre dissipated on the rail, per run, wheelset and cell, and the
    share of the contaminant it leaves for the wheelsets behind (:meth:`remaining`)."""

    def __init__(self, recovery: dict, track: dict, n_runs: int, n_axles: int = 4):
        self.x0 = track["start_m"]
        self.cell = recovery["cell_m"]
        self.scale = recovery["cleaning_energy"]
        self.max_cleaned = recovery["max_cleaned"]
        n = int(np.floor((track["end_m"] - self.x0) / self.cell)) + 1
        self.energy = np.zeros((n_runs, n_axles, n))
        """Creep energy each wheelset (index 0 leads) dissipated over each cell [J/m],
        (runs, axles, cells)."""

    def remaining(self, x):
        """Share of the contaminant the wheelsets ahead have left at each wheelset's position
        ``x`` (runs, axles): 1 for the leading one and on rail no wheel has slid over."""
        out = np.empty(x.shape)
        for r in range(x.shape[0]):
            for a in range(x.shape[1]):
                out[r, a] = remaining_at(self.energy, r, a, x[r, a], self.x0, self.cell,
                                         self.scale, self.max_cleaned)
        return out


@jit
def cell_index(x, x0, cell, n):
    """The cell of position ``x`` [m] on a grid of ``n`` cells; outside the track the end cell."""
    return int(min(max(np.floor((x - x0) / cell), 0.0), n - 1.0))


@jit
def remaining_at(energy, r, axle, x, x0, cell, scale, max_cleaned):
    """Share of the contaminant left at ``x`` for wheelset ``axle`` of run ``r`` by the
    wheelsets ahead of it, from ``energy`` (runs, axles, cells) [J/m] (the kernel; a fixed order
    of addition); a single row serves every run."""
    c = cell_index(x, x0, cell, energy.shape[2])
    row = r if energy.shape[0] > 1 else 0
    e = 0.0
    for b in range(axle):
        e = e + energy[row, b, c]
    return 1.0 - max_cleaned * -np.expm1(-e / scale)


@jit
def deposit_at(energy, r, axle, x, x0, cell, creep_energy):
    """Add the creep energy [J] wheelset ``axle`` of run ``r`` dissipated at ``x`` to
    ``energy`` (a single row serves every run)."""
    c = cell_index(x, x0, cell, energy.shape[2])
    energy[r if energy.shape[0] > 1 else 0, axle, c] += creep_energy / cell
