"""The strategy records of section 3: the feedback functions against the paper's formulas, the
registry, the parameter tables and their checks."""
from __future__ import annotations

import math
import re
from itertools import pairwise

import numpy as np
import pytest

from antislip_ros.core import control, strategies
from antislip_ros.core.params import G, ParameterError
from antislip_ros.core.strategies import P_FULL

PAPER_FEEDBACK = ("piecewise_linear", "quadratic", "root", "exponential")

NU_GRID = [-1.0, -0.3, -0.1, -0.071, -0.05, -0.04, -0.035, -0.0301, -0.03, -0.02, -0.003, 0.0,
           0.05]
EPS_GRID = [-300.0, -40.0, -17.5, -12.0, -9.0, -8.0, -7.99, -6.0, -2.4, 0.0, 5.0]

# Non-default q for every function, so that each parameter has to be used to match.
Q = {
    "piecewise_linear": dict(nu_0=-0.03, eps_0=-8.0, c=0.7, lambda_nu=-2.5e7, lambda_eps=-6.0e4),
    "quadratic": dict(nu_0=-0.03, eps_0=-8.0, c=0.7, lambda_nu=1.2e9, lambda_eps=2.0e4),
    "root": dict(nu_0=-0.03, eps_0=-8.0, c=0.7, lambda_nu=3.0e6, lambda_eps=1.5e5, n=3.0),
    "exponential": dict(nu_0=-0.03, eps_0=-8.0, c=0.7, lambda_nu=3.5e5, lambda_eps=2.9e5,
                        T_nu=0.01, T_eps=3.0),
}


def paper_g(kind, nu, eps, q):
    """Section 3.1's formula for one point, written out with ``math``; U(0) = 1."""
    def U(x):
        return 1.0 if x >= 0.0 else 0.0

    def branch(x, x0, lam, scale):
        if kind == "piecewise_linear":
            return lam * (x - x0)
        if kind == "quadratic":
            return lam * (1.0 - U(x - x0)) * (x - x0) ** 2
        if kind == "root":
            return lam * (1.0 - U(x - x0)) * abs(x - x0) ** (1.0 / q["n"])
        return lam * (1.0 - U(x - x0)) * (1.0 - math.exp((x - x0) / scale)) if x < x0 else 0.0

    a = branch(nu, q["nu_0"], q["lambda_nu"], q.get("T_nu"))
    b = branch(eps, q["eps_0"], q["lambda_eps"], q.get("T_eps"))
    return min(q["c"] * 3.8e5, max(max(0.0, a), max(0.0, b)))


@pytest.mark.parametrize("kind", PAPER_FEEDBACK)
@pytest.mark.parametrize("which", ["given", "default"])
def test_feedback_function_matches_the_paper_on_a_grid(kind, which):
    q = strategies.validate_q(kind, Q[kind] if which == "given" else {})
    nu, eps = np.meshgrid(NU_GRID, EPS_GRID, indexing="ij")
    got = strategies.strategy(kind).g(nu, eps, q)
    expected = np.array([[paper_g(kind, n, e, q) for e in EPS_GRID] for n in NU_GRID])
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9)
    assert got.max() == pytest.approx(q["c"] * 3.8e5)  # the grid reaches saturation
    assert np.count_nonzero((got > 0.0) & (got < q["c"] * 3.8e5)) >= 10  # and the graded part


@pytest.mark.parametrize("kind", PAPER_FEEDBACK)
def test_feedback_is_bounded_and_zero_before_the_thresholds(kind):
    q = strategies.validate_q(kind, Q[kind])
    rng = np.random.default_rng(3)
    nu = np.concatenate([rng.uniform(-0.1, 0.02, 4000), [-np.inf, np.inf]])
    eps = np.concatenate([rng.uniform(-30.0, 10.0, 4000), [np.inf, -np.inf]])
    g = strategies.strategy(kind).g(nu, eps, q)
    assert np.all((g >= 0.0) & (g <= 0.7 * 3.8e5))
    quiet = (nu >= q["nu_0"]) & (eps >= q["eps_0"])
    assert quiet.sum() > 100 and np.all(g[quiet] == 0.0)
    assert np.all(g[~quiet] > 0.0)
    assert g[-2] == g[-1] == 0.7 * 3.8e5


def one_sided(kind, x0_name, h):
    """g at the threshold, just beyond it and just before it along one branch (the other quiet)."""
    q = strategies.validate_q(kind, Q[kind])
    g = strategies.strategy(kind).g
    if x0_name == "nu_0":
        return q, g(q["nu_0"] + np.array([0.0, -h, h]), 0.0, q)
    return q, g(0.0, q["eps_0"] + np.array([0.0, -h, h]), q)


