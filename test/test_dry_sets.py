"""The dry-rail sets of ``track.dry_set``: the calibrated set's peak against Curtius-Kniffler and
its fit, the default left as it was, and the setting as a scenario takes it."""
from __future__ import annotations

import numpy as np
import pytest

from antislip_ros.core.adhesion import CK_DRY_SPECS, P_NAMES, P_SPECS, peak_creepage
from antislip_ros.core.params import G, ParameterError
from antislip_ros.core.scenario import Scenario

TOLERANCE = 0.01
"""Largest difference allowed between the calibrated peak and Curtius-Kniffler."""


def _curtius_kniffler(kmh):
    return 7.5 / (np.asarray(kmh, float) + 44.0) + 0.161


def _peaks(kmh, p):
    s = Scenario.from_dict({})
    v = s.vehicle
    axle_load = G * (v["m_body"] / 4 + v["m_bogie"] / 2 + v["m_wheelset"])
    return peak_creepage(np.asarray(kmh, float) / 3.6, axle_load, p,
                         s.adhesion["contact_stiffness_N"])[0]


def _vector(specs):
    return np.array([specs[k].default for k in P_NAMES])


def test_calibrated_peak_follows_curtius_kniffler():
    kmh = [30.0, 80.0, 120.0, 160.0]
    peak = _peaks(kmh, _vector(CK_DRY_SPECS))
    assert np.abs(peak - _curtius_kniffler(kmh)).max() < TOLERANCE
    # Polach's dry set, the default, is far above it (the reason for the calibrated set)
    assert np.all(_peaks(kmh, _vector(P_SPECS)) > 1.5 * _curtius_kniffler(kmh))


@pytest.mark.parametrize("key", ["mu_0", "B"])
@pytest.mark.parametrize("factor", [0.97, 1.03])
def test_calibrated_set_is_the_least_squares_fit(key, factor):
    """The fit its source states: mu_0 and B minimise the squared peak error at 20-160 km/h."""
    kmh = np.arange(20.0, 161.0, 10.0)
    p = _vector(CK_DRY_SPECS)

    def cost(q):
        return float(np.sum((_peaks(kmh, q) - _curtius_kniffler(kmh)) ** 2))

    moved = p.copy()
    moved[P_NAMES.index(key)] *= factor
    assert cost(moved) > cost(p)


def test_default_is_polach_and_the_set_gives_the_base_defaults():
    default = Scenario.from_dict({})
    assert default.track["dry_set"] == "polach"
    assert [default.track[f"base_{k}"] for k in P_NAMES] == list(_vector(P_SPECS))
    ck = Scenario.from_dict({"track": {"dry_set": "curtius_kniffler"}})
    assert [ck.track[f"base_{k}"] for k in P_NAMES] == list(_vector(CK_DRY_SPECS))
    assert Scenario.from_flat(ck.flat()) == ck
    own = Scenario.from_dict({"track": {"dry_set": "curtius_kniffler", "base_mu_0": 0.3}})
    assert own.track["base_mu_0"] == 0.3 and own.track["base_B"] == CK_DRY_SPECS["B"].default
    # a new set brings its own base values, but those given with it
    assert ck.replace(track={"dry_set": "polach"}) == default
    assert default.replace(track={"dry_set": "curtius_kniffler"}) == ck
    mixed = default.replace(track={"dry_set": "curtius_kniffler", "base_A": 0.5})
    assert mixed.track["base_A"] == 0.5 and mixed.track["base_mu_0"] == 0.357


@pytest.mark.parametrize("track, message", [
    ({"dry_set": "dry_ck"}, r"^track.dry_set: 'dry_ck' is not one of polach, curtius_kniffler$"),
    ({"dry_set": ["polach"]}, r"^track.dry_set: .* is not one of polach, curtius_kniffler$"),
    ({"dry_set": "curtius_kniffler", "base_B": 6.0},
     r"^track.base_B: 6 .*\[0, 5\][^\n]*$"),
])
def test_bad_dry_set_is_a_one_line_error(track, message):
    with pytest.raises(ParameterError, match=message):
        Scenario.from_dict({"track": track})
