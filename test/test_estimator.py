"""The device-side creepage estimate from four quantised wheel speeds and a reference speed."""
from __future__ import annotations

import numpy as np
import pytest

from antislip_ros.core.estimator import ESTIMATOR_SPECS, ReferenceSpeedEstimator
from antislip_ros.core.params import ParameterError

R, DT = 0.46, 0.01


def estimator(shape=(4,), **kw):
    return ReferenceSpeedEstimator(R, DT, shape, **kw)


@pytest.mark.parametrize("v", [3.0, 19.987, 33.3333])
def test_constant_speed_rolling_reads_zero(v):
    est = estimator()
    for _ in range(50):
        creepage, ang_acc, v_ref = est.step(np.full(4, v / R))
        np.testing.assert_array_equal(creepage, 0.0)
        np.testing.assert_array_equal(ang_acc, 0.0)
    assert abs(v_ref - v) <= 0.005 + 1e-12  # within half a quantum


def test_steady_braking_reads_zero_creepage_and_the_rolling_deceleration():
    est = estimator()
    a, v0, res = 1.1, 25.0, ESTIMATOR_SPECS["speed_resolution"].default
    accs = []
    for k in range(300):
        creepage, ang_acc, v_ref = est.step(np.full(4, (v0 - a * k * DT) / R))
        # a quantum may fall faster than the reference may: a lag of at most one quantum
        assert np.all(creepage == creepage[0]) and -res / v_ref <= creepage[0] <= 0.0
        if k >= 50:
            accs.append(ang_acc)
            assert np.all(np.abs(ang_acc + a / R) <= res / (R * DT) + 1e-9)
    assert np.mean(accs) == pytest.approx(-a / R, rel=0.01)
    assert v_ref == pytest.approx(v0 - a * 299 * DT, abs=0.005 + 1e-9)


def test_one_wheel_slowing_gives_negative_creepage_for_that_axle_only():
    est = estimator()
    v = 20.0
    for k in range(40):
        omega = np.full(4, v / R)
        omega[2] -= 25.0 * k * DT  # this axle decelerates at 25 rad/s^2 on its own
        creepage, ang_acc, v_ref = est.step(omega)
    assert v_ref == pytest.approx(v)
    np.testing.assert_array_equal(creepage[[0, 1, 3]], 0.0)
    np.testing.assert_array_equal(ang_acc[[0, 1, 3]], 0.0)
    measured = round(R * omega[2] / 0.01) * 0.01
    assert creepage[2] == pytest.approx((measured - v_ref) / v_ref, rel=1e-12)
    assert creepage[2] == pytest.approx(-25.0 * 39 * DT * R / v, abs=0.01 / v)
    assert ang_acc[2] == pytest.approx(-25.0, abs=0.5)


def test_all_wheels_sliding_the_reference_falls_at_its_limit_then_follows_the_fastest():
    est = estimator(max_ref_decel=1.8)
    v0 = 20.0
    for k in range(30):
        creepage, _, v_ref = est.step(np.full(4, (v0 - 10.0 * k * DT) / R))
        assert v_ref == pytest.approx(v0 - 1.8 * k * DT, abs=1e-9)
    assert np.all(creepage < -0.1)
    omega = np.full(4, 12.0 / R)
    omega[0] = 19.7 / R  # one wheel recovers to about the vehicle speed
    creepage, _, v_ref = est.step(omega)
    assert v_ref == pytest.approx(19.7)  # rises to the fastest wheel, not above
    assert creepage[0] == 0.0 and creepage[1] == pytest.approx(12.0 / 19.7 - 1.0)


@pytest.mark.parametrize("a", [0.5, 1.1])
def test_all_wheels_sliding_steadily_the_reference_keeps_the_vehicle_deceleration(a):
    """Braking at ``a``; then every wheel slides in 0.1 s to creepage -0.1 and stays there for
    10 s (long low adhesion): the reference follows the vehicle, not the fastest wheel."""
    est = estimator()
    v0, t_slide = 20.0, 3.0
    for k in range(1300):
        t = k * DT
        v = v0 - a * t
        slip = -0.1 * min(max((t - t_slide) / 0.1, 0.0), 1.0)
        creepage, _, v_ref = est.step(np.full(4, v * (1.0 + slip) / R))
    drift = ESTIMATOR_SPECS["decel_margin"].default * 10.0  # the margin over the 10 s slide
    assert v - drift - 0.02 <= v_ref <= v + 0.02
    np.testing.assert_allclose(creepage, -0.1, atol=drift / v + 0.005)
    assert est.decel == pytest.approx(a, rel=0.05)  # learnt from the wheel sliding steadily
    omega = np.full(4, 0.9 * v / R)
    omega[1] = v / R  # one wheel recovers: the reference takes it
    creepage, _, v_ref = est.step(omega)
    assert v_ref == pytest.approx(v, abs=0.01) and creepage[1] == pytest.approx(0.0, abs=1e-3)


