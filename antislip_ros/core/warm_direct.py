"""The kernels called on their own from Python, with the argument types they are called with.

Most kernels are inlined into the whole-stop and period kernels, and :func:`.warm.warm`'s stops
compile those. The ones below are also called directly: by the core's Python paths that the
stops of the warm-up do not take (the recorded peaks, the cleaned rail's share, the field sampled
at given points, the observer's learning) and by callers checking the physics one function at a
time (the tests, a notebook). :func:`compile_direct` compiles each for its signature, into the
same cache, without running it.
"""
from __future__ import annotations

from importlib import import_module


def _signatures() -> dict[tuple[str, str], tuple]:
    from numba import typeof, types

    f, b, i = types.float64, types.boolean, types.int64
    a1, a2, a3 = types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1]
    a4 = types.Array(types.float64, 4, "C")
    b1, b2 = types.boolean[::1], types.boolean[:, ::1]
    from .coach_kernel import Constants

    constants = typeof(Constants(*[0.0] * len(Constants._fields)))
    law = (f,) * 7
    return {
        ("adhesion", "polach"): (f,) * 10,
        ("adhesion", "_creep_force_flat"): (a1, a1, a1, a2, f, f),
        ("adhesion", "_mu_bound"): (f,) * 9,
        ("adhesion", "grid_peak_at"): (f, f, a1, f, f, a1, a1, f, a1, f),
        ("adhesion", "peak_at"): (f, f, a1, f, f, a1, a1, f, a2, f),
        ("coach_kernel", "_solve_slip"): (f,) * 14,
        ("coach_kernel", "rotate_wheel"): (f, f, b, f, f, f, a1, constants, f),
        ("coach_kernel", "pad_moment"): (constants, f, f),
        ("coach_kernel", "observe_peaks"): (a2, a3, a3, b2, b1, a2, a1, a1, a4, a3, a3, f, f,
                                            a3, f, f, f, f, a1, a1, f, a2, a2, a2),
        ("control", "_observe_all"): (a1, a1, a1, b1, a1, a1, a1, types.UniTuple(f, 7)),
        ("estimator", "_measure_all"): (a1, f, f),
        ("estimator", "_quantised"): (f, f),
        ("kernel", "maximum"): (f, f),
        ("kernel", "minimum"): (f, f),
        ("pneumatics", "_advance_cylinders"): (a1,) * 5 + (f,) * 4,
        ("recovery", "remaining_at"): (a3, i, i, f, f, f, f, f),
        ("strategies", "_linear"): law,
        ("strategies", "_quadratic"): law,
        ("strategies", "_root"): (f,) * 8,
        ("strategies", "_exponential"): (f,) * 9,
        ("strategies", "_adaptive_threshold"): (f,) * 8,
        ("supply", "recharge"): (f, b, f, f, f, f),
        ("tribology", "_sample_batch"): (a4, a3, a3, f, f, a2, a2, a3),
        ("valves", "flow_rate"): (f, f, f),
        ("valves", "valve_flow"): (f, i, f, f, f, f),
    }


def compile_direct() -> None:
    """Compile (or load from the cache) each kernel of :func:`_signatures` for its signature."""
    for (module, name), signature in _signatures().items():
        getattr(import_module(f"{__package__}.{module}"), name).compile(signature)
