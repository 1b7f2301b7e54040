"""The anti-slip controllers of the paper, section 3, one per wheelset; pressures in Pa.

Feedback functions (section 3.1) give the cylinder-pressure reduction ``g(nu, eps, q)`` in
``0..p_hmax`` from the creepage ``nu`` and the angular acceleration ``eps`` (both negative while
braking); the axle's command is ``max(0, p_h - g)``. The two- and three-tact strategies
(section 3.2) step a held reduction once per control period. ``adaptive`` is the root feedback
with thresholds taken from the local tribology (section 3, before 3.1). Every function works
elementwise on arrays of any shape, so a batch of axles gives bit for bit what separate
single-axle controllers give.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from .params import BAR, G, ParameterError, Spec, check, check_all

P_FULL = 3.8 * BAR
"""Full-service cylinder pressure [Pa]; the paper's ``p_hmax = c * 3.8 bar``."""

STRATEGIES = ("none", "piecewise_linear", "quadratic", "root", "exponential",
              "two_tact", "three_tact", "adaptive")
FEEDBACK = ("piecewise_linear", "quadratic", "root", "exponential")
TACT = ("two_tact", "three_tact")

# Design figures behind the defaults (the paper gives no numbers).
ROLLING_EPS = 1.1 / 0.46
"""Angular deceleration [rad/s^2] of a wheel (R = 0.46 m) rolling under 1.1 m/s^2 service braking."""
D_NU = 0.02
"""Creepage beyond ``nu_0`` at which the default feedback reaches the full reduction."""
D_EPS = 5.0
"""Angular acceleration [rad/s^2] beyond ``eps_0`` at which the default reaches the full reduction."""
EXP_LEVEL = 4.0 * BAR
"""Default exponential level ``lambda`` [Pa], just above ``P_FULL`` so that the curve reaches it."""

_FULL = "full reduction p_hmax = 3.8 bar (c = 1)"
_C = Spec("1", 1.0, 0.0, 1.0,
          "paper 3.1.1: p_hmax = c * 3.8 bar, 0 <= c <= 1; c = 1 lets the device empty the cylinder",
          "factor of the largest reduction p_hmax = c * 3.8 bar")
_NU_0 = Spec("1", -0.04, -0.5, -1e-3,
             "no number in the paper: beyond the dry-rail adhesion peak (creepage -0.005 to -0.02) "
             "and far from macro-sliding (-1); twice the far end of the dry peak",
             "commanded creepage nu_0: the device acts when nu < nu_0")
_EPS_0 = Spec("rad/s^2", -10.0, -200.0, -0.1,
              f"no number in the paper: about 4 times the {ROLLING_EPS:.1f} rad/s^2 a wheel "
              "(R = 0.46 m) shows rolling under 1.1 m/s^2 dry-rail service braking",
              "limit angular acceleration eps_0: the device acts when eps < eps_0")
_THRESHOLDS = {"nu_0": _NU_0, "eps_0": _EPS_0, "c": _C}


def _slope(unit, default, lo, hi, law, dist, what):
    return Spec(unit, default, lo, hi, f"paper 3.1 gives no number: {_FULL} reached {dist} "
                f"beyond the threshold, {law}", what)


_ROOT = {
    **_THRESHOLDS,
    "lambda_nu": _slope("Pa", P_FULL / math.sqrt(D_NU), 1e3, 1e10,
                        f"3.8e5 Pa / {D_NU:g}^(1/2)", D_NU, "root slope of the creepage branch"),
    "lambda_eps": _slope("Pa/(rad/s^2)^(1/n)", P_FULL / math.sqrt(D_EPS), 1.0, 1e8,
                         f"3.8e5 Pa / {D_EPS:g}^(1/2)", f"{D_EPS:g} rad/s^2",
                         "root slope of the angular-acceleration branch"),
    "n": Spec("1", 2.0, 1.0, 10.0, "paper 3.1.3: the square root (n = 2); any root exponent n > 1",
              "root exponent; the default slopes reach p_hmax at the design distance only for n = 2"),
}

