"""The controllers of section 3 against the paper's formulas, step rules, safety timer and bad input."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from antislip_ros.core import control
from antislip_ros.core.control import AxleController, P_FULL
from antislip_ros.core.params import G, ParameterError

NU_GRID = [-1.0, -0.3, -0.1, -0.071, -0.05, -0.04, -0.035, -0.0301, -0.03, -0.02, -0.003, 0.0, 0.05]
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


@pytest.mark.parametrize("kind", control.FEEDBACK)
@pytest.mark.parametrize("which", ["given", "default"])
def test_feedback_function_matches_the_paper_on_a_grid(kind, which):
    q = control.validate_q(kind, Q[kind] if which == "given" else {})
    nu, eps = np.meshgrid(NU_GRID, EPS_GRID, indexing="ij")
    got = control.G_FUNCTIONS[kind](nu, eps, q)
    expected = np.array([[paper_g(kind, n, e, q) for e in EPS_GRID] for n in NU_GRID])
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9)
    assert got.max() == pytest.approx(q["c"] * 3.8e5)  # the grid reaches saturation
    assert np.count_nonzero((got > 0.0) & (got < q["c"] * 3.8e5)) >= 10  # and the graded part


@pytest.mark.parametrize("kind", control.FEEDBACK)
def test_feedback_is_bounded_and_zero_before_the_thresholds(kind):
    q = control.validate_q(kind, Q[kind])
    rng = np.random.default_rng(3)
    nu = np.concatenate([rng.uniform(-0.1, 0.02, 4000), [-np.inf, np.inf]])
    eps = np.concatenate([rng.uniform(-30.0, 10.0, 4000), [np.inf, -np.inf]])
    g = control.G_FUNCTIONS[kind](nu, eps, q)
    assert np.all((g >= 0.0) & (g <= 0.7 * 3.8e5))
    quiet = (nu >= q["nu_0"]) & (eps >= q["eps_0"])
    assert quiet.sum() > 100 and np.all(g[quiet] == 0.0)
    assert np.all(g[~quiet] > 0.0)
    assert g[-2] == g[-1] == 0.7 * 3.8e5


def one_sided(kind, x0_name, h):
    """g at the threshold, just beyond it and just before it along one branch (the other quiet)."""
    q = control.validate_q(kind, Q[kind])
    g = control.G_FUNCTIONS[kind]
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


@pytest.mark.parametrize("kind", control.FEEDBACK)
@pytest.mark.parametrize("x0_name", ["nu_0", "eps_0"])
def test_feedback_is_continuous_at_the_threshold_and_the_saturation(kind, x0_name):
    steps = (1e-3, 1e-7, 1e-11, 1e-15) if x0_name == "nu_0" else (1e-2, 1e-6, 1e-10, 1e-13)
    beyond = []
    for h in steps:
        q, (at, past, before) = one_sided(kind, x0_name, h)
        assert at == 0.0 and before == 0.0 and past > 0.0
        beyond.append(past)
    p_hmax = q["c"] * 3.8e5
    assert all(a > b for a, b in zip(beyond, beyond[1:])) and beyond[-1] < 1e-3 * p_hmax
    x_sat = saturation_point(kind, x0_name, q)
    g = control.G_FUNCTIONS[kind]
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
    lin, root = control.default_q("piecewise_linear"), control.default_q("root")
    small = lin["nu_0"] - 0.002
    assert control.g_root(small, 0.0, root) > 2.0 * control.g_piecewise_linear(small, 0.0, lin)


@pytest.mark.parametrize("kind", control.FEEDBACK)
def test_defaults_spare_a_rolling_wheel_and_release_a_sliding_one(kind):
    q = control.default_q(kind)
    g = control.G_FUNCTIONS[kind]
    assert g(-0.005, -control.ROLLING_EPS, q) == 0.0
    assert g(q["nu_0"] - control.D_NU, 0.0, q) == pytest.approx(P_FULL, rel=1e-9)
    assert g(0.0, q["eps_0"] - control.D_EPS, q) == pytest.approx(P_FULL, rel=1e-9)
    assert g(q["nu_0"] - 0.5 * control.D_NU, 0.0, q) < P_FULL


def test_feedback_command_is_p_h_minus_g_floored_at_zero():
    q = control.validate_q("root", Q["root"])
    ctl = AxleController("root", Q["root"], dt=0.01, shape=(3,))
    nu = np.array([-0.02, -0.035, -0.5])
    p_h = np.array([3.0e5, 3.0e5, 1.0e5])
    cmd = ctl.step(nu, 0.0, p_h)
    np.testing.assert_allclose(cmd, np.maximum(0.0, p_h - control.g_root(nu, 0.0, q)), rtol=1e-15)
    assert cmd[0] == 3.0e5 and 0.0 < cmd[1] < 3.0e5 and cmd[2] == 0.0


def test_none_commands_p_h():
    ctl = AxleController("none", None, dt=0.01, shape=(2, 4))
    p_h = np.array([1.0e5, 3.8e5])
    cmd = ctl.step(np.full((2, 4), -1.0), np.full((2, 4), -500.0), p_h)
    np.testing.assert_array_equal(cmd, np.repeat(p_h[:, None], 4, axis=1))


# ---- time-stepped strategies (section 3.2) ----

TACT_Q = dict(nu_1=-0.03, nu_2=-0.06, c_1=1.0, c_2=6.0, dp_rate=2.0e5, c=1.0)
DP = 2.0e5 * 0.01


@pytest.mark.parametrize("strategy", control.TACT)
def test_tact_steps_in_each_creepage_event(strategy):
    q = dict(TACT_Q, **({"c_3": 1.5} if strategy == "three_tact" else {}))
    ctl = AxleController(strategy, q, dt=0.01, shape=(1,))
    p_h = 3.8e5
    assert ctl.step(-0.01, 0.0, p_h)[0] == p_h  # nu > nu_1, nothing to raise: capped at p_h
    assert ctl.step(-0.03, 0.0, p_h)[0] == pytest.approx(p_h - DP)  # nu = nu_1: in the interval
    assert ctl.step(-0.05, 0.0, p_h)[0] == pytest.approx(p_h - 2 * DP)
    assert ctl.step(-0.06, 0.0, p_h)[0] == pytest.approx(p_h - 3 * DP)  # nu = nu_2: in the interval
    assert ctl.step(-0.2, 0.0, p_h)[0] == pytest.approx(p_h - 9 * DP)  # nu < nu_2: c_2 = 6
    after = ctl.step(-0.01, 0.0, p_h)[0]  # nu > nu_1 again
    if strategy == "two_tact":
        assert after == pytest.approx(p_h - 9 * DP)  # held
    else:
        assert after == pytest.approx(p_h - 7.5 * DP)  # raised by c_3 * dp
        for _ in range(10):
            after = ctl.step(-0.01, 0.0, p_h)[0]
        assert after == p_h  # never above p_h


@pytest.mark.parametrize("strategy", control.TACT)
def test_tact_reduction_is_capped_at_p_hmax_and_command_at_zero(strategy):
    ctl = AxleController(strategy, dict(TACT_Q, c=0.25), dt=0.01, shape=(2,))
    p_h = np.array([3.8e5, 0.5e5])
    for _ in range(200):
        cmd = ctl.step(-0.5, 0.0, p_h)
    np.testing.assert_allclose(ctl.reduction, 0.25 * 3.8e5)
    np.testing.assert_allclose(cmd, [3.8e5 - 0.25 * 3.8e5, 0.0])


def test_two_tact_hold_lets_the_cylinder_follow_the_filling_distributor():
    ctl = AxleController("two_tact", TACT_Q, dt=0.01, shape=(1,))
    ctl.step(-0.04, 0.0, 1.0e5)
    for p_h in (1.5e5, 2.0e5, 3.8e5):
        assert ctl.step(-0.01, 0.0, p_h)[0] == pytest.approx(p_h - DP)


def test_tact_step_scales_with_the_control_period():
    fast = AxleController("two_tact", TACT_Q, dt=0.005, shape=(1,))
    slow = AxleController("two_tact", TACT_Q, dt=0.02, shape=(1,))
    for _ in range(4):
        a = fast.step(-0.04, 0.0, 3.8e5)
    b = slow.step(-0.04, 0.0, 3.8e5)
    assert a[0] == pytest.approx(b[0])
    assert b[0] == pytest.approx(3.8e5 - 2.0e5 * 0.02)


# ---- adaptive ----

def test_adaptive_uses_thresholds_from_the_local_tribology():
    q = control.default_q("adaptive")
    nu_peak, mu_peak = np.array([-0.01, -0.001, 0.02]), np.array([0.3, 0.04, -0.1])
    nu_0, eps_0 = control.thresholds("adaptive", q, nu_peak, mu_peak)
    np.testing.assert_allclose(nu_0, [-0.02, -0.01, -0.01])  # k_nu * nu_peak, kept <= nu_0_max
    np.testing.assert_allclose(eps_0, [-2.0 * 0.3 * G / 0.46, -3.0, -3.0])
    ctl = AxleController("adaptive", q, dt=0.01, shape=(3,))
    nu, eps = np.array([-0.03, -0.03, -0.03]), np.array([-2.4, -2.4, -2.4])
    expected = np.maximum(0.0, 3.8e5 - control.g_root(nu, eps, {**q, "nu_0": nu_0, "eps_0": eps_0}))
    np.testing.assert_array_equal(ctl.step(nu, eps, 3.8e5, nu_peak, mu_peak), expected)
    assert expected[0] < 3.8e5 and expected[1] < expected[0]  # a lower peak acts harder
    with pytest.raises(ValueError, match="nu_peak"):
        ctl.step(nu, eps, 3.8e5)


def test_thresholds_of_fixed_strategies():
    assert control.thresholds("root", {"nu_0": -0.05}) == (-0.05, -10.0)
    assert control.thresholds("two_tact", {}) == (-0.03, -0.06)
    assert all(math.isnan(x) for x in control.thresholds("none"))


# ---- safety timer ----

def test_safety_timer_locks_out_after_continuous_venting_until_reset():
    ctl = AxleController("piecewise_linear", None, dt=0.01, shape=(2,))  # default 7 s
    sliding = np.array([-0.5, -0.01])
    for _ in range(700):
        cmd = ctl.step(sliding, 0.0, 3.8e5)
    assert not ctl.locked_out.any() and cmd[0] == 0.0
    assert ctl.venting_time[0] == pytest.approx(7.0) and ctl.venting_time[1] == 0.0
    cmd = ctl.step(sliding, 0.0, 3.8e5)
    np.testing.assert_array_equal(ctl.locked_out, [True, False])
    np.testing.assert_array_equal(cmd, [3.8e5, 3.8e5])
    cmd = ctl.step(np.array([-0.5, -0.5]), 0.0, 2.0e5)
    np.testing.assert_array_equal(cmd, [2.0e5, 0.0])  # locked one brakes at p_h, the other vents
    ctl.reset()
    assert not ctl.locked_out.any() and ctl.step(sliding, 0.0, 3.8e5)[0] == 0.0


@pytest.mark.parametrize("strategy", ["root", "two_tact"])
def test_safety_timer_counts_only_uninterrupted_reduction(strategy):
    ctl = AxleController(strategy, None, dt=0.01, shape=(1,), safety_timer_s=0.5)
    for _ in range(3):
        for _ in range(50):
            ctl.step(-0.5, 0.0, 3.8e5)
        ctl.step(-0.5, 0.0, 0.0)  # p_h = 0: nothing to reduce, the timer restarts
    assert not ctl.locked_out[0]
    for _ in range(51):
        cmd = ctl.step(-0.5, 0.0, 3.8e5)
    assert ctl.locked_out[0] and cmd[0] == 3.8e5


def test_small_reductions_do_not_run_the_safety_timer():
    q = control.default_q("quadratic")
    ctl = AxleController("quadratic", q, dt=0.01, shape=(1,), safety_timer_s=0.1)
    nu = q["nu_0"] - 0.001  # g = 950 Pa < 0.01 bar
    for _ in range(50):
        cmd = ctl.step(nu, 0.0, 3.8e5)
    assert not ctl.locked_out[0] and cmd[0] == pytest.approx(3.8e5 - 950.0)


# ---- bad input ----

@pytest.mark.parametrize("strategy", control.STRATEGIES)
def test_non_finite_input_is_fail_safe_and_counted(strategy):
    ctl = AxleController(strategy, None, dt=0.01, shape=(7,))
    nu = np.array([-0.5, np.nan, -0.5, -0.5, -0.5, -0.5, -0.5])
    eps = np.array([-50.0, -50.0, np.inf, -50.0, -50.0, -np.inf, -50.0])
    p_h = np.array([3.0e5, 3.0e5, 3.0e5, np.nan, -1.0, 3.0e5, 3.0e5])
    peaks = {}
    if strategy == "adaptive":
        peaks = dict(nu_peak=np.full(7, -0.01), mu_peak=np.array([0.04] * 6 + [np.nan]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(3):
            cmd = ctl.step(nu, eps, p_h, **peaks)
    np.testing.assert_array_equal(cmd[1:6], [3.0e5, 3.0e5, P_FULL, 0.0, 3.0e5])
    np.testing.assert_array_equal(ctl.invalid_inputs[:6], [0, 3, 3, 3, 3, 3])
    np.testing.assert_array_equal(ctl.reduction[1:6], 0.0)
    if strategy == "adaptive":
        assert cmd[6] == 3.0e5 and ctl.invalid_inputs[6] == 3
    else:
        assert cmd[6] == cmd[0] and ctl.invalid_inputs[6] == 0
    if strategy == "none":
        assert cmd[0] == 3.0e5
    elif strategy in control.TACT:
        assert cmd[0] == pytest.approx(3.0e5 - 3 * 6.0 * 1.25e5 * 0.01)
    else:
        assert cmd[0] == 0.0


def test_invalid_step_keeps_the_tact_state():
    ctl = AxleController("two_tact", TACT_Q, dt=0.01, shape=(1,))
    ctl.step(-0.04, 0.0, 3.8e5)
    assert ctl.step(np.nan, 0.0, 3.8e5)[0] == 3.8e5
    assert ctl.step(-0.01, 0.0, 3.8e5)[0] == pytest.approx(3.8e5 - DP)


def test_validate_q_names_the_key_and_the_range():
    with pytest.raises(ParameterError, match=r"lambdaa.*allowed: .*lambda_eps"):
        control.validate_q("piecewise_linear", {"lambdaa": 1.0})
    with pytest.raises(ParameterError, match=r"q\[piecewise_linear\]\.lambda_nu.*\[-1e\+10, -1000\]"):
        control.validate_q("piecewise_linear", {"lambda_nu": 1.0e6})  # the slope must be negative
    with pytest.raises(ParameterError, match=r"q\[root\]\.nu_0: expected a number in \[-0.5, -0.001\]"):
        control.validate_q("root", {"nu_0": "-0.04"})
    with pytest.raises(ParameterError, match=r"q\[exponential\]\.T_nu.*not finite"):
        control.validate_q("exponential", {"T_nu": float("nan")})
    with pytest.raises(ParameterError, match=r"q\[root\]\.n: .*> 1"):
        control.validate_q("root", {"n": 1.0})
    with pytest.raises(ParameterError, match=r"q\[two_tact\]\.nu_2: -0.02 must be below nu_1 = -0.03"):
        control.validate_q("two_tact", {"nu_2": -0.02})
    with pytest.raises(ParameterError, match=r"q\[three_tact\]\.c_2: .*c_1"):
        control.validate_q("three_tact", {"c_1": 2.0, "c_2": 1.0})
    with pytest.raises(ParameterError, match=r"strategy: unknown 'pid'.*root"):
        AxleController("pid", None, 0.01, (1,))
    with pytest.raises(ParameterError, match=r"safety_timer_s.*\[0.1, 120\] s"):
        AxleController("root", None, 0.01, (1,), safety_timer_s=0.0)
    with pytest.raises(ValueError, match=r"creepage: shape \(3,\)"):
        AxleController("root", None, 0.01, (4,)).step(np.zeros(3), 0.0, 3.8e5)


@pytest.mark.parametrize("strategy", control.STRATEGIES)
def test_every_spec_default_is_inside_its_range_and_documented(strategy):
    for key, spec in control.q_specs(strategy).items():
        assert spec.lo <= spec.default <= spec.hi, key
        assert spec.source and spec.unit, key


# ---- batch equals separate instances ----

@pytest.mark.parametrize("strategy", control.STRATEGIES)
def test_batch_equals_single_axle_instances_bit_for_bit(strategy):
    runs, steps = 2, 400
    rng = np.random.default_rng(11)
    nu = np.cumsum(rng.normal(0.0, 0.01, (steps, runs, 4)), axis=0).clip(-1.0, 0.0)
    eps = rng.normal(-5.0, 15.0, (steps, runs, 4))
    nu[50, 1, 2] = np.nan
    eps[60, 0, 3] = np.inf
    p_h = np.minimum(3.8e5, np.arange(steps)[:, None] * 2.0e3 + np.zeros((1, runs)))
    nu_peak = rng.uniform(-0.02, -0.002, (steps, runs, 4))
    mu_peak = rng.uniform(0.02, 0.3, (steps, runs, 4))
    kw = dict(dt=0.01, safety_timer_s=0.5)
    batch = AxleController(strategy, None, shape=(runs, 4), **kw)
    singles = [[AxleController(strategy, None, shape=(1,), **kw) for _ in range(4)] for _ in range(runs)]
    for k in range(steps):
        peaks = (nu_peak[k], mu_peak[k]) if strategy == "adaptive" else (None, None)
        got = batch.step(nu[k], eps[k], p_h[k], *peaks)
        for r in range(runs):
            for a in range(4):
                pk = (nu_peak[k, r, a:a + 1], mu_peak[k, r, a:a + 1]) if strategy == "adaptive" else ()
                one = singles[r][a].step(nu[k, r, a:a + 1], eps[k, r, a:a + 1], p_h[k, r], *pk)
                assert got[r, a].tobytes() == one[0].tobytes(), (k, r, a)
    assert np.array_equal(batch.locked_out, [[s.locked_out[0] for s in row] for row in singles])
    assert np.array_equal(batch.invalid_inputs, [[s.invalid_inputs[0] for s in row] for row in singles])
    if strategy != "none":
        assert batch.locked_out.any() or (batch.venting_steps > 0).any()
