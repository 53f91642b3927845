"""Stage: drop-case uncertainty sweep of the landing gear (issue 9).

Case A of Table 4 run through :func:`rom.drop_peak_outputs` (the coupled
gear-ROM / mass / tire drop model) with the coarse sweep settings
(:data:`rom.sweep.DROP_SWEEP_SETTINGS`, 1 ms steps).  Gear model: the
nonlinear ROM the earlier stages produced
(``ctx.artifacts["drop_model"]``, the ROM the drop stage used, or else
``ctx.artifacts["landing_gear_rom"]``) when present, else the synthetic
stand-in gear (:func:`rom.synthetic_gear_rom`).  The input scatter is an
ASSUMPTION (the papers give none), on physical quantities: mass 3 % (normal),
release height 10 % (lognormal), tire stiffness 10 % (normal), tire damping
25 % (lognormal), the gear's stiffness 4 % (normal: one factor k on omega^2,
a and b together, :func:`rom._drop.scale_stiffness`, so the balance of linear
and nonlinear stiffness is kept; 4 % on omega^2 is what 2 % on omega was),
damping ratios 30 % (lognormal).  ``rig.omega`` alone (a, b fixed) is no
longer in the default scatter (it changes the linear/nonlinear balance); pass
it in a scatter of your own to study it.

Failed cases are run again at a quarter of the time step
(:func:`rom.sweep.rerun_failed`); whatever still fails makes the p99 a bound
(:func:`rom.sweep.percentile_bounds`: the failed cases' loads unknown), with
the failed share in the summary.

Quick (CI-sized) run: the coupled drop model's compilation alone exceeds the
quick budget, so 10^4 cases of the documented ANALYTIC SDOF DROP STAND-IN
(:func:`rom.sweep.sdof_drop_outputs`: rigid mass on one spring-damper, closed
form) run instead, with the same scatter (gear stiffness 5 % in place of the
modal parameters); the summary's ``model`` says which one ran.

Outputs: the distribution of the peak tire (ground) load, its 99th percentile
with a bootstrap CI, and which inputs matter: standardised regression
coefficients from the sweep itself (free), a tornado, and Sobol total indices
(Jansen) from a Saltelli design (``top_sensitivities``).
"""

from __future__ import annotations

import warnings

import numpy as np

from rom._files import atomic_write_text, save_figure

TITLE = "Uncertainty: drop-case sweep of peak loads with sensitivities"

SCATTER = {
    "case.mass": ("normal", {"cv": 0.03}),
    "case.height": ("lognormal", {"cv": 0.10}),
    "rig.tire.vertical_stiffness": ("normal", {"cv": 0.10}),
    "rig.tire.vertical_damping": ("lognormal", {"cv": 0.25}),
    "gear.stiffness_factor": ("normal", {"cv": 0.04}),
    "rig.zeta": ("lognormal", {"cv": 0.30}),
}
RERUN_DT_FACTOR = 0.25  # failed drop cases run again at this fraction of the sweep's time step
OUTPUTS = ["peak_tire_force_n", "peak_acceleration_g", "max_deflection_m"]


def distributions(scatter=None):
    from rom import sweep

    kinds = {"normal": sweep.Normal, "lognormal": sweep.LogNormal}
    return {path: kinds[kind](**kw) for path, (kind, kw) in (scatter or SCATTER).items()}


SDOF_SCATTER = {
    "mass": ("normal", {"cv": 0.03}),
    "height": ("lognormal", {"cv": 0.10}),
    "tire_stiffness": ("normal", {"cv": 0.10}),
    "tire_damping": ("lognormal", {"cv": 0.25}),
    "gear_stiffness": ("normal", {"cv": 0.05}),
}
SDOF_LABEL = "analytic SDOF drop stand-in (rom.sweep.sdof_drop_outputs; quick run)"


