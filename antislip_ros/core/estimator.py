"""What real wheel-slide protection devices measure: creepage against an estimated reference speed.

The device knows no true vehicle speed. It reads the four wheel angular speeds through its speed
sensors (with white Gaussian noise of ``speed_noise``, then quantised to their resolution) and
takes as the vehicle reference speed the largest wheel peripheral speed, but never lets it fall
faster than the vehicle deceleration it has learnt plus ``decel_margin`` (within
``min_ref_decel..max_ref_decel``): bounded-deceleration extrapolation, as WSP units do, so that the
reference survives every wheel sliding. The deceleration is learnt from the fall of the fastest
wheel, scaled by the ratio of the reference to that wheel's speed (a wheel sliding at a steady
creepage ``nu`` falls ``1 + nu`` times as fast as the vehicle) and low-pass filtered, leaving out
samples that fall faster than the reference may by more than a speed quantum per period (a wheel
that starts to slide). It reports per axle the creepage ``(R omega - v_ref) / v_ref`` and the
angular acceleration (difference of the quantised speeds over the control period, through a
first-order low-pass filter). Below ``min_speed`` it reports creepage and angular acceleration 0:
devices stop acting near standstill.

The noise is fixed by the run's seed: a counter-based generator (:func:`_normal`) keyed on the
run's key (child :data:`SEED_STREAM_SENSOR` of its SeedSequence), the estimator's period count
and the axle, inside the kernel that every path steps (the Python loop, the whole-stop kernel,
the axle controller nodes), so that they read the same noise bit for bit.
"""
from __future__ import annotations

import numpy as np

from .control import CONTROLLER_SPECS, q_specs
from .kernel import contiguous, entry, jit, maximum, minimum
from .params import Spec, check

SEED_STREAM_SENSOR = 3
"""Child index of a run's SeedSequence used for the wheel-speed sensor noise."""
MAX_FALL_RATIO = 2.0
"""Largest ratio of reference to fastest wheel speed by which a wheel's fall is scaled up to the
vehicle's (creepage -0.5; deeper slides are not steady)."""

ESTIMATOR_SPECS = {
    "wheel_radius": q_specs("adaptive")["wheel_radius"],
    "speed_resolution": Spec(
        "m/s", 0.01, 0.0, 1.0,
        "typical, no primary source: a phonic wheel of 90 teeth (80 to 100 usual) on a 0.46 m "
        "wheel has a 32 mm pitch; timing the teeth that pass in one 10 ms period with a 1 MHz "
        "counter resolves 1e-4 of the speed (0.003 m/s at 100 km/h), tooth-pitch tolerance of "
        "about 0.1 % adds more; 0.01 m/s taken. 0 turns quantisation off",
        "quantum of the measured wheel peripheral speed"),
    "speed_noise": Spec(
        "m/s", 0.0, 0.0, 0.5,
        "typical, not verified: a tooth-pitch tolerance of about 0.1 % (a phonic wheel of 90 "
        "teeth) over the 7 teeth that pass in 10 ms at 80 km/h scatters the read speed by about "
        "0.01 m/s; off by default, so that the shipped figures (made without noise) stand, and "
        "varied in `antislip sensitivity` (sensor_noise). 0 turns the noise off",
        "standard deviation of the white noise on each wheel speed read, before quantisation"),
    "max_ref_decel": Spec(
        "m/s^2", 1.8, 0.5, 5.0,
        "above the coach's largest braking deceleration (service 1.0 to 1.2 m/s^2, emergency "
        "about 1.5 m/s^2 without magnetic track brake, typical) so that a rolling wheel never "
        "falls faster than the reference may",
        "fastest fall of the reference speed; a wheel falling faster is sliding"),
    "min_ref_decel": Spec(
        "m/s^2", 0.3, 0.0, 2.0,
        "typical (not verified): below any braked deceleration on low adhesion (oil about "
        "0.5 m/s^2) and above the running resistance alone (0.02 m/s^2), so that an "
        "extrapolated reference never stays above a braked coach for long",
        "slowest fall of the reference while every wheel slides"),
    "decel_margin": Spec(
        "m/s^2", 0.02, 0.0, 5.0,
        "typical (not verified): covers the lag of the learnt deceleration while the brake "
        "builds up at a small drift while every wheel slides (0.02 m/s^2 for 10 s is "
        "0.2 m/s); on the uniformly oiled stop 0.02 to 0.03 keep root within 1 % of its stop "
        "on true creepage, 0.05 gives 5 % more",
        "how much faster than the learnt deceleration the reference may fall"),
    "decel_filter_time": Spec(
        "s", 0.3, 0.01, 10.0,
        "typical (not verified): thirty control periods average the 1 m/s^2 steps that "
        "0.01 m/s speed quanta make over 10 ms (to about 0.1 m/s^2) and follow the brake "
        "build-up of 4 s; a wheel that falls faster than the reference may is left out, so a "
        "slide that starts does not teach it",
        "time constant of the learnt vehicle deceleration"),
    "min_speed": Spec("m/s", 0.5, 0.0, 5.0,
                      "typical: devices stop acting near standstill, "
                      "where creepage is ill-defined",
                      "reference speed below which creepage and angular acceleration read 0"),
    "acc_filter_time": Spec(
        "s", 0.02, 0.0, 1.0,
        "two control periods: the raw difference of 0.01 m/s quanta over 10 ms jumps by "
        "2.2 rad/s^2; the filter cuts that to below a third of it at 20 ms lag. 0 turns it off",
        "time constant of the low-pass filter on the angular acceleration"),
}


