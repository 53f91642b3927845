"""Does optimistix serve the static root finding?  ``integrators.newton_root`` against ``optimistix.root_find``.

Workload (synthetic stand-in): the static-fit equilibria omega^2 q + a q^2 + b q^3 = p of the 2-mode cubic
ROM of the static-identification tests (``tests/_static_id_truth.true_rom``) for B random modal loads up to
5 % of the linear force scale, solved under ``vmap`` from the linear guess p / omega^2.  Both run plain
Newton with the same closed-form residual, tolerance 1e-12 and at most 60 steps; optimistix with
``optx.Newton`` and its ``ImplicitAdjoint``.  Timed: the value (sum of q^2) and its ``jax.grad`` w.r.t. the
cubic coefficients, best of interleaved repeats after compilation.  The two gradients are compared
(a consistency check of two implicit-function derivatives).  The static fit itself needs damped Newton
(backtracking), which ``optx.root_find`` with ``optx.Newton`` does not offer.

    python benchmarks/root.py [--quick]

Writes benchmarks/results/root.json: {"ratios": {"optimistix": optimistix time / newton_root time}, ...}.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import integrators

integrators.configure()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optimistix as optx  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _common import best_times_interleaved, machine, print_table, quick_vs_full, write_results  # noqa: E402
from _static_id_truth import true_rom  # noqa: E402

from identification._static_fit import _residual, _residual_and_tangent, _residual_of_loads  # noqa: E402


def workloads(batch: int):
    model, _ = true_rom()
    rng = np.random.default_rng(0)
    loads = jnp.asarray(rng.uniform(-1, 1, (batch, 2)) * np.asarray(model.omega) ** 2 * 0.05)
    om, a = model.omega, model.quadratic

    def ours(b):
        def one(p):
            return integrators.newton_root(_residual_of_loads, p / om**2, (om, a, b, p), tol=1e-12 * jnp.max(jnp.abs(p)),
                                           max_steps=60, residual_and_jacobian=_residual_and_tangent,
                                           norm="max").value
        return jnp.sum(jax.vmap(one)(loads) ** 2)

    def theirs(b):
        def one(p):
            sol = optx.root_find(lambda q, args: _residual(q, *args), optx.Newton(rtol=1e-12, atol=1e-12),
                                 p / om**2, (om, a, b, p), max_steps=60, throw=False,
                                 adjoint=optx.ImplicitAdjoint())
            return sol.value
        return jnp.sum(jax.vmap(one)(loads) ** 2)

    return model.cubic, {"newton_root": ours, "optimistix": theirs}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="B = 256 loads, 5 repeats (the full run: B = 4096, 20)")
    args = ap.parse_args(argv)
    batch, repeats = (256, 5) if args.quick else (4096, 20)
    b, fns = workloads(batch)
    rows, raw = [], {}
    for kind in ("value", "grad"):
        compiled, compile_s, outs = {}, {}, {}
        for name, f in fns.items():
            g = jax.jit(f if kind == "value" else jax.grad(f))
            t0 = time.perf_counter()
            outs[name] = np.asarray(jax.block_until_ready(g(b)))
            compile_s[name] = time.perf_counter() - t0
            compiled[name] = g
        times = best_times_interleaved([lambda g=g: jax.block_until_ready(g(b)) for g in compiled.values()], repeats)
        t = dict(zip(compiled, times))
        diff = float(np.max(np.abs(outs["optimistix"] - outs["newton_root"])) / np.max(np.abs(outs["newton_root"])))
        raw[kind] = {"seconds": t, "first_call_seconds": compile_s, "relative_difference": diff}
        rows.append({"quantity": kind, "newton_root_ms": 1e3 * t["newton_root"], "optimistix_ms": 1e3 * t["optimistix"],
                     "optimistix/ours": t["optimistix"] / t["newton_root"], "rel_diff": diff})
    print_table(rows, ["quantity", "newton_root_ms", "optimistix_ms", "optimistix/ours", "rel_diff"])
    ratios = {"optimistix": raw["value"]["seconds"]["optimistix"] / raw["value"]["seconds"]["newton_root"],
              "optimistix_grad": raw["grad"]["seconds"]["optimistix"] / raw["grad"]["seconds"]["newton_root"]}
    relation = quick_vs_full("root", ratios, "B = 256 loads, 5 repeats (full: 4096, 20); per-load overheads "
                             "weigh more at the small batch") if args.quick else None
    path = write_results("root", {
        "benchmark": "root", "workload": f"static equilibria of a 2-mode cubic ROM, B = {batch} loads (synthetic)",
        "quick": args.quick, "batch": batch, "repeats": repeats, "ratios": ratios, "raw": raw,
        "note": "ratios are peer time / newton_root time (best of interleaved repeats, compiled)",
        "relation_to_full_run": relation, "machine": machine()}, quick=args.quick)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
