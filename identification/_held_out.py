"""Out-of-sample check of a static identification: fit the virtual article's static test on some load paths,
predict a load path the fit never saw, and say whether the article's response lies in the ROM's own
posterior interval.

Every other comparison of an identified ROM with the data it was fitted to says only how well it fits; this
one says how well it predicts.  The article is the full-order FE stand-in (``rom.articles``), so the
"measurement" is noise free and the ROM's residual scatter on the training paths is model error, which the
identification's noise estimate carries into the predictive interval.
"""

from __future__ import annotations

import warnings

import numpy as np

from rom._standins import GEAR_DOFS

from ._admissible import fit_static_admissible, sample_posterior
from ._studies import article_static_test, static_response

GEAR_TRAIN_PATHS = {"vertical": {"wheel:z": 1000.0}, "lateral": {"wheel:y": 300.0}}
"""Training load paths of the gear's held-out check (each ramped both ways): vertical to +-1 kN (Table 2's
range) and lateral to +-300 N."""
GEAR_HELD_OUT_PATH = {"wheel:z": 1000.0, "wheel:y": 300.0}
"""The held-out path: both loads together (both ways), a direction the training paths do not contain."""


def _checked_paths(level, train_paths, held_out_path, default_train, default_held_out):
    """(train_paths, held_out_path) with their defaults, or a clear error (shared by both held-out checks)."""
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    train_paths = dict(default_train if train_paths is None else train_paths)
    held_out_path = dict(default_held_out if held_out_path is None else held_out_path)
    if not train_paths:
        raise ValueError("train_paths must name at least one load path {name: {dof: N}}")
    if held_out_path in list(train_paths.values()):
        raise ValueError("held_out_path is one of train_paths: the check needs a path the fit did not see")
    return train_paths, held_out_path


def held_out_check(article, linear=None, train_paths=None, held_out_path=None, *, dofs=GEAR_DOFS, n_steps: int = 5,
                   n_samples: int = 48, level: float = 0.95, seed: int = 0, substeps: int = 2, **fit_kwargs) -> dict:
    """Identify on ``train_paths`` of the article's virtual static test, predict ``held_out_path``.

    ``article``: a virtual article (``rom.articles``); ``linear``: the linear ROM (default the article's exact
    modes 1-4 at ``dofs``).  ``train_paths`` {name: {dof: N}} and ``held_out_path`` {dof: N}: full-scale load
    patterns, each ramped in ``n_steps`` both ways (:func:`identification.article_static_test`); defaults
    :data:`GEAR_TRAIN_PATHS` / :data:`GEAR_HELD_OUT_PATH`.  The fit is
    :func:`identification.fit_static_admissible` (``fit_kwargs`` passed on; default no cross-validation);
    ``n_samples`` posterior draws give the credible band of the predicted displacement and, with the fit's
    noise std added in quadrature, the predictive band (central ``level``).

    Returns a JSON-able dict: ``within_interval`` (every held-out point of the article inside the predictive
    band), ``fraction_inside_predictive``, ``fraction_inside_credible``, RMS on the training paths (the fit)
    and on the held-out path (the prediction), the largest error and the band's half-width there, the
    chosen modes/terms and the posterior sample count.  Labelled as the out-of-sample check it is.
    """
    train_paths, held_out_path = _checked_paths(level, train_paths, held_out_path, GEAR_TRAIN_PATHS,
                                                GEAR_HELD_OUT_PATH)
    dofs = list(dofs)
    lin = article.modal_rom(4, dofs) if linear is None else linear
    train = article_static_test(article, dofs, patterns=list(train_paths.values()), n_steps=n_steps,
                                substeps=substeps, label="virtual article static test, training paths (synthetic)")
    held = article_static_test(article, dofs, patterns=[held_out_path], n_steps=n_steps, substeps=substeps,
                               label="virtual article static test, held-out path (synthetic)")
    kw = dict(cross_validate=False)
    kw.update(fit_kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_static_admissible(lin, train, **kw)
    rows = [fit.model.dof_index(d) for d in held.measured_dofs]
    loads = held.force_matrix(fit.model.dofs)
    meas = held.displacement_matrix()
    y_map, ok_map = static_response(fit.model, loads, rows)
    _, models = sample_posterior(fit.model, n_samples, seed)
    ys = []
    for m in models:
        y, ok = static_response(m, loads, rows)
        if ok.all():
            ys.append(y)
    if len(ys) < 3:
        raise RuntimeError(f"held-out check: {len(models)} of {n_samples} posterior samples admissible, {len(ys)} "
                           f"of them solved the held-out path (fit: modes {[m + 1 for m in fit.modes]}, "
                           f"{', '.join(fit.names)}); fewer than 3: no interval")
    ys = np.stack(ys)
    lo_q, hi_q = 50 * (1 - level), 50 * (1 + level)
    c_lo, c_hi = np.percentile(ys, lo_q, axis=0), np.percentile(ys, hi_q, axis=0)
    # predictive band: the sample spread plus the residual scatter of the fit (a normal quantile)
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + level / 2))
    centre = 0.5 * (c_lo + c_hi)
    half = np.sqrt((0.5 * (c_hi - c_lo)) ** 2 + (z * fit.noise_std) ** 2)
    inside_c = (meas >= c_lo) & (meas <= c_hi)
    inside_p = np.abs(meas - centre) <= half
    err = y_map - meas
    k = int(np.argmax(np.abs(err)))
    return {
        "what": ("out-of-sample check: ROM identified on the virtual article's static test along "
                 f"{', '.join(train_paths)} (each both ways), predicting the held-out path {held_out_path} "
                 "(both ways) it never saw; the article is a synthetic full-order stand-in, not a test"),
        "train_paths": train_paths,
        "held_out_path": held_out_path,
        "modes": [int(m) + 1 for m in fit.modes],
        "terms": list(fit.terms),
        "rms_train_mm": 1e3 * float(fit.rms),
        "rms_held_out_mm": 1e3 * float(np.sqrt(np.mean(err**2))),
        "rms_held_out_mm_linear_rom": 1e3 * float(np.sqrt(np.mean((static_response(lin.linear(), loads, rows)[0]
                                                                   - meas) ** 2))),
        "max_abs_error_mm": 1e3 * float(np.abs(err).ravel()[k]),
        "predictive_half_width_mm_there": 1e3 * float(half.ravel()[k]),
        "largest_held_out_displacement_mm": 1e3 * float(np.max(np.abs(meas))),
        "noise_std_mm": 1e3 * float(fit.noise_std),
        "level": level,
        "n_samples": int(ys.shape[0]),
        "fraction_inside_credible": float(np.mean(inside_c)),
        "fraction_inside_predictive": float(np.mean(inside_p)),
        "within_interval": bool(np.all(inside_p)),
        "map_converged": bool(ok_map.all()),
    }


