"""Benchmark: a 10^5-case drop uncertainty sweep, its memory, a scipy process pool, and the gradient cost.

Ours: ``rom.sweep.run_sweep`` on ``rom.drop_peak_outputs`` (synthetic stand-in gear ROM, case A,
sampled mass, height, tire and ROM parameters), coarse sweep settings (1 ms steps, 0.15 s: the compression phase), chunks
sharded over all local devices and written to disk (resumable), steady-state cases/s (the first
chunk, which compiles, is excluded and reported separately).

Peer: the same cases (the same sampled parameters) integrated by scipy ``solve_ivp`` (the
first-order form of the same equations, ``benchmarks/drop_sweep.scipy_case``) in a
``multiprocessing`` pool of 2 workers, at the loosest tolerance of a ladder that reaches our
accuracy (max relative error of the peak tire force vs. our scheme at dt / 10 on a few cases).
scipy is timed on a subset (``--scipy-cases``) and scaled to all cases (its cost per case does
not depend on the batch).  ``ratios.scipy_pool`` = scipy pool time / our time (target >= 100).

Gradient: d mean(peak tire force) / d (every float leaf of the rig -- all ROM coefficients,
shapes, participation, tire -- and every distribution parameter) by
``rom.sweep.statistic_gradient`` (reparameterised, one reverse pass per case), steady-state
seconds per case over the forward sweep's: ``grad_over_forward`` (target <= 4).

Memory: ``peak_memory_mb`` (``resource.getrusage``) after the 10^5 sweep, and a 10^6-case sweep
of the same drop streamed through the same runner to disk (``million``).

    python benchmarks/sweep.py [--quick] [--cases 100000] [--chunk 4096] [--scipy-cases 16] [--no-million]

``--quick``: 16 384 cases in chunks of 4096, 4 scipy cases, no 10^6 run (results/sweep_quick.json, with
the full run's ratio beside it).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import numpy as np  # noqa: E402
from _common import machine, print_table, quick_vs_full, write_results  # noqa: E402

import rom  # noqa: E402
from rom import sweep  # noqa: E402

rom.configure()  # float64, one CPU device per core (before the first computation)

DISTS = {
    "case.mass": sweep.Normal(cv=0.03),
    "case.height": sweep.LogNormal(cv=0.10),
    "rig.tire.vertical_stiffness": sweep.Normal(cv=0.10),
    "rig.tire.vertical_damping": sweep.LogNormal(cv=0.25),
    "rig.omega": sweep.Normal(cv=0.02),
    "rig.zeta": sweep.LogNormal(cv=0.30),
    "rig.cubic": sweep.Normal(cv=0.10),
}
OUTPUT = "peak_tire_force_n"


def _numpy(tree):
    return jax.tree.map(np.asarray, tree)


def _scipy_task(args):
    from drop_sweep import scipy_case

    rig, case, duration, rtol, method, t_eval = args
    t0 = time.perf_counter()
    peak, nfev = scipy_case(rig, case, duration, rtol, method, t_eval)
    return peak, nfev, time.perf_counter() - t0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=100_000)
    p.add_argument("--chunk", type=int, default=4096)
    p.add_argument("--scipy-cases", type=int, default=16)
    p.add_argument("--accuracy-cases", type=int, default=4)
    p.add_argument("--method", default="RK45")
    p.add_argument("--no-million", action="store_true", help="skip the 10^6-case memory run")
    p.add_argument("--quick", action="store_true", help="16384 cases, 4 scipy cases, no 10^6-case run")
    args = p.parse_args(argv)
    if args.quick:
        args.cases, args.scipy_cases, args.no_million = 16_384, 4, True

    settings = rom.DropSettings(**sweep.DROP_SWEEP_SETTINGS)
    fn, base = sweep.drop_scenario(None, "A", settings)
    space = sweep.ParameterSpace(base, DISTS)

    # -- ours: the streamed, sharded, resumable sweep
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = sweep.run_sweep(fn, base, DISTS, args.cases, [OUTPUT, "peak_acceleration_g"], args.chunk,
                              out_dir=tmp, progress=True, scenario_name="drop A benchmark")
    ours_rate = res.cases_per_second
    t_ours = args.cases / ours_rate
    mem_drop = res.peak_memory_mb

    # -- accuracy of ours vs a fine reference on a few cases
    n_acc = args.accuracy_cases
    fine = rom.DropSettings(duration=settings.duration, dt=settings.dt / 10, save_every=1)
    params = [
        space.insert(space.base, jax.numpy.asarray(res.parameters[i])) for i in range(max(n_acc, args.scipy_cases))
    ]
    ref = np.array([float(jax.jit(lambda p: rom.drop_peak_outputs(p["rig"], p["case"], fine)[OUTPUT])(params[i]))
                    for i in range(n_acc)])
    ours_err = float(np.max(np.abs(res.outputs[OUTPUT][:n_acc] - ref) / ref))

    # -- peer: scipy in a pool of 2 workers, loosest tolerance that reaches our accuracy
    t_eval = np.arange(0.0, settings.duration, settings.dt / 10)
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        pool.map(
            _scipy_task,
            [(_numpy(params[0]["rig"]), _numpy(params[0]["case"]), 0.01, 1e-4, args.method, t_eval[:10])] * 2,
        )
        ladder, chosen = [], None
        for rtol in (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9):
            outs = pool.map(_scipy_task, [(_numpy(params[i]["rig"]), _numpy(params[i]["case"]), settings.duration, rtol,
                                           args.method, t_eval) for i in range(n_acc)])
            err = float(np.max(np.abs(np.array([o[0] for o in outs]) - ref) / ref))
            ladder.append({"rtol": rtol, "max_rel_error": err})
            if err <= ours_err:
                chosen = rtol
                break
        chosen = chosen or ladder[-1]["rtol"]
        tasks = [(_numpy(params[i]["rig"]), _numpy(params[i]["case"]), settings.duration, chosen, args.method, t_eval)
                 for i in range(args.scipy_cases)]
        t0 = time.perf_counter()
        outs = pool.map(_scipy_task, tasks, chunksize=1)
        t_pool_subset = time.perf_counter() - t0
    scipy_per_case = t_pool_subset / args.scipy_cases
    t_scipy = scipy_per_case * args.cases
    ratio = t_scipy / t_ours

    # -- gradient of the mean peak load w.r.t. all rig (ROM, tire) leaves and the distribution parameters
    n_grad = 2 * res.meta["chunk_size"]
    g = sweep.statistic_gradient(fn, base, DISTS, n_grad, OUTPUT, chunk_size=args.chunk)
    grad_per_case = float(np.mean(g["chunk_seconds"][1:])) / g["chunk_size"]
    grad_over_forward = grad_per_case * ours_rate
    n_rom_params = sum(int(np.size(x)) for x in jax.tree.leaves(g["grad_mean"]["base"]["rig"]))

    # -- memory: 10^6 drop cases (the same coupled ROM drop) streamed through the same runner
    million = None
    if not args.no_million:
        with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            r6 = sweep.run_sweep(fn, base, DISTS, 10**6, [OUTPUT], 4 * args.chunk, out_dir=tmp, progress=True,
                                 scenario_name="drop A benchmark 1e6")
        million = {"cases": r6.n, "seconds": r6.seconds, "cases_per_second": r6.cases_per_second,
                   "failed": r6.n_failed, "peak_memory_mb": r6.peak_memory_mb,
                   "p99_peak_tire_force_n": r6.statistics(OUTPUT, percentiles=(99,))["percentiles"]["p99"]}

    rows = [
        {"who": "ours (run_sweep)", "cases/s": ours_rate, "seconds (all cases)": t_ours, "max rel err": ours_err},
        {"who": f"scipy {args.method} pool(2)", "cases/s": 1 / scipy_per_case, "seconds (all cases)": t_scipy,
         "max rel err": ladder[-1]["max_rel_error"]},
    ]
    print_table(rows, ["who", "cases/s", "seconds (all cases)", "max rel err"])
    print(f"ratio scipy_pool/ours: {ratio:.1f}x (target >= 100); grad/forward per case: {grad_over_forward:.2f} "
          f"(target <= 4); peak memory {mem_drop:.0f} MiB; failed {res.n_failed}")
    if million:
        print(f"10^6 drop cases: {million['seconds']:.1f} s, peak memory {million['peak_memory_mb']:.0f} MiB, "
              f"failed {million['failed']}")
    payload = {
        "benchmark": "sweep",
        "note": "synthetic stand-in gear ROM (rom.synthetic_gear_rom), drop case A with assumed scatter; scipy timed on "
        "a subset in a 2-worker pool and scaled per case",
        "machine": machine(),
        "cases": args.cases,
        "chunk_size": res.meta["chunk_size"],
        "devices": res.meta["devices"],
        "settings": sweep.DROP_SWEEP_SETTINGS,
        "ours": {
            "cases_per_second": ours_rate,
            "seconds_all_cases_steady": t_ours,
            "seconds_total": res.seconds,
            "first_chunk_seconds": res.meta["first_chunk_seconds"],
            "failed": res.n_failed,
            "max_rel_error_peak_force": ours_err,
            "peak_memory_mb": mem_drop,
            "p99_peak_tire_force_n": res.statistics(OUTPUT, percentiles=(99,))["percentiles"]["p99"],
        },
        "scipy_pool": {
            "workers": 2,
            "method": args.method,
            "rtol": chosen,
            "ladder": ladder,
            "timed_cases": args.scipy_cases,
            "seconds_per_case_wall": scipy_per_case,
            "seconds_all_cases_est": t_scipy,
            "mean_rhs_evaluations": float(np.mean([o[1] for o in outs])),
        },
        "gradient": {
            "cases": n_grad,
            "seconds_per_case": grad_per_case,
            "forward_seconds_per_case": 1 / ours_rate,
            "differentiated_rig_leaves": n_rom_params,
            "chunk_seconds": g["chunk_seconds"],
        },
        "grad_over_forward": grad_over_forward,
        "peak_memory_mb": mem_drop,
        "million": million,
        "ratios": {"scipy_pool": ratio},
    }
    if args.quick:
        payload["quick"] = True
        payload["relation_to_full_run"] = quick_vs_full(
            "sweep", payload["ratios"], "16384 cases (full: 10^5), 4 scipy cases, no 10^6 run; the steady rate "
            "excludes the compiling chunk in both, so the ratio changes little with the case count")
    print(f"wrote {write_results('sweep', payload, quick=args.quick)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
