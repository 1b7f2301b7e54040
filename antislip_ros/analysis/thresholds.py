"""``antislip thresholds``: the default creepage thresholds derived from the model's creep curves.

For the default coach (nominal axle load, contact stiffness) the adhesion peak of Polach's creep
curve (:func:`~antislip_ros.core.adhesion.peak_creepage`) is found per speed over 3-22 m/s, on
dry rail (the track's base parameters) and on the oil patch (the patch defaults). A strategy
should act at or just beyond the contaminated-rail peak at every speed: ``NU_MARGIN`` times the
deepest oil peak, rounded outward to 0.005, is the ``nu_0`` of the feedback strategies and the
``nu_1`` of the tact strategies (``strategies.NU_ACT``); the adaptive ones act at ``k_nu`` times
the local peak within ``nu_0_min..nu_0_max``.
"""
from __future__ import annotations

import json
import math

import numpy as np

from ..core import strategies
from ..core.adhesion import CONTACT_SPECS, P_NAMES, peak_creepage
from ..core.scenario import PATCH_SPECS, TRACK_SPECS

SPEEDS = np.arange(3.0, 22.5, 1.0)
"""Speeds [m/s] of the derivation: 3-22 m/s, every 1 m/s."""
ROUNDING = 0.005
"""Thresholds are rounded outward (deeper) to this creepage."""


def rails() -> dict[str, np.ndarray]:
    """The tribology vectors of dry rail and of the default oil patch."""
    return {"dry": np.array([TRACK_SPECS[f"base_{k}"].default for k in P_NAMES]),
            "oil": np.array([PATCH_SPECS[k].default for k in P_NAMES])}


def peaks(speeds=SPEEDS) -> dict[str, dict[str, list]]:
    """Per rail: the peak creepage ``nu_peak`` and adhesion ``mu_peak`` at each speed."""
    out = {}
    for rail, p in rails().items():
        mu, nu = peak_creepage(speeds, strategies.NOMINAL_AXLE_LOAD, p,
                               CONTACT_SPECS["contact_stiffness_N"].default)
        out[rail] = {"nu_peak": nu.tolist(), "mu_peak": mu.tolist()}
    return out


def outward(x: float) -> float:
    """Negative ``x`` rounded away from zero to ``ROUNDING``."""
    return -math.ceil(round(-x / ROUNDING, 6)) * ROUNDING


def inward(x: float) -> float:
    """Negative ``x`` rounded toward zero to ``ROUNDING``."""
    return -math.floor(round(-x / ROUNDING, 6)) * ROUNDING


def derivation(speeds=SPEEDS) -> dict:
    """The peaks per speed and the thresholds derived from them, beside the defaults in use."""
    table = peaks(speeds)
    oil = np.asarray(table["oil"]["nu_peak"])
    derived = {"nu_act": outward(strategies.NU_MARGIN * oil.min()),
               "nu_shallow": inward(oil.max())}
    in_use = {"nu_act": strategies.NU_ACT, "nu_shallow": strategies.NU_SHALLOW}
    per_strategy = {}
    for name in strategies.STRATEGIES:
        record = strategies.strategy(name)
        q = strategies.default_q(name)
        if "k_target" in q:
            per_strategy[name] = {"nu_target": f"{q['k_target']:g} x nu_peak"}
        elif record.needs_peak or record.observes:
            per_strategy[name] = {"nu_0": f"{q['k_nu']:g} x nu_peak in "
                                          f"[{q['nu_0_min']:g}, {q['nu_0_max']:g}]"}
        else:
            per_strategy[name] = record.thresholds(q)
    return {"speeds_m_s": list(map(float, speeds)), "peaks": table, "margin": strategies.NU_MARGIN,
            "derived": derived, "in_use": in_use, "strategies": per_strategy}


def add_thresholds_arguments(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the derivation as JSON")


def run_thresholds(args) -> int:
    d = derivation()
    if args.json:
        print(json.dumps(d))
        return 0
    print("adhesion peak of the creep curve (default coach, nominal axle load)")
    print(f"{'v [m/s]':>8}  {'dry nu_peak':>11}  {'dry mu_peak':>11}  {'oil nu_peak':>11}  "
          f"{'oil mu_peak':>11}")
    dry, oil = d["peaks"]["dry"], d["peaks"]["oil"]
    for i, v in enumerate(d["speeds_m_s"]):
        print(f"{v:8.1f}  {dry['nu_peak'][i]:11.4f}  {dry['mu_peak'][i]:11.4f}  "
              f"{oil['nu_peak'][i]:11.4f}  {oil['mu_peak'][i]:11.4f}")
    print(f"\nact at {d['margin']:g} x the deepest oil peak, rounded outward to {ROUNDING:g}: "
          f"{d['derived']['nu_act']:g} (in use {d['in_use']['nu_act']:g}); shallowest oil "
          f"peak {d['derived']['nu_shallow']:g} (in use {d['in_use']['nu_shallow']:g})")
    print("\nthresholds per strategy (defaults):")
    for name, th in d["strategies"].items():
        text = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                         for k, v in th.items()) or "(never acts)"
        print(f"  {name:>16}: {text}")
    return 0
