"""Creep force of a wheelset against creepage: Polach's model with falling friction.

The force-connection coefficient of the paper (section 2), ``mu(nu; p)``, has a peak and a falling
branch. Polach, Wear 258 (2005) 992-1000, eqs. (8)-(12):

    mu_f = mu_0 * ((1 - A) * exp(-B * w) + A)           friction with slip velocity w [m/s]
    eps  = C * |nu| / (Q * mu_f),  C = G*pi*a*b*c11/4    gradient of tangential stress
    F    = 2*Q*mu_f/pi * (k_A*eps/(1 + (k_A*eps)^2) + atan(k_S*eps))

per wheel, ``Q`` the wheel load. A wheelset has two wheels, each carrying half the axle load.
The tribology vector ``p`` is (mu_0, k_A, k_S, A, B) in that order (:data:`P_NAMES`).

``adhesion.sliding_model`` (:data:`SLIDING_MODELS`) sets how far the falling friction ``mu_f``
falls at large slip velocity, as a locked wheel's: ``polach`` (the default) as the law above,
``floor`` no lower than ``min(sliding_floor, mu_0)``: the kernels take the floor (0 for
``polach``, which leaves every result as it was, bit for bit).
"""
from __future__ import annotations

import numpy as np

from .kernel import contiguous, jit
from .params import Spec

P_NAMES = ("mu_0", "k_A", "k_S", "A", "B")
"""Order of the tribology parameters in every ``p`` array (last axis)."""

P_SPECS = {
    "mu_0": Spec("1", 0.55, 0.005, 1.0, "Polach (2005) dry set", "maximum friction coefficient"),
    "k_A": Spec("1", 1.00, 0.01, 2.0, "Polach (2005) dry set",
                "reduction factor in the area of adhesion"),
    "k_S": Spec("1", 0.40, 0.001, 2.0, "Polach (2005) dry set",
                "reduction factor in the area of slip"),
    "A": Spec("1", 0.40, 0.01, 1.0, "Polach (2005) dry set",
              "ratio of friction at infinite slip velocity to mu_0"),
    "B": Spec("s/m", 0.60, 0.0, 5.0, "Polach (2005) dry set",
              "exponential friction decrease rate"),
}

_CK_FIT = ("least-squares fit of the model's peak (peak_creepage; the default coach's axle load "
           "117.7 kN, contact stiffness 9.7e6 N) to Curtius-Kniffler, mu_max = 7.5/(v_kmh + 44) "
           "+ 0.161, at 20 to 160 km/h every 10 km/h, with mu_0 and B free: residuals within "
           "0.0035 (A free too runs B to its bound for a residual of 0.002)")
_CK_KEPT = "Polach (2005) dry set, kept in the Curtius-Kniffler fit"

CK_DRY_SPECS = {
    "mu_0": Spec("1", 0.357, 0.005, 1.0, _CK_FIT, "maximum friction coefficient"),
    "k_A": Spec("1", 1.00, 0.01, 2.0, _CK_KEPT, P_SPECS["k_A"].description),
    "k_S": Spec("1", 0.40, 0.001, 2.0, _CK_KEPT, P_SPECS["k_S"].description),
    "A": Spec("1", 0.40, 0.01, 1.0, _CK_KEPT, P_SPECS["A"].description),
    "B": Spec("s/m", 2.87, 0.0, 5.0, _CK_FIT, P_SPECS["B"].description),
}
"""The dry-rail set whose adhesion peak follows Curtius-Kniffler (``track.dry_set:
curtius_kniffler``): on the default coach 0.26 at 30 km/h to 0.19 at 160 km/h, where
:data:`P_SPECS` peaks at 0.46 to 0.37."""

DRY_SETS = {"polach": P_SPECS, "curtius_kniffler": CK_DRY_SPECS}
"""``track.dry_set``: the Polach set of the clean rail (the track's ``base_*`` defaults).
``polach`` (the default) Polach's dry set, 1.7 to 1.9 times Curtius-Kniffler; ``curtius_kniffler``
the set calibrated to it."""

