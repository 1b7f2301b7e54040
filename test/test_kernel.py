"""The compiled kernels: the same code uncompiled gives the same physics, and the wrappers
broadcast like numpy."""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from antislip_ros.core import adhesion, coach_kernel, kernel, vehicle
from antislip_ros.core.adhesion import P_SPECS, adhesion_peak, creep_force, polach
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.tribology import realise

REPO = Path(__file__).resolve().parents[1]
C = adhesion.CONTACT_SPECS["contact_stiffness_N"].default
DRY = np.array([s.default for s in P_SPECS.values()])
OIL = np.array([0.12, 0.3, 0.1, 0.4, 0.6])


def realise_for(seeds):
    scenario = load_scenario("oil_spot")
    return realise(scenario.track, scenario.patches, seeds, scenario.contamination)


def _python(function):
    """The uncompiled Python function behind a numba dispatcher (itself without numba)."""
    return getattr(function, "py_func", function)


def test_kernel_is_compiled_when_numba_is_there():
    pytest.importorskip("numba")
    if os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0"):
        assert kernel.COMPILED and hasattr(polach, "py_func")


@pytest.mark.parametrize("floor", [0.0, 0.08])
@pytest.mark.parametrize("p", [DRY, OIL])
def test_compiled_and_uncompiled_creep_force_agree(p, floor):
    slips = np.concatenate([-np.geomspace(1e-6, 20.0, 40), [0.0], np.geomspace(1e-6, 20.0, 40)])
    for v_ref in (0.1, 3.0, 40.0):
        for slip in slips:
            compiled = polach(slip, v_ref, 117e3, *p, C, floor)
            plain = _python(polach)(slip, v_ref, 117e3, *p, C, floor)
            np.testing.assert_allclose(compiled, plain, rtol=1e-12, atol=0.0)


def test_creep_force_broadcasts_and_is_odd():
    slip = np.linspace(-2.0, 2.0, 9)[:, None]
    p = np.stack([DRY, OIL])[None, :, :]
    force, dforce = creep_force(slip, np.array(10.0), np.array(117e3), p, C)
    assert force.shape == dforce.shape == (9, 2)
    np.testing.assert_array_equal(force, -force[::-1])
    np.testing.assert_array_equal(dforce, dforce[::-1])
    assert force[4].tolist() == [0.0, 0.0]
    one = creep_force(np.array(0.5), np.array(10.0), np.array(117e3), OIL, C, derivative=False)
    assert np.shape(one) == () and one == force[5, 1] > 0.0


def test_compiled_and_uncompiled_adhesion_peak_agree():
    rng = np.random.default_rng(3)
    v = rng.uniform(0.0, 45.0, 50)
    load = rng.uniform(80e3, 140e3, 50)
    p = np.where(rng.random((50, 1)) < 0.5, DRY, OIL) * rng.uniform(0.8, 1.2, (50, 5))
    for grid in (False, True):
        for floor in (0.0, 0.08):
            args = (v, load, p, C, 0.1, *adhesion.PEAK_SEARCH, grid, floor)
            compiled = adhesion._adhesion_peak_flat(*args)
            plain = _python(adhesion._adhesion_peak_flat)(*args)
            np.testing.assert_allclose(compiled, plain, rtol=1e-12, atol=0.0)
    mu_peak, nu_peak = adhesion_peak(v.reshape(10, 5), load.reshape(10, 5), p.reshape(10, 5, 5),
                                     C, 0.1, grid=True, floor=0.08)
    np.testing.assert_array_equal(mu_peak.ravel(), compiled[0])
    np.testing.assert_array_equal(nu_peak.ravel(), compiled[1])


