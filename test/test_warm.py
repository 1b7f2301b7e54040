"""The install's warm-up (``python -m antislip_ros.core.warm``, run by ``make``) leaves in numba's
cache every kernel that a later process needs for a whole stop of each strategy, either
measurement, and a controller node's period: such a process loads them all and compiles none
(numba's cache log says which). The later process reads a copy of the installed cache, so that a
kernel it had to compile fails every run of the test, not only the first."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import timeouts
from antislip_ros.core.kernel import COMPILED
from graph_helpers import short_scenario
from ros_domain import REPO

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not COMPILED, reason="numba is missing or switched off")]

STAGE = "== stage "
LATER = f"""
import sys
from antislip_ros import cli
from antislip_ros.core import warm
print("{STAGE}warm", flush=True)
warm.main()
for measurement in ("true", "estimated"):
    print("{STAGE}" + measurement, flush=True)
    assert cli.main(["simulate", sys.argv[1], "--strategy", "all", "--measurement",
                     measurement, "--runs", "2", "--json"]) == 0
print("{STAGE}node", flush=True)
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import make_controller, make_estimator
for strategy in ("root", "adaptive", "adaptive_oracle"):
    scenario = load_scenario(None).with_strategy(strategy)
    make_controller(scenario, (1,)).step([0.01], [0.0], [3.0e5], [0.02], [0.1], [2.0e5])
make_estimator(scenario, [1]).step([[50.0, 50.0, 49.0, 50.0]])
"""
"""A later process, in stages: the warm-up again; a whole stop (the scenario ``argv[1]``) of
each strategy, with either measurement; a controller node's period, as the axle controller node
builds and steps its controller and estimator (one axle)."""


def _python(cache, *args) -> str:
    """stdout and stderr of ``python ARGS`` with ``cache`` as numba's cache, logging it."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "NUMBA_DEBUG_CACHE": "1",
           "PYTHONPATH": str(REPO)}
    env.pop("NUMBA_DISABLE_JIT", None)
    done = subprocess.run([sys.executable, *args], env=env, cwd=REPO, capture_output=True,
                          text=True, timeout=timeouts.BUILD)
    assert done.returncode == 0, done.stderr
    return done.stdout + done.stderr


def _copy_installed_cache(into: Path) -> int:
    """The package's numba cache files, where numba keeps them without ``NUMBA_CACHE_DIR`` (a
    ``__pycache__`` beside each source folder) or in ``NUMBA_CACHE_DIR``, copied to where numba
    looks for them with ``NUMBA_CACHE_DIR=into``; the number of files."""
    from numba.core.caching import UserProvidedCacheLocator

    if os.environ.get("NUMBA_CACHE_DIR"):
        shutil.copytree(os.environ["NUMBA_CACHE_DIR"], into)
        return sum(1 for _ in into.rglob("*.nb[ic]"))
    copied = 0
    for pycache in (REPO / "antislip_ros").rglob("__pycache__"):
        files = [f for f in pycache.iterdir() if f.suffix in (".nbi", ".nbc")]
        if files:
            # the locator places a source folder's kernels by that folder's path
            target = into / UserProvidedCacheLocator.get_suitable_cache_subpath(
                str(pycache.parent / "any.py"))
            target.mkdir(parents=True)
            for f in files:
                shutil.copy2(f, target)
            copied += len(files)
    return copied


def test_after_the_install_warm_up_a_process_compiles_no_kernel(tmp_path):
    cache = tmp_path / "numba"
    assert _copy_installed_cache(cache) > 0, "no numba cache: run make (its warm-up) first"
    # a short stop to standstill calls the kernels, signatures and all, that the paper's does
    log = _python(cache, "-c", LATER, str(short_scenario(tmp_path)))
    stages = dict(part.split("\n", 1) for part in log.split(STAGE)[1:])
    assert list(stages) == ["warm", "true", "estimated", "node"]
    assert "[cache] data loaded" in stages["warm"]
    for stage, log in stages.items():
        saved = [x for x in log.splitlines() if "[cache] data saved" in x]
        assert not saved, (f"stage {stage} compiled (the warm-up misses these kernels, or is "
                           f"older than the code: make runs it again):\n" + "\n".join(saved))
