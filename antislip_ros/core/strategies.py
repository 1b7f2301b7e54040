"""The anti-slip strategies of the paper, section 3: one :class:`Strategy` record each, one
registry.


Feedback functions (section 3.1) give the cylinder-pressure reduction ``g(nu, eps, q)`` in
``0..p_hmax`` from the creepage ``nu`` and the angular acceleration ``eps`` (both negative while
braking); the axle's command is ``max(0, p_h - g)``. The two- and three-tact strategies
(section 3.2) step a held reduction once per control period. ``adaptive`` is the root feedback
with thresholds that follow the adhesion peak (section 3, before 3.1) as the device's adhesion
observer estimates it; ``adaptive_oracle`` reads the plant's true local peak instead, an upper
bound that no device can reach. ``ideal`` is no device either: a bound that tracks the plant's
true local adhesion peak on the true creepage (:func:`_ideal_law`), with preview of the track's
known tribology (:func:`_ideal_preview`). The default creepage
thresholds are derived from the model's creep curves on contaminated rail (``NU_ACT``,
``antislip thresholds``). Every law works elementwise, so a batch of axles gives bit for bit
what separate single-axle controllers give.
The laws are kernels on scalars, compiled by numba (:mod:`.kernel`), which each record steps
over the elements of a period in one loop (:attr:`Strategy.law`); ``g_*`` and
:func:`adaptive_thresholds` apply them to arrays of any shape. A stateless feedback strategy is
one :func:`feedback_strategy` record appended to ``REGISTRY``.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .kernel import entry, jit, maximum, minimum
from .params import BAR, G, ParameterError, Spec, check_all
from .pneumatics import CYLINDER_SPECS, FULL_BAR, P_FULL
from .vehicle import BRAKE_SPECS, VEHICLE_SPECS

PEAK_INPUTS = ("nu_peak", "mu_peak")
"""The plant's true local adhesion peak, its creepage and its force-connection coefficient: no
device can measure it (``adaptive_oracle`` reads it, as an upper bound)."""
TRUE_INPUTS = ("true_creepage",)
"""The plant's true creepage and angular acceleration whatever the measurement: ``ideal`` reads
them (no wheel-speed estimate), as a bound."""
PREVIEW_INPUTS = ("patch_preview",)
"""The contaminated stretch each wheelset is in, from the track's known tribology
(:mod:`.preview`): ``ideal``'s preview, an oracle's."""
OBSERVER_INPUTS = ("p_cyl",)
"""The measured cylinder pressure, from which the device's adhesion observer estimates the
peak (``control.AdhesionObserver``)."""


class Period(NamedTuple):
    """One control period's inputs per element; invalid elements hold quiet stand-ins."""

    nu: np.ndarray
    """Creepage [1]."""
    eps: np.ndarray
    """Angular acceleration [rad/s^2]."""
    p_h: np.ndarray
    """Distributor pressure [Pa], >= 0."""
    held: np.ndarray
    """Held reduction [Pa] of a stateful strategy before the period."""
    dt: float
    """Control period [s]."""
    nu_peak: np.ndarray | None = None
    mu_peak: np.ndarray | None = None


@dataclass(frozen=True)
class Strategy:
    """One strategy of section 3: its parameter vector ``q``, its inputs and its control law."""

    name: str
    section: str
    """The paper's section, e.g. ``"3.1.3"``."""
    q_specs: Mapping[str, Spec]
    law: Callable
    """``law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, params)``: the commanded cylinder
    pressure [Pa], ``0..p_h``, of one period for every element of flat float arrays (``active``
    a bool array); a stateful law first steps ``held`` in place where ``active``. The paper's
    laws are compiled kernels (:func:`.kernel.jit`); ``nu_peak``, ``mu_peak`` are stand-ins for
    a strategy that reads no peak."""
    params: Callable[[dict], object]
    """``params(q)``: what ``law`` reads of ``q``, unpacked once (floats for a kernel)."""
    creepage_thresholds: Callable[[dict, object, object], dict]
    """``(q, nu_peak, mu_peak) -> {name: creepage}``: where the device acts, for the plots."""
    inputs: tuple[str, ...] = ()
    """Inputs beyond creepage, angular acceleration and ``p_h`` that the strategy cannot do
    without: ``PEAK_INPUTS`` or ``OBSERVER_INPUTS``."""
    check_q: Callable[[str, dict, Mapping[str, Spec]], None] | None = None
    """``check_q(section, q, specs)`` raises ParameterError for bad relations between keys."""
    stateful: bool = False
    """Whether the strategy holds a reduction from one period to the next (section 3.2)."""
    g: Callable | None = None
    """The section 3.1 reduction ``g(nu, eps, q)`` [Pa] of a feedback strategy."""
    preview: Callable | None = None
    """``preview(command, nu, eps, p_h, mu_peak, remaining_m, to_core_m, mu_patch,
    to_low_end_m, mu_after, v, params)``: the command after the preview of the stretch ahead
    (``PREVIEW_INPUTS``, :meth:`.preview.Preview.ahead`), flat arrays."""
    aim: Callable | None = None
    """``aim(nu_peak, cleaning, params)``: with the preview, the peak creepage the law aims
    relative to, from the preview's rail-cleaning flags (flat arrays)."""

    @property
    def needs_peak(self) -> bool:
        """Whether :meth:`command` needs the local adhesion peak ``nu_peak``, ``mu_peak``."""
        return all(name in self.inputs for name in PEAK_INPUTS)

    @property
    def reads_true_creepage(self) -> bool:
        """Whether the strategy takes the plant's true creepage whatever the measurement."""
        return all(name in self.inputs for name in TRUE_INPUTS)

    @property
    def previews(self) -> bool:
        """Whether the strategy reads the track ahead (:mod:`.preview`), an oracle."""
        return self.preview is not None

    @property
    def observes(self) -> bool:
        """Whether the adhesion peak comes from the device's observer (needs ``p_cyl``)."""
        return all(name in self.inputs for name in OBSERVER_INPUTS) and not self.needs_peak

    def command(self, x: Period, q: Mapping) -> np.ndarray:
        """The commanded cylinder pressure [Pa] of period ``x`` for every element, as the device
        commands it; a stateful strategy first steps (a copy of) ``x.held``."""
        peak = (x.nu_peak, x.mu_peak) if x.nu_peak is not None else (-1.0, 0.0)
        arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                       for a in (x.nu, x.eps, x.p_h, x.held, *peak)))
        nu, eps, p_h, held, nu_peak, mu_peak = (np.array(a, dtype=float).ravel() for a in arrays)
        return self.law(nu, eps, p_h, held, np.ones(nu.size, dtype=bool), nu_peak, mu_peak,
                        float(x.dt), self.params(q)).reshape(arrays[0].shape)

    def validate_q(self, q: Mapping[str, object] | None) -> dict:
        """``q`` with defaults filled in, checked key by key and for the relations between keys."""
        section = f"q[{self.name}]"
        if q is None:
            q = {}
        if not isinstance(q, Mapping):
            raise ParameterError(f"{section}: expected a mapping, got {type(q).__name__}")
        out = check_all(section, q, self.q_specs)
        if self.check_q is not None:
            self.check_q(section, out, self.q_specs)
        return out

    def thresholds(self, q: Mapping | None = None, nu_peak=None, mu_peak=None) -> dict:
        """The creepage thresholds: ``nu_0``, or ``nu_1``, ``nu_2`` (tact), the band
        ``nu_0_min``, ``nu_0_max`` of ``nu_0`` for the observing ``adaptive``, none for
        ``none``; arrays shaped like ``nu_peak`` for a strategy that needs the adhesion peak."""
        if self.needs_peak and (nu_peak is None or mu_peak is None):
            raise ValueError(f"{self.name} thresholds need nu_peak and mu_peak")
        return self.creepage_thresholds(self.validate_q(q), nu_peak, mu_peak)