def test_compiled_and_uncompiled_wheelset_rotation_agree():
    """Random states with turning, held and locking wheels, both branches of the slip solve."""
    rng = np.random.default_rng(5)
    n = 800
    v = rng.uniform(-0.05, 40.0, n)
    omega = np.where(rng.random(n) < 0.2, 0.0, v / 0.46 * rng.uniform(0.7, 1.02, n))
    locked = omega == 0.0
    f_guid = rng.normal(0.0, 2e3, n)
    M_f = rng.uniform(0.0, 2e4, n)
    load = rng.uniform(90e3, 130e3, n)
    p = np.where(rng.random((n, 1)) < 0.5, DRY, OIL)
    built = vehicle.Coach(load_scenario("oil_spot"), realise_for([1]), [1])
    coach = coach_kernel.Constants(*built._constants())
    held = np.empty(n, bool)
    for i in range(n):
        args = (v[i], omega[i], locked[i], f_guid[i], M_f[i], load[i], p[i], coach, 0.0025)
        compiled = coach_kernel.rotate_wheel(*args)
        plain = _python(coach_kernel.rotate_wheel)(*args)
        assert compiled[0] == plain[0]
        np.testing.assert_allclose(compiled[1:], plain[1:], rtol=1e-12, atol=0.0)
        held[i] = compiled[0]
        if held[i]:
            assert compiled[2] == 0.0
    assert held.any() and (~held).any() and (held & ~locked).any()


def test_compiled_and_uncompiled_period_agree(tmp_path):
    """One batch stepped by the compiled kernel and by the same code uncompiled (a subprocess
    with NUMBA_DISABLE_JIT=1) ends in the same state to 1e-12."""
    code = ("import numpy as np, sys; from antislip_ros.core.scenario import load_scenario; "
            "from antislip_ros.core.simulate import simulate; "
            "r = simulate(load_scenario('random_contamination').replace(run={'max_time': 3.0}),"
            " [1, 2], record=True, clean_rail=False); "
            "np.savez(sys.argv[1], **{k: np.asarray(v, float) for k, v in r.trace.items()})")
    out = {}
    for jit_off in ("0", "1"):
        path = tmp_path / f"trace-{jit_off}.npz"
        env = dict(os.environ, NUMBA_DISABLE_JIT=jit_off)
        subprocess.run([sys.executable, "-c", code, str(path)], cwd=REPO, env=env, check=True)
        out[jit_off] = dict(np.load(path))
    assert out["0"].keys() == out["1"].keys()
    for key, compiled in out["0"].items():
        np.testing.assert_allclose(compiled, out["1"][key], rtol=1e-12, atol=1e-12, err_msg=key)


def test_physics_tests_pass_without_compilation():
    """The same kernels run as plain Python with numba's JIT switched off."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    check = ("from antislip_ros.core import kernel, adhesion; "
             "assert not kernel.COMPILED and not hasattr(adhesion.polach, 'py_func')")
    subprocess.run([sys.executable, "-c", check], cwd=REPO, env=env, check=True)
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                           "test/test_core_models.py"], cwd=REPO, env=env,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]


def test_a_peak_added_later_equals_the_observation_with_it():
    """An observation made without the adhesion peak and completed by ``add_peak`` equals the
    observation with it, bit for bit, on a batch that slides through patches with recovery."""
    scenario = load_scenario("random_contamination")
    assert scenario.recovery["enabled"]
    seeds = [1, 2, 3]
    coach = vehicle.Coach(scenario, realise(scenario.track, scenario.patches, seeds,
                                            scenario.contamination), seeds)
    p_max = scenario.distributor["p_max"]
    command, p_h = np.full((3, 4), p_max), np.full(3, p_max)
    for _ in range(300):
        coach.advance(command, p_h, 0.01)
    later = coach.observe(with_peak=False)
    assert np.isnan(later.mu_peak).all() and np.isnan(later.nu_peak).all()
    coach.add_peak(later)
    full = coach.observe()
    assert np.isfinite(full.mu_peak).all()
    for field in dataclasses.fields(full):
        np.testing.assert_array_equal(getattr(later, field.name), getattr(full, field.name),
                                      err_msg=field.name)