@jit
def _mix(x):
    """A bijective mix of the 32-bit integer ``x`` (Wellons' lowbias32), in products below
    2**49 so that numba's int64 and Python's integers give the same bits."""
    x ^= x >> 16
    x = _times(x, 0x7FEB352D)
    x ^= x >> 15
    x = _times(x, 0x846CA68B)
    return x ^ (x >> 16)


@jit
def _times(x, m):
    """``x * m`` modulo 2**32 of two 32-bit integers, in two 16-bit halves of ``m``."""
    return (x * (m & 0xFFFF) + (((x * (m >> 16)) & 0xFFFF) << 16)) & 0xFFFFFFFF


@jit
def _normal(key, count, axle):
    """A standard normal number fixed by a run's ``key``, the period ``count`` and the ``axle``
    (Box-Muller on two uniforms of :func:`_mix`)."""
    base = _mix(_mix(int(key)) ^ (int(count) & 0xFFFFFFFF))
    u1 = (_mix(base ^ (2 * axle + 1)) + 0.5) / 4294967296.0
    u2 = (_mix(base ^ (2 * axle + 2)) + 0.5) / 4294967296.0
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


def sensor_keys(seeds) -> np.ndarray:
    """The key of each run's sensor noise (floats, exact), from child :data:`SEED_STREAM_SENSOR`
    of the seed's SeedSequence."""
    return np.array([float(np.random.SeedSequence(int(seed), spawn_key=(SEED_STREAM_SENSOR,))
                           .generate_state(1, np.uint32)[0]) for seed in seeds])


@jit
def _measured(omega, wheel_radius, resolution):
    """A wheel peripheral speed [m/s] as the speed sensor reads it (quantised, no noise)."""
    return _quantised(wheel_radius * omega, resolution)


@jit
def _quantised(speed, resolution):
    if resolution > 0.0:
        speed = np.rint(speed / resolution) * resolution
    return speed


@jit
def _measure_all(omega, wheel_radius, resolution):
    out = np.empty(omega.size)
    for i in range(omega.size):
        out[i] = _measured(omega[i], wheel_radius, resolution)
    return out