# ---- parameter tables (the paper gives no numbers; design figures behind the defaults) ----

ROLLING_EPS = 1.1 / 0.46
"""Angular deceleration [rad/s^2] of a wheel (R = 0.46 m) rolling under 1.1 m/s^2 braking."""
D_NU = 0.02
"""Creepage beyond ``nu_0`` at which the default feedback reaches the full reduction."""
D_EPS = 5.0
"""Angular acceleration [rad/s^2] beyond ``eps_0`` at which the default reaches the full
reduction."""
EXP_LEVEL = 4.0 * BAR
"""Default exponential level ``lambda`` [Pa], just above ``P_FULL`` so that the curve reaches
it."""

_FULL = f"full reduction p_hmax = {FULL_BAR} (c = 1)"
_C = Spec("1", 1.0, 0.0, 1.0,
          f"paper 3.1.1: p_hmax = c * {FULL_BAR}, 0 <= c <= 1; c = 1 lets the device empty the "
          "cylinder", f"factor of the largest reduction p_hmax = c * {FULL_BAR}")
_PA = f"{P_FULL / BAR:g}e5 Pa"  # P_FULL as the slopes' sources write it
NU_ACT = -0.075
"""Creepage [1] at which the fixed-threshold strategies act, derived from the model by
``antislip thresholds`` (:mod:`antislip_ros.analysis.thresholds`): ``NU_MARGIN`` times the
deepest adhesion peak of the creep curve on the default oil patch over 3-22 m/s (-0.067 at
3 m/s), rounded outward to 0.005. It lies beyond the dry-rail peak too (-0.021 to -0.056)."""
NU_MARGIN = 1.1
"""How far beyond the adhesion peak a strategy acts ("just beyond": 10 % deeper creepage)."""
NU_SHALLOW = -0.025
"""The shallowest adhesion peak [1] of the oil patch over 3-22 m/s (22 m/s), rounded toward zero to
0.005 (``antislip thresholds``)."""
_DERIVED = ("derived from the model's creep curves (antislip thresholds): 1.1 x the deepest "
            "adhesion peak on the oil patch over 3-22 m/s (-0.067 at 3 m/s), rounded outward to "
            "0.005; so at or just beyond the contaminated-rail peak at every speed of the range "
            "and beyond the dry-rail peak (-0.021 to -0.056); the paper gives no number")
_NU_0 = Spec("1", NU_ACT, -0.5, -1e-3, _DERIVED,
             "commanded creepage nu_0: the device acts when nu < nu_0")
_EPS_0 = Spec("rad/s^2", -10.0, -200.0, -0.1,
              f"no number in the paper: about 4 times the {ROLLING_EPS:.1f} rad/s^2 a wheel "
              "(R = 0.46 m) shows rolling under 1.1 m/s^2 dry-rail service braking",
              "limit angular acceleration eps_0: the device acts when eps < eps_0")
THRESHOLD_SPECS = {"nu_0": _NU_0, "eps_0": _EPS_0, "c": _C}
"""``nu_0``, ``eps_0`` and ``c`` shared by the section 3.1 feedback functions."""


def _slope(unit, default, lo, hi, law, dist, what):
    return Spec(unit, default, lo, hi, f"paper 3.1 gives no number: {_FULL} reached {dist} "
                f"beyond the threshold, {law}", what)


