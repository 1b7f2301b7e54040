"""What real wheel-slide protection devices measure: creepage against an estimated reference speed.

The device knows no true vehicle speed. It reads the four wheel angular speeds through its speed
sensors (quantised to their resolution), takes as the vehicle reference speed the largest wheel
peripheral speed, never letting the reference fall faster than ``max_ref_decel``, and reports per
axle the creepage ``(R omega - v_ref) / v_ref`` and the angular acceleration (difference of the
quantised speeds over the control period, through a first-order low-pass filter). Below
``min_speed`` it reports creepage and angular acceleration 0: devices stop acting near standstill.
"""
from __future__ import annotations

import numpy as np

from .control import CONTROLLER_SPECS, q_specs
from .params import Spec, check

ESTIMATOR_SPECS = {
    "wheel_radius": q_specs("adaptive")["wheel_radius"],
    "speed_resolution": Spec(
        "m/s", 0.01, 0.0, 1.0,
        "typical, no primary source: a phonic wheel of 90 teeth (80 to 100 usual) on a 0.46 m "
        "wheel has a 32 mm pitch; timing the teeth that pass in one 10 ms period with a 1 MHz "
        "counter resolves 1e-4 of the speed (0.003 m/s at 100 km/h), tooth-pitch tolerance of "
        "about 0.1 % adds more; 0.01 m/s taken. 0 turns quantisation off",
        "quantum of the measured wheel peripheral speed"),
    "max_ref_decel": Spec(
        "m/s^2", 1.8, 0.5, 5.0,
        "above the coach's largest braking deceleration (service 1.0 to 1.2 m/s^2, emergency "
        "about 1.5 m/s^2 without magnetic track brake, typical) so that a rolling wheel never "
        "falls below the reference; when all wheels slide the reference errs by at most "
        "(1.8 - a) m/s^2",
        "fastest fall of the reference speed"),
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


class ReferenceSpeedEstimator:
    """Per-axle creepage and angular acceleration from wheel speeds of ``shape = (..., axles)``."""

    def __init__(self, wheel_radius: float, dt: float, shape,
                 speed_resolution: float = ESTIMATOR_SPECS["speed_resolution"].default,
                 max_ref_decel: float = ESTIMATOR_SPECS["max_ref_decel"].default,
                 min_speed: float = ESTIMATOR_SPECS["min_speed"].default,
                 acc_filter_time: float = ESTIMATOR_SPECS["acc_filter_time"].default):
        given = dict(wheel_radius=wheel_radius, speed_resolution=speed_resolution,
                     max_ref_decel=max_ref_decel, min_speed=min_speed,
                     acc_filter_time=acc_filter_time)
        for name, value in given.items():
            setattr(self, name, check(f"estimator.{name}", value, ESTIMATOR_SPECS[name]))
        self.dt = check("estimator.dt", dt, CONTROLLER_SPECS["dt"])
        self.shape = tuple(np.zeros(shape).shape)
        if not self.shape:
            raise ValueError("estimator shape needs an axle dimension, e.g. (4,) or (runs, 4)")
        self._alpha = self.dt / (self.acc_filter_time + self.dt)
        self.reset()

    def reset(self) -> None:
        """Forget the past: the next sample initialises the reference and the filter."""
        self.v_ref = np.full(self.shape[:-1], -np.inf)
        self._omega = np.full(self.shape, np.nan)
        self._acc = np.zeros(self.shape)

    def measure(self, omega) -> np.ndarray:
        """Wheel peripheral speeds [m/s] as the speed sensors read them (quantised)."""
        omega = np.ascontiguousarray(np.broadcast_to(np.asarray(omega, dtype=float), self.shape))
        speed = self.wheel_radius * omega
        if self.speed_resolution > 0.0:
            speed = np.rint(speed / self.speed_resolution) * self.speed_resolution
        return speed

    def step(self, omega):
        """``(creepage, ang_acc, v_ref)`` from the wheel angular speeds [rad/s] of this period.

        A non-finite wheel speed gives NaN creepage and angular acceleration for that axle (the
        controller treats it as fail-safe), is left out of the reference, and restarts that axle's
        filter at its next valid sample. With no valid wheel the reference falls at
        ``max_ref_decel``.
        """
        speed = self.measure(omega)
        valid = np.isfinite(speed)
        omega_q = speed / self.wheel_radius
        fastest = np.where(valid, speed, -np.inf).max(axis=-1)
        self.v_ref = np.maximum(np.maximum(fastest, self.v_ref - self.max_ref_decel * self.dt),
                                0.0)

        known = valid & np.isfinite(self._omega)
        raw = np.where(known, omega_q - np.where(known, self._omega, 0.0), 0.0) / self.dt
        self._acc = np.where(known, self._acc + self._alpha * (raw - self._acc), 0.0)
        self._omega = np.where(valid, omega_q, np.nan)

        moving = (self.v_ref >= self.min_speed)[..., None] & (self.v_ref > 0.0)[..., None]
        v_ref = np.where(moving, self.v_ref[..., None], 1.0)
        creepage = np.where(moving, (np.where(valid, speed, 0.0) - v_ref) / v_ref, 0.0)
        ang_acc = np.where(moving, self._acc, 0.0)
        return (np.where(valid, creepage, np.nan), np.where(valid, ang_acc, np.nan),
                self.v_ref.copy())