Q_SPECS: dict[str, dict[str, Spec]] = {
    "none": {},
    "piecewise_linear": {
        **_THRESHOLDS,
        "lambda_nu": _slope("Pa", -P_FULL / D_NU, -1e10, -1e3, f"-3.8e5 Pa / {D_NU:g}", D_NU,
                            "slope of the creepage branch (negative, paper 3.1.1)"),
        "lambda_eps": _slope("Pa/(rad/s^2)", -P_FULL / D_EPS, -1e8, -1.0,
                             f"-3.8e5 Pa / {D_EPS:g}", f"{D_EPS:g} rad/s^2",
                             "slope of the angular-acceleration branch (negative, paper 3.1.1)"),
    },
    "quadratic": {
        **_THRESHOLDS,
        "lambda_nu": _slope("Pa", P_FULL / D_NU**2, 1e3, 1e13, f"3.8e5 Pa / {D_NU:g}^2", D_NU,
                            "parabola factor of the creepage branch"),
        "lambda_eps": _slope("Pa/(rad/s^2)^2", P_FULL / D_EPS**2, 0.1, 1e9,
                             f"3.8e5 Pa / {D_EPS:g}^2", f"{D_EPS:g} rad/s^2",
                             "parabola factor of the angular-acceleration branch"),
    },
    "root": _ROOT,
    "exponential": {
        **_THRESHOLDS,
        "lambda_nu": Spec("Pa", EXP_LEVEL, 1e3, 1e7,
                          "no number in the paper: the level the branch tends to, 4 bar, just "
                          "above 3.8 bar so that the branch reaches p_hmax", "exponential level"),
        "lambda_eps": Spec("Pa", EXP_LEVEL, 1e3, 1e7, "as lambda_nu", "exponential level"),
        "T_nu": _slope("1", D_NU / math.log(EXP_LEVEL / (EXP_LEVEL - P_FULL)), 1e-4, 1.0,
                       f"T = {D_NU:g} / ln(4 / (4 - 3.8))", D_NU, "creepage scale of the exponential"),
        "T_eps": _slope("rad/s^2", D_EPS / math.log(EXP_LEVEL / (EXP_LEVEL - P_FULL)), 1e-2, 100.0,
                        f"T = {D_EPS:g} / ln(4 / (4 - 3.8))", f"{D_EPS:g} rad/s^2",
                        "angular-acceleration scale of the exponential"),
    },
}

_TACT = {
    "nu_1": Spec("1", -0.03, -0.5, -1e-3,
                 "paper 3.2 gives no number: the critical interval starts just beyond the dry-rail "
                 "adhesion peak (creepage -0.005 to -0.02)", "upper end of the critical interval"),
    "nu_2": Spec("1", -0.06, -1.0, -2e-3,
                 "paper 3.2 gives no number: twice nu_1, still far from macro-sliding (-1)",
                 "lower end of the critical interval (nu_2 < nu_1)"),
    "c_1": Spec("1", 1.0, 0.0, 100.0, "paper 3.2: the unit step factor; slow lowering "
                "c_1 * dp_rate = 1.25 bar/s empties a 3.8 bar cylinder in 3 s",
                "step factor inside the critical interval"),
    "c_2": Spec("1", 6.0, 0.0, 100.0, "paper 3.2: c_2 about 5 to 7 times c_1; 7.5 bar/s empties "
                "3.8 bar in 0.5 s, the order of a dump valve", "step factor beyond the interval"),
    "dp_rate": Spec("Pa/s", 1.25 * BAR, 1e2, 1e7,
                    "paper 3.2: a very small pressure change dp per step, no number; given as a rate "
                    "so that dp = dp_rate * dt (0.0125 bar at 10 ms) and the strategy does not depend "
                    "on the control period", "pressure change rate dp/dt of one unit step"),
    "c": _C,
}
Q_SPECS["two_tact"] = _TACT
Q_SPECS["three_tact"] = {
    **_TACT,
    "c_3": Spec("1", 1.0, 0.0, 100.0, "paper 3.2: c_1 = c_3 gives a balanced operation",
                "raising step factor when nu > nu_1"),
}
Q_SPECS["adaptive"] = {
    **{k: s for k, s in _ROOT.items() if k not in ("nu_0", "eps_0")},
    "k_nu": Spec("1", 2.0, 1.0, 20.0, "no number in the paper: nu_0 = k_nu * nu_peak, twice the "
                 "creepage of the local adhesion peak (just onto the falling branch)",
                 "creepage threshold as a multiple of the local peak creepage"),
    "k_eps": Spec("1", 2.0, 1.0, 20.0, "no number in the paper: eps_0 = -k_eps * mu_peak * G / R; a "
                  "wheel rolling at the adhesion limit decelerates at mu_peak * G / R, doubled "
                  "(-12.8 rad/s^2 at mu_peak = 0.3, near the fixed default -10)",
                  "angular-acceleration threshold as a multiple of the adhesion-limit deceleration"),
    "nu_0_max": Spec("1", -0.01, -0.5, -1e-3, "keeps nu_0 beyond the creepage of a wheel rolling "
                     "under dry-rail service braking (-0.002 to -0.005, typical)",
                     "least negative creepage threshold"),
    "eps_0_max": Spec("rad/s^2", -3.0, -200.0, -0.1,
                      f"keeps eps_0 beyond the {ROLLING_EPS:.1f} rad/s^2 of a wheel rolling under "
                      "service braking, so that a rolling wheel on oil is not released",
                      "least negative angular-acceleration threshold"),
    "wheel_radius": Spec("m", 0.46, 0.2, 0.7, "920 mm new wheel of a UIC-Z1 class coach",
                         "wheel radius R configured in the device"),
}