_LINEAR_Q = {
    **THRESHOLD_SPECS,
    "lambda_nu": _slope("Pa", -P_FULL / D_NU, -1e10, -1e3, f"-{_PA} / {D_NU:g}", D_NU,
                        "slope of the creepage branch (negative, paper 3.1.1)"),
    "lambda_eps": _slope("Pa/(rad/s^2)", -P_FULL / D_EPS, -1e8, -1.0,
                         f"-{_PA} / {D_EPS:g}", f"{D_EPS:g} rad/s^2",
                         "slope of the angular-acceleration branch (negative, paper 3.1.1)"),
}
_QUADRATIC_Q = {
    **THRESHOLD_SPECS,
    "lambda_nu": _slope("Pa", P_FULL / D_NU**2, 1e3, 1e13, f"{_PA} / {D_NU:g}^2", D_NU,
                        "parabola factor of the creepage branch"),
    "lambda_eps": _slope("Pa/(rad/s^2)^2", P_FULL / D_EPS**2, 0.1, 1e9,
                         f"{_PA} / {D_EPS:g}^2", f"{D_EPS:g} rad/s^2",
                         "parabola factor of the angular-acceleration branch"),
}
_ROOT_Q = {
    **THRESHOLD_SPECS,
    "lambda_nu": _slope("Pa", P_FULL / math.sqrt(D_NU), 1e3, 1e10,
                        f"{_PA} / {D_NU:g}^(1/2)", D_NU, "root slope of the creepage branch"),
    "lambda_eps": _slope("Pa/(rad/s^2)^(1/n)", P_FULL / math.sqrt(D_EPS), 1.0, 1e8,
                         f"{_PA} / {D_EPS:g}^(1/2)", f"{D_EPS:g} rad/s^2",
                         "root slope of the angular-acceleration branch"),
    "n": Spec("1", 2.0, 1.0, 10.0,
              "paper 3.1.3: the square root (n = 2); any root exponent n > 1",
              "root exponent; the default slopes reach p_hmax at the design distance only for "
              "n = 2"),
}
_EXP_T = math.log(EXP_LEVEL / (EXP_LEVEL - P_FULL))
_EXP_LN = f"ln({EXP_LEVEL / BAR:g} / ({EXP_LEVEL / BAR:g} - {P_FULL / BAR:g}))"
_EXPONENTIAL_Q = {
    **THRESHOLD_SPECS,
    "lambda_nu": Spec("Pa", EXP_LEVEL, 1e3, 1e7,
                      "no number in the paper: the level the branch tends to, "
                      f"{EXP_LEVEL / BAR:g} bar, just above {FULL_BAR} so that the branch "
                      "reaches p_hmax", "exponential level"),
    "lambda_eps": Spec("Pa", EXP_LEVEL, 1e3, 1e7, "as lambda_nu", "exponential level"),
    "T_nu": _slope("1", D_NU / _EXP_T, 1e-4, 1.0, f"T = {D_NU:g} / {_EXP_LN}", D_NU,
                   "creepage scale of the exponential"),
    "T_eps": _slope("rad/s^2", D_EPS / _EXP_T, 1e-2, 100.0,
                    f"T = {D_EPS:g} / {_EXP_LN}", f"{D_EPS:g} rad/s^2",
                    "angular-acceleration scale of the exponential"),
}
_TACT_Q = {
    "nu_1": Spec("1", NU_ACT, -0.5, -1e-3,
                 f"paper 3.2: the critical interval starts just beyond the adhesion peak; "
                 f"{_DERIVED}", "upper end of the critical interval"),
    "nu_2": Spec("1", 2 * NU_ACT, -1.0, -2e-3,
                 "paper 3.2 gives no number: twice nu_1, still far from macro-sliding (-1)",
                 "lower end of the critical interval (nu_2 < nu_1)"),
    "c_1": Spec("1", 1.0, 0.0, 100.0, "paper 3.2: the unit step factor; slow lowering "
                f"c_1 * dp_rate = 1.25 bar/s empties a {FULL_BAR} cylinder in "
                f"{P_FULL / (1.25 * BAR):.0f} s",
                "step factor inside the critical interval"),
    "c_2": Spec("1", 6.0, 0.0, 100.0, "paper 3.2: c_2 about 5 to 7 times c_1; 7.5 bar/s "
                f"empties {FULL_BAR} in {P_FULL / (7.5 * BAR):.1f} s, the order of a dump valve",
                "step factor beyond the interval"),
    "dp_rate": Spec("Pa/s", 1.25 * BAR, 1e2, 1e7,
                    "paper 3.2: a very small pressure change dp per step, no number; given as a "
                    "rate so that dp = dp_rate * dt (0.0125 bar at 10 ms) and the strategy does "
                    "not depend on the control period",
                    "pressure change rate dp/dt of one unit step"),
    "c": _C,
}
_THREE_TACT_Q = {
    **_TACT_Q,
    "c_3": Spec("1", 1.0, 0.0, 100.0, "paper 3.2: c_1 = c_3 gives a balanced operation",
                "raising step factor when nu > nu_1"),
}
_V = {k: spec.default for k, spec in {**VEHICLE_SPECS, **BRAKE_SPECS}.items()}
NOMINAL_AXLE_LOAD = G * (_V["m_body"] / 4 + _V["m_bogie"] / 2 + _V["m_wheelset"])
"""Static axle load [N] of the default coach."""
BRAKE_MOMENT_PER_PA = (2 * _V["discs_per_axle"] * _V["pad_friction"] * _V["friction_radius"]
                       * _V["clamp_gain"])