# ----------------------------------------------------------------------------- the held-out DROP check
SCRUB_RATIO = 0.8
"""Lateral / vertical load ratio of the gear's scrub load paths: the tire's Coulomb limit (``rom.Tire.paper``'s
friction 0.8).  In a drop the wheel slides outward (+y) as the bow compresses, so friction pushes it inward:
the drop's load path is close to F_y = -0.8 F_z (measured on the full-order article: |F_lat| / F_n = 0.74-0.75
at the peak of A/B/C)."""
DROP_STATIC_LOAD_N = 5000.0
"""Full-scale vertical load (N) of the drop-range static test's ramps: above the article's drop peaks
(2.6 / 4.1 / 4.3 kN per wheel for A / B / C)."""
GEAR_DROP_TRAIN_PATHS = {"vertical": {"wheel:z": DROP_STATIC_LOAD_N},
                         "scrub outward": {"wheel:z": DROP_STATIC_LOAD_N, "wheel:y": SCRUB_RATIO * DROP_STATIC_LOAD_N}}
"""Training part of the article's drop-range static test (each ramped both ways): the vertical load alone and
with the outward scrub load."""
GEAR_DROP_HELD_OUT_PATH = {"wheel:z": DROP_STATIC_LOAD_N, "wheel:y": -SCRUB_RATIO * DROP_STATIC_LOAD_N}
"""The held-out part: vertical load with the INWARD scrub load (both ways), the direction the drops load the
wheel in (see :data:`SCRUB_RATIO`).  The fit never sees it; the drops follow it."""
DROP_QUANTITIES = (("peak_tire_force_n", "tire_force", 1.0), ("max_deflection_mm", "deflection", 1e3),
                   ("peak_acceleration_g", "acceleration", None))


