"""Integrator benchmark: our transition-matrix schemes against diffrax and scipy.

Two workloads (documented stand-ins: Table 1 frequencies of the landing gear,
assumed mode shapes at the wheel junction and an assumed hardening
polynomial on the first four modes, sized so a 20 ms half-sine impact pulse
makes the response clearly nonlinear):

* stiff:     all 20 modes of Table 1 (34-1303 Hz), zeta 0.02, nonlinear in modes 1-4;
* non-stiff: the first four modes only.

Cases in a batch differ in pulse amplitude and cubic scale.  Every method runs
at the cheapest setting of its ladder whose max relative error of the wheel
response against a diffrax Dopri8 (rtol 1e-12) reference is <= 1e-4; then it
is timed at B = 1, 64, 1024, 4096.  scipy loops over cases; its time for large
B is extrapolated from the cases it ran (stated in the output).

    python benchmarks/integrator.py [--quick | --throughput | --grad-only [--grad-batches B ...]]

grad_over_forward: jax.grad of sum(y^2) w.r.t. every ROM coefficient over the
forward run, both through the chunked, sharded path of the timings above, at
B = 64, 256, 1024, 4096 (by_batch); the headline value is B = 4096.
``--grad-only`` re-measures just that and merges those keys into the results.

writes benchmarks/results/integrator.json with ratios.{scipy, diffrax,
scipy_nonstiff, diffrax_nonstiff} = peer time / our time at B = 4096, float64.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _common import best_time, best_times_interleaved, machine, print_table, quick_vs_full, write_results  # noqa: E402

import integrators as itg  # noqa: E402
import rom  # noqa: E402

rom.configure()  # float64, one CPU device per core (before the first computation)

TARGET_ERR = 1e-4
T_END = 0.5
DT_OUT = 1e-3
PULSE = 0.02
F0 = 800.0
N_NL = 4


def workload(stiff: bool):
    data = rom.seed_data("landing_gear")
    freqs = np.array(data["modal_test"]["frequency_hz"])
    l = 20 if stiff else 4
    omega = 2 * np.pi * freqs[:l]
    rng = np.random.default_rng(2024)
    # stand-in wheel-junction mode shapes (1/sqrt(kg)), alternating sign, decaying
    phi = np.array([1.1 * (-1) ** r * (0.9 ** r) * (0.7 + 0.3 * rng.random()) for r in range(l)])
    c = rng.standard_normal(rom.n_cubic(N_NL)) * 2e4
    d = np.abs(rng.standard_normal(rom.n_quartic(N_NL))) * 2e6
    base = rom.ModalROM.from_potential(omega[:N_NL], np.full(N_NL, 0.02), phi[None, :N_NL], ["wheel:z"], c, d)
    model = rom.ModalROM(omega, np.full(l, 0.02), phi[None, :], ["wheel:z"], base.quadratic, base.cubic)
    return model


def case_params(batch: int):
    u = (0.5 + np.arange(batch) * 0.6180339887498949) % 1.0  # the same first cases for every batch size
    return jnp.asarray(0.8 + 0.4 * u), jnp.asarray(1.2 - 0.4 * u)  # amplitude factor, cubic factor


def pulse(t):
    return jnp.where(t < PULSE, jnp.sin(jnp.pi * jnp.clip(t, 0.0, PULSE) / PULSE), 0.0) * F0


def scaled(model, cubic_factor):
    import equinox as eqx

    if model.cubic is None:
        return model
    return eqx.tree_at(lambda m: m.cubic, model, model.cubic * cubic_factor)


def rhs_factory(model):
    phi = model.phi[0]

    def rhs(t, z, args):
        amp, cf = args
        l = model.n_modes
        q, v = z[:l], z[l:]
        g = scaled(model, cf).gamma(q)
        acc = phi * pulse(t) * amp - 2 * model.zeta * model.omega * v - model.omega**2 * q - g
        return jnp.concatenate([v, acc])

    return rhs


N_OUT = int(round(T_END / DT_OUT)) + 1
T_OUT = np.arange(N_OUT) * DT_OUT


# ------------------------------------------------------------------ ours
def batched_model(model, cubic_factors):
    """The model with one cubic coefficient set per case on a trailing axis (a scalar factor: shared)."""
    import equinox as eqx

    factors = jnp.asarray(cubic_factors)
    return eqx.tree_at(lambda m: m.cubic, model, model.cubic * factors if factors.ndim == 0
                       else model.cubic[..., None] * factors)


def ours_response(model, solver, substeps, amps, cfs, dtype, checkpoint=False, adjoint=None):
    """Batch-native run: every case on the trailing axis of one integration; y (T, B)."""
    m = batched_model(model.astype(dtype), cfs.astype(dtype))
    phi = m.phi[0]

    def load(t, args):
        return phi[:, None] * (pulse(t) * amps).astype(dtype)[None, :]

    sol = itg.integrate(rom.ROMTerm(m), solver, load_fn=load, n_save=N_OUT, dt_save=DT_OUT,
                        substeps=substeps, throw=False, checkpoint=checkpoint, adjoint=adjoint)
    return jnp.einsum("tlb,l->tb", sol.q, phi)


CHUNK = 256  # cases per pass on each device: per-case state and coefficients stay in cache


def ours_fn(model, solver, substeps, dtype, per_case_cubic=True):
    def run(cases, shared):
        amps, cfs = cases
        if not per_case_cubic:
            cfs = jnp.ones((), dtype)
        return ours_response(model, solver, substeps, amps, cfs, dtype)

    sharded = itg.shard_cases(run, chunk=CHUNK)
    return lambda params, _=None: sharded(params, None).T


# --------------------------------------------------------------- diffrax
def diffrax_fn(model, solver_name, setting, dtype):
    import diffrax

    rhs = rhs_factory(model.astype(dtype))
    solver = {"tsit5": diffrax.Tsit5(), "kvaerno5": diffrax.Kvaerno5(), "dopri8": diffrax.Dopri8()}[solver_name]
    if setting[0] == "adaptive":
        rtol = setting[1]
        controller = diffrax.PIDController(rtol=rtol, atol=rtol * 1e-4)
        dt0 = 1e-5
    else:
        controller = diffrax.ConstantStepSize()
        dt0 = setting[1]
    l = model.n_modes
    ts = jnp.asarray(T_OUT, dtype)

    def one(params):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(rhs), solver, 0.0, T_END, dt0, jnp.zeros(2 * l, dtype), args=params,
            saveat=diffrax.SaveAt(ts=ts), stepsize_controller=controller, max_steps=2_000_000,
            throw=False,
        )
        return sol.ys[:, :l] @ model.phi[0].astype(dtype)

    vm = jax.jit(jax.vmap(one))
    return lambda params, _=None: vm(params)


def reference(model, n_check):
    amps, cfs = case_params(n_check)
    return np.asarray(diffrax_fn(model, "dopri8", ("adaptive", 1e-12), jnp.float64)((amps, cfs)))


def rel_err(y, ref):
    y = np.asarray(y, dtype=float)
    if not np.all(np.isfinite(y)):
        return float("inf")
    return float(np.max(np.abs(y - ref)) / np.max(np.abs(ref)))


# ----------------------------------------------------------------- scipy
def scipy_run(model, method, rtol, n_cases):
    from scipy.integrate import solve_ivp

    omega = np.asarray(model.omega)
    zeta = np.asarray(model.zeta)
    phi = np.asarray(model.phi[0])
    amps, cfs = (np.asarray(x) for x in case_params(n_cases))
    l = len(omega)
    ja, jb = (np.asarray(x) for x in model.jacobian_tensors())
    m = model.n_nonlinear
    out = []
    for amp, cf in zip(amps, cfs):
        jbc = jb * cf

        def gamma(q):
            qm = q[:m]
            g = 0.5 * (ja @ qm) @ qm + ((jbc.reshape(m, m, m * m) @ np.outer(qm, qm).ravel()) @ qm) / 3.0
            full = np.zeros(l)
            full[:m] = g
            return full

        def f(t, z):
            q, v = z[:l], z[l:]
            p = F0 * np.sin(np.pi * min(t, PULSE) / PULSE) if t < PULSE else 0.0
            return np.concatenate([v, phi * p * amp - 2 * zeta * omega * v - omega**2 * q - gamma(q)])

        sol = solve_ivp(f, (0, T_END), np.zeros(2 * l), method=method, t_eval=T_OUT, rtol=rtol, atol=rtol * 1e-6)
        out.append(sol.y[:l].T @ phi if sol.success else np.full(N_OUT, np.nan))
    return np.stack(out)


# ------------------------------------------------------------ machinery
def choose(label, make, ladder, ref, n_check):
    """Coarsest setting of the ladder that meets TARGET_ERR on the check cases."""
    amps, cfs = case_params(n_check)
    tried = []
    for setting in ladder:
        try:
            fn = make(setting)
            y = np.asarray(fn((amps, cfs), None))
            err = rel_err(y, ref)
        except Exception as exc:  # a peer setting that fails is recorded, not fatal
            err = float("inf")
            print(f"    {label} {setting}: failed ({type(exc).__name__}: {str(exc)[:80]})")
        tried.append((setting, err))
        print(f"    {label} {setting}: err {err:.2e}")
        if err <= TARGET_ERR:
            return setting, fn, err, tried
    return None, None, float("inf"), tried


def time_batches(fn, model, batches, cap_s=90.0):
    out = {}
    last = None
    for b in batches:
        if last is not None and last[1] * b / last[0] > cap_s:
            out[b] = {"seconds": last[1] * b / last[0], "extrapolated_from_batch": last[0]}
            continue
        params = case_params(b)
        t0 = time.perf_counter()
        jax.block_until_ready(fn(params, model))
        compile_s = time.perf_counter() - t0
        secs = best_time(lambda: jax.block_until_ready(fn(params, model)), repeats=2)
        out[b] = {"seconds": secs, "compile_seconds": max(compile_s - secs, 0.0)}
        last = (b, secs)
    return out


def flops_per_case_step(model, mean_iterations, method):
    """Analytic flop estimate of one step for one case (documented formula).

    Cacciola-Muscolino: per Jacobian (one per Newton iteration) the fused
    force-and-Jacobian contraction (quadratic Hessian times q, folded cubic
    tensor times the m(m+1)/2 products) and one small solve; plus one force
    from the monomials and one more solve for the differentiable update.
    """
    l, m = model.n_modes, model.n_nonlinear
    linear = 14 * l
    n_pairs = rom.n_quadratic(m)
    dense_eval = 2 * m**3 + 2 * m * m * n_pairs + n_pairs + 4 * m * m  # force + Jacobian
    mono_eval = 2 * m * (rom.n_quadratic(m) + rom.n_cubic(m)) + 3 * rom.n_cubic(m)
    if method == "cacciola-muscolino":
        solve = (2 * m**3) // 3 + 2 * m**2
        return linear + mono_eval + mean_iterations * (dense_eval + solve + 4 * m) + solve + 2 * m * m
    return 2 * linear + 4 * mono_eval + 30 * l  # etdrk4: 4 force evaluations, 2 propagations


def matmul_peak_gflops():
    a = jnp.ones((1024, 1024))
    f = jax.jit(lambda x: x @ x)
    f(a).block_until_ready()
    secs = best_time(lambda: f(a).block_until_ready(), repeats=3)
    return 2 * 1024**3 / secs / 1e9


def run_workload(stiff: bool, batches, quick: bool):
    name = "stiff" if stiff else "nonstiff"
    print(f"\n=== {name} workload ===")
    model = workload(stiff)
    n_check = 4
    ref = reference(model, n_check)
    lin = diffrax_fn(model.linear(), "dopri8", ("adaptive", 1e-10), jnp.float64)(case_params(n_check))
    nonlinearity = rel_err(lin, ref)
    print(
        f"  nonlinearity: the linear ROM differs from the nonlinear one by {100 * nonlinearity:.1f} % (max, relative)"
    )
    results = {"methods": {}, "reference": "diffrax Dopri8 PID rtol 1e-12 atol 1e-16",
               "linear_vs_nonlinear_rel_diff": nonlinearity}

    cm_ladder = [1, 2, 4, 5, 10, 20, 40, 80]  # substeps per 1 ms output interval (coarse first)
    etd_ladder = [1, 2, 4, 8, 16]
    candidates = {
        "ours_cacciola_muscolino": (lambda s: ours_fn(model, itg.CacciolaMuscolino(), s, jnp.float64), cm_ladder),
        "ours_etdrk4": (lambda s: ours_fn(model, itg.ETDRK4(), s, jnp.float64), etd_ladder),
        "diffrax_tsit5_adaptive": (
            lambda s: diffrax_fn(model, "tsit5", ("adaptive", s), jnp.float64),
            [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9],
        ),
        "diffrax_tsit5_fixed": (
            lambda s: diffrax_fn(model, "tsit5", ("fixed", s), jnp.float64),
            [1e-3, 5e-4, 2.5e-4, 2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5],
        ),
    }
    if stiff:
        candidates["diffrax_kvaerno5_adaptive"] = (
            lambda s: diffrax_fn(model, "kvaerno5", ("adaptive", s), jnp.float64), [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8])
    chosen = {}
    for label, (make, ladder) in candidates.items():
        setting, fn, err, tried = choose(label, make, ladder, ref, n_check)
        results["methods"][label] = {"setting": setting, "error": err, "ladder": [[s, e] for s, e in tried]}
        if fn is not None:
            chosen[label] = (fn, setting)
    for label, (fn, setting) in chosen.items():
        print(f"  timing {label} at {setting}")
        results["methods"][label]["times"] = time_batches(fn, model, batches)

    # float32: our schemes at their float64 setting
    for label, solver in (("ours_cacciola_muscolino", itg.CacciolaMuscolino()), ("ours_etdrk4", itg.ETDRK4())):
        setting = results["methods"][label]["setting"]
        if setting is None:
            continue
        fn32 = ours_fn(model, solver, setting, jnp.float32)
        y32 = np.asarray(fn32(case_params(n_check), None))
        results["methods"][label + "_float32"] = {
            "setting": setting, "error": rel_err(y32, ref), "times": time_batches(fn32, model, batches)}

    # scipy, looping over cases
    n_sc = 2 if quick else 4
    for method, ladder in (("RK45", [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9]), ("Radau", [1e-4, 1e-5, 1e-6, 1e-7, 1e-8])):
        label = f"scipy_{method.lower()}"
        found = None
        tried = []
        for rtol in ladder:
            t0 = time.perf_counter()
            y = scipy_run(model, method, rtol, n_sc)
            secs = time.perf_counter() - t0
            err = rel_err(y, ref[:n_sc])
            tried.append([rtol, err])
            print(f"    {label} rtol {rtol}: err {err:.2e} ({secs / n_sc:.3f} s/case)")
            if err <= TARGET_ERR:
                found = (rtol, secs / n_sc, err)
                break
            if secs / n_sc > 30:
                break
        entry = {"ladder": tried}
        if found:
            entry.update(setting=found[0], error=found[2], seconds_per_case=found[1],
                         times={b: {"seconds": found[1] * b, "extrapolated_from_cases": n_sc} for b in batches})
        results["methods"][label] = entry

    cm_setting = results["methods"]["ours_cacciola_muscolino"].get("setting")
    if cm_setting:
        results["methods"]["ours_cacciola_muscolino"]["mean_newton_iterations"] = newton_iterations(
            model, cm_setting, 64
        )

    # step throughput at the largest batch: cases differing in load only (one
    # shared model), and in load and cubic coefficients (the workload above)
    if not stiff and results["methods"]["ours_cacciola_muscolino"].get("setting"):
        results["throughput"] = throughput(model, results, max(batches))

    # gradient cost: jax.grad of a scalar of the response w.r.t. all ROM coefficients
    setting = results["methods"]["ours_cacciola_muscolino"]["setting"] or cm_ladder[-1]
    results["grad_over_forward"] = grad_cost(model, setting, (16, 64) if quick else GRAD_BATCHES)
    return model, results


def newton_iterations(model, substeps, batch):
    """Mean Jacobian evaluations per step of our CM step on the benchmark cases."""
    amps, cfs = case_params(batch)
    m = batched_model(model, cfs)
    phi = m.phi[0]
    sol = itg.integrate(
        rom.ROMTerm(m),
        itg.CacciolaMuscolino(),
        load_fn=lambda t, a: phi[:, None] * (pulse(t) * amps)[None],
        n_save=N_OUT,
        dt_save=DT_OUT,
        substeps=substeps,
        throw=False,
        checkpoint=False,
    )
    # per save interval the maximum over its substeps: an upper bound of the per-step mean
    return float(np.mean(np.asarray(sol.newton_iterations)[1:]))


def throughput(model, results, batch):
    out = {"batch": batch, "chunk": CHUNK, "dtype": "float64"}
    for label, solver in (("cacciola_muscolino", itg.CacciolaMuscolino()), ("etdrk4", itg.ETDRK4())):
        setting = results["methods"][f"ours_{label}"].get("setting")
        if setting is None:
            continue
        steps = (N_OUT - 1) * setting
        for kind, per_case in (("shared_model", False), ("per_case_cubic", True)):
            fn = ours_fn(model, solver, setting, jnp.float64, per_case_cubic=per_case)
            params = case_params(batch)
            jax.block_until_ready(fn(params))
            secs = best_time(lambda: jax.block_until_ready(fn(params)), repeats=2)
            out[f"{label}_{kind}"] = {"seconds": secs, "case_steps_per_s": batch * steps / secs}
            print(f"  throughput {label} {kind}: {batch * steps / secs / 1e6:.2f} M case-steps/s")
    return out


def throughput_only():
    """Re-measure the throughput section alone (e.g. on a quiet machine) and merge it into the results."""
    import json

    model = workload(False)
    ref = reference(model, 4)
    results = {"methods": {}}
    for label, solver, ladder in (("ours_cacciola_muscolino", itg.CacciolaMuscolino(), [1, 2, 4, 5, 10, 20, 40, 80]),
                                  ("ours_etdrk4", itg.ETDRK4(), [1, 2, 4, 8, 16])):
        setting, _, err, _ = choose(label, lambda s, sv=solver: ours_fn(model, sv, s, jnp.float64), ladder, ref, 4)
        results["methods"][label] = {"setting": setting, "error": err}
    tp = throughput(model, results, 4096)
    tp["machine"] = machine()
    path = Path(__file__).parent / "results" / "integrator.json"
    out = json.loads(path.read_text()) if path.exists() else {"ratios": {}}
    out.setdefault("workloads", {}).setdefault("nonstiff", {})["throughput"] = tp
    out.setdefault("case_steps_per_s", {})["nonstiff_shared_model"] = tp["cacciola_muscolino_shared_model"][
        "case_steps_per_s"
    ]
    out["case_steps_per_s"]["nonstiff_per_case_cubic"] = tp["cacciola_muscolino_per_case_cubic"]["case_steps_per_s"]
    out["case_steps_per_s"]["target_nonstiff"] = 10e6
    print("wrote", write_results("integrator", out))


GRAD_BATCHES = (64, 256, 1024, 4096)
GRAD_TARGET_BATCH = 4096  # the headline grad_over_forward, like the other targets


def grad_fns(model, substeps, adjoint=None):
    """(forward, gradient) of loss(model) = sum over cases and samples of y^2, on the benchmark's path.

    Both run through ``shard_cases(chunk=CHUNK)`` (cases split over the devices, CHUNK at a time), the
    path the forward timings use, with the model passed as the shared (replicated) argument so the
    gradient is taken w.r.t. every ROM coefficient; the forward is the same function without the
    reverse pass.  checkpoint=True (rematerialised steps), as a gradient run needs.
    """

    def run(cases, m):
        amps, cfs = cases
        return ours_response(m, itg.CacciolaMuscolino(), substeps, amps, cfs, jnp.float64, checkpoint=True,
                             adjoint=adjoint)

    sharded = itg.shard_cases(run, chunk=CHUNK)

    def loss(m, cases):
        return jnp.sum(sharded(cases, m) ** 2)

    return jax.jit(loss), jax.jit(jax.grad(loss))


def grad_cost(model, substeps, batches=GRAD_BATCHES):
    """Cost of jax.grad of a scalar of the response w.r.t. all ROM coefficients, per batch size.

    The gradient uses the hand-written reverse pass (``DiscreteAdjoint()``); at the headline batch the
    same with ``store_substeps=True`` and the autodiff one (``CheckpointAdjoint``, the default of
    ``integrate``) are timed too, in the same rounds.  Forward and gradients take turns in every timing
    round (the machine's speed drifts).
    """
    adjoints = {"discrete": itg.DiscreteAdjoint(), "checkpoint": itg.CheckpointAdjoint(),
                "stored": itg.DiscreteAdjoint(store_substeps=True)}
    fns = {k: grad_fns(model, substeps, adj) for k, adj in adjoints.items()}
    fwd, grd = fns["discrete"]
    head = GRAD_TARGET_BATCH if GRAD_TARGET_BATCH in batches else max(batches)
    out = {"path": f"shard_cases(chunk={CHUNK}) over {len(jax.devices())} device(s), forward and gradient alike",
           "loss": "sum of y^2 over cases and samples; gradient w.r.t. every ROM coefficient (omega, zeta, phi, "
                   "quadratic, cubic)", "substeps": substeps, "adjoint": "DiscreteAdjoint", "by_batch": {}}
    for b in batches:
        cases = case_params(b)
        runs = [lambda: jax.block_until_ready(fwd(model, cases)), lambda: jax.block_until_ready(grd(model, cases))]
        if b == head:
            grd_ck, grd_st = fns["checkpoint"][1], fns["stored"][1]
            runs.append(lambda: jax.block_until_ready(grd_ck(model, cases)))
            runs.append(lambda: jax.block_until_ready(grd_st(model, cases)))
        for run in runs:
            run()
        times = best_times_interleaved(runs, 3)
        t_f, t_g = times[:2]
        row = {"forward_s": t_f, "grad_s": t_g, "ratio": t_g / t_f}
        if b == head:
            row.update(grad_checkpoint_s=times[2], ratio_checkpoint=times[2] / t_f,
                       grad_stored_substeps_s=times[3], ratio_stored_substeps=times[3] / t_f)
        out["by_batch"][str(b)] = row
        extra = (f" (CheckpointAdjoint {times[2]:.3f} s, ratio {times[2] / t_f:.2f}; store_substeps=True "
                 f"{times[3]:.3f} s, ratio {times[3] / t_f:.2f})" if b == head else "")
        print(f"  grad/forward B={b}: forward {t_f:.3f} s, grad {t_g:.3f} s, ratio {t_g / t_f:.2f}{extra}", flush=True)
    out.update(batch=int(head), ratio=out["by_batch"][str(head)]["ratio"],
               ratio_checkpoint=out["by_batch"][str(head)]["ratio_checkpoint"],
               ratio_stored_substeps=out["by_batch"][str(head)]["ratio_stored_substeps"])
    return out


def summarise_grad(out):
    """The top-level grad_over_forward keys from the two workloads' grad_cost results."""
    res = {k: out["workloads"][k]["grad_over_forward"] for k in ("stiff", "nonstiff")}
    out["grad_over_forward"] = {**{k: r["ratio"] for k, r in res.items()}, "batch": res["stiff"]["batch"],
                                "target_max": 4.0, "adjoint": "DiscreteAdjoint",
                                "checkpoint_adjoint": {k: r["ratio_checkpoint"] for k, r in res.items()},
                                "store_substeps": {k: r["ratio_stored_substeps"] for k, r in res.items()}}
    out["grad_over_forward_by_batch"] = {k: {b: v["ratio"] for b, v in r["by_batch"].items()} for k, r in res.items()}


def grad_only(batches=GRAD_BATCHES):
    """Re-measure grad_over_forward alone and merge only its keys into results/integrator.json."""
    import json

    path = Path(__file__).parent / "results" / "integrator.json"
    out = json.loads(path.read_text()) if path.exists() else {"ratios": {}}
    ladders = {"stiff": [1, 2, 4, 5, 10, 20, 40, 80], "nonstiff": [1, 2, 4, 5, 10, 20, 40, 80]}
    for stiff in (True, False):
        name = "stiff" if stiff else "nonstiff"
        model = workload(stiff)
        setting = (
            out.get("workloads", {}).get(name, {}).get("methods", {}).get("ours_cacciola_muscolino", {}).get("setting")
        )
        if setting is None:  # no earlier full run: find the setting as the full run does
            setting, *_ = choose("ours_cacciola_muscolino", lambda s: ours_fn(model, itg.CacciolaMuscolino(), s,
                                                                              jnp.float64), ladders[name],
                                 reference(model, 4), 4)
        print(f"=== {name}: CM at {setting} substeps")
        res = grad_cost(model, setting, batches)
        res["machine"] = machine()
        out.setdefault("workloads", {}).setdefault(name, {})["grad_over_forward"] = res
    summarise_grad(out)
    print("grad_over_forward:", out["grad_over_forward"])
    print("wrote", write_results("integrator", out))


def summarise(name, model, res, batches, peak):
    rows = []
    ours = {
        k: v for k, v in res["methods"].items() if k.startswith("ours") and not k.endswith("float32") and v.get("times")
    }
    bmax = max(batches)
    n_steps_out = N_OUT - 1
    for label, entry in res["methods"].items():
        times = entry.get("times") or {}
        for b in batches:
            if b in times:
                row = {"workload": name, "method": label, "setting": entry.get("setting"), "error": entry.get("error"),
                       "B": b, "seconds": times[b]["seconds"]}
                if label.startswith("ours"):
                    steps = n_steps_out * entry["setting"]
                    row["Mcase_steps_per_s"] = b * steps / times[b]["seconds"] / 1e6
                rows.append(row)
    best_ours_label = min(ours, key=lambda k: ours[k]["times"][bmax]["seconds"])
    best_ours = ours[best_ours_label]["times"][bmax]["seconds"]

    def best_peer(prefix):
        cands = [(k, v["times"][bmax]["seconds"]) for k, v in res["methods"].items()
                 if k.startswith(prefix) and v.get("times") and bmax in v["times"]]
        return min(cands, key=lambda kv: kv[1]) if cands else (None, None)

    d_label, d_time = best_peer("diffrax")
    s_label, s_time = best_peer("scipy")
    cm = res["methods"]["ours_cacciola_muscolino"]
    cm_steps = n_steps_out * cm["setting"] if cm.get("setting") else None
    cm_rate = bmax * cm_steps / cm["times"][bmax]["seconds"] if cm.get("times") else None
    flops = flops_per_case_step(model, cm.get("mean_newton_iterations", 1.0), "cacciola-muscolino")
    return {
        "best_ours": best_ours_label,
        "best_diffrax": d_label,
        "best_scipy": s_label,
        "ratio_diffrax": d_time / best_ours if d_time else None,
        "ratio_scipy": s_time / best_ours if s_time else None,
        "cm_case_steps_per_s": cm_rate,
        "cm_flops_per_case_step_estimate": flops,
        "cm_fraction_of_matmul_peak": (cm_rate * flops / 1e9 / peak) if cm_rate else None,
    }, rows


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="B = 1, 64 only (smoke run)")
    parser.add_argument("--throughput", action="store_true",
                        help="only re-measure the non-stiff step throughput at B = 4096 (settings from the "
                             "accuracy ladder) and update that part of results/integrator.json")
    parser.add_argument("--grad-only", action="store_true",
                        help="only re-measure grad_over_forward (B = 64, 256, 1024, 4096 on the chunked path; "
                             "--grad-batches to change) and merge those keys into results/integrator.json")
    parser.add_argument("--grad-batches", type=int, nargs="*", default=list(GRAD_BATCHES),
                        help="batch sizes for --grad-only (default: %(default)s)")
    args = parser.parse_args()
    if args.throughput:
        return throughput_only()
    if args.grad_only:
        return grad_only(tuple(args.grad_batches))
    batches = [1, 64] if args.quick else [1, 64, 1024, 4096]
    peak = matmul_peak_gflops()
    print(f"float64 1024^2 matmul peak: {peak:.2f} GFLOP/s on {len(jax.devices())} device(s)")
    out = {"machine": machine(), "matmul_peak_gflops_float64": peak, "target_error": TARGET_ERR,
           "batches": batches, "workloads": {}, "stand_in": "Table 1 frequencies; assumed phi and polynomial"}
    all_rows = []
    summaries = {}
    for stiff in (True, False):
        model, res = run_workload(stiff, batches, args.quick)
        name = "stiff" if stiff else "nonstiff"
        summ, rows = summarise(name, model, res, batches, peak)
        res["summary"] = summ
        out["workloads"][name] = res
        summaries[name] = summ
        all_rows += rows
    out["ratios"] = {
        "diffrax": summaries["stiff"]["ratio_diffrax"],
        "scipy": summaries["stiff"]["ratio_scipy"],
        "diffrax_nonstiff": summaries["nonstiff"]["ratio_diffrax"],
        "scipy_nonstiff": summaries["nonstiff"]["ratio_scipy"],
    }
    summarise_grad(out)
    out["case_steps_per_s"] = {k: summaries[k]["cm_case_steps_per_s"] for k in summaries}
    tp = out["workloads"]["nonstiff"].get("throughput", {})
    if "cacciola_muscolino_shared_model" in tp:
        out["case_steps_per_s"]["nonstiff_shared_model"] = tp["cacciola_muscolino_shared_model"]["case_steps_per_s"]
        out["case_steps_per_s"]["nonstiff_per_case_cubic"] = tp["cacciola_muscolino_per_case_cubic"]["case_steps_per_s"]
        out["case_steps_per_s"]["target_nonstiff"] = 10e6
    out["rows"] = all_rows
    print()
    print_table(all_rows, ["workload", "method", "setting", "error", "B", "seconds", "Mcase_steps_per_s"])
    print("\nratios (peer time / our time, B = %d, float64):" % max(batches), out["ratios"])
    print("grad_over_forward:", out["grad_over_forward"])
    if args.quick:
        out["quick"] = True
        out["relation_to_full_run"] = quick_vs_full(
            "integrator", out["ratios"], "batches 1 and 64 (full: up to 4096), 2 scipy cases, gradients at B = 16, 64; "
            "our batch advantage grows with B, so the quick ratios are lower bounds of the full run's")
    print("wrote", write_results("integrator", out, quick=args.quick))


if __name__ == "__main__":
    main()