"""Disc moment [N m] per Pa above the return pressure of the default rigging."""
_ADAPTIVE_Q = {
    **{k: s for k, s in _ROOT_Q.items() if k not in ("nu_0", "eps_0")},
    "k_nu": Spec("1", NU_MARGIN, 1.0, 20.0,
                 "derived (antislip thresholds): nu_0 = k_nu * nu_peak acts just beyond the "
                 "peak, 10 % deeper, the margin of the fixed thresholds; the paper gives no "
                 "number", "creepage threshold as a multiple of the peak creepage"),
    "k_eps": Spec("1", 2.0, 1.0, 20.0, "no number in the paper: eps_0 = -k_eps * mu_peak * G / "
                  "R; a wheel rolling at the adhesion limit decelerates at mu_peak * G / R, "
                  "doubled (-12.8 rad/s^2 at mu_peak = 0.3, near the fixed default -10)",
                  "angular-acceleration threshold as a multiple of the adhesion-limit "
                  "deceleration"),
    "nu_0_max": Spec("1", NU_SHALLOW, -0.5, -1e-3,
                     "derived (antislip thresholds): the shallowest adhesion peak on the oil "
                     "patch over 3-22 m/s (-0.025 at 22 m/s); a peak read shallower (as on dry "
                     "rail at high speed, or an observer that has seen no peak yet) does not "
                     "let the device act before it", "least negative creepage threshold"),
    "nu_0_min": Spec("1", NU_ACT, -1.0, -1e-3,
                     "the fixed strategies' nu_0 (antislip thresholds): the adaptive threshold "
                     "acts no later than they do", "most negative creepage threshold"),
    "eps_0_max": Spec("rad/s^2", -3.0, -200.0, -0.1,
                      f"keeps eps_0 beyond the {ROLLING_EPS:.1f} rad/s^2 of a wheel rolling "
                      "under service braking, so that a rolling wheel on oil is not released",
                      "least negative angular-acceleration threshold"),
    "wheel_radius": Spec("m", 0.46, 0.2, 0.7, "920 mm new wheel of a UIC-Z1 class coach",
                         "wheel radius R configured in the device"),
}
"""The adaptive thresholds of section 3 from an adhesion peak (read or estimated)."""
_OBSERVER_Q = {
    **_ADAPTIVE_Q,
    "inertia": Spec("kg m^2", VEHICLE_SPECS["J_wheelset"].default, 20.0, 500.0,
                    f"the default coach's wheelset: {VEHICLE_SPECS['J_wheelset'].source}",
                    "wheelset moment of inertia J configured in the device"),
    "axle_load": Spec("N", NOMINAL_AXLE_LOAD, 1e4, 4e5,
                      "derived: the default coach's static axle load G (m_body / 4 + m_bogie / 2 "
                      "+ m_wheelset)", "nominal axle load Q configured in the device"),
    "brake_moment_per_pa": Spec(
        "N m/Pa", round(BRAKE_MOMENT_PER_PA, 8), 1e-4, 1.0,
        "derived: the default rigging, 2 faces x discs_per_axle x pad_friction x "
        "friction_radius x clamp_gain", "disc moment per Pa of cylinder pressure above the "
        "return pressure, configured in the device"),
    "return_pressure": Spec("Pa", BRAKE_SPECS["return_pressure"].default, 0.0, 1.0 * BAR,
                            BRAKE_SPECS["return_pressure"].source,
                            "cylinder pressure below which the pads do not clamp"),
    "mu_filter_time": Spec("s", 0.05, 0.0, 1.0,
                           "typical (not verified): five control periods smooth the 0.01 m/s "
                           "speed quanta of the angular acceleration (about 0.005 in mu) at "
                           "a lag short against a slide", "time constant of the observer's "
                           "low-pass filter on mu"),
    "peak_memory": Spec("s", 2.0, 0.05, 60.0,
                        "typical (not verified): adhesion changes over metres to tens of "
                        "metres, 2 s is 6 to 44 m at 3 to 22 m/s",
                        "time constant with which the estimated peak decays while the wheel "
                        "creeps less than at the peak"),
}
"""The adaptive thresholds from the device's adhesion observer: its configuration besides."""


def _check_root(section, q, specs):
    if not q["n"] > 1.0:
        raise ParameterError(f"{section}.n: the root exponent must be > 1 (allowed (1, 10]), "
                             f"got {q['n']:g}")


def _check_adaptive(section, q, specs):
    _check_root(section, q, specs)
    if not q["nu_0_min"] <= q["nu_0_max"]:
        raise ParameterError(f"{section}.nu_0_min: {q['nu_0_min']:g} must not be above "
                             f"nu_0_max = {q['nu_0_max']:g} (allowed "
                             f"{specs['nu_0_min'].range_text()})")


def _check_tact(section, q, specs):
    if not q["nu_2"] < q["nu_1"]:
        raise ParameterError(f"{section}.nu_2: {q['nu_2']:g} must be below nu_1 = "
                             f"{q['nu_1']:g} (nu_2 < nu_1 < 0; nu_2 allowed "
                             f"{specs['nu_2'].range_text()})")
    if not q["c_2"] >= q["c_1"]:
        raise ParameterError(f"{section}.c_2: {q['c_2']:g} must not be below c_1 = "
                             f"{q['c_1']:g} (deeper creepage lowers faster; allowed "
                             f"{specs['c_2'].range_text()})")


def _pointwise(kernel, width, *args):
    """The scalar ``kernel`` on every element of the broadcast ``args``, shaped
    ``(..., width)``: the array face of a compiled law, for analysis and tests."""
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in args))
    values = [kernel(*point) for point in zip(*(a.ravel().tolist() for a in arrays), strict=True)]
    return np.array(values, dtype=float).reshape(arrays[0].shape + (width,))


# ---- section 3.1: the feedback functions g(nu, eps, q) ----

@jit
def _combine(a, b, p_hmax):
    """The outer ``min(p_hmax, max(max(0, a), max(0, b)))`` common to section 3.1."""
    return minimum(p_hmax, maximum(maximum(0.0, a), maximum(0.0, b)))


@jit
def _linear(nu, eps, nu_0, eps_0, lambda_nu, lambda_eps, p_hmax):
    """Section 3.1.1 at one point: ``min(p_hmax, max(0, l_nu (nu - nu_0), l_eps (eps -
    eps_0)))``, the slopes ``l`` negative."""
    return _combine(lambda_nu * (nu - nu_0), lambda_eps * (eps - eps_0), p_hmax)


@jit
def _quadratic(nu, eps, nu_0, eps_0, lambda_nu, lambda_eps, p_hmax):
    """Section 3.1.2 at one point: ``l (1 - U(x - x_0)) (x - x_0)^2`` per branch, joining zero
    smoothly."""
    a = (nu - nu_0) * (nu - nu_0) if nu < nu_0 else 0.0
    b = (eps - eps_0) * (eps - eps_0) if eps < eps_0 else 0.0
    return _combine(lambda_nu * a, lambda_eps * b, p_hmax)