def along(kind, x0_name, x, q):
    return paper_g(kind, x, 0.0, q) if x0_name == "nu_0" else paper_g(kind, 0.0, x, q)


def saturation_point(kind, x0_name, q):
    """Where the paper's branch reaches p_hmax, by bisection."""
    p_hmax = q["c"] * 3.8e5
    lo, hi = q[x0_name] - (1.0 if x0_name == "nu_0" else 300.0), q[x0_name]
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if along(kind, x0_name, mid, q) >= p_hmax else (lo, mid)
    return lo


@pytest.mark.parametrize("kind", PAPER_FEEDBACK)
@pytest.mark.parametrize("x0_name", ["nu_0", "eps_0"])
def test_feedback_is_continuous_at_the_threshold_and_the_saturation(kind, x0_name):
    steps = (1e-3, 1e-7, 1e-11, 1e-15) if x0_name == "nu_0" else (1e-2, 1e-6, 1e-10, 1e-13)
    beyond = []
    for h in steps:
        q, (at, past, before) = one_sided(kind, x0_name, h)
        assert at == 0.0 and before == 0.0 and past > 0.0
        beyond.append(past)
    p_hmax = q["c"] * 3.8e5
    assert all(a > b for a, b in pairwise(beyond)) and beyond[-1] < 1e-3 * p_hmax
    x_sat = saturation_point(kind, x0_name, q)
    g = strategies.strategy(kind).g
    for h in (1e-6, 1e-9):
        x = np.array([x_sat - h, x_sat + h])
        inside, outside = g(x, 0.0, q) if x0_name == "nu_0" else g(0.0, x, q)
        assert inside == p_hmax and 0.0 < p_hmax - outside < 1e-3 * p_hmax * h / 1e-6


@pytest.mark.parametrize("x0_name", ["nu_0", "eps_0"])
def test_quadratic_joins_zero_with_zero_slope_linear_does_not(x0_name):
    for kind, slope_at_zero in (("quadratic", True), ("piecewise_linear", False)):
        slopes = []
        for h in (1e-3, 1e-5):
            q, (at, beyond, before) = one_sided(kind, x0_name, h)
            slopes.append((beyond - at) / h)
        lam = abs(q["lambda_nu" if x0_name == "nu_0" else "lambda_eps"])
        if slope_at_zero:
            assert slopes[1] == pytest.approx(lam * 1e-5, rel=1e-6)  # the slope is lambda * h -> 0
        else:
            assert slopes[1] == pytest.approx(lam, rel=1e-6)


def test_root_starts_faster_than_linear_with_the_same_full_reduction_distance():
    lin, root = strategies.default_q("piecewise_linear"), strategies.default_q("root")
    small = lin["nu_0"] - 0.002
    linear = strategies.g_piecewise_linear(small, 0.0, lin)
    assert strategies.g_root(small, 0.0, root) > 2.0 * linear


@pytest.mark.parametrize("kind", PAPER_FEEDBACK)
def test_defaults_spare_a_rolling_wheel_and_release_a_sliding_one(kind):
    q = strategies.default_q(kind)
    g = strategies.strategy(kind).g
    assert g(-0.005, -strategies.ROLLING_EPS, q) == 0.0
    assert g(q["nu_0"] - strategies.D_NU, 0.0, q) == pytest.approx(P_FULL, rel=1e-9)
    assert g(0.0, q["eps_0"] - strategies.D_EPS, q) == pytest.approx(P_FULL, rel=1e-9)
    assert g(q["nu_0"] - 0.5 * strategies.D_NU, 0.0, q) < P_FULL


# ---- registry ----

def test_registry_holds_the_papers_strategies_first_in_order():
    paper = ("none", *PAPER_FEEDBACK, "two_tact", "three_tact", "adaptive")
    assert control.STRATEGIES[:len(paper)] == paper  # a new strategy follows them
    assert all(control.strategy(name).name == name for name in control.STRATEGIES)
    assert all(control.strategy(name).section for name in control.STRATEGIES)
    assert control.DEFAULT_STRATEGY == "root"
    records = [control.strategy(name) for name in paper]
    assert [r.name for r in records if r.observes] == ["adaptive"]
    assert [control.strategy(n).name for n in control.STRATEGIES
            if control.strategy(n).needs_peak] == ["adaptive_oracle", "ideal"]
    assert [n for n in control.STRATEGIES
            if control.strategy(n).reads_true_creepage] == ["ideal"]
    assert [r.name for r in records if r.stateful] == ["two_tact", "three_tact"]
    assert [r.name for r in records if r.g] == list(PAPER_FEEDBACK)