def interval_coverage(draws, reference: float, level: float = 0.95) -> dict:
    """Central ``level`` interval of ``draws`` (1-D, the successful drops) and whether ``reference`` lies in it:
    {"ci": [low, high] or None (fewer than 3 draws), "covered", "half_width_rel_pct" (half-width / |reference|)}."""
    y = np.asarray(draws, float).ravel()
    y = y[np.isfinite(y)]
    if y.size < 3:
        return {"ci": None, "covered": False, "half_width_rel_pct": None}
    ci = [float(np.percentile(y, 50 * (1 - level))), float(np.percentile(y, 50 * (1 + level)))]
    return {"ci": ci, "covered": bool(ci[0] <= reference <= ci[1]),
            "half_width_rel_pct": 100 * 0.5 * (ci[1] - ci[0]) / max(abs(float(reference)), 1e-300)}


def _batched_rig(model, models, factors, participation):
    """One DropRig with the posterior samples ``models`` (same linear part) and stiffness ``factors`` on a leading
    sample axis (:func:`rom._drop.scale_stiffness` keeps the balance of linear and nonlinear stiffness)."""
    import equinox as eqx
    import jax.numpy as jnp

    import rom
    from rom import _polynomial as poly
    from rom._drop import scale_stiffness

    base = rom.DropRig.from_model(model.with_meta(**participation), warn=False)
    l, n = model.n_modes, len(models)
    za, zb = jnp.zeros((l, poly.n_quadratic(l))), jnp.zeros((l, poly.n_cubic(l)))
    a = jnp.stack([za if m.quadratic is None else m.quadratic for m in models])
    b = jnp.stack([zb if m.cubic is None else m.cubic for m in models])
    omega = jnp.broadcast_to(base.omega, (n,) + base.omega.shape)
    rig = eqx.tree_at(lambda r: (r.omega, r.quadratic, r.cubic), base, (omega, a, b),
                      is_leaf=lambda x: x is None)
    return scale_stiffness(rig, jnp.asarray(factors, float))