@jit
def _root_branch(x, x0, inv_n):
    """``(1 - U(x - x_0)) |x - x_0|^(1/n)``; the square root exactly for ``n = 2``."""
    if not x < x0:
        return 0.0
    return np.sqrt(abs(x - x0)) if inv_n == 0.5 else abs(x - x0) ** inv_n


@jit
def _root(nu, eps, nu_0, eps_0, lambda_nu, lambda_eps, inv_n, p_hmax):
    """Section 3.1.3 at one point (read as in the notes): ``l (1 - U(x - x_0))
    |x - x_0|^(1/n)`` per branch."""
    return _combine(lambda_nu * _root_branch(nu, nu_0, inv_n),
                    lambda_eps * _root_branch(eps, eps_0, inv_n), p_hmax)


@jit
def _exponential(nu, eps, nu_0, eps_0, lambda_nu, lambda_eps, exp_nu, exp_eps, p_hmax):
    """Section 3.1.4 at one point: ``l (1 - U(x - x_0)) (1 - exp((x - x_0) / T))`` per
    branch, ``exp_nu``, ``exp_eps`` the exponentials (from :func:`_exponentials`)."""
    a = 1.0 - exp_nu if nu < nu_0 else 0.0
    b = 1.0 - exp_eps if eps < eps_0 else 0.0
    return _combine(lambda_nu * a, lambda_eps * b, p_hmax)


def _exponentials(nu, eps, nu_0, eps_0, T_nu, T_eps):
    """``exp((x - x_0) / T)`` of both branches, the exponent clipped at 0 where ``U = 1``
    against overflow. numpy's exp, not the C library's that a kernel calls: the two differ in
    the last bit, and the law keeps the same results with and without numba."""
    return (np.exp(np.minimum(np.subtract(nu, nu_0), 0.0) / T_nu),
            np.exp(np.minimum(np.subtract(eps, eps_0), 0.0) / T_eps))


def _thresholds(q):
    return q["nu_0"], q["eps_0"], q["lambda_nu"], q["lambda_eps"]


def _linear_params(q):
    return (*_thresholds(q), q["c"] * P_FULL)


def _root_params(q):
    return (*_thresholds(q), 1.0 / q["n"], q["c"] * P_FULL)


def _exponential_params(q):
    return (*_thresholds(q), q["T_nu"], q["T_eps"], q["c"] * P_FULL)


def _g(kernel, params):
    """The public ``g(nu, eps, q)`` of a scalar kernel; ``q`` values may be arrays too."""
    def g(nu, eps, q):
        return _pointwise(kernel, 1, nu, eps, *params(q))[..., 0]
    g.__doc__ = kernel.__doc__
    return g


g_piecewise_linear = _g(_linear, _linear_params)
g_quadratic = _g(_quadratic, _linear_params)
g_root = _g(_root, _root_params)


def g_exponential(nu, eps, q):
    """Section 3.1.4: ``l (1 - U(x - x_0)) (1 - exp((x - x_0) / T))`` per branch."""
    nu_0, eps_0, lambda_nu, lambda_eps, T_nu, T_eps, p_hmax = _exponential_params(q)
    exp_nu, exp_eps = _exponentials(nu, eps, nu_0, eps_0, T_nu, T_eps)
    return _pointwise(_exponential, 1, nu, eps, nu_0, eps_0, lambda_nu, lambda_eps, exp_nu,
                      exp_eps, p_hmax)[..., 0]


# The laws of the feedback records: one loop each, as numba compiles no function passed in
# (and inlines no call with *args).

@entry
def _linear_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, params):
    nu_0, eps_0, lambda_nu, lambda_eps, p_hmax = params
    out = np.empty(nu.size)
    for i in range(nu.size):
        g = _linear(nu[i], eps[i], nu_0, eps_0, lambda_nu, lambda_eps, p_hmax)
        out[i] = maximum(0.0, p_h[i] - g)
    return out


@entry
def _quadratic_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, params):
    nu_0, eps_0, lambda_nu, lambda_eps, p_hmax = params
    out = np.empty(nu.size)
    for i in range(nu.size):
        g = _quadratic(nu[i], eps[i], nu_0, eps_0, lambda_nu, lambda_eps, p_hmax)
        out[i] = maximum(0.0, p_h[i] - g)
    return out


@entry
def _root_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, params):
    nu_0, eps_0, lambda_nu, lambda_eps, inv_n, p_hmax = params
    out = np.empty(nu.size)
    for i in range(nu.size):
        g = _root(nu[i], eps[i], nu_0, eps_0, lambda_nu, lambda_eps, inv_n, p_hmax)
        out[i] = maximum(0.0, p_h[i] - g)
    return out


@entry
def _exponential_loop(nu, eps, p_h, exp_nu, exp_eps, params):
    nu_0, eps_0, lambda_nu, lambda_eps, _, _, p_hmax = params
    out = np.empty(nu.size)
    for i in range(nu.size):
        out[i] = maximum(0.0, p_h[i] - _exponential(nu[i], eps[i], nu_0, eps_0, lambda_nu,
                                                    lambda_eps, exp_nu[i], exp_eps[i], p_hmax))
    return out


def _exponential_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, params):
    nu_0, eps_0, _, _, T_nu, T_eps, _ = params
    return _exponential_loop(nu, eps, p_h, *_exponentials(nu, eps, nu_0, eps_0, T_nu, T_eps),
                             params)