SLIDING_MODELS = ("polach", "floor")
"""``adhesion.sliding_model``: ``polach`` extrapolates the falling friction to any slip
velocity (on the shipped oil 0.044 at 3 m/s down to 0.024 at 22 m/s, a locked wheel's
friction); ``floor`` stops it at ``adhesion.sliding_floor`` (at most the rail's ``mu_0``)."""

CONTACT_SPECS = {
    "contact_stiffness_N": Spec(
        "N", 9.7e6, 1e5, 1e8,
        "C = G*pi*a*b*c11/4 with G = 80 GPa, Hertz semi-axes a = 6.5 mm, b = 5.5 mm (typical "
        "for a 0.46 m wheel on a UIC 60 rail at ~58 kN) and Kalker's c11 = 4.3",
        "contact shear stiffness of one wheel"),
    "v_min": Spec(
        "m/s", 0.1, 1e-3, 1.0,
        "numerical regularisation: creepage is referred to max(v, v_min) so that it stays "
        "finite at standstill",
        "smallest reference speed for creepage"),
    "sliding_floor": Spec(
        "1", 0.08, 0.0, 0.5,
        "Open Rails (MSTSWagon.cs, SkidFriction = 0.08, 'based upon wheel dynamic friction of "
        "approx 0.08'), a skidding wagon's friction on any rail; typical, not verified",
        "least falling friction coefficient of a sliding wheel (adhesion.sliding_model: "
        "floor), at most the rail's mu_0"),
}


def sliding_floor(adhesion: dict) -> float:
    """The floor the kernels take for the scenario's ``adhesion`` section: its
    ``sliding_floor`` with ``sliding_model: floor``, else 0 (Polach's law as it is)."""
    return adhesion["sliding_floor"] if adhesion["sliding_model"] == "floor" else 0.0


@jit
def polach(slip, v_ref, wheel_load, mu_0, k_a, k_s, a_ratio, b, contact_stiffness, floor):
    """Creep force of one wheelset [N] and its derivative by ``slip`` [N s/m] (the kernel).

    Scalars; the arguments as in :func:`creep_force`, the tribology vector spelt out.
    """
    q = 0.5 * wheel_load
    w = np.abs(slip)
    decay = (1.0 - a_ratio) * np.exp(-b * w)
    mu = mu_0 * (decay + a_ratio)
    dmu_dw = -mu_0 * b * decay
    lowest = min(floor, mu_0)
    if mu < lowest:
        mu, dmu_dw = lowest, 0.0
    qmu = q * mu
    eps = (contact_stiffness / v_ref) * w / qmu
    ka_eps = k_a * eps
    ks_eps = k_s * eps
    ka_eps2 = 1.0 + ka_eps * ka_eps
    shape = ka_eps / ka_eps2 + np.arctan(ks_eps)
    force = (4.0 / np.pi) * qmu * shape
    dshape = k_a * (2.0 - ka_eps2) / (ka_eps2 * ka_eps2) + k_s / (1.0 + ks_eps * ks_eps)
    # d eps / d w = eps/w - eps*mu'/mu, written without dividing by w
    deps_dw = contact_stiffness / (v_ref * qmu) - eps * dmu_dw / mu
    dforce = (4.0 / np.pi) * q * (dmu_dw * shape + mu * dshape * deps_dw)
    sign = 1.0 if slip > 0.0 else (-1.0 if slip < 0.0 else 0.0)
    return sign * force, dforce


@jit
def _creep_force_flat(slip, v_ref, wheel_load, p, contact_stiffness, floor):
    """:func:`polach` over flat arrays; ``p`` (n, 5)."""
    force = np.empty(slip.size)
    dforce = np.empty(slip.size)
    for i in range(slip.size):
        force[i], dforce[i] = polach(slip[i], v_ref[i], wheel_load[i], p[i, 0], p[i, 1], p[i, 2],
                                     p[i, 3], p[i, 4], contact_stiffness, floor)
    return force, dforce


def _flat(p, *arrays):
    """The broadcast shape of ``arrays`` and of the tribology vectors ``p`` (..., 5), the arrays
    flattened to it and ``p`` as rows (n, 5), all contiguous floats for the kernels."""
    p = np.asarray(p, float)
    shape = np.broadcast_shapes(*(np.shape(a) for a in arrays), p.shape[:-1])
    flat = [contiguous(a, shape).ravel() for a in arrays]
    return shape, flat, contiguous(p, shape + (5,)).reshape(-1, 5)