def held_out_drop_check(article, linear=None, train_paths=None, held_out_path=None, cases=None, *,
                        n_steps: int = 4, n_samples: int = 32, level: float = 0.95, seed: int = 0,
                        discrepancy: bool = True, settings=None, max_modes: int = 2, substeps: int = 2,
                        **fit_kwargs) -> dict:
    """Identify an admissible ROM on PART of the virtual gear article's drop-range static test, fly the drops
    along the held-out load path, and compare the article's own full-order drop with the ROM's interval.

    The article (``rom.articles``) is a synthetic full-order FE stand-in, not a test: its full-order drop
    (:func:`rom._drop_full.full_order_drop`, same rig, tire and mass) is the reference "measurement".

    Design (fixed before the held-out result was looked at, 2026-12-17):

    * Static test: ramps (``n_steps`` each, both ways) along load lines in the wheel's plane to 5 kN
      (:data:`DROP_STATIC_LOAD_N`), wheel:y and wheel:z measured.  Training = ``train_paths`` (default
      :data:`GEAR_DROP_TRAIN_PATHS`: vertical, vertical + outward scrub); held out = ``held_out_path``
      (default :data:`GEAR_DROP_HELD_OUT_PATH`: vertical + inward scrub, the path the drops follow).
    * Linear part ``linear``: default the article's exact modes 1-7 at wheel:x/y/z (the modal test; modes 1, 4,
      7 move the wheel in the plane, the others out of it and stay linear).  Order: the first
      1..``max_modes`` driven modes x the potential term sets, chosen by AICc on the training data
      (:func:`identification.fit_static_admissible`, ``fit_kwargs`` passed on; admissible over +-5 kN).
    * Interval: ``n_samples`` draws of the Laplace posterior (noise = the training residual's std) fly
      ``cases`` (default paper cases A, B, C) as one batched drop per case; with ``discrepancy`` each draw also
      gets a common stiffness factor exp(s xi), xi ~ N(0, 1), where s is the relative RMS displacement residual
      of the fit on the TRAINING paths (a model-form discrepancy the coefficient posterior ignores; it is not
      estimated from the held-out data).  The central ``level`` interval of the successful draws; the
      posterior-only interval is returned beside it.

    Measured 2026-12-17 (32 draws, 4 steps per ramp; 906 s on the loaded 2-core machine): it does NOT hold.
    AICc picks mode 1 with a quartic potential; the fit's RMS on the training paths is 20.4 mm (linear ROM
    22.0 mm; relative residual s = 18 %), on the held-out static path 16.4 mm.  The ROM is too stiff along the
    inward-scrub path: peak tire force +8 / +17 / +16 % (A / B / C), max deflection -14 / -22 / -21 %.  The
    posterior-only interval is 0.1-0.4 % wide (the coefficients are well determined; the misfit is model form,
    not scatter) and misses everything; with the discrepancy factor the interval is 5-7 % (force) and 16-18 %
    (deflection) half-width and covers only A's deflection.  Why: a cubic + quartic potential in one or two
    modes with a positive-definite tangent cannot follow the article's direction-dependent nonlinearity in
    the drop range (at 5 kN it softens by 57 % with inward scrub, stays near linear with outward scrub and
    hardens in extension); its training residual says so before the held-out path is looked at.

    Returns a JSON-able dict: per case and quantity (peak tire force N, max deflection mm, peak acceleration
    g, kinematic) the article's value, the ROM's MAP value, its relative error, the interval, its relative
    half-width, ``covered`` (article inside), the same for the posterior-only interval, and the variance
    shares of the interval (test scatter / prior / discrepancy, from linear sensitivities over the draws);
    per case the MAP drop's validity (modal amplitude / load ratios to the identified range); the static
    RMS on the training and the held-out path; ``within_interval`` (every peak force and deflection covered).
    """
    import rom
    from rom._drop import participation_from_article
    from rom._drop_full import full_order_drop

    train_paths, held_out_path = _checked_paths(level, train_paths, held_out_path, GEAR_DROP_TRAIN_PATHS,
                                                GEAR_DROP_HELD_OUT_PATH)
    if not (isinstance(n_samples, (int, np.integer)) and n_samples >= 8):
        raise ValueError(f"n_samples must be an integer >= 8 (posterior draws), got {n_samples!r}")
    cases = {k: rom.PAPER_DROP_CASES[k] for k in "ABC"} if cases is None else dict(cases)
    settings = settings or rom.DropSettings(duration=0.2, dt=1e-4, save_every=5)
    dofs = ("wheel:y", "wheel:z")
    lin = article.modal_rom(7, ("wheel:x", "wheel:y", "wheel:z")) if linear is None else linear
    train = article_static_test(article, dofs, patterns=list(train_paths.values()), n_steps=n_steps,
                                substeps=substeps, label="virtual article drop-range static test, training paths "
                                                         "(synthetic)")
    held = article_static_test(article, dofs, patterns=[held_out_path], n_steps=n_steps, substeps=substeps,
                               label="virtual article drop-range static test, held-out path (synthetic)")
    kw = dict(cross_validate=False, max_modes=max_modes, admissible_load=float(np.max(np.abs(train.load_axis()))))
    kw.update(fit_kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_static_admissible(lin, train, **kw)
    model = fit.model
    meas = train.displacement_matrix()
    s_rel = float(np.sqrt(np.mean(np.sum((fit.predicted - meas) ** 2, 1)) / np.mean(np.sum(meas**2, 1))))
    rows = [model.dof_index(d) for d in held.measured_dofs]
    y_held, ok_held = static_response(model, held.force_matrix(model.dofs), rows)
    m_held = held.displacement_matrix()
    # posterior draws x discrepancy factors: one batched drop per case
    samples, models = sample_posterior(model, n_samples, seed)
    if len(models) < 8:
        raise RuntimeError(f"held-out drop check: {len(models)} of {n_samples} posterior draws admissible; "
                           "fewer than 8: no interval")
    rng = np.random.default_rng(seed + 1)
    xi = rng.standard_normal(len(models))
    factors = np.exp(s_rel * xi) if discrepancy else np.ones(len(models))
    part = participation_from_article(article, model)
    rig = _batched_rig(model, models, factors, part)
    rig_post = _batched_rig(model, models, np.ones(len(models)), part)
    rec = (model.meta.get("extra_fields") or {})["posterior"]
    cov_d = np.asarray(rec["covariance_scaled_from_data"], float)
    cov_p = np.asarray(rec["covariance_scaled_from_prior"], float)
    flown = model.with_meta(**part)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        map_res = rom.drop_test(flown, cases, settings=settings, check=False)
        full = full_order_drop(article, cases, settings=settings)
    g0 = settings.g
    out_cases, within = {}, True
    for name, case in cases.items():
        res = rom.drop_peak_outputs(rig, case, settings)
        res_p = rom.drop_peak_outputs(rig_post, case, settings)
        ok = np.asarray(res["failed"]) == 0
        ok_p = np.asarray(res_p["failed"]) == 0
        val = rom.drop_validity(flown, map_res[name], float(case.attitude_deg))
        entry = {"n_draws": len(models), "n_failed": int(np.sum(~ok)), "n_failed_posterior_only": int(np.sum(~ok_p)),
                 "full_order_succeeded": bool(full[name].succeeded), "map_succeeded": bool(map_res[name].succeeded),
                 "validity": {k: val.get(k) for k in ("verdict", "usable", "max_modal_amplitude_ratio",
                                                      "max_load_ratio", "equilibrium_along_load_path", "messages")
                              if k in val}}
        for key, peak, scale in DROP_QUANTITIES:
            sc = (1.0 / g0) if scale is None else scale
            src = {"peak_tire_force_n": "peak_tire_force_n", "max_deflection_mm": "max_deflection_m",
                   "peak_acceleration_g": "peak_acceleration_g"}[key]
            f = 1.0 if key == "peak_acceleration_g" else sc
            y, y_p = np.asarray(res[src], float) * f, np.asarray(res_p[src], float) * f
            ref = float(full[name].peaks[peak]) * sc
            rom_map = float(map_res[name].peaks[peak]) * sc
            q = {"article_full_order": ref, "rom_map": rom_map,
                 "rel_error_map_pct": 100 * (rom_map - ref) / abs(ref)}
            for tag, yy, kk in (("", y, ok), ("_posterior_only", y_p, ok_p)):
                q.update({k + tag: v for k, v in interval_coverage(yy[kk], ref, level).items()})
            # variance shares: linear sensitivity of the output to (scaled coefficients, log stiffness factor)
            x = np.column_stack([samples, np.log(factors)])[ok]
            xc = x - x.mean(0)
            gs = np.linalg.lstsq(xc, y[ok] - y[ok].mean(), rcond=None)[0]
            gt, gk = gs[:-1], gs[-1]
            v = np.array([gt @ cov_d @ gt, gt @ cov_p @ gt, (gk * s_rel) ** 2 if discrepancy else 0.0])
            tot = float(v.sum())
            q["share_test_scatter"], q["share_prior"], q["share_discrepancy"] = (
                [float(t / tot) for t in v] if tot > 0 else [None] * 3)
            entry[key] = q
        within &= all(entry[k]["covered"] for k in ("peak_tire_force_n", "max_deflection_mm"))
        out_cases[name] = entry
    return {
        "what": ("held-out drop check: ROM identified on the virtual article's drop-range static test along "
                 f"{', '.join(train_paths)} (each both ways) flies the drops, whose load path (vertical + inward "
                 f"scrub, {held_out_path}) the fit never saw; compared with the article's own full-order drop "
                 "(a synthetic stand-in, not a test)"),
        "reference": "full-order FE drop of the virtual article (rom._drop_full.full_order_drop), same rig/tire/mass",
        "train_paths": train_paths,
        "held_out_path": held_out_path,
        "modes": [int(m) + 1 for m in fit.modes],
        "terms": list(fit.terms),
        "order_selection": [{k: r.get(k) for k in ("modes", "terms", "k", "rms_mm", "aicc", "determined",
                                                   "admissible", "chosen")} for r in fit.order],
        "rms_train_mm": 1e3 * float(fit.rms),
        "rms_held_out_static_mm": 1e3 * float(np.sqrt(np.mean((y_held - m_held) ** 2))),
        "held_out_static_converged": bool(ok_held.all()),
        "largest_held_out_displacement_mm": 1e3 * float(np.max(np.abs(m_held))),
        "noise_std_mm": 1e3 * float(fit.noise_std),
        "discrepancy": ({"relative_std": s_rel, "what": "common stiffness factor exp(s xi), s = relative RMS "
                         "displacement residual of the fit on the training paths (not the held-out data)"}
                        if discrepancy else None),
        "interval": (f"central {100 * level:.0f} % of {len(models)} posterior draws (Laplace: test scatter + "
                     "prior)" + (" x the discrepancy factor" if discrepancy else "") + ", one batched drop per case"),
        "level": level,
        "n_posterior_draws": int(n_samples),
        "n_admissible_draws": len(models),
        "drop_settings": {"duration_s": float(settings.duration), "dt_s": float(settings.dt)},
        "cases": out_cases,
        "within_interval": bool(within),
    }
