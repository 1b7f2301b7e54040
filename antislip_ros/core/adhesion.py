"""Creep force of a wheelset against creepage: Polach's model with falling friction.

The force-connection coefficient of the paper (section 2), ``mu(nu; p)``, has a peak and a falling
branch. Polach, Wear 258 (2005) 992-1000, eqs. (8)-(12):

    mu_f = mu_0 * ((1 - A) * exp(-B * w) + A)           friction with slip velocity w [m/s]
    eps  = C * |nu| / (Q * mu_f),  C = G*pi*a*b*c11/4    gradient of tangential stress
    F    = 2*Q*mu_f/pi * (k_A*eps/(1 + (k_A*eps)^2) + atan(k_S*eps))

per wheel, ``Q`` the wheel load. A wheelset has two wheels, each carrying half the axle load.
The tribology vector ``p`` is (mu_0, k_A, k_S, A, B) in that order (:data:`P_NAMES`).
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
}


@jit
def polach(slip, v_ref, wheel_load, mu_0, k_a, k_s, a_ratio, b, contact_stiffness):
    """Creep force of one wheelset [N] and its derivative by ``slip`` [N s/m] (the kernel).

    Scalars; the arguments as in :func:`creep_force`, the tribology vector spelt out.
    """
    q = 0.5 * wheel_load
    w = np.abs(slip)
    decay = (1.0 - a_ratio) * np.exp(-b * w)
    mu = mu_0 * (decay + a_ratio)
    qmu = q * mu
    eps = (contact_stiffness / v_ref) * w / qmu
    ka_eps = k_a * eps
    ks_eps = k_s * eps
    ka_eps2 = 1.0 + ka_eps * ka_eps
    shape = ka_eps / ka_eps2 + np.arctan(ks_eps)
    force = (4.0 / np.pi) * qmu * shape
    dmu_dw = -mu_0 * b * decay
    dshape = k_a * (2.0 - ka_eps2) / (ka_eps2 * ka_eps2) + k_s / (1.0 + ks_eps * ks_eps)
    # d eps / d w = eps/w - eps*mu'/mu, written without dividing by w
    deps_dw = contact_stiffness / (v_ref * qmu) - eps * dmu_dw / mu
    dforce = (4.0 / np.pi) * q * (dmu_dw * shape + mu * dshape * deps_dw)
    sign = 1.0 if slip > 0.0 else (-1.0 if slip < 0.0 else 0.0)
    return sign * force, dforce


@jit
def _creep_force_flat(slip, v_ref, wheel_load, p, contact_stiffness):
    """:func:`polach` over flat arrays; ``p`` (n, 5)."""
    force = np.empty(slip.size)
    dforce = np.empty(slip.size)
    for i in range(slip.size):
        force[i], dforce[i] = polach(slip[i], v_ref[i], wheel_load[i], p[i, 0], p[i, 1], p[i, 2],
                                     p[i, 3], p[i, 4], contact_stiffness)
    return force, dforce


def _flat(p, *arrays):
    """The broadcast shape of ``arrays`` and of the tribology vectors ``p`` (..., 5), the arrays
    flattened to it and ``p`` as rows (n, 5), all contiguous floats for the kernels."""
    p = np.asarray(p, float)
    shape = np.broadcast_shapes(*(np.shape(a) for a in arrays), p.shape[:-1])
    flat = [contiguous(a, shape).ravel() for a in arrays]
    return shape, flat, contiguous(p, shape + (5,)).reshape(-1, 5)


def creep_force(slip, v_ref, wheel_load, p, contact_stiffness, derivative=True):
    """Creep force of a wheelset [N] and, if ``derivative``, its derivative by ``slip`` [N s/m].

    ``slip`` = v - R*omega [m/s] (positive while braking, the force then acts backwards on the
    wheelset and is returned positive), ``v_ref`` > 0 the speed creepage is referred to,
    ``wheel_load`` the axle load F_n [N] (two wheels share it), ``p`` the tribology vector
    (shape (..., 5)); the arrays broadcast.
    """
    shape, flat, p_flat = _flat(p, slip, v_ref, wheel_load)
    force, dforce = _creep_force_flat(*flat, p_flat, float(contact_stiffness))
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


@jit
def peak_at(v, wheel_load, p, contact_stiffness, v_min, creepages, log_creepages, h, mu):
    """The peak search of :func:`adhesion_peak` at one wheelset (the kernel); ``p`` (5,),
    ``mu`` scratch shaped like ``creepages``. Returns ``(mu_peak, nu_peak)``."""
    m = creepages.size
    v_ref = max(v, v_min)
    best = 0
    for j in range(m):
        force, _ = polach(creepages[j] * v_ref, v_ref, wheel_load, p[0], p[1], p[2], p[3], p[4],
                          contact_stiffness)
        mu[j] = force / wheel_load
        if mu[j] > mu[best]:
            best = j
    i = min(max(best, 1), m - 2)
    y0, y1, y2 = mu[i - 1], mu[i], mu[i + 1]
    curvature = y0 - 2.0 * y1 + y2
    shift = 0.0
    if curvature < 0.0:
        shift = min(max(0.5 * h * (y0 - y2) / curvature, -h), h)
    return max(y1 - 0.25 * (y0 - y2) * shift / h, y1), -np.exp(log_creepages[i] + shift)


@jit
def _adhesion_peak_flat(v, wheel_load, p, contact_stiffness, v_min, creepages, log_creepages,
                        h):
    """:func:`peak_at` over flat arrays; ``p`` (n, 5)."""
    mu_peak = np.empty(v.size)
    nu_peak = np.empty(v.size)
    mu = np.empty(creepages.size)
    for k in range(v.size):
        mu_peak[k], nu_peak[k] = peak_at(v[k], wheel_load[k], p[k], contact_stiffness, v_min,
                                         creepages, log_creepages, h, mu)
    return mu_peak, nu_peak


def adhesion_peak(v, wheel_load, p, contact_stiffness, v_min):
    """Peak force-connection coefficient and the (negative) creepage where it occurs.

    ``v`` (...), ``wheel_load`` (...), ``p`` (..., 5). Returns ``(mu_peak, nu_peak)`` shaped (...).
    The peak is searched on :data:`PEAK_CREEPAGES` and refined by the parabola through the best
    three points in log creepage.
    """
    shape, flat, p_flat = _flat(p, v, wheel_load)
    mu_peak, nu_peak = _adhesion_peak_flat(*flat, p_flat, float(contact_stiffness),
                                           float(v_min), *PEAK_SEARCH)
    return mu_peak.reshape(shape), nu_peak.reshape(shape)


def peak_creepage(v, wheel_load, p, contact_stiffness, points: int = 4001):
    """``(mu_peak, nu_peak)`` of the creep curve at speeds ``v`` [m/s] by a fine search.

    The slow, accurate counterpart of :func:`adhesion_peak` for derivations: the largest of
    ``points`` creepages spaced evenly in log creepage from 1e-3 to 1 (0.17 % apart at the
    default). ``wheel_load`` is the axle load [N], ``p`` one tribology vector (5,).
    """
    v = np.asarray(v, dtype=float)[..., None]
    creepages = np.geomspace(1e-3, 1.0, points)
    force = creep_force(creepages * v, v, np.asarray(wheel_load, float), np.asarray(p, float),
                        contact_stiffness, derivative=False)
    i = np.argmax(force, axis=-1)
    return np.take_along_axis(force, i[..., None], -1)[..., 0] / wheel_load, -creepages[i]