def creep_force(slip, v_ref, wheel_load, p, contact_stiffness, derivative=True, floor=0.0):
    """Creep force of a wheelset [N] and, if ``derivative``, its derivative by ``slip`` [N s/m].

    ``slip`` = v - R*omega [m/s] (positive while braking, the force then acts backwards on the
    wheelset and is returned positive), ``v_ref`` > 0 the speed creepage is referred to,
    ``wheel_load`` the axle load F_n [N] (two wheels share it), ``p`` the tribology vector
    (shape (..., 5)); the arrays broadcast. ``floor`` the sliding floor (:func:`sliding_floor`).
    """
    shape, flat, p_flat = _flat(p, slip, v_ref, wheel_load)
    force, dforce = _creep_force_flat(*flat, p_flat, float(contact_stiffness), float(floor))
    if not derivative:
        return force.reshape(shape)
    return force.reshape(shape), dforce.reshape(shape)


PEAK_CREEPAGES = np.geomspace(1e-3, 1.0, 13)
"""Creepage magnitudes searched for the adhesion peak (refined by a parabola through the best
three)."""
_LOG_STEP = float(np.log(PEAK_CREEPAGES[1] / PEAK_CREEPAGES[0]))
_LOG_PEAK_CREEPAGES = np.log(PEAK_CREEPAGES)
PEAK_SEARCH = (PEAK_CREEPAGES, _LOG_PEAK_CREEPAGES, _LOG_STEP)
"""The creepages of the peak search, their logarithms and the log step (:func:`peak_at`)."""
BOUND_MARGIN = 1e-9
"""Relative margin of :func:`_mu_bound` over its own rounding and that of the creep force."""


@jit
def _refined(mu, best, log_creepages, h):
    """``(mu_peak, nu_peak)``: the parabola in log creepage through the best grid value
    ``mu[best]`` and its neighbours (the ends' neighbours at the grid's ends)."""
    i = min(max(best, 1), mu.size - 2)
    y0, y1, y2 = mu[i - 1], mu[i], mu[i + 1]
    curvature = y0 - 2.0 * y1 + y2
    shift = 0.0
    if curvature < 0.0:
        shift = min(max(0.5 * h * (y0 - y2) / curvature, -h), h)
    return max(y1 - 0.25 * (y0 - y2) * shift / h, y1), -np.exp(log_creepages[i] + shift)


@jit
def _mu_at(creepage, v_ref, wheel_load, p, contact_stiffness, floor):
    """The force-connection coefficient at ``creepage`` of the search (:func:`polach`)."""
    force, _ = polach(creepage * v_ref, v_ref, wheel_load, p[0], p[1], p[2], p[3], p[4],
                      contact_stiffness, floor)
    return force / wheel_load


@jit
def grid_peak_at(v, wheel_load, p, contact_stiffness, v_min, creepages, log_creepages, h, mu,
                 floor):
    """The reference of :func:`peak_at`: the creep force at every one of ``creepages`` (the
    first largest refined); ``mu`` scratch shaped like ``creepages``."""
    v_ref = max(v, v_min)
    best = 0
    for j in range(creepages.size):
        mu[j] = _mu_at(creepages[j], v_ref, wheel_load, p, contact_stiffness, floor)
        if mu[j] > mu[best]:
            best = j
    return _refined(mu, best, log_creepages, h)


