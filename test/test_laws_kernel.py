"""The compiled laws of the device (strategies, controller, estimator, KPIs): the same code run
uncompiled gives the same stops, and the kernels agree with numpy where they stand in for it."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from antislip_ros.core import control, estimator, kernel, kpi, strategies
from antislip_ros.core.control import AxleController
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate

REPO = Path(__file__).resolve().parents[1]
CASES = [(s, "estimated") for s in control.STRATEGIES] + [("adaptive_oracle", "true"),
                                                         ("two_tact", "true")]
"""Every strategy on estimated creepage, and two on the plant's true creepage."""
SHORT = {"max_time": 2.5}
"""The first 2.5 s of the stop on oil: the device acts on every axle from the start."""


def short_stops(out: Path) -> None:
    """Record the short stop of every case into ``out`` (npz), as the current process runs it."""
    base = load_scenario("uniform_oil").replace(run=SHORT)
    arrays = {}
    for strategy, measurement in CASES:
        scenario = base.replace(control={"strategy": strategy, "q": {},
                                         "measurement": measurement})
        result = simulate(scenario, [1, 2], record=True, clean_rail=False)
        for name, value in result.trace.items():
            arrays[f"{strategy}/{measurement}/{name}"] = np.asarray(value, dtype=float)
        for k, row in enumerate(result.kpis):
            for name, value in row.items():
                if isinstance(value, float):
                    arrays[f"{strategy}/{measurement}/kpi/{k}/{name}"] = np.array(value)
    np.savez(out, **arrays)


def test_the_laws_are_compiled_when_numba_is_there():
    pytest.importorskip("numba")
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        pytest.skip("numba switched off")
    assert kernel.COMPILED
    for function in (strategies._root_law, strategies._tact_law, strategies._adaptive_law,
                     control._prepare, control._supervise, estimator._estimate,
                     kpi._accumulate):
        assert hasattr(function, "py_func"), function


@pytest.mark.slow
def test_uncompiled_laws_give_the_same_stops(tmp_path):
    """Every strategy's short stop with numba's JIT switched off, in a fresh process, equals the
    compiled one to 1e-12 (trace and KPIs)."""
    plain = tmp_path / "plain.npz"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    code = (f"import sys; from pathlib import Path; sys.path.insert(0, 'test'); "
            f"from test_laws_kernel import short_stops; from antislip_ros.core import kernel; "
            f"assert not kernel.COMPILED; short_stops(Path({str(plain)!r}))")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    compiled = tmp_path / "compiled.npz"
    short_stops(compiled)
    with np.load(plain) as a, np.load(compiled) as b:
        assert sorted(a.files) == sorted(b.files) and len(a.files) > 100
        for name in a.files:
            np.testing.assert_allclose(b[name], a[name], rtol=1e-12, atol=1e-300, err_msg=name)
        command = b["root/estimated/p_cmd"]
        assert command.min() == 0.0 and command.max() > 0.0  # the device vented and braked


def test_maximum_and_minimum_are_numpys():
    values = [-np.inf, -1.5, -0.0, 0.0, 2.0, np.inf, np.nan]
    for a in values:
        for b in values:
            for mine, ref in ((strategies.maximum, np.maximum), (strategies.minimum, np.minimum)):
                got, want = mine(a, b), float(ref(a, b))
                assert got == want or (np.isnan(got) and np.isnan(want)), (mine, a, b)


def _numpy_root(nu, eps, q):
    """Section 3.1.3 written with numpy arrays, as a strategy prototyped without a kernel."""
    def branch(x, x0, lam):
        return lam * np.where(x < x0, np.abs(x - x0) ** (1.0 / q["n"]), 0.0)
    a, b = branch(nu, q["nu_0"], q["lambda_nu"]), branch(eps, q["eps_0"], q["lambda_eps"])
    return np.minimum(q["c"] * strategies.P_FULL, np.maximum(np.maximum(0.0, a),
                                                             np.maximum(0.0, b)))


def test_a_numpy_feedback_record_steps_as_the_compiled_one():
    """A feedback record built from a numpy ``g`` runs in the controller; for the root law
    it commands bit for bit what the compiled record does, watchdog and fail-safe included."""
    record = strategies.feedback_strategy("numpy_root", _numpy_root, strategies.REGISTRY[
        "root"].q_specs, "test")
    assert record.params is dict and not hasattr(record.law, "py_func")
    strategies.REGISTRY["numpy_root"] = record
    try:
        prototype = AxleController("numpy_root", None, 0.01, (3, 4), safety_timer_s=0.3)
    finally:
        del strategies.REGISTRY["numpy_root"]
    compiled = AxleController("root", None, 0.01, (3, 4), safety_timer_s=0.3)
    rng = np.random.default_rng(7)
    for k in range(200):
        nu = np.clip(rng.normal(-0.08, 0.06, (3, 4)), -1.0, 0.0)
        eps = rng.normal(-8.0, 12.0, (3, 4))
        nu[k % 3, k % 4] = np.nan if k % 17 == 0 else nu[k % 3, k % 4]
        nu[0, 0] = -0.5  # a wheel that slides all along: the watchdog locks it out
        p_h = rng.uniform(1.0e5, 3.8e5, 3)
        a = prototype.step(nu, eps, p_h)
        b = compiled.step(nu, eps, p_h)
        assert a.tobytes() == b.tobytes(), k
    assert compiled.locked_out.any() and compiled.invalid_inputs.sum() > 0
    np.testing.assert_array_equal(prototype.locked_out, compiled.locked_out)


@pytest.mark.parametrize("name", ["piecewise_linear", "quadratic", "root", "exponential"])
def test_record_law_is_p_h_minus_its_g(name):
    """The record's compiled loop and its public ``g`` are the same scalar law."""
    record, q = strategies.REGISTRY[name], strategies.default_q(name)
    rng = np.random.default_rng(2)
    nu, eps = rng.uniform(-0.2, 0.01, 500), rng.uniform(-40.0, 5.0, 500)
    p_h = rng.uniform(0.0, 3.8e5, 500)
    x = strategies.Period(nu, eps, p_h, np.zeros(500), 0.01)
    command = record.command(x, q)
    np.testing.assert_array_equal(command, np.maximum(0.0, p_h - record.g(nu, eps, q)))
    assert (command == 0.0).any() and (command == p_h).any() and ((command > 0.0)
                                                                 & (command < p_h)).any()
