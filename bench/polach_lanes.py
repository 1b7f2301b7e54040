"""Polach's creep force in SIMD lanes: the least the law could cost on this CPU.

:func:`.adhesion.polach` calls libm's ``exp`` and ``atan``, which LLVM cannot vectorise (the
llvmlite wheels are built without SVML), so the kernel computes one wheelset at a time. Here
the same force (no derivative) is written for a loop that LLVM turns into 4-wide AVX2 code:
``exp`` by Cody-Waite reduction and a degree-13 Taylor polynomial, ``atan`` by Cephes' rational
approximation with its three ranges as selects, both within 1 ulp of libm. ``bench_core.py``
times it on the stop's own arguments for the floor row "Polach's law in SIMD lanes".
"""
from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_ROUND = 6755399441055744.0
"""1.5 * 2**52: adding it rounds to an integer that sits in the mantissa's low bits."""
_TAYLOR = tuple(1.0 / float(np.prod(np.arange(1, k + 1))) for k in range(13, -1, -1))
"""1/13!, ..., 1/1!, 1/0!: exp(r) on |r| <= ln2/2 (remainder below 1e-17)."""
_ATAN_P = (-8.750608600031904122785e-01, -1.615753718733365076637e1, -7.500855792314704667340e1,
           -1.228866684490136173410e2, -6.485021904942025371773e1)
_ATAN_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
           4.853903996359136964868e2, 1.945506571482613964425e2)
_TAN_3PI_8 = 2.41421356237309504880
_MOREBITS = 6.123233995736765886130e-17
_lanes = numba.njit(inline="always", error_model="numpy")


@intrinsic
def _bits(typingctx, x):
    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@intrinsic
def _double(typingctx, x):
    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@_lanes
def exp_lane(x):
    """exp(x) for -708 <= x <= 709 without a call: 2^n exp(r), n = round(x / ln 2)."""
    x = min(max(x, -708.0), 709.0)
    t = x * _LOG2E + _ROUND
    n = t - _ROUND
    r = (x - n * _LN2_HI) - n * _LN2_LO
    c = _TAYLOR
    y = c[0]
    for k in range(1, 14):
        y = y * r + c[k]
    return y * _double((_bits(t) - _bits(_ROUND) + 1023) << 52)


@_lanes
def atan_lane(x):
    """atan(x) without a call or a branch (Cephes: atan(-1/x) + pi/2 above tan(3 pi/8),
    atan((x-1)/(x+1)) + pi/4 above 0.66)."""
    a = abs(x)
    big = a > _TAN_3PI_8
    mid = a > 0.66
    num = -1.0 if big else (a - 1.0 if mid else a)
    den = a if big else (a + 1.0 if mid else 1.0)
    base = 0.5 * np.pi if big else (0.25 * np.pi if mid else 0.0)
    extra = _MOREBITS if big else (0.5 * _MOREBITS if mid else 0.0)
    u = num / den
    z = u * u
    p, q = _ATAN_P, _ATAN_Q
    poly = z * ((((p[0] * z + p[1]) * z + p[2]) * z + p[3]) * z + p[4]) \
        / (((((z + q[0]) * z + q[1]) * z + q[2]) * z + q[3]) * z + q[4])
    y = base + ((u * poly + u) + extra)
    return -y if x < 0.0 else y


@_lanes
def force_lane(slip, v_ref, wheel_load, mu_0, k_a, k_s, a_ratio, b, contact_stiffness):
    """:func:`.adhesion.polach`'s force, in the same order of operations."""
    q = 0.5 * wheel_load
    w = abs(slip)
    mu = mu_0 * ((1.0 - a_ratio) * exp_lane(-b * w) + a_ratio)
    qmu = q * mu
    eps = (contact_stiffness / v_ref) * w / qmu
    ka_eps = k_a * eps
    shape = ka_eps / (1.0 + ka_eps * ka_eps) + atan_lane(k_s * eps)
    force = (4.0 / np.pi) * qmu * shape
    return force if slip > 0.0 else (-force if slip < 0.0 else 0.0)


@numba.njit(error_model="numpy")
def forces(slip, v_ref, wheel_load, mu_0, k_a, k_s, a_ratio, b, contact_stiffness, out):
    """:func:`force_lane` over contiguous columns into ``out``: one vectorised loop."""
    for i in range(slip.size):
        out[i] = force_lane(slip[i], v_ref[i], wheel_load[i], mu_0[i], k_a[i], k_s[i],
                            a_ratio[i], b[i], contact_stiffness)


def vectorised() -> bool:
    """Whether LLVM compiled :func:`forces` to packed 4-wide divisions (AVX2 ``ymm``)."""
    asm = next(iter(forces.inspect_asm().values()))
    return "vdivpd\t%ymm" in asm