CONTROLLER_SPECS = {
    "safety_timer_s": Spec("s", 7.0, 0.1, 120.0,
                           "Open Rails locks a dump valve out after 7 s of continuous venting until "
                           "standstill; EN 15595:2018 5.1.4 has a normative WSP watchdog clause whose "
                           "value was not available", "longest continuous pressure reduction"),
    "dt": Spec("s", 0.01, 1e-4, 1.0, "10 ms, a common WSP control period (typical)",
               "control period"),
}
REDUCTION_TOLERANCE = 0.01 * BAR
"""A command this far [Pa] or more below ``p_h`` counts as a reduction for the safety timer."""


def q_specs(strategy: str) -> dict[str, Spec]:
    """The parameter table of ``strategy``."""
    if strategy not in Q_SPECS:
        raise ParameterError(f"control.strategy: unknown {strategy!r}; allowed: {', '.join(STRATEGIES)}")
    return dict(Q_SPECS[strategy])


def default_q(strategy: str) -> dict:
    """The default parameter vector ``q`` of ``strategy``."""
    return validate_q(strategy, {})


def validate_q(strategy: str, q: Mapping[str, object] | None) -> dict:
    """``q`` with defaults filled in, checked key by key and for the relations between keys."""
    section = f"q[{strategy}]"
    if q is None:
        q = {}
    if not isinstance(q, Mapping):
        raise ParameterError(f"{section}: expected a mapping, got {type(q).__name__}")
    specs = q_specs(strategy)
    out = check_all(section, q, specs)
    if "n" in out and not out["n"] > 1.0:
        raise ParameterError(
            f"{section}.n: the root exponent must be > 1 (allowed (1, 10]), got {out['n']:g}")
    if strategy in TACT:
        if not out["nu_2"] < out["nu_1"]:
            raise ParameterError(f"{section}.nu_2: {out['nu_2']:g} must be below nu_1 = {out['nu_1']:g} "
                                 f"(nu_2 < nu_1 < 0; nu_2 allowed {specs['nu_2'].range_text()})")
        if not out["c_2"] >= out["c_1"]:
            raise ParameterError(f"{section}.c_2: {out['c_2']:g} must not be below c_1 = {out['c_1']:g} "
                                 f"(deeper creepage lowers faster; allowed {specs['c_2'].range_text()})")
    return out


def _combine(a, b, q):
    """The outer ``min(p_hmax, max(max(0, a), max(0, b)))`` common to section 3.1."""
    return np.minimum(q["c"] * P_FULL, np.maximum(np.maximum(0.0, a), np.maximum(0.0, b)))


def _beyond(x, x0, value):
    """``(1 - U(x - x0)) * value``: ``value`` where ``x < x0``, else 0 (also for infinite ``value``)."""
    return np.where(np.asarray(x) < x0, value, 0.0)


def g_piecewise_linear(nu, eps, q):
    """Section 3.1.1: ``min(p_hmax, max(0, l_nu (nu - nu_0), l_eps (eps - eps_0)))``, slopes < 0."""
    return _combine(q["lambda_nu"] * (nu - q["nu_0"]), q["lambda_eps"] * (eps - q["eps_0"]), q)


def g_quadratic(nu, eps, q):
    """Section 3.1.2: ``l (1 - U(x - x_0)) (x - x_0)^2`` per branch, joining zero smoothly."""
    return _combine(q["lambda_nu"] * _beyond(nu, q["nu_0"], (nu - q["nu_0"]) ** 2),
                    q["lambda_eps"] * _beyond(eps, q["eps_0"], (eps - q["eps_0"]) ** 2), q)