def test_speeds_are_quantised_to_the_sensor_resolution():
    res = 0.05
    est = estimator(speed_resolution=res, acc_filter_time=0.0)
    twin = estimator(speed_resolution=res, acc_filter_time=0.0)
    rng = np.random.default_rng(5)
    v = 15.0 - np.cumsum(rng.uniform(0.0, 0.05, (100, 4)), axis=0)
    for k in range(100):
        jitter = rng.uniform(-0.2, 0.2, 4) * res  # stays inside the same quantum
        centre = np.round(v[k] / res) * res
        a = est.step(centre / R)
        b = twin.step((centre + jitter) / R)
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
        creepage, ang_acc, v_ref = a
        measured = est.measure(centre / R) / res
        np.testing.assert_allclose(measured, np.round(measured), atol=1e-9)
        np.testing.assert_allclose((1.0 + creepage) * v_ref, measured * res, atol=1e-9)
        steps = ang_acc * R * DT / res
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    coarse = estimator(speed_resolution=0.0).measure(np.array([15.0123 / R] * 4))
    np.testing.assert_allclose(coarse, 15.0123, rtol=1e-15)


def test_sensor_noise_scatters_the_read_speeds_by_its_standard_deviation():
    """On wheels rolling at one steady speed, white read noise of sd ``s`` (no quantisation)
    gives two axles' creepages a difference of sd ``sqrt(2) s / v`` and the unfiltered angular
    acceleration an sd of ``sqrt(2) s / (R dt)``, successive values correlated by -1/2 (a
    difference of independent reads), the axles uncorrelated."""
    s, v, n = 0.02, 20.0, 4000
    est = estimator(speed_resolution=0.0, speed_noise=s, acc_filter_time=0.0)
    out = [est.step(np.full(4, v / R))[:2] for _ in range(n)]
    creepage = np.array([c for c, _ in out])
    acc = np.array([a for _, a in out])[1:]
    spread = np.diff(creepage, axis=1)[:, [0, 2]]  # axle 2 - 1 and 4 - 3, independent pairs
    assert spread.std() == pytest.approx(np.sqrt(2.0) * s / v, rel=0.05)
    assert acc.std() == pytest.approx(np.sqrt(2.0) * s / (R * DT), rel=0.05)
    lag = np.mean([np.corrcoef(acc[1:, a], acc[:-1, a])[0, 1] for a in range(4)])
    assert lag == pytest.approx(-0.5, abs=0.05)
    assert np.abs(np.corrcoef(acc.T)[np.triu_indices(4, 1)]).max() < 0.05


def test_the_noise_is_fixed_by_the_run_seed_and_off_at_zero():
    omega = np.full(4, 15.0 / R)
    noisy = {"speed_noise": 0.05, "speed_resolution": 0.0, "acc_filter_time": 0.0}

    def reads(shape=(4,), steps=20, **kw):
        est = estimator(shape, **kw)
        return np.array([est.step(np.broadcast_to(omega, shape))[1] for _ in range(steps)])

    batch = reads((2, 4), seeds=[7, 8], **noisy)
    np.testing.assert_array_equal(batch[:, 0], reads(seeds=[7], **noisy))
    np.testing.assert_array_equal(batch[:, 1], reads(seeds=[8], **noisy))
    assert not np.array_equal(batch[:, 0], batch[:, 1])
    assert np.abs(batch[1:]).min() > 0.0  # every period and axle draws its own noise
    np.testing.assert_array_equal(reads(seeds=[7], speed_noise=0.0), 0.0)
    with pytest.raises(ValueError, match="2 seeds for 1 runs"):
        estimator(seeds=[1, 2])


def test_first_sample_initialises_without_false_alarm():
    est = estimator()
    omega = np.array([20.0, 20.0, 18.0, 20.0]) / R
    creepage, ang_acc, v_ref = est.step(omega)
    np.testing.assert_array_equal(ang_acc, 0.0)
    assert v_ref == pytest.approx(20.0)
    assert creepage[2] == pytest.approx(-0.1) and creepage[0] == 0.0