def _sweep(ctx, model, label, n, chunk):
    from rom import sweep

    if label == SDOF_LABEL:
        fn, base = sweep.sdof_drop_outputs, sweep.sdof_drop_base("A")
        dists = distributions(SDOF_SCATTER)
        outputs = ["peak_load_n", "peak_load_factor", "max_compression_m"]
    else:
        fn, base = sweep.drop_scenario(model, "A")
        dists = distributions()
        outputs = OUTPUTS
    devices = None  # every local device (the drop scenario runs batch-native chunks on each)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        res = sweep.run_sweep(fn, base, dists, n, outputs, chunk, out_dir=ctx.out / "uncertainty_chunks",
                              progress=False, overwrite=True, scenario_name=f"drop A ({label})", seed=9,
                              devices=devices)
    for w in caught:
        ctx.log(f"warning: {str(w.message)[:200]}")
    return fn, base, dists, res, devices


def run(ctx) -> dict:
    import json

    from matplotlib import pyplot as plt

    from rom import sweep

    n = 10_000
    chunk = 5000 if ctx.quick else 2048
    # The ROM the drop stage flew (it checks it against the full-order article), else the
    # static-identification stage's Table-2 ROM.
    model = ctx.artifacts.get("drop_model")
    label = "gear ROM of the drop stage (compared with the full-order article there)"
    if model is None:
        model = ctx.artifacts.get("landing_gear_rom")
        label = "identified gear ROM (static-identification stage)" if model is not None else \
            "synthetic stand-in gear ROM (rom.synthetic_gear_rom)"
    if model is not None and "wheel:z" not in model.dofs:
        model, label = None, "synthetic stand-in gear ROM (rom.synthetic_gear_rom)"
    if ctx.quick:
        model, label = None, SDOF_LABEL
    fn, base, dists, res, devices = _sweep(ctx, model, label, n, chunk)
    load = "peak_load_n" if label == SDOF_LABEL else "peak_tire_force_n"
    if model is not None and res.n_failed > n // 2:
        ctx.log(f"{res.n_failed} of {n} cases failed with the identified ROM; rerunning on the stand-in gear")
        label = f"synthetic stand-in gear ROM (the identified ROM failed in {res.n_failed} of {n} cases)"
        model = None
        fn, base, dists, res, devices = _sweep(ctx, None, label, n, chunk)
    failed_first = res.n_failed
    rerun = {"cases": 0, "recovered": 0, "still_failed": 0, "dt_s": None}
    if res.n_failed and label != SDOF_LABEL:
        fine = dict(sweep.DROP_SWEEP_SETTINGS, dt=RERUN_DT_FACTOR * sweep.DROP_SWEEP_SETTINGS["dt"])
        fine_fn, _ = sweep.drop_scenario(model, "A", settings=fine)
        res = sweep.rerun_failed(res, fine_fn, base, dists, chunk_size=64, label="rerun_finer_step")
        rerun = dict(res.meta["rerun_finer_step"], dt_s=fine["dt"])
        rerun.pop("indices", None)
        ctx.log(f"{failed_first} failed case(s) run again at dt = {fine['dt']:g} s: {rerun['recovered']} recovered, "
                f"{rerun['still_failed']} still failed")
    ctx.log(
        f"{res.n} drop cases ({label}), {res.n_failed} failed, {res.cases_per_second:.0f} cases/s "
        f"(first chunk incl. compile {res.meta['first_chunk_seconds']:.1f} s), peak memory {res.peak_memory_mb:.0f} MiB"
    )
    st = res.statistics(load, percentiles=(1, 50, 99))
    p99 = st["percentiles"]["p99"]
    p99_bound = sweep.percentile_bounds(res.values(load), res.n_failed, 99.0)
    groups = sweep.ParameterSpace(base, dists).groups
    reg = sweep.regression_sensitivities(res, load, groups)
    tor = sweep.tornado(fn, base, dists, load, chunk_size=chunk, devices=devices)
    # Sobol total indices: one compiled chunk's worth of the Saltelli design (n (k + 2) cases).
    n_sobol = 1024 if ctx.quick else max(16, chunk // (len(groups) + 2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        sobol = sweep.sobol_indices(fn, base, dists, n_sobol, load, chunk_size=chunk, n_boot=200, devices=devices)
    top = [{"parameter": k, "index": round(sobol["indices"][k]["total"], 4),
            "ci": [round(v, 4) for v in sobol["indices"][k]["total_ci"]], "measure": "Sobol total (Jansen)"}
           for k in sobol["ranking"][:3]]
    fig = sweep.histogram_plot(
        res.values(load),
        percentiles=(1, 50, 99),
        label="peak tire force [N]",
        title=f"drop case A, {res.n - res.n_failed} sampled cases\n{label}; assumed input scatter",
    )
    save_figure(fig, ctx.out / "uncertainty_peak_load_hist.png", overwrite=True)
    plt.close(fig)
    fig = sweep.tornado_plot(tor, title=f"peak tire force, drop A (5 % / 95 % of each input)\n{label}")
    save_figure(fig, ctx.out / "uncertainty_tornado.png", overwrite=True)
    plt.close(fig)
    detail = {
        "label": label,
        "scatter_assumed": {
            k: {"type": t, **kw} for k, (t, kw) in (SDOF_SCATTER if label == SDOF_LABEL else SCATTER).items()
        },
        "summary": res.summary(percentiles=(1, 50, 99)),
        "failed_first_pass": failed_first,
        "rerun_finer_step": rerun,
        "p99_bound": p99_bound,
        "regression": reg,
        "tornado": tor,
        "sobol": sobol,
    }
    atomic_write_text(ctx.out / "uncertainty.json", json.dumps(detail, indent=1, default=float) + "\n", overwrite=True)
    ctx.artifacts["uncertainty_result"] = res
    lines = [
        f"\n## {TITLE}\n",
        f"Drop case A (Table 4), model: {label}. Input scatter is an assumption "
        "(mass 3 %, height 10 %, tire stiffness 10 %, tire damping 25 %, the gear's stiffness 4 % (one factor on "
        "omega^2, a and b) and damping ratios 30 % (gear ROM) or gear stiffness 5 % (SDOF stand-in)).\n",
        "| quantity | ours | target |",
        "|---|---|---|",
        f"| cases | {res.n} | >= 10^4 (full run) |",
        f"| failed at the sweep's step / after a rerun at {RERUN_DT_FACTOR:g} x the step | {failed_first} / "
        f"{res.n_failed} (listed in uncertainty.json) | reported, never aborting |",
        f"| mean peak tire force | {st['mean']['value']:.1f} N [{st['mean']['low']:.1f}, {st['mean']['high']:.1f}] | - |",
        f"| p99 peak tire force | {p99['value']:.1f} N [{p99['low']:.1f}, {p99['high']:.1f}] (bootstrap 95 %) | - |",
        (f"| p99 with the {res.n_failed} failed case(s) unknown ({100 * p99_bound['failed_share']:.2g} %) | a bound: "
         f"[{p99_bound['low']:.1f}, {p99_bound['high']:.1f}] N | - |" if p99_bound["is_bound"]
         else "| p99 bound from failed cases | none failed: the p99 is not a bound | - |"),
        f"| throughput | {res.cases_per_second:.0f} cases/s ({res.meta['devices']} devices) | - |",
        f"| peak memory | {res.peak_memory_mb:.0f} MiB | bounded by chunk size |",
        f"| linearity of the response (R^2 of the regression) | {reg['r2']:.3f} | - |",
        "",
        "Top sensitivities ("
        + top[0]["measure"]
        + "): "
        + ", ".join(f"{t['parameter']} {t['index']:.3f}" for t in top),
        "",
    ]
    ctx.report.append("\n".join(lines))
    return {
        "uncertainty": {
            "cases": int(res.n),
            "failed": int(res.n_failed),
            "failed_first_pass": int(failed_first),
            "failed_share": res.n_failed / res.n,
            "rerun_finer_step": rerun,
            "p99_peak_load_is_bound": bool(p99_bound["is_bound"]),
            # [low, high] N; null where unbounded (more failed than the 1 % tail)
            "p99_peak_load_bound_n": [None if not np.isfinite(v) else round(v, 3)
                                      for v in (p99_bound["low"], p99_bound["high"])],
            "p99_peak_load_n": round(p99["value"], 3),
            "p99_peak_load_ci_n": [round(p99["low"], 3), round(p99["high"], 3)],
            "mean_peak_load_n": round(st["mean"]["value"], 3),
            "top_sensitivities": top,
            "cases_per_second": round(res.cases_per_second, 1),
            "peak_memory_mb": round(res.peak_memory_mb, 1),
            "model": label,
            "scenario": "drop case A, "
            + ("analytic SDOF stand-in" if label == SDOF_LABEL else "rom.drop_peak_outputs"),
        }
    }