def feedback_strategy(name: str, g, q_specs: Mapping[str, Spec], section: str,
                      check_q=None, law=None, params=None) -> Strategy:
    """The record of a stateless section 3.1 feedback ``g(nu, eps, q)``: the command is
    ``max(0, p_h - g)``; ``q_specs`` holds ``nu_0`` (e.g. from ``THRESHOLD_SPECS``). ``law``
    and ``params`` give the same law compiled; without them the record steps ``g`` itself
    (numpy, with ``q`` as its params)."""
    if law is None:
        def law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, q):
            return np.maximum(0.0, p_h - g(nu, eps, q))
        params = dict
    return Strategy(name, section, q_specs, law=law, params=params,
                    creepage_thresholds=lambda q, nu_peak, mu_peak: {"nu_0": q["nu_0"]},
                    check_q=check_q, g=g)


# ---- section 3.2: the tact strategies ----

@entry
def _tact_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, params):
    """Section 3.2, one step of the held reduction where ``active``: hold (two-tact, ``c_3 =
    0``) or raise the pressure by ``c_3 dp`` (three-tact) when ``nu > nu_1``; lower it by
    ``c_1 dp`` for ``nu_2 <= nu <= nu_1`` and by ``c_2 dp`` for ``nu < nu_2``; ``dp = dp_rate
    dt``; the reduction stays in ``0..p_hmax``, so the command ``max(0, p_h - held)`` never
    exceeds ``p_h``. The paper writes the rules on the cylinder pressure with the distributor
    pressure fixed; holding the reduction below a time-varying ``p_h`` keeps the rules and
    lets the cylinder fill with the distributor, where a held pressure would keep a cylinder
    empty through the filling."""
    nu_1, nu_2, c_1, c_2, c_3, dp_rate, p_hmax = params
    dp = dp_rate * dt
    out = np.empty(nu.size)
    for i in range(nu.size):
        if active[i]:
            if nu[i] > nu_1:
                change = -c_3 * dp
            else:
                change = c_1 * dp if nu[i] >= nu_2 else c_2 * dp
            held[i] = minimum(maximum(held[i] + change, 0.0), p_hmax)
        out[i] = maximum(0.0, p_h[i] - held[i])
    return out


def _tact_strategy(name, q_specs, raising):
    """``raising``: three-tact raises the pressure above ``nu_1`` by ``c_3 dp``; two-tact
    holds it (``c_3 = 0``)."""
    def params(q):
        return (q["nu_1"], q["nu_2"], q["c_1"], q["c_2"], q["c_3"] if raising else 0.0,
                q["dp_rate"], q["c"] * P_FULL)
    return Strategy(name, "3.2", q_specs, law=_tact_law, params=params,
                    creepage_thresholds=lambda q, nu_peak, mu_peak: {"nu_1": q["nu_1"],
                                                                     "nu_2": q["nu_2"]},
                    check_q=_check_tact, stateful=True)


# ---- section 3, before 3.1: adaptive thresholds ----

@jit
def _adaptive_threshold(nu_peak, mu_peak, k_nu, k_eps, nu_0_min, nu_0_max, eps_0_max,
                        wheel_radius):
    """``(nu_0, eps_0)`` at one point: ``nu_0 = k_nu nu_peak`` kept in ``nu_0_min..nu_0_max``,
    ``eps_0 = -k_eps mu_peak G / R`` at or beyond ``eps_0_max``."""
    nu_0 = minimum(maximum(k_nu * nu_peak, nu_0_min), nu_0_max)
    eps_0 = minimum(-k_eps * mu_peak * G / wheel_radius, eps_0_max)
    return nu_0, eps_0


def _adaptive_params(q):
    return (q["k_nu"], q["k_eps"], q["nu_0_min"], q["nu_0_max"], q["eps_0_max"],
            q["wheel_radius"], q["lambda_nu"], q["lambda_eps"], 1.0 / q["n"], q["c"] * P_FULL)


def adaptive_thresholds(nu_peak, mu_peak, q):
    """Section 3 (adaptive): ``nu_0 = k_nu nu_peak`` kept in ``nu_0_min..nu_0_max``,
    ``eps_0 = -k_eps mu_peak G / R`` at or beyond ``eps_0_max`` (a non-physical peak, e.g.
    positive, falls back to the bound)."""
    out = _pointwise(_adaptive_threshold, 2, nu_peak, mu_peak, *_adaptive_params(q)[:6])
    return out[..., 0], out[..., 1]


@entry
def _adaptive_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, params):
    """The root feedback (3.1.3) with :func:`adaptive_thresholds` from the peak (two loops:
    numba vectorises each, not the two fused)."""
    k_nu, k_eps, nu_0_min, nu_0_max, eps_0_max, radius, l_nu, l_eps, inv_n, p_hmax = params
    nu_0, eps_0 = np.empty(nu.size), np.empty(nu.size)
    for i in range(nu.size):
        nu_0[i], eps_0[i] = _adaptive_threshold(nu_peak[i], mu_peak[i], k_nu, k_eps, nu_0_min,
                                                nu_0_max, eps_0_max, radius)
    out = np.empty(nu.size)
    for i in range(nu.size):
        g = _root(nu[i], eps[i], nu_0[i], eps_0[i], l_nu, l_eps, inv_n, p_hmax)
        out[i] = maximum(0.0, p_h[i] - g)
    return out


@entry
def _none_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, params):
    """Without the device: the distributor pressure."""
    return p_h.copy()


def _oracle_thresholds(q, nu_peak, mu_peak):
    return {"nu_0": adaptive_thresholds(nu_peak, mu_peak, q)[0]}


def _observer_bounds(q, nu_peak, mu_peak):
    """The observer's peak lives in the device: the plots show the band ``nu_0`` stays in."""
    return {"nu_0_min": q["nu_0_min"], "nu_0_max": q["nu_0_max"]}


def _adaptive_strategy(name, q_specs, inputs, thresholds):
    """``adaptive``: the peak from the device's adhesion observer (``OBSERVER_INPUTS``);
    ``adaptive_oracle``: the plant's true local peak (``PEAK_INPUTS``), which no device can
    measure, an upper bound of what adaptation can give."""
    return Strategy(name, "3 (adaptive), 3.1.3", q_specs, law=_adaptive_law,
                    params=_adaptive_params, creepage_thresholds=thresholds, inputs=inputs,
                    check_q=_check_adaptive)


