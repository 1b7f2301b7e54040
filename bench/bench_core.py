"""Core speed: the table of issue 23, each figure beside its goal and a baseline from the same run.

Rows: N = 1000 runs of the default oil-spot stop in one process and split over ``--workers``
processes (goal >= 1000 stops/s with two, <= 2 ms per stop per core); N = 1, wall time per 10 ms
simulated (goal <= 0.02 ms; baseline: the same kernels uncompiled, ``NUMBA_DISABLE_JIT=1``, the
plain-Python reference path of the same code); random_contamination against oil_spot, N =
``--contamination-runs`` in one process (goal: the oil spot's rate, met at >= 95 % of it); a
campaign of the strategies none and root over ``--campaign-seeds`` seeds, each run with its
clean-rail figures, on a Dask LocalCluster of ``--workers`` workers as ``antislip campaign`` runs
it (goal >= 90 % of the baseline ``simulate(workers=W)`` of the same runs, strategy by strategy).
Then the cost per stop against the batch size N (``--sizes``, seeds seed .. seed+N-1, without the
clean-rail companion stop), in one process and split. Besides: a floor, the stop's calls of
Polach's creep law (counted in an uncompiled stop, the adhesion-peak search apart) times the
compiled cost of one call, and the same calls in 4-wide SIMD lanes (:mod:`polach_lanes`); numba's
start-up, a process that compiles the kernels into an empty cache and one that loads them.

Each batch below N = 10000 is timed ``--repeat`` times and the fastest trial is printed. The
batches run in a warmed process (one stop first loads the kernels from the cache; start-up has
its own rows). A quick run: ``--sizes 1 1000 --campaign-seeds 0 --contamination-runs 0``.

    python bench/bench_core.py [--sizes 1 10 100 1000 10000] [--workers 2] [--repeat 2]
        [--contamination-runs 200] [--campaign-seeds 200]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from antislip_ros.core.scenario import load_scenario  # noqa: E402
from antislip_ros.core.simulate import simulate  # noqa: E402

GOAL_RUNS_PER_S = 1000.0
"""N = 1000 with ``--workers`` (two) processes [stops/s]."""
GOAL_MS_PER_10MS = 0.02
GOAL_CONTAMINATION = 0.95
"""random_contamination's rate over the oil spot's ("the same rate", within timing noise)."""
GOAL_CAMPAIGN = 0.90
"""A campaign's rate over ``simulate(workers=W)`` of the same runs."""
ONE_STOP = ("import sys, time; t0 = time.perf_counter(); "
            "from antislip_ros.core.scenario import load_scenario; "
            "from antislip_ros.core.simulate import simulate; "
            "t1 = time.perf_counter(); simulate(load_scenario(None), clean_rail=False); "
            "print(t1 - t0, time.perf_counter() - t1)")
"""One default stop in a fresh process; prints its import time and the stop's wall time."""
COUNT_POLACH = """
import sys
import numpy as np
from antislip_ros.core import adhesion, coach_kernel
from antislip_ros.core.scenario import load_scenario
from antislip_ros.core.simulate import simulate
counts, sample = {"step": 0, "peak": 0}, []
def counting(module, where):
    law = module.polach
    def polach(*args):
        counts[where] += 1
        if (counts["step"] + counts["peak"]) % 97 == 0:
            sample.append(args)
        return law(*args)
    module.polach = polach
counting(coach_kernel, "step")
counting(adhesion, "peak")
simulate(load_scenario(None), clean_rail=False)
np.save(sys.argv[1], np.array(sample, float))
print(counts["step"], counts["peak"])
"""
"""One uncompiled default stop that counts the calls of Polach's law in the coach's step and in
the adhesion-peak search, and saves every 97th call's arguments to the file ``argv[1]``."""


def log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def timed_batch(scenario, n: int, workers: int) -> dict:
    """Wall time of one batch of ``n`` runs; with one process also the stepping loop alone."""
    seeds = [scenario.run["seed"] + i for i in range(n)]
    marks = []

    def progress(k, steps):
        marks.append((k, time.perf_counter()))
        if k % 500 == 0:
            log(f"  N={n} workers={workers}: period {k}")

    start = time.perf_counter()
    result = simulate(scenario, seeds, clean_rail=False, workers=workers,
                      progress=progress if workers == 1 else None)
    wall = time.perf_counter() - start
    end_t = max(k["braking_time_s"] for k in result.kpis) + scenario.run["demand_start"]
    loop = None
    if len(marks) >= 2:
        (k0, t0), (k1, t1) = marks[0], marks[-1]
        loop = (t1 - t0) / (k1 - k0)
    return {"wall": wall, "rate": n / wall, "periods": int(round(end_t / scenario.run["dt"])),
            "loop_per_period": loop}