def g_root(nu, eps, q):
    """Section 3.1.3 (read as in the notes): ``l (1 - U(x - x_0)) |x - x_0|^(1/n)`` per branch."""
    inv_n = 1.0 / q["n"]
    return _combine(q["lambda_nu"] * _beyond(nu, q["nu_0"], np.abs(nu - q["nu_0"]) ** inv_n),
                    q["lambda_eps"] * _beyond(eps, q["eps_0"], np.abs(eps - q["eps_0"]) ** inv_n), q)


def g_exponential(nu, eps, q):
    """Section 3.1.4: ``l (1 - U(x - x_0)) (1 - exp((x - x_0) / T))`` per branch."""
    def branch(x, x0, lam, scale):  # the exponent is clipped at 0 where U = 1, to avoid overflow
        return lam * _beyond(x, x0, 1.0 - np.exp(np.minimum(x - x0, 0.0) / scale))
    return _combine(branch(nu, q["nu_0"], q["lambda_nu"], q["T_nu"]),
                    branch(eps, q["eps_0"], q["lambda_eps"], q["T_eps"]), q)


G_FUNCTIONS = {"piecewise_linear": g_piecewise_linear, "quadratic": g_quadratic,
               "root": g_root, "exponential": g_exponential}


def adaptive_thresholds(nu_peak, mu_peak, q):
    """Section 3 (adaptive): ``nu_0 = k_nu nu_peak``, ``eps_0 = -k_eps mu_peak G / R``, each kept
    at or beyond its ``*_max`` (a non-physical peak, e.g. positive, falls back to that bound)."""
    nu_0 = np.minimum(q["k_nu"] * np.asarray(nu_peak, dtype=float), q["nu_0_max"])
    eps_0 = np.minimum(-q["k_eps"] * np.asarray(mu_peak, dtype=float) * G / q["wheel_radius"],
                       q["eps_0_max"])
    return nu_0, eps_0


def thresholds(strategy: str, q: Mapping | None = None, nu_peak=None, mu_peak=None):
    """``(nu_0, eps_0)`` where the device starts to act; ``(nu_1, nu_2)`` for the tact strategies,
    ``(nan, nan)`` for ``none``; arrays shaped like ``nu_peak`` for ``adaptive``."""
    q = validate_q(strategy, q)
    if strategy in FEEDBACK:
        return q["nu_0"], q["eps_0"]
    if strategy in TACT:
        return q["nu_1"], q["nu_2"]
    if strategy == "adaptive":
        if nu_peak is None or mu_peak is None:
            raise ValueError("adaptive thresholds need nu_peak and mu_peak")
        return adaptive_thresholds(nu_peak, mu_peak, q)
    return math.nan, math.nan