# ---- the ideal: a bound no device reaches ----

_IDEAL_Q = {
    "inertia": _OBSERVER_Q["inertia"],
    "axle_load": _OBSERVER_Q["axle_load"],
    "brake_moment_per_pa": _OBSERVER_Q["brake_moment_per_pa"],
    "return_pressure": _OBSERVER_Q["return_pressure"],
    "wheel_radius": _ADAPTIVE_Q["wheel_radius"],
    "k_target": Spec("1", 1.2, 0.5, 1.5,
                     "tuned on the shipped scenarios (3 seeds each): just beyond the peak the "
                     "creep force is within a fraction of a per cent of the peak, and with "
                     "adhesion recovery the deeper creepage cleans the rail for the trailing "
                     "axles (low_adhesion_test: shorter than at 1.0 or 1.1)",
                     "target creepage as a multiple of the local peak creepage"),
    "k_clean": Spec("1", 1.5, 0.5, 2.0,
                    "tuned on low_adhesion_test and random_contamination, seeds 1-50: at 1.2 "
                    "(k_target) adaptive was up to 0.46 m shorter on low_adhesion_test in 6 "
                    "seeds, its deeper creepage cleaning the rail for the trailing axles; at "
                    "1.5, 1.8 and 2.0 no device is shorter, the mean stop there 1.35, 1.88 and "
                    "1.96 m shorter than at 1.2; at 1.6 and 1.8 a wheel locks above 1 m/s on "
                    "random_contamination (seeds 70 and 150), at 1.5 in none of seeds 1-200",
                    "target creepage as a multiple of the local peak creepage, with the "
                    "preview, for an axle inside a contaminated stretch whose slip cleans the "
                    "rail for the axles behind it (adhesion recovery on)"),
    "k_p": Spec("Pa", 20.0 * BAR, 0.0, 1e9,
                "tuned on the shipped scenarios (3 seeds each): 0.2 bar per 0.01 creepage "
                "of error", "proportional gain of the creepage feedback"),
    "k_i": Spec("Pa/s", 100.0 * BAR, 0.0, 1e10,
                "tuned on the shipped scenarios: the integral absorbs the wheel-load error of "
                "the feed-forward in about 0.2 s",
                "integral gain of the creepage feedback"),
    "c": _C,
    "vent_rate": CYLINDER_SPECS["vent_rate"],
}
"""The ideal tracker: the device's rigging and wheelset as configured, and its feedback gains."""


INTEGRAL_BAND = 0.5
"""The ideal's integral learns while the creepage error is within this share of the target: the
load error of the feed-forward near the peak, not the dive into a patch."""


@jit
def _ideal_law(nu, eps, p_h, held, active, nu_peak, mu_peak, dt, params):
    """A tracker of the local adhesion peak from the true creepage: the pressure whose disc
    moment equals the peak creep-force moment ``R mu_peak Q`` plus the inertia term ``J |eps*|``
    of a wheel that follows the vehicle at the target creepage (``eps* = (1 + nu*) a / R``, the
    vehicle decelerating at ``a = -mu_peak G``), corrected by a PI feedback on the creepage error
    ``nu - nu*`` (``nu* = k_target nu_peak``); ``held`` is the integral, which learns only near
    the target (:data:`INTEGRAL_BAND`) and not while the command is at a bound that the error
    would drive it beyond."""
    inertia, load, moment_per_pa, return_p, radius, k_target, k_p, k_i, p_hmax = params[:9]
    out = np.empty(nu.size)
    for i in range(nu.size):
        target = k_target * minimum(nu_peak[i], 0.0)
        eps_target = -(1.0 + target) * mu_peak[i] * G / radius
        moment = radius * mu_peak[i] * load - inertia * eps_target
        feed = moment / moment_per_pa + return_p
        error = nu[i] - target
        command = feed + k_p * error + held[i]
        low = maximum(p_h[i] - p_hmax, 0.0)
        if active[i]:
            saturated = (command >= p_h[i] and error > 0.0) or (command <= low and error < 0.0)
            if not saturated and abs(error) <= INTEGRAL_BAND * abs(target):
                held[i] = minimum(maximum(held[i] + k_i * error * dt, -p_hmax), p_hmax)
        out[i] = minimum(maximum(feed + k_p * error + held[i], low), p_h[i])
    return out


HOLD_BUDGET = 0.7
"""The ideal holds the distributor pressure through a contaminated stretch while the slip
velocity it predicts at the stretch's end stays below this share of the vehicle speed. Tuned on
random_contamination, seeds 1-100, with :data:`DIVE_BUDGET`: at 0.6 the mean stop is 0.6 m
longer; at 0.5 without the venting ahead, wheels lock above 1 m/s."""
DIVE_BUDGET = 1.0
"""The ideal vents ahead of a patch where the wheel, entering it at the pressure it has and
venting from there, would slip by more than this share of the vehicle speed (at low speed,
where it would lock). Tuned with :data:`HOLD_BUDGET`: at 0.7, 0.5 and 0.35 a device is shorter
than ideal in 1, 2 and 7 of the seeds (venting ahead of patches that the wheel could have
crossed)."""
HOLD_MIN_SPEED = 0.5
"""Below this speed [m/s] the ideal neither holds nor vents ahead: it only tracks."""
VENT_LAG_S = 0.05
"""Time [s] the ideal allows the valve before the cylinder pressure starts to fall."""


