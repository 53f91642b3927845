"""Reproduce stage: calibrate the virtual test articles (synthetic stand-ins) to the published tables."""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from rom._files import atomic_write_text, save_figure

TITLE = "Virtual test articles (synthetic stand-ins) calibrated to the published tables"

# Start the calibration from the stored parameters perturbed by these factors, so the stage shows the
# optimiser actually moving back to the published targets.
_PERTURBATION = (1.03, 0.98, 1.02, 0.97, 1.02, 0.98, 1.01)


def _calibrate(key, problem_fn, article_fn, calibrated, n_elements, max_steps, spread, cache):
    from identification import CalibrationResult, calibrate_article
    from rom._result_cache import load_or_compute

    start = {k: v * (1 + spread * (_PERTURBATION[i % len(_PERTURBATION)] - 1))
             for i, (k, v) in enumerate(calibrated.items())}
    problem = problem_fn(n_elements, initial=start)
    # A calibration is a pure function of these inputs and the code: stored by content hash (rom._result_cache),
    # it saves a second run the FE Jacobian's compile (most of this stage).  --no-cache computes it afresh.
    inputs = {"article": key, "n_elements": n_elements, "start": start, "max_steps": max_steps}
    result, cached = load_or_compute("article-calibration", inputs,
                                     lambda: calibrate_article(problem, max_steps=max_steps),
                                     encode=CalibrationResult.to_json, decode=CalibrationResult.from_json,
                                     cache=cache)
    message = (f"{key}: calibration {result.message} in {result.steps} steps, cost {result.cost_initial:.3g} -> "
               f"{result.cost:.3g}; frequency errors {np.round(result.frequency_error_pct, 2).tolist()} %, "
               f"static RMS {result.static_rms_mm:.3f} mm"
               + (f" (stored result {cached[:12]}, same inputs and code; --no-cache recomputes)" if cached else ""))
    article = article_fn(n_elements, params=result.params)
    article.frequencies_hz(8)  # compiles the article's eigen-solution here, beside the other calibration
    return problem, result, article, message, cached