@entry
def _estimate(omega, constants, v_ref, decel, fastest_before, omega_before, acc, key, count):
    """:meth:`ReferenceSpeedEstimator.step` on ``omega`` (runs, axles); the state (``v_ref``,
    ``decel``, ``fastest_before`` (runs,), ``omega_before``, ``acc`` (runs, axles), the noise's
    ``key`` and period ``count`` (runs,)) in place. Returns ``(creepage, ang_acc)``."""
    (radius, resolution, dt, min_decel, max_decel, margin, quantum_rate, alpha, beta,
     min_speed, noise) = constants
    runs, axles = omega.shape
    creepage = np.empty((runs, axles))
    ang_acc = np.empty((runs, axles))
    speed = np.empty(axles)
    for r in range(runs):
        fastest = -np.inf
        for a in range(axles):
            speed[a] = radius * omega[r, a]
            if noise > 0.0:
                speed[a] += noise * _normal(key[r], count[r], a)
            speed[a] = _quantised(speed[a], resolution)
            if np.isfinite(speed[a]):
                fastest = maximum(fastest, speed[a])
        wheel_fall = (fastest_before[r] - fastest) / dt
        bound = minimum(maximum(decel[r] + margin, min_decel), max_decel)
        plausible = np.isfinite(wheel_fall) and wheel_fall <= bound + quantum_rate
        # a wheel sliding at steady creepage nu falls (1 + nu) times as fast as the vehicle
        known = np.isfinite(v_ref[r]) and fastest_before[r] > 0.0
        ratio = (v_ref[r] if known else 1.0) / (fastest_before[r] if known else 1.0)
        ratio = minimum(maximum(ratio, 1.0), MAX_FALL_RATIO)
        if plausible:
            sample = maximum(wheel_fall, 0.0) * ratio
            decel[r] = decel[r] + beta * (sample - decel[r])
        count[r] += 1.0
        fastest_before[r] = fastest if np.isfinite(fastest) else np.nan
        v_ref[r] = maximum(maximum(fastest, v_ref[r] - bound * dt), 0.0)
        moving = v_ref[r] >= min_speed and v_ref[r] > 0.0
        for a in range(axles):
            valid = np.isfinite(speed[a])
            omega_q = speed[a] / radius
            if valid and np.isfinite(omega_before[r, a]):
                raw = (omega_q - omega_before[r, a]) / dt
                acc[r, a] = acc[r, a] + alpha * (raw - acc[r, a])
            else:
                acc[r, a] = 0.0
            omega_before[r, a] = omega_q if valid else np.nan
            if not valid:
                creepage[r, a] = ang_acc[r, a] = np.nan
            elif moving:
                creepage[r, a] = (speed[a] - v_ref[r]) / v_ref[r]
                ang_acc[r, a] = acc[r, a]
            else:
                creepage[r, a] = ang_acc[r, a] = 0.0
    return creepage, ang_acc


