"""The warm-up removes the core's numba cache once a core module is newer than it: a kernel
inlined into a cached caller would otherwise keep its old machine code there. It also compiles
the kernels called on their own, each for the types of all its parameters."""
from __future__ import annotations

import inspect
import os
from importlib import import_module

import pytest

from antislip_ros.core.warm import clear_stale_cache


def _core(tmp_path, source_age_s: float):
    (tmp_path / "__pycache__").mkdir()
    for name in ("whole_stop.nbi", "whole_stop.whole_stop-1.py311.nbc", "other.pyc"):
        (tmp_path / "__pycache__" / name).write_bytes(b"x")
    source = tmp_path / "estimator.py"
    source.write_text("")
    stamp = (tmp_path / "__pycache__" / "whole_stop.nbi").stat().st_mtime - source_age_s
    os.utime(source, (stamp, stamp))
    return tmp_path


def test_a_cache_newer_than_every_module_is_kept(tmp_path):
    core = _core(tmp_path, source_age_s=60.0)
    assert clear_stale_cache(core) == 0
    assert len(list((core / "__pycache__").iterdir())) == 3


def test_a_module_newer_than_the_cache_removes_the_numba_files_only(tmp_path):
    core = _core(tmp_path, source_age_s=-60.0)
    assert clear_stale_cache(core) == 2
    assert [p.name for p in (core / "__pycache__").iterdir()] == ["other.pyc"]


def test_each_kernel_called_on_its_own_is_warmed_with_one_type_per_parameter():
    """:mod:`.warm_direct` names kernels that exist, each with as many types as parameters (a
    kernel that gains one would otherwise be compiled for the old signature and again by its
    first caller)."""
    pytest.importorskip("numba")
    from antislip_ros.core import warm_direct

    for (module, name), signature in warm_direct._signatures().items():
        kernel = getattr(import_module(f"antislip_ros.core.{module}"), name)
        parameters = inspect.signature(kernel.py_func).parameters
        assert len(signature) == len(parameters), (module, name, list(parameters))