def _python(code: str, *args: str, env: dict) -> list[str]:
    """The words ``code`` prints, run in a new interpreter with ``env`` added."""
    done = subprocess.run([sys.executable, "-c", code, *args], cwd=REPO, check=True,
                          capture_output=True, text=True, env={**os.environ, **env})
    return done.stdout.split()


def fresh_process(env: dict) -> tuple[float, float]:
    """(import [s], one default stop [s]) in a new interpreter with ``env`` added."""
    imported, stop = map(float, _python(ONE_STOP, env=env))
    return imported, stop


def polach_floor() -> dict:
    """Polach's law per stop: its calls counted in an uncompiled stop (only there are they
    Python calls to count), then the cost of one call on a sample of their arguments, compiled as
    the kernel has it (libm, force and derivative) and in SIMD lanes (:mod:`polach_lanes`, force
    only), and the stop's cost in that law alone; the lanes' largest deviation from the kernel."""
    import numpy as np
    import polach_lanes

    from antislip_ros.core import adhesion

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "args.npy"
        step, peak = map(int, _python(COUNT_POLACH, str(path), env={"NUMBA_DISABLE_JIT": "1"}))
        args = np.load(path)
    args = np.tile(args, (max(1, 20000 // len(args)), 1))
    slip, v_ref, load = (np.ascontiguousarray(args[:, i]) for i in range(3))
    p, stiffness = np.ascontiguousarray(args[:, 3:8]), float(args[0, 8])
    columns = [np.ascontiguousarray(p[:, i]) for i in range(5)]
    lanes = np.empty(len(slip))

    def libm():
        return adhesion._creep_force_flat(slip, v_ref, load, p, stiffness, 0.0)[0]

    def simd():
        polach_lanes.forces(slip, v_ref, load, *columns, stiffness, lanes)
        return lanes

    exact, lane = libm(), simd().copy()
    deviation = float(np.max(np.abs(lane - exact) / np.maximum(np.abs(exact), 1e-300)))
    calls = step + peak
    out = {"step": step, "peak": peak, "deviation": deviation,
           "vectorised": polach_lanes.vectorised()}
    for name, law in (("libm", libm), ("lanes", simd)):
        best = np.inf
        for _ in range(20):
            start = time.perf_counter()
            law()
            best = min(best, (time.perf_counter() - start) / len(slip))
        out[name] = {"s_per_call": best, "s_per_stop": calls * best}
    return out


def contamination_rates(n: int, repeat: int) -> dict:
    """Runs/s of ``n`` runs of random_contamination and of oil_spot in one process, interleaved
    ``repeat`` times, the fastest of each."""
    rates = {"random_contamination": 0.0, "oil_spot": 0.0}
    for _ in range(repeat):
        for name in rates:
            scenario = load_scenario(name)
            seeds = [scenario.run["seed"] + i for i in range(n)]
            start = time.perf_counter()
            simulate(scenario, seeds, clean_rail=False)
            rates[name] = max(rates[name], n / (time.perf_counter() - start))
    return rates


def campaign_rates(n_seeds: int, workers: int, repeat: int, strategies=("none", "root")) -> dict:
    """Runs/s of the campaign ``strategies`` x ``n_seeds`` (clean-rail figures included): through
    a LocalCluster of ``workers`` as ``antislip campaign`` runs it (chunks of the default size,
    each written as Parquet; cluster start-up apart), and ``simulate(workers=W)`` strategy by
    strategy, interleaved ``repeat`` times, the fastest of each."""
    from antislip_ros.campaign.cluster import cluster
    from antislip_ros.campaign.command import DEFAULT_CHUNK, run_chunks
    from antislip_ros.campaign.runs import plan

    base = load_scenario(None)
    scenarios = [base.with_strategy(s) for s in strategies]
    seeds = range(1, n_seeds + 1)
    chunks = plan([("oil_spot", s) for s in scenarios], seeds, DEFAULT_CHUNK)
    runs = n_seeds * len(strategies)
    out = {"campaign": 0.0, "simulate": 0.0, "startup": float("inf"), "failed": 0}
    for _ in range(repeat):
        start = time.perf_counter()
        for scenario in scenarios:
            simulate(scenario, list(seeds), workers=workers)
        out["simulate"] = max(out["simulate"], runs / (time.perf_counter() - start))
        with tempfile.TemporaryDirectory() as tmp:
            (Path(tmp) / "runs").mkdir()
            start = time.perf_counter()
            with cluster(workers=workers) as client:
                up = time.perf_counter()
                failed = run_chunks(client, Path(tmp), chunks)
                wall = time.perf_counter() - up
            out["failed"] += len(failed)
        out["startup"] = min(out["startup"], up - start)
        out["campaign"] = max(out["campaign"], runs / wall)
    return out


def _met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def _ms_per_10ms(wall: float, periods: int, dt: float) -> float:
    return 1e3 * wall / periods * 0.01 / dt


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 10, 100, 1000, 10000],
                        help="batch sizes N")
    parser.add_argument("--workers", type=int, default=2, help="processes of the split batch")
    parser.add_argument("--repeat", type=int, default=2,
                        help="time each batch below N = 10000 this often and keep the fastest "
                             "(the machine is shared)")
    parser.add_argument("--contamination-runs", type=int, default=200,
                        help="runs of random_contamination and oil_spot compared (0: skip)")
    parser.add_argument("--campaign-seeds", type=int, default=200,
                        help="seeds of the campaign row, strategies none and root (0: skip)")
    args = parser.parse_args(argv)
    scenario = load_scenario(None)
    dt = scenario.run["dt"]
    log(f"default stop: strategy {scenario.strategy}, v0 {scenario.run['v0']} m/s, "
        f"dt {dt} s, {scenario.run['substeps']} substeps")
    with tempfile.TemporaryDirectory() as cache:
        log("numba start-up: compiling into an empty cache, then loading from it ...")
        compile_import, compile_stop = fresh_process({"NUMBA_CACHE_DIR": cache})
        cached_import, cached_stop = fresh_process({"NUMBA_CACHE_DIR": cache})
    log("baseline: the same kernels uncompiled, one run ...")
    _, plain_stop = fresh_process({"NUMBA_DISABLE_JIT": "1"})
    log("floor: Polach's law counted in an uncompiled run, timed compiled ...")
    floor = polach_floor()

    log("warm-up: one stop loads the compiled kernels into this process ...")
    simulate(scenario, clean_rail=False)
    single = {}
    for n in args.sizes:
        for workers in (1, args.workers):
            if workers > 1 and n == 1:
                continue
            trials = []
            for i in range(args.repeat if n < 10000 else 1):
                log(f"N={n} workers={workers} (trial {i + 1}) ...")
                trials.append(timed_batch(scenario, n, workers))
            single[n, workers] = min(trials, key=lambda r: r["wall"])
    contamination = (contamination_rates(args.contamination_runs, args.repeat)
                     if args.contamination_runs > 0 else None)
    if args.campaign_seeds > 0:
        log(f"campaign none,root x {args.campaign_seeds} seeds against simulate(workers="
            f"{args.workers}) ...")
    campaign = (campaign_rates(args.campaign_seeds, args.workers, args.repeat)
                if args.campaign_seeds > 0 else None)
    n1 = single.get((1, 1)) or timed_batch(scenario, 1, 1)
    periods = n1["periods"]
    plain = _ms_per_10ms(plain_stop, periods, dt)

    print(f"default oil-spot stop ({scenario.strategy}, seed {scenario.run['seed']}): "
          f"{periods} control periods of {1e3 * dt:g} ms, {scenario.run['substeps']} substeps; "
          f"batches without the clean-rail stop; load average {os.getloadavg()[0]:.1f}")
    print()
    rows = []
    if (1000, 1) in single:
        rate = single[1000, 1]["rate"]
        rows.append(("N=1000, 1 worker", f"{rate:.1f} runs/s ({1e3 / rate:.1f} ms per stop)",
                     "", ""))
    if (1000, args.workers) in single:
        rate = single[1000, args.workers]["rate"]
        rows.append((f"N=1000, {args.workers} workers",
                     f"{rate:.1f} runs/s ({1e3 * args.workers / rate:.1f} ms per stop on one "
                     "core)", f">= {GOAL_RUNS_PER_S:g} stops/s "
                     f"(<= {1e3 * args.workers / GOAL_RUNS_PER_S:g} ms per stop per core)",
                     _met(rate >= GOAL_RUNS_PER_S)))
    whole = _ms_per_10ms(n1["wall"], periods, dt)
    rows.append(("N=1, per 10 ms simulated", f"{whole:.3f} ms ({plain / whole:.0f} x uncompiled)",
                 f"<= {GOAL_MS_PER_10MS:g} ms", _met(whole <= GOAL_MS_PER_10MS)))
    if n1["loop_per_period"] is not None:
        loop = _ms_per_10ms(n1["loop_per_period"], 1, dt)
        rows.append(("N=1, stepping loop alone", f"{loop:.3f} ms", f"<= {GOAL_MS_PER_10MS:g} ms",
                     _met(loop <= GOAL_MS_PER_10MS)))
    if contamination is not None:
        ratio = contamination["random_contamination"] / contamination["oil_spot"]
        rows.append((f"random_contamination, N={args.contamination_runs}, 1 worker",
                     f"{contamination['random_contamination']:.1f} runs/s (oil_spot "
                     f"{contamination['oil_spot']:.1f}, {100 * ratio:.0f} %)",
                     f"the oil spot's rate (>= {100 * GOAL_CONTAMINATION:.0f} %)",
                     _met(ratio >= GOAL_CONTAMINATION)))
    if campaign is not None:
        ratio = campaign["campaign"] / campaign["simulate"]
        failed = f", {campaign['failed']} chunks FAILED" if campaign["failed"] else ""
        rows.append((f"campaign none,root x {args.campaign_seeds} seeds (clean-rail figures)",
                     f"{campaign['campaign']:.1f} runs/s against {campaign['simulate']:.1f} for "
                     f"simulate(workers={args.workers}), {100 * ratio:.0f} % (cluster start-up "
                     f"{campaign['startup']:.1f} s apart{failed})",
                     f">= {100 * GOAL_CAMPAIGN:.0f} % of the core's rate",
                     _met(ratio >= GOAL_CAMPAIGN and not campaign["failed"])))
    for name, label, detail in (
            ("libm", "floor: Polach's law alone, 1 worker",
             f"{floor['step'] + floor['peak']} calls per stop, {floor['peak']} of them the peak "
             "search, "),
            ("lanes", "floor: the same in SIMD lanes, force only",
             f"{'4-wide' if floor['vectorised'] else 'NOT vectorised'}, within "
             f"{floor['deviation']:.1e} of the kernel, ")):
        rate = 1.0 / floor[name]["s_per_stop"]
        rows.append((label, f"{rate:.0f} runs/s ({detail}"
                            f"x {1e9 * floor[name]['s_per_call']:.1f} ns)",
                     f">= {GOAL_RUNS_PER_S / args.workers:g} runs/s",
                     _met(rate >= GOAL_RUNS_PER_S / args.workers)))
    rows.append(("baseline: uncompiled, N=1, per 10 ms", f"{plain:.3f} ms", "", ""))
    rows.append(("start-up, compiling (empty cache)",
                 f"import {compile_import:.2f} s, first stop {compile_stop:.2f} s", "", ""))
    rows.append(("start-up, from the cache",
                 f"import {cached_import:.2f} s, first stop {cached_stop:.2f} s", "", ""))
    widths = [max(len(r[i]) for r in rows + [("figure", "measured", "goal", "")])
              for i in range(4)]
    for row in [("figure", "measured", "goal", ""), tuple("-" * w for w in widths)] + rows:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
    print()
    print("scaling: wall time per stop [ms]")
    print(f"{'N':>6}  " + "  ".join(f"{f'{w} worker' + ('s' if w > 1 else ''):>10}"
                                    for w in (1, args.workers)))
    for n in args.sizes:
        cells = [f"{1e3 * single[n, w]['wall'] / n:10.2f}" if (n, w) in single else f"{'-':>10}"
                 for w in (1, args.workers)]
        print(f"{n:>6}  " + "  ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