class ReferenceSpeedEstimator:
    """Per-axle creepage and angular acceleration from wheel speeds of ``shape = (..., axles)``;
    ``seeds``, one per run (``shape[:-1]``, flat), fix each run's sensor noise (None: seed 0)."""

    def __init__(self, wheel_radius: float, dt: float, shape, seeds=None,
                 speed_resolution: float = ESTIMATOR_SPECS["speed_resolution"].default,
                 speed_noise: float = ESTIMATOR_SPECS["speed_noise"].default,
                 max_ref_decel: float = ESTIMATOR_SPECS["max_ref_decel"].default,
                 min_ref_decel: float = ESTIMATOR_SPECS["min_ref_decel"].default,
                 decel_margin: float = ESTIMATOR_SPECS["decel_margin"].default,
                 decel_filter_time: float = ESTIMATOR_SPECS["decel_filter_time"].default,
                 min_speed: float = ESTIMATOR_SPECS["min_speed"].default,
                 acc_filter_time: float = ESTIMATOR_SPECS["acc_filter_time"].default):
        given = dict(wheel_radius=wheel_radius, speed_resolution=speed_resolution,
                     speed_noise=speed_noise, max_ref_decel=max_ref_decel,
                     min_ref_decel=min_ref_decel, decel_margin=decel_margin,
                     decel_filter_time=decel_filter_time, min_speed=min_speed,
                     acc_filter_time=acc_filter_time)
        for name, value in given.items():
            setattr(self, name, check(f"estimator.{name}", value, ESTIMATOR_SPECS[name]))
        self.dt = check("estimator.dt", dt, CONTROLLER_SPECS["dt"])
        self.shape = tuple(np.zeros(shape).shape)
        if not self.shape:
            raise ValueError("estimator shape needs an axle dimension, e.g. (4,) or (runs, 4)")
        runs = int(np.prod(self.shape[:-1]))
        seeds = np.zeros(runs, int) if seeds is None else np.asarray(seeds).reshape(-1)
        if seeds.size != runs:
            raise ValueError(f"estimator: {seeds.size} seeds for {runs} runs")
        self._keys = sensor_keys(seeds)
        self._alpha = self.dt / (self.acc_filter_time + self.dt)
        self._beta = self.dt / (self.decel_filter_time + self.dt)
        self._quantum_rate = self.speed_resolution / self.dt
        """One speed quantum per period [m/s^2]: a wheel sample that falls faster than the
        reference's bound by more than that is sliding and teaches nothing."""
        self._constants = (self.wheel_radius, self.speed_resolution, self.dt,
                           self.min_ref_decel, self.max_ref_decel, self.decel_margin,
                           self._quantum_rate, self._alpha, self._beta, self.min_speed,
                           self.speed_noise)
        """What :func:`_estimate` reads of the configuration."""
        self.reset()
        # one period of no run: the kernel is loaded (compiled on the first run after an
        # install) while the estimator is built, not in its first period
        none, no_axles = np.empty(0), np.empty((0, self.shape[-1]))
        _estimate(no_axles, self._constants, none, none, none, no_axles, no_axles, none, none)

    def reset(self) -> None:
        """Forget the past: the next sample initialises the reference and the filter."""
        self.v_ref = np.full(self.shape[:-1], -np.inf)
        self.decel = np.full(self.shape[:-1], self.max_ref_decel)
        """Learnt vehicle deceleration [m/s^2] that bounds the fall of the reference; it starts
        at ``max_ref_decel``, the bound before anything is learnt."""
        self._fastest = np.full(self.shape[:-1], np.nan)
        self._omega = np.full(self.shape, np.nan)
        self._acc = np.zeros(self.shape)
        self._count = np.zeros(self._keys.size)
        """Periods stepped per run: the noise generator's counter."""
        axles = self.shape[-1]
        self._state = (self.v_ref.reshape(-1), self.decel.reshape(-1), self._fastest.reshape(-1),
                       self._omega.reshape(-1, axles), self._acc.reshape(-1, axles), self._keys,
                       self._count)
        """Flat views of the state, which :func:`_estimate` updates in place."""

    @property
    def state_arrays(self) -> tuple:
        """The state a period updates in place, runs first (flat over ``shape[:-1]``)."""
        return tuple(a for a in self._state if a is not self._keys)

    def measure(self, omega) -> np.ndarray:
        """Wheel peripheral speeds [m/s] as the speed sensors read them (quantised)."""
        omega = contiguous(omega, self.shape)
        return _measure_all(omega.reshape(-1), self.wheel_radius,
                            self.speed_resolution).reshape(self.shape)

    def step(self, omega):
        """``(creepage, ang_acc, v_ref)`` from the wheel angular speeds [rad/s] of this period.

        A non-finite wheel speed gives NaN creepage and angular acceleration for that axle (the
        controller treats it as fail-safe), is left out of the reference, and restarts that axle's
        filter at its next valid sample. With no valid wheel the reference is extrapolated.
        """
        omega = contiguous(omega, self.shape)
        creepage, ang_acc = _estimate(omega.reshape(-1, self.shape[-1]), self._constants,
                                      *self._state)
        return creepage.reshape(self.shape), ang_acc.reshape(self.shape), self.v_ref.copy()