def test_unknown_strategy_names_the_allowed_ones():
    for lookup in (control.strategy, control.q_specs, control.default_q):
        text = f"control.strategy: unknown 'pid'; allowed: {', '.join(control.STRATEGIES)}"
        with pytest.raises(ParameterError, match=re.escape(text)):
            lookup("pid")


def test_feedback_strategy_builds_a_stateless_record():
    def g_half(nu, eps, q):
        return np.where(np.asarray(nu) < q["nu_0"], 0.5 * q["c"] * P_FULL, 0.0)

    record = strategies.feedback_strategy("half", g_half, strategies.THRESHOLD_SPECS, "test")
    assert not record.needs_peak and not record.stateful and record.g is g_half
    assert record.thresholds({"nu_0": -0.05}) == {"nu_0": -0.05}
    x = strategies.Period(np.array([-0.1, -0.01]), np.zeros(2), np.array([1.0e5, 3.0e5]),
                          np.zeros(2), 0.01)
    np.testing.assert_array_equal(record.command(x, record.validate_q({})),
                                  [0.0, 3.0e5])


def test_thresholds_of_fixed_strategies():
    assert control.strategy("root").thresholds({"nu_0": -0.05}) == {"nu_0": -0.05}
    assert control.strategy("two_tact").thresholds({}) == {"nu_1": strategies.NU_ACT,
                                                           "nu_2": 2 * strategies.NU_ACT}
    assert control.strategy("none").thresholds() == {}


def test_adaptive_thresholds_from_the_local_tribology():
    q = control.default_q("adaptive_oracle")
    nu_peak, mu_peak = np.array([-0.05, -0.001, 0.02]), np.array([0.3, 0.04, -0.1])
    nu_0, eps_0 = strategies.adaptive_thresholds(nu_peak, mu_peak, q)
    np.testing.assert_allclose(nu_0, [-0.055, -0.025, -0.025])  # k_nu * nu_peak, <= nu_0_max
    np.testing.assert_allclose(eps_0, [-2.0 * 0.3 * G / 0.46, -3.0, -3.0])
    marks = control.strategy("adaptive_oracle").thresholds(q, nu_peak, mu_peak)
    assert list(marks) == ["nu_0"]
    np.testing.assert_array_equal(marks["nu_0"], nu_0)
    with pytest.raises(ValueError, match="adaptive_oracle thresholds need nu_peak and mu_peak"):
        control.strategy("adaptive_oracle").thresholds(q)


# ---- parameter tables ----

def test_validate_q_names_the_key_and_the_range():
    with pytest.raises(ParameterError, match=r"lambdaa.*allowed: .*lambda_eps"):
        control.validate_q("piecewise_linear", {"lambdaa": 1.0})
    with pytest.raises(ParameterError,
                       match=r"q\[piecewise_linear\]\.lambda_nu.*\[-1e\+10, -1000\]"):
        control.validate_q("piecewise_linear", {"lambda_nu": 1.0e6})  # the slope must be < 0
    with pytest.raises(ParameterError,
                       match=r"q\[root\]\.nu_0: expected a number in \[-0.5, -0.001\]"):
        control.validate_q("root", {"nu_0": "-0.04"})
    with pytest.raises(ParameterError, match=r"q\[exponential\]\.T_nu.*not finite"):
        control.validate_q("exponential", {"T_nu": float("nan")})
    for strategy in ("root", "adaptive"):
        with pytest.raises(ParameterError, match=rf"q\[{strategy}\]\.n: .*> 1"):
            control.validate_q(strategy, {"n": 1.0})
    with pytest.raises(ParameterError,
                       match=r"q\[two_tact\]\.nu_2: -0.02 must be below nu_1 = -0.075"):
        control.validate_q("two_tact", {"nu_2": -0.02})
    with pytest.raises(ParameterError, match=r"q\[three_tact\]\.c_2: .*c_1"):
        control.validate_q("three_tact", {"c_1": 2.0, "c_2": 1.0})
    with pytest.raises(ParameterError, match=r"q\[root\]: expected a mapping, got list"):
        control.validate_q("root", [])


@pytest.mark.parametrize("strategy", control.STRATEGIES)
def test_every_spec_default_is_inside_its_range_and_documented(strategy):
    for key, spec in control.q_specs(strategy).items():
        assert spec.lo <= spec.default <= spec.hi, key
        assert spec.source and spec.unit, key
    specs = control.q_specs(strategy)
    assert control.default_q(strategy) == {k: s.default for k, s in specs.items()}