def run(ctx) -> dict:
    from rom.articles import _landing_gear as gear_mod
    from rom.articles import _wing as wing_mod

    quick = ctx.quick
    steps = 6 if quick else 20
    out: dict = {}
    report_json: dict = {"stand_in": True, "note": "virtual test articles are synthetic FE stand-ins, not measured"}
    figs = []
    articles = (
        ("landing_gear", "landing_gear_article", gear_mod, gear_mod.landing_gear_calibration,
         gear_mod.landing_gear_article, gear_mod.DEFAULT_ELEMENTS),
        ("composite_wing", "wing_article", wing_mod, wing_mod.wing_calibration,
         wing_mod.wing_article, wing_mod.DEFAULT_ELEMENTS),
    )

    def calibrate(key, pmod, problem_fn, article_fn, n_el):
        # the wing's imposed small-load slope (rom.articles._wing.wing_calibration) makes its problem
        # stiffer: 6 steps leave mode 1 1.2 % off in the quick run, 10 bring it to 0.5 %
        n_steps = max(steps, 10) if key == "composite_wing" else steps
        return _calibrate(key, problem_fn, article_fn, pmod.CALIBRATED, n_el, n_steps, 0.3 if quick else 1.0,
                          getattr(ctx, "cache", True))

    # The two calibrations are independent and their time is mostly XLA compiling the FE Jacobians (one
    # core each): run them side by side.  Same computations, same numbers as one after the other.
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = [pool.submit(calibrate, key, pmod, pfn, afn, n_el) for key, _, pmod, pfn, afn, n_el in articles]
        calibrations = [f.result() for f in futures]
    for (key, art_key, pmod, _, _, n_el), (problem, result, article, message, cached) in zip(articles, calibrations):
        ctx.log(message)
        ctx.artifacts[art_key] = article
        published = article.published
        n_cal = int(problem.target_frequencies_hz.shape[0])
        f_pub = np.asarray(published["frequencies_hz"][:n_cal])
        f_art = np.asarray(result.frequencies_hz)
        more = article.frequencies_hz(8)
        loads = np.asarray(published["static_test"]["load_n"])
        d_pub = np.asarray(published["static_test"]["displacement_mm"])
        out[key] = {
            "frequencies_hz": {"published": f_pub.round(3).tolist(), "article": f_art.round(3).tolist()},
            "frequency_error_pct": np.round(100 * (f_art / f_pub - 1), 3).tolist(),
            "static_article_rms_mm": round(result.static_rms_mm, 4),
            "article": {"stand_in": True, "n_elements": n_el, "params": result.params,
                        "calibration_success": result.success, "calibration_steps": result.steps,
                        "calibration_from_cache": cached is not None,
                        "first8_frequencies_hz": np.round(more, 2).tolist()},
        }
        report_json[key] = {**out[key], "static": {"load_n": loads.tolist(), "published_mm": d_pub.tolist(),
                                                   "article_mm": np.round(result.static_mm, 4).tolist()},
                            "cost_initial": result.cost_initial, "cost": result.cost, "message": result.message}
        figs.append((key, f_pub, f_art, published["frequencies_hz"][:8], more, loads, d_pub, result))
    atomic_write_text(ctx.out / "articles_calibration.json", json.dumps(report_json, indent=2) + "\n",
                          overwrite=True)
    _plot(ctx, figs)
    g, w = out["landing_gear"], out["composite_wing"]
    solvers = sorted({result.solver for _, result, _, _, _ in calibrations})
    ctx.report.append(
        "\n## Virtual test articles (synthetic stand-ins)\n\n"
        f"Co-rotational 3-D beam FE models calibrated by {' and '.join(solvers)} to the published "
        "tables. Target: modes 1-4 within 3 %, static curves reproduced.\n\n"
        f"| article | frequency error modes 1-4 (%) (target < 3) | static RMS (mm) |\n|---|---|---|\n"
        f"| landing gear | {g['frequency_error_pct']} | {g['static_article_rms_mm']} (table scatter ~0.3; "
        f"cubic fit 0.33) |\n"
        f"| composite wing | {w['frequency_error_pct']} | {w['static_article_rms_mm']} |\n\n"
        "Not matched by a beam: chordwise plate modes of the wing and the paired modes of the two-legged gear "
        "beyond mode 4; the wing's hardening comes from a calibrated quartic flapwise section term (a cantilever "
        "beam's geometric stiffening is < 0.5 % at 5 % span deflection). Figure: `articles_calibration.png`.\n")
    return out


def _plot(ctx, figs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    for row, (key, f_pub, f_art, pub8, art8, loads, d_pub, result) in enumerate(figs):
        ax = axes[row, 0]
        n = len(pub8)
        ax.plot(range(1, n + 1), pub8, "ko", label="published")
        ax.plot(range(1, len(art8) + 1), art8, "r^", mfc="none", label="virtual article (stand-in)")
        ax.axvspan(0.5, len(f_pub) + 0.5, color="0.9", label="calibrated modes")
        ax.set_xlabel("mode")
        ax.set_ylabel("frequency (Hz)")
        ax.set_title(f"{key}: frequencies")
        ax.legend()
        ax = axes[row, 1]
        ax.plot(loads, d_pub, "ko", label="published static test")
        ax.plot(loads, result.static_mm, "r-", label=f"stand-in FE (RMS {result.static_rms_mm:.2f} mm)")
        lin = result.static_mm[0] / loads[0] * loads
        ax.plot(loads, lin, "b:", label="FE linear (first step)")
        ax.set_xlabel("load (N)")
        ax.set_ylabel("displacement (mm)")
        ax.set_title(f"{key}: static curve")
        ax.legend()
    fig.suptitle("Virtual test articles: SYNTHETIC stand-ins calibrated to the published tables")
    save_figure(fig, ctx.out / "articles_calibration.png", overwrite=True)
    plt.close(fig)
