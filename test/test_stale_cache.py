"""The warm-up removes the core's numba cache once a core module is newer than it: a kernel
inlined into a cached caller would otherwise keep its old machine code there."""
from __future__ import annotations

import os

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
