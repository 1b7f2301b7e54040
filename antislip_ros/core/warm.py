"""The kernels compiled into numba's on-disk cache, so that no later process compiles them.

    python -m antislip_ros.core.warm

runs one short stop per strategy and measurement, recorded (the Python loop) and not (the
whole-stop kernel), which compiles every kernel the simulation, the nodes and the campaign workers
call, then the kernels called on their own (:mod:`.warm_direct`). The cache lives in
``__pycache__`` beside the modules, or under ``NUMBA_CACHE_DIR``.
``make`` runs it once the package is installed; with the cache warm it takes a second or two and
compiles nothing. It first removes the cache beside the modules once a core module is newer than
it (:func:`clear_stale_cache`).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

MEASUREMENTS = ("true", "estimated")
MAX_TIME_S = 1.0
"""Simulated time of each stop: long enough to reach every branch of the laws' kernels."""


def _dispatchers() -> list:
    """The numba dispatchers of the loaded core modules (none without numba)."""
    try:
        from numba.core.registry import CPUDispatcher
    except ImportError:
        return []
    return [obj for name, module in list(sys.modules.items())
            if name.startswith("antislip_ros.core.") for obj in vars(module).values()
            if isinstance(obj, CPUDispatcher)]


def clear_stale_cache(core: Path = Path(__file__).parent) -> int:
    """Remove the numba cache files in ``core/__pycache__`` once a module of ``core`` is newer
    than the oldest of them; the number removed. Kernels are inlined into their callers
    (:func:`.kernel.jit`) and numba checks a cached kernel against its own file only, so a
    changed callee in another module would leave its callers' cached machine code stale."""
    cache = list((core / "__pycache__").glob("*.nb[ic]"))
    if not cache or max(p.stat().st_mtime for p in core.glob("*.py")) <= min(
            p.stat().st_mtime for p in cache):
        return 0
    for path in cache:
        path.unlink(missing_ok=True)
    return len(cache)


def warm() -> int:
    """Run the short stops; the number of kernel signatures compiled (0: the cache was warm)."""
    from .kernel import COMPILED
    from .scenario import load_scenario
    from .simulate import simulate
    from .strategies import STRATEGIES
    from .warm_direct import compile_direct

    short = load_scenario("random_contamination").replace(run={"max_time": MAX_TIME_S})
    for strategy in STRATEGIES:
        for measurement in MEASUREMENTS:
            scenario = short.with_strategy(strategy).replace(control={"measurement": measurement})
            for record in (True, False):  # the Python loop, and the whole-stop kernel
                simulate(scenario, record=record)
    if COMPILED:
        compile_direct()
    return sum(sum(d.stats.cache_misses.values()) for d in _dispatchers())


def preload() -> None:
    """Load the kernels of the lock-step loop from numba's cache into this process: a short
    recorded stop per measurement. The first call of any compiled kernel in a process costs
    about 0.4 s of CPU beyond the kernel's own load; a process that forks the graph's nodes
    pays it once for all of them (:mod:`..nodes.starter`)."""
    from .scenario import load_scenario
    from .simulate import simulate

    short = load_scenario(None).replace(run={"max_time": MAX_TIME_S})
    for measurement in MEASUREMENTS:
        simulate(short.replace(control={"measurement": measurement}), record=True,
                 clean_rail=False)


def main() -> int:
    start = time.monotonic()
    if removed := clear_stale_cache():
        print(f"numba cache: {removed} files older than a core module removed")
    compiled = warm()
    print(f"numba cache: {compiled} kernel signatures compiled, "
          f"{time.monotonic() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