@jit
def _mu_bound(slip, stiffness, mu_0, k_a, k_s, inverse_k_s, a_ratio, b, lowest):
    """An upper bound of :func:`polach`'s force over the wheel load at ``slip`` > 0 [m/s],
    ``stiffness`` = C / (v_ref * Q), ``inverse_k_s`` = 1 / k_S, without exp or arctan and with one
    division; and the number it divides by (rounding holds the bound where it is normal).

    At a given slip the force grows with the friction coefficient mu_f (both terms of
    ``mu_f * shape(eps)``, ``eps ~ 1/mu_f``, do), so mu_f at ``1/(1 + B*w) >= exp(-B*w)`` bounds
    it from above (for 0 <= A <= 1, B >= 0), as does ``lowest`` (the sliding floor, at most
    mu_0) where it is larger, and ``arctan(y) <= y`` (y < 1),
    ``<= pi/2 - 1/y + 1/(3 y^3)`` (y >= 1)."""
    t = 1.0 + b * slip
    d = max(mu_0 * ((1.0 - a_ratio) + a_ratio * t), lowest * t)  # the friction bound times t
    n = stiffness * slip * t  # eps = n / d
    ka_n = k_a * n
    e = d * d + ka_n * ka_n
    scale = n * d * t * e
    r = 1.0 / scale
    eps = n * n * t * e * r
    inverse = d * d * t * e * r * inverse_k_s  # 1 / (k_S * eps)
    y = k_s * eps
    arctan = y if y < 1.0 else 0.5 * np.pi - inverse + inverse * inverse * inverse / 3.0
    shape = ka_n * d * n * d * t * r + arctan  # k_A*eps / (1 + (k_A*eps)^2) + arctan
    return (2.0 / np.pi) * (1.0 + BOUND_MARGIN) * n * d * d * e * r * shape, scale


@jit
def peak_at(v, wheel_load, p, contact_stiffness, v_min, creepages, log_creepages, h, scratch,
            floor):
    """The peak search of :func:`adhesion_peak` at one wheelset (the kernel); ``p`` (5,),
    ``scratch`` (2, creepages.size). Returns ``(mu_peak, nu_peak)``, equal bit for bit to
    :func:`grid_peak_at`'s.

    The force is evaluated only where its bound (:func:`_mu_bound`) is not below the best value
    evaluated: first at the creepage of the largest bound and its neighbours, then at any
    creepage whose bound still reaches the best (seldom: 3.3 of 13 evaluations on the default
    stop), and at the best's neighbours for the parabola. Outside the bound's domain, the
    grid. ``floor`` the sliding floor (:func:`sliding_floor`)."""
    m = creepages.size
    mu, bound = scratch[0], scratch[1]
    mu_0, k_a, k_s, a_ratio, b = p[0], p[1], p[2], p[3], p[4]
    if not (mu_0 > 0.0 and k_a >= 0.0 and k_s > 0.0 and 0.0 <= a_ratio <= 1.0 and b >= 0.0
            and wheel_load > 0.0 and contact_stiffness > 0.0 and abs(v) < np.inf):
        return grid_peak_at(v, wheel_load, p, contact_stiffness, v_min, creepages,
                            log_creepages, h, mu, floor)
    v_ref = max(v, v_min)
    stiffness = contact_stiffness / (v_ref * 0.5 * wheel_load)
    inverse_k_s = 1.0 / k_s
    lowest = min(floor, mu_0)
    # the divisor of the bound grows with the creepage: normal at both ends, normal throughout
    low = _mu_bound(creepages[0] * v_ref, stiffness, mu_0, k_a, k_s, inverse_k_s, a_ratio,
                    b, lowest)[1]
    high = _mu_bound(creepages[m - 1] * v_ref, stiffness, mu_0, k_a, k_s, inverse_k_s, a_ratio,
                     b, lowest)[1]
    if not (low > 1e-280 and high < 1e280):
        return grid_peak_at(v, wheel_load, p, contact_stiffness, v_min, creepages,
                            log_creepages, h, mu, floor)
    for j in range(m):
        bound[j] = _mu_bound(creepages[j] * v_ref, stiffness, mu_0, k_a, k_s, inverse_k_s,
                             a_ratio, b, lowest)[0]
    top = 0
    for j in range(m):
        if bound[j] > bound[top]:
            top = j
    i = min(max(top, 1), m - 2)
    mu[:] = -np.inf
    mu[i - 1] = _mu_at(creepages[i - 1], v_ref, wheel_load, p, contact_stiffness, floor)
    mu[i] = _mu_at(creepages[i], v_ref, wheel_load, p, contact_stiffness, floor)
    mu[i + 1] = _mu_at(creepages[i + 1], v_ref, wheel_load, p, contact_stiffness, floor)
    best = i - 1
    if mu[i] > mu[best]:
        best = i
    if mu[i + 1] > mu[best]:
        best = i + 1
    while True:
        if not np.isfinite(mu[best]):
            return grid_peak_at(v, wheel_load, p, contact_stiffness, v_min, creepages,
                                log_creepages, h, mu, floor)
        candidate = -1
        for j in range(m):
            if mu[j] == -np.inf and not bound[j] < mu[best] and (
                    candidate < 0 or bound[j] > bound[candidate]):
                candidate = j
        if candidate < 0:
            break
        best = _evaluate_around(candidate, v_ref, wheel_load, p, contact_stiffness, creepages,
                                mu, floor)
    _evaluate_around(best, v_ref, wheel_load, p, contact_stiffness, creepages, mu, floor)
    return _refined(mu, best, log_creepages, h)