@jit
def _ideal_preview(command, nu, eps, p_h, mu_peak, remaining, to_core, mu_patch, to_low_end,
                   mu_after, v, params):
    """The preview of the ideal, from the stretch each wheelset is in or the patch ahead
    (:mod:`.preview`). Through a stretch that the wheelset can cross at the full distributor
    pressure without its slip velocity passing :data:`HOLD_BUDGET` of the vehicle speed, it
    keeps that pressure: the slip it builds comes back as braking force when the rail grips
    again, where venting would lose the refill time. The prediction: slip velocity ``-nu v``
    now, growing at the larger of ``R (M_f(p_h) - R mu Q) / J`` (``mu`` the lower of the local
    peak and the stretch's lowest) and what the true angular acceleration shows up to the end
    of the stretch's lowest patch, then at ``R (M_f(p_h) - R mu_after Q) / J`` to the stretch's
    end (``mu_after`` the lowest peak beyond that patch). A low patch inside a higher one thus
    ends where the low patch ends: predicted at its peak to the stretch's end, the wheel would
    refill only after leaving it. Ahead of a patch whose dive would slip by more than
    :data:`DIVE_BUDGET` of the speed before the cylinder has vented to the patch's level, it
    vents ahead so as to enter at that level (the vent rate of the device, ``vent_rate`` in
    ``q``). Elsewhere the tracker's command."""
    inertia, load, moment_per_pa, return_p, radius = params[:5]
    vent_rate = params[9]
    out = command.copy()
    for i in range(command.size):
        speed = abs(v[i])
        if speed < HOLD_MIN_SPEED or not to_core[i] < np.inf:
            continue
        mu = minimum(mu_peak[i], mu_patch[i])
        moment = moment_per_pa * maximum(p_h[i] - return_p, 0.0)
        if remaining[i] > 0.0:
            growth = maximum(radius * (moment - radius * mu * load) / inertia,
                             -radius * eps[i] - G * mu)
            later = radius * (moment - radius * mu_after[i] * load) / inertia
            slip = (-nu[i] * speed + maximum(growth, 0.0) * to_low_end[i] / speed
                    + maximum(later, 0.0) * (remaining[i] - to_low_end[i]) / speed)
            if slip < HOLD_BUDGET * speed:
                out[i] = p_h[i]
                continue
        if to_core[i] > 0.0:
            level = radius * mu_patch[i] * load / moment_per_pa + return_p
            growth = radius * (moment - radius * mu_patch[i] * load) / inertia
            venting = maximum(p_h[i] - level, 0.0) / vent_rate + VENT_LAG_S
            if 0.5 * growth * venting > DIVE_BUDGET * speed:
                ahead = level + vent_rate * maximum(to_core[i] / speed - VENT_LAG_S, 0.0)
                out[i] = maximum(minimum(out[i], ahead), 0.0)
    return out


def _ideal_aim(nu_peak, cleaning, params):
    """Where the axle cleans the rail for those behind (``cleaning``), ``k_clean / k_target``
    times the peak creepage: its deeper slip raises their peak for a small loss of its own."""
    k_target, k_clean = params[5], params[10]
    return nu_peak * np.where(cleaning > 0.0, k_clean / k_target, 1.0)


def _ideal_params(q):
    return (q["inertia"], q["axle_load"], q["brake_moment_per_pa"], q["return_pressure"],
            q["wheel_radius"], q["k_target"], q["k_p"], q["k_i"], q["c"] * P_FULL,
            q["vent_rate"], q["k_clean"])


def _ideal_thresholds(q, nu_peak, mu_peak):
    return {"nu_target": q["k_target"] * np.minimum(nu_peak, 0.0)}


# ---- the registry ----

REGISTRY: dict[str, Strategy] = {s.name: s for s in (
    Strategy("none", "5 (without the device)", {}, law=_none_law, params=lambda q: (),
             creepage_thresholds=lambda q, nu_peak, mu_peak: {}),
    feedback_strategy("piecewise_linear", g_piecewise_linear, _LINEAR_Q, "3.1.1",
                      law=_linear_law, params=_linear_params),
    feedback_strategy("quadratic", g_quadratic, _QUADRATIC_Q, "3.1.2", law=_quadratic_law,
                      params=_linear_params),
    feedback_strategy("root", g_root, _ROOT_Q, "3.1.3", check_q=_check_root, law=_root_law,
                      params=_root_params),
    feedback_strategy("exponential", g_exponential, _EXPONENTIAL_Q, "3.1.4",
                      law=_exponential_law, params=_exponential_params),
    _tact_strategy("two_tact", _TACT_Q, raising=False),
    _tact_strategy("three_tact", _THREE_TACT_Q, raising=True),
    _adaptive_strategy("adaptive", _OBSERVER_Q, OBSERVER_INPUTS, _observer_bounds),
    _adaptive_strategy("adaptive_oracle", _ADAPTIVE_Q, PEAK_INPUTS, _oracle_thresholds),
    Strategy("ideal", "bound (no device): local-peak tracker with preview", _IDEAL_Q,
             law=_ideal_law, params=_ideal_params, creepage_thresholds=_ideal_thresholds,
             inputs=PEAK_INPUTS + TRUE_INPUTS + PREVIEW_INPUTS, stateful=True,
             preview=_ideal_preview, aim=_ideal_aim),
)}
"""Every strategy by name, in the order of the paper (``none`` first, as the reference)."""
STRATEGIES = tuple(REGISTRY)
DEFAULT_STRATEGY = "root"
"""The paper's conclusion names the root strategy the best."""


def strategy(name: str) -> Strategy:
    """The record of strategy ``name``."""
    if name not in REGISTRY:
        raise ParameterError(f"control.strategy: unknown {name!r}; allowed: "
                             f"{', '.join(STRATEGIES)}")
    return REGISTRY[name]


def q_specs(name: str) -> dict[str, Spec]:
    """The parameter table of strategy ``name``."""
    return dict(strategy(name).q_specs)


def default_q(name: str) -> dict:
    """The default parameter vector ``q`` of strategy ``name``."""
    return validate_q(name, {})


def validate_q(name: str, q: Mapping[str, object] | None) -> dict:
    """``q`` with defaults filled in, checked key by key and for the relations between keys."""
    return strategy(name).validate_q(q)