def test_below_the_minimum_speed_the_device_reads_zero():
    for v, acting in ((0.4, False), (0.6, True)):
        est = estimator(min_speed=0.5)
        est.step(np.full(4, v / R))
        omega = np.full(4, v / R)
        omega[1] = 0.0  # a locked wheel
        creepage, ang_acc, _ = est.step(omega)
        assert (creepage[1] == -1.0 and ang_acc[1] < -40.0) if acting else (
            np.all(creepage == 0.0) and np.all(ang_acc == 0.0))


def test_a_missing_wheel_speed_is_nan_for_that_axle_and_restarts_its_filter():
    est = estimator()
    v = 20.0
    est.step(np.full(4, v / R))
    omega = np.full(4, v / R)
    omega[3] = np.nan
    creepage, ang_acc, v_ref = est.step(omega)
    assert np.isnan(creepage[3]) and np.isnan(ang_acc[3]) and v_ref == pytest.approx(v)
    np.testing.assert_array_equal(creepage[:3], 0.0)
    omega[3] = 18.0 / R
    creepage, ang_acc, _ = est.step(omega)
    assert ang_acc[3] == 0.0 and creepage[3] == pytest.approx(-0.1)
    creepage, ang_acc, v_ref = est.step(np.full(4, np.inf))
    # no wheel: the reference is extrapolated at the learnt deceleration (at most 1.8 m/s^2)
    assert np.all(np.isnan(creepage)) and v - 1.8 * DT <= v_ref < v


def test_batch_equals_runs_one_by_one_bit_for_bit():
    runs, steps = 3, 200
    rng = np.random.default_rng(9)
    omega = 40.0 - np.cumsum(rng.uniform(0.0, 0.3, (steps, runs, 4)), axis=0)
    omega[80, 1, 2] = np.nan
    batch = estimator((runs, 4))
    singles = [estimator((4,)) for _ in range(runs)]
    for k in range(steps):
        got = batch.step(omega[k])
        for r in range(runs):
            one = singles[r].step(omega[k, r])
            for x, y in zip(got, one, strict=True):
                assert x[r].tobytes() == np.asarray(y).tobytes(), (k, r)


def test_the_compiled_estimate_is_its_python_bit_for_bit():
    """The kernel against the same code uncompiled, on the wheel speeds of a braked stop over
    contamination (rolling, sliding, a missing sample, standstill) for three runs at once."""
    from antislip_ros.core import estimator as module
    from antislip_ros.core.scenario import load_scenario
    from antislip_ros.core.simulate import simulate

    scenario = load_scenario("random_contamination").with_strategy("none")
    omega = np.moveaxis(simulate(scenario, [1, 2, 3], record=True, clean_rail=False)
                        .trace["omega"], 1, 0).copy()  # (steps, runs, axles)
    omega[300, 1, 2] = np.nan
    assert (omega[-1] == 0.0).any() and (omega[:, :, 0] < omega[:, :, 3]).any()
    est = estimator((3, 4))
    compiled, plain = est._state, tuple(x.copy() for x in est._state)
    python = getattr(module._estimate, "py_func", module._estimate)
    for k in range(len(omega)):
        got = module._estimate(omega[k], est._constants, *compiled)
        want = python(omega[k], est._constants, *plain)
        for x, y in zip((*got, *compiled), (*want, *plain), strict=True):
            assert x.tobytes() == y.tobytes(), k


@pytest.mark.parametrize("key, value, text", [
    ("speed_resolution", -0.01,
     r"estimator\.speed_resolution: -0.01 is outside the allowed range \[0, 1\] m/s"),
    ("max_ref_decel", float("nan"), r"estimator\.max_ref_decel: nan is not finite"),
    ("min_speed", "fast", r"estimator\.min_speed: expected a number"),
    ("decel_margin", -1.0, r"estimator\.decel_margin: -1 is outside the allowed range"),
    ("speed_noise", 0.6,
     r"estimator\.speed_noise: 0.6 is outside the allowed range \[0, 0.5\] m/s"),
])
def test_bad_parameters_name_the_key_and_range(key, value, text):
    with pytest.raises(ParameterError, match=text):
        estimator(**{key: value})
    with pytest.raises(ParameterError, match=r"estimator\.wheel_radius.*\[0.2, 0.7\] m"):
        ReferenceSpeedEstimator(1.5, DT, (4,))