@jit
def _evaluate_around(j, v_ref, wheel_load, p, contact_stiffness, creepages, mu, floor):
    """The force at the three creepages of the parabola through ``j`` (:func:`_refined`) into
    ``mu`` where not yet there (``-inf``); returns the index of the first largest of ``mu``."""
    middle = min(max(j, 1), creepages.size - 2)
    for i in range(middle - 1, middle + 2):
        if mu[i] == -np.inf:
            mu[i] = _mu_at(creepages[i], v_ref, wheel_load, p, contact_stiffness, floor)
    best = 0
    for i in range(creepages.size):
        if mu[i] > mu[best]:
            best = i
    return best


@jit
def _adhesion_peak_flat(v, wheel_load, p, contact_stiffness, v_min, creepages, log_creepages,
                        h, grid, floor):
    """:func:`peak_at` (or, ``grid``, :func:`grid_peak_at`) over flat arrays; ``p`` (n, 5)."""
    mu_peak = np.empty(v.size)
    nu_peak = np.empty(v.size)
    scratch = np.empty((2, creepages.size))
    for k in range(v.size):
        if grid:
            mu_peak[k], nu_peak[k] = grid_peak_at(v[k], wheel_load[k], p[k], contact_stiffness,
                                                  v_min, creepages, log_creepages, h,
                                                  scratch[0], floor)
        else:
            mu_peak[k], nu_peak[k] = peak_at(v[k], wheel_load[k], p[k], contact_stiffness,
                                             v_min, creepages, log_creepages, h, scratch,
                                             floor)
    return mu_peak, nu_peak


def adhesion_peak(v, wheel_load, p, contact_stiffness, v_min, grid: bool = False,
                  floor: float = 0.0):
    """Peak force-connection coefficient and the (negative) creepage where it occurs.

    ``v`` (...), ``wheel_load`` (...), ``p`` (..., 5). Returns ``(mu_peak, nu_peak)`` shaped (...).
    The peak is the largest force on :data:`PEAK_CREEPAGES`, refined by the parabola through it
    and its neighbours in log creepage; ``grid`` evaluates the force at every creepage (the
    reference), else only where a bound allows the peak (:func:`peak_at`), with the same result;
    ``floor`` the sliding floor (:func:`sliding_floor`).
    """
    shape, flat, p_flat = _flat(p, v, wheel_load)
    mu_peak, nu_peak = _adhesion_peak_flat(*flat, p_flat, float(contact_stiffness),
                                           float(v_min), *PEAK_SEARCH, bool(grid),
                                           float(floor))
    return mu_peak.reshape(shape), nu_peak.reshape(shape)


def peak_creepage(v, wheel_load, p, contact_stiffness, points: int = 4001, floor: float = 0.0):
    """``(mu_peak, nu_peak)`` of the creep curve at speeds ``v`` [m/s] by a fine search.

    The slow, accurate counterpart of :func:`adhesion_peak` for derivations: the largest of
    ``points`` creepages spaced evenly in log creepage from 1e-3 to 1 (0.17 % apart at the
    default). ``wheel_load`` is the axle load [N], ``p`` one tribology vector (5,), ``floor`` the
    sliding floor.
    """
    v = np.asarray(v, dtype=float)[..., None]
    creepages = np.geomspace(1e-3, 1.0, points)
    force = creep_force(creepages * v, v, np.asarray(wheel_load, float), np.asarray(p, float),
                        contact_stiffness, derivative=False, floor=floor)
    i = np.argmax(force, axis=-1)
    return np.take_along_axis(force, i[..., None], -1)[..., 0] / wheel_load, -creepages[i]