class AxleController:
    """One controller per element of ``shape`` (e.g. ``(runs, 4)``), stepped once per control period.

    Safety timer: an element that commands a reduction (at least ``REDUCTION_TOLERANCE`` below
    ``p_h``) for more than ``safety_timer_s`` without a break is locked out and commands ``p_h``
    until :meth:`reset` (the owner calls it at standstill or for a new run). A non-finite input or a
    negative ``p_h`` is no valid measurement: that element commands ``p_h`` (or ``P_FULL`` when
    ``p_h`` itself is not finite), keeps its state and counts it in ``invalid_inputs``.
    """

    def __init__(self, strategy: str, q: Mapping | None = None, dt: float = 0.01, shape=(1,),
                 safety_timer_s: float = CONTROLLER_SPECS["safety_timer_s"].default):
        self.q = validate_q(strategy, q)
        self.strategy = strategy
        self.dt = check("control.dt", dt, CONTROLLER_SPECS["dt"])
        self.safety_timer_s = check("control.safety_timer_s", safety_timer_s,
                                    CONTROLLER_SPECS["safety_timer_s"])
        self.shape = tuple(np.zeros(shape).shape)
        self._lockout_steps = int(round(self.safety_timer_s / self.dt))
        self.reset()

    def reset(self) -> None:
        """Clear held reductions, safety-timer state, lock-outs and the invalid-input counts."""
        self.reduction = np.zeros(self.shape)
        """Held reduction [Pa] of the tact strategies; the command is ``max(0, p_h - reduction)``."""
        self.venting_steps = np.zeros(self.shape, dtype=np.int64)
        self.locked_out = np.zeros(self.shape, dtype=bool)
        self.invalid_inputs = np.zeros(self.shape, dtype=np.int64)

    @property
    def venting_time(self) -> np.ndarray:
        """Time [s] of the current uninterrupted reduction, per element."""
        return self.venting_steps * self.dt

    def _input(self, name, x):
        try:
            return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), self.shape))
        except ValueError:
            raise ValueError(f"{name}: shape {np.shape(x)} does not fit the controller's {self.shape}") from None

    def step(self, creepage, ang_acc, p_h, nu_peak=None, mu_peak=None) -> np.ndarray:
        """Commanded cylinder pressure [Pa] for this period. ``p_h`` may be shaped ``shape[:-1]``
        (one distributor per run). ``adaptive`` needs ``nu_peak`` and ``mu_peak``."""
        p_h = np.asarray(p_h, dtype=float)
        if len(self.shape) > 1 and p_h.ndim and p_h.shape == self.shape[:-1]:
            p_h = p_h[..., None]
        p_h = self._input("p_h", p_h)
        nu, eps = self._input("creepage", creepage), self._input("ang_acc", ang_acc)
        valid = np.isfinite(nu) & np.isfinite(eps) & np.isfinite(p_h) & (p_h >= 0.0)
        if self.strategy == "adaptive":
            if nu_peak is None or mu_peak is None:
                raise ValueError("the adaptive strategy needs nu_peak and mu_peak")
            nu_peak, mu_peak = self._input("nu_peak", nu_peak), self._input("mu_peak", mu_peak)
            valid &= np.isfinite(nu_peak) & np.isfinite(mu_peak)
            nu_peak, mu_peak = np.where(valid, nu_peak, -1.0), np.where(valid, mu_peak, 0.0)
        nu, eps = np.where(valid, nu, 0.0), np.where(valid, eps, 0.0)
        fail_safe = np.where(np.isfinite(p_h), np.maximum(p_h, 0.0), P_FULL)
        p_ok = np.where(valid, p_h, 0.0)
        command = np.where(valid, self._command(nu, eps, p_ok, valid, nu_peak, mu_peak), fail_safe)

        reducing = valid & ~self.locked_out & (command < p_ok - REDUCTION_TOLERANCE)
        self.venting_steps = np.where(reducing, self.venting_steps + 1, 0)
        self.locked_out = self.locked_out | (self.venting_steps > self._lockout_steps)
        self.invalid_inputs = self.invalid_inputs + ~valid
        return np.where(self.locked_out, fail_safe, command)

    def _command(self, nu, eps, p_h, valid, nu_peak, mu_peak):
        q = self.q
        if self.strategy in FEEDBACK:
            return np.maximum(0.0, p_h - G_FUNCTIONS[self.strategy](nu, eps, q))
        if self.strategy == "adaptive":
            nu_0, eps_0 = adaptive_thresholds(nu_peak, mu_peak, q)
            return np.maximum(0.0, p_h - g_root(nu, eps, {**q, "nu_0": nu_0, "eps_0": eps_0}))
        if self.strategy in TACT:
            self._tact(nu, valid & ~self.locked_out)
            return np.maximum(0.0, p_h - self.reduction)
        return p_h

    def _tact(self, nu, active):
        """Section 3.2, one step of the held reduction: hold (two-tact) or raise the pressure by
        ``c_3 dp`` (three-tact) when ``nu > nu_1``; lower it by ``c_1 dp`` for ``nu_2 <= nu <= nu_1``
        and by ``c_2 dp`` for ``nu < nu_2``; ``dp = dp_rate dt``; the reduction stays in
        ``0..p_hmax``, so the command never exceeds ``p_h``. The paper writes the rules on the
        cylinder pressure with the distributor pressure fixed; holding the reduction below a
        time-varying ``p_h`` keeps the rules and lets the cylinder fill with the distributor,
        where a held pressure would keep a cylinder empty through the filling."""
        q = self.q
        dp = q["dp_rate"] * self.dt
        above = -q["c_3"] * dp if self.strategy == "three_tact" else 0.0
        change = np.where(nu > q["nu_1"], above, np.where(nu >= q["nu_2"], q["c_1"] * dp, q["c_2"] * dp))
        stepped = np.clip(self.reduction + change, 0.0, q["c"] * P_FULL)
        self.reduction = np.where(active, stepped, self.reduction)
