"""Compiled inner loops: :func:`jit` compiles a function with numba when it is installed.

The kernels are plain Python functions on scalars and arrays that numba can compile
(``numba.njit(cache=True, inline="always")``: the machine code is cached on disk beside the
module, or under ``NUMBA_CACHE_DIR``; a kernel called from another is inlined into it). An
:func:`entry`, a kernel that Python calls and the whole-stop kernel too (:mod:`.whole_stop`), is
called rather than inlined, so that both share its machine code and the whole-stop kernel
compiles in some 15 s beyond the kernels it calls.
Without numba, or with ``NUMBA_DISABLE_JIT=1``, the same functions run uncompiled, slowly but
with the same results, for debugging.
"""
from __future__ import annotations

import os

import numpy as np


def _numba():
    """The numba module, or None when it is missing or switched off."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba


_NUMBA = _numba()
COMPILED = _NUMBA is not None
"""Whether the kernels are compiled (numba present and not disabled)."""


def jit(function):
    """``function`` compiled by numba (cached on disk), or itself without numba."""
    return _NUMBA.njit(cache=True, inline="always")(function) if COMPILED else function


def entry(function):
    """``function`` compiled by numba (cached on disk) as a kernel of its own, called and not
    inlined by the kernels that call it; or itself without numba."""
    return _NUMBA.njit(cache=True)(function) if COMPILED else function


@jit
def maximum(a, b):
    """``np.maximum`` of two floats (NaN if either is NaN), for the kernels."""
    return a if a >= b or a != a else b


@jit
def minimum(a, b):
    """``np.minimum`` of two floats (NaN if either is NaN), for the kernels."""
    return a if a <= b or a != a else b


def contiguous(values, shape, dtype=float) -> np.ndarray:
    """``values`` broadcast to ``shape`` as a writeable C-contiguous array of ``dtype``, as the
    kernels take their arrays (``values`` itself when it is one already). A read-only array is
    copied: numba types it apart, and its kernels are not among those cached at install."""
    x = np.asarray(values, dtype=dtype)
    if x.shape != tuple(shape) or not x.flags.c_contiguous:
        x = np.ascontiguousarray(np.broadcast_to(x, shape))
    return x if x.flags.writeable else x.copy()
