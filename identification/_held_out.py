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
from typing import Any, cast

import numpy as np

from rom._standins import GEAR_DOFS

from ._admissible import fit_static_admissible, sample_posterior
from ._static_test import StaticTest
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
    kw: dict[str, Any] = dict(cross_validate=False)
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
GEAR_DROP_TRAIN_PATHS_R3 = {"vertical": {"wheel:z": DROP_STATIC_LOAD_N},
                            "scrub outward": {"wheel:z": DROP_STATIC_LOAD_N,
                                              "wheel:y": SCRUB_RATIO * DROP_STATIC_LOAD_N},
                            "lateral": {"wheel:y": SCRUB_RATIO * DROP_STATIC_LOAD_N}}
"""Design R3's training paths (each ramped both ways): the vertical load alone, with the outward scrub load, and
the scrub load alone (pure lateral, added 2026-12-18 before the held-out result of the revised design was looked
at: leaving one path out of two gives only two out-of-path estimates, and a lateral ramp both ways is the one
training path without the held-out quadrant that informs the terms odd in the scrub coordinate)."""
GEAR_DROP_TRAIN_PATHS_2026_12_17 = {k: GEAR_DROP_TRAIN_PATHS_R3[k] for k in ("vertical", "scrub outward")}
"""The first design's two training paths (vertical, vertical + outward scrub), kept for its reported numbers."""
INWARD_SCRUB_BRACKET = (0.5, 1.1)
"""|F_y| / F_z of design R4's two inward-scrub training paths: one on each side of the held-out drop direction
(:data:`SCRUB_RATIO` 0.8), so the held-out line lies between training lines (interpolation in load direction)."""
GEAR_DROP_TRAIN_PATHS_BRACKETING = {
    "vertical": {"wheel:z": DROP_STATIC_LOAD_N},
    **{f"inward scrub {r:g}": {"wheel:z": DROP_STATIC_LOAD_N, "wheel:y": -r * DROP_STATIC_LOAD_N}
       for r in INWARD_SCRUB_BRACKET}}
"""Design R4's training paths (each ramped both ways): vertical, and vertical with the inward scrub load at
F_y = -0.5 F_z and -1.1 F_z, bracketing the held-out drop line F_y = -0.8 F_z (:data:`GEAR_DROP_HELD_OUT_PATH`)."""
GEAR_DROP_TRAIN_PATHS = GEAR_DROP_TRAIN_PATHS_BRACKETING
"""The default training paths of :func:`held_out_drop_check`: design R4's (chosen as the default before its
held-out result was run, because it is the design that matches the question)."""
DISCREPANCY_METHODS = ("leave_one_path_out", "training_residual")
"""Model-form discrepancy of :func:`held_out_drop_check` (see there); ``None`` = the coefficient posterior only."""
DROP_RANGE_FRACTION = 0.5
"""Load steps with |F_z| >= this fraction of the static test's largest vertical load are the drop range of the
leave-one-path-out discrepancy (the drops peak at 2.6-4.3 kN per wheel; the test goes to 5 kN)."""
GEAR_DROP_HELD_OUT_PATH = {"wheel:z": DROP_STATIC_LOAD_N, "wheel:y": -SCRUB_RATIO * DROP_STATIC_LOAD_N}
"""The held-out part: vertical load with the INWARD scrub load (both ways), the direction the drops load the
wheel in (see :data:`SCRUB_RATIO`).  The fit never sees it; the drops follow it."""
DROP_QUANTITIES = (("peak_tire_force_n", "tire_force", 1.0), ("max_deflection_mm", "deflection", 1e3),
                   ("peak_acceleration_g", "acceleration", None))


def load_direction_bracket(train_paths, held_out_path) -> dict:
    """Where the held-out load line lies among the training lines, in the plane of the two loaded DOFs.

    Every path is ramped both ways, so each is a line through the origin (two opposite rays).  Returns
    {"plane": (dof_a, dof_b), "below_deg", "above_deg"}: the signed angles from the held-out ray to the nearest
    training ray on each side (negative / positive, None where no training ray lies strictly on that side
    within 90 degrees, i.e. extrapolation in load direction), and ``bracketed`` (both sides present).
    Paths loading other DOFs than two raise ValueError (the angle is defined in one plane)."""
    dofs = sorted({d for p in [held_out_path, *train_paths.values()] for d in p})
    if len(dofs) != 2:
        raise ValueError(f"load_direction_bracket needs paths in the plane of two DOFs, got {dofs}")
    def angle(p):
        return np.degrees(np.arctan2(float(p.get(dofs[1], 0.0)), float(p.get(dofs[0], 0.0))))
    h = angle(held_out_path)
    # each training line's ray nearest the held-out ray (the opposite one is 180 degrees further)
    rel = [(angle(p) - h + 90.0) % 180.0 - 90.0 for p in train_paths.values()]
    below = [a for a in rel if -90.0 < a < 0.0]
    above = [a for a in rel if 0.0 < a < 90.0]
    lo = float(max(below)) if below else None
    hi = float(min(above)) if above else None
    return {"plane": tuple(dofs), "below_deg": lo, "above_deg": hi, "bracketed": lo is not None and hi is not None}


def interval_coverage(draws, reference: float, level: float = 0.95) -> dict:
    """Central ``level`` interval of ``draws`` (1-D, the successful drops) and whether ``reference`` lies in it:
    {"ci": [low, high] or None (fewer than 3 draws), "covered", "half_width_rel_pct" (half-width / |reference|),
    "margin_rel_pct" (distance of ``reference`` to the nearer end / |reference|: > 0 inside, < 0 outside)}."""
    y = np.asarray(draws, float).ravel()
    y = y[np.isfinite(y)]
    if y.size < 3:
        return {"ci": None, "covered": False, "half_width_rel_pct": None, "margin_rel_pct": None}
    ci = [float(np.percentile(y, 50 * (1 - level))), float(np.percentile(y, 50 * (1 + level)))]
    scale = max(abs(float(reference)), 1e-300)
    return {"ci": ci, "covered": bool(ci[0] <= reference <= ci[1]), "half_width_rel_pct": 100 * 0.5 * (ci[1] - ci[0]) / scale,
            "margin_rel_pct": 100 * min(reference - ci[0], ci[1] - reference) / scale}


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


def _subset(test: StaticTest, steps, label: str) -> StaticTest:
    """The load steps ``steps`` of ``test`` as a StaticTest of their own (every load DOF kept)."""
    steps = np.asarray(steps, int)
    return StaticTest({d: np.asarray(v)[steps] for d, v in test.loads.items()},
                      {d: np.asarray(v)[steps] for d, v in test.displacements.items()}, label=label)


def leave_one_path_out(linear, train: StaticTest, path_names, n_steps: int, order, *, drop_dof: str = "wheel:z",
                       fraction: float = DROP_RANGE_FRACTION, **fit_kwargs) -> dict:
    """Model-form discrepancy from the load DIRECTIONS: leave each training path out, refit, predict it.

    ``train``: the training static test, ramp by ramp (``article_static_test`` with ``patterns``: path j owns
    steps [2 j n_steps, 2 (j + 1) n_steps), both ways); ``path_names``: its paths in that order; ``order``:
    (n_modes, terms) of the fit on all paths (each fold refits that order, no new selection);
    ``fit_kwargs``: the options of that fit (:func:`identification.fit_static_admissible`).

    For each fold the admissible ROM fitted on the other paths predicts the left-out path's static response;
    at its drop-range steps (|F at ``drop_dof``| >= ``fraction`` x the training test's largest there) the log
    secant-compliance ratio r = log(||y_article|| / ||y_ROM||) of the measured displacement (= minus the log
    ratio of the secant stiffnesses) is the out-of-path error.  ``relative_std`` s = RMS of all r over the
    folds (bias included): the std of the stiffness discrepancy factor exp(s xi).  A fold whose prediction has
    no converged equilibrium at a drop-range step raises RuntimeError (the spread cannot be estimated).
    """
    names = list(path_names)
    per = 2 * int(n_steps)
    if train.n_steps != per * len(names):
        raise ValueError(f"train has {train.n_steps} load steps; {len(names)} paths x 2 ways x n_steps={n_steps} "
                         f"expected")
    if len(names) < 2:
        raise ValueError("leave-one-path-out needs at least two training paths")
    fz_all = np.abs(np.asarray(train.loads.get(drop_dof, np.zeros(train.n_steps)), float))
    threshold = fraction * float(fz_all.max())
    kw = dict(fit_kwargs, order=order)
    folds, ratios = [], []
    for j, name in enumerate(names):
        out_steps = np.arange(j * per, (j + 1) * per)
        in_steps = np.setdiff1d(np.arange(train.n_steps), out_steps)
        fitted_on = [n for n in names if n != name]
        part = _subset(train, in_steps, f"training paths {', '.join(fitted_on)} (fold without {name})")
        left = _subset(train, out_steps, f"left-out training path {name}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fit_static_admissible(linear, part, **kw)
        rows = [fit.model.dof_index(d) for d in left.measured_dofs]
        y, ok = static_response(fit.model, left.force_matrix(fit.model.dofs), rows)
        meas = left.displacement_matrix()
        in_range = fz_all[out_steps] >= threshold
        if not np.all(ok[in_range]):
            raise RuntimeError(f"leave-one-path-out: the ROM fitted on {fitted_on} has no converged equilibrium at "
                               f"{int(np.sum(~ok[in_range]))} drop-range step(s) of the left-out path {name!r}")
        r = np.log(np.linalg.norm(meas[in_range], axis=1) / np.linalg.norm(y[in_range], axis=1))
        ratios.append(r)
        folds.append({"left_out": name, "fitted_on": fitted_on, "rms_fit_mm": 1e3 * float(fit.rms),
                      "rms_left_out_mm": 1e3 * float(np.sqrt(np.mean((y[ok] - meas[ok]) ** 2))),
                      "converged_left_out": int(ok.sum()), "n_left_out": int(ok.size),
                      "drop_range_steps": int(in_range.sum()),
                      "log_secant_compliance_ratio": [float(v) for v in r]})
    r_all = np.concatenate(ratios)
    if r_all.size == 0:
        raise RuntimeError(f"leave-one-path-out: no left-out step reaches the drop range (|{drop_dof}| >= "
                           f"{threshold:g} N)")
    return {"relative_std": float(np.sqrt(np.mean(r_all**2))), "mean_log_ratio": float(np.mean(r_all)),
            "n_errors": int(r_all.size), "drop_range_n": threshold, "folds": folds,
            "what": ("common stiffness factor exp(s xi), s = RMS over leave-one-path-out folds of the log secant-"
                     f"compliance ratio article / ROM at the left-out path's drop-range steps (|{drop_dof}| >= "
                     f"{threshold:g} N); each fold refits the chosen order on the other training paths (the "
                     "held-out path is never used)")}


def _discrepancy_method(discrepancy):
    """The discrepancy option as a method name or None (True/False: the first design's spelling)."""
    if discrepancy is True:
        return "training_residual"
    if discrepancy is False or discrepancy is None:
        return None
    if discrepancy not in DISCREPANCY_METHODS:
        raise ValueError(f"discrepancy must be one of {DISCREPANCY_METHODS} or None, got {discrepancy!r}")
    return discrepancy


def held_out_drop_check(article, linear=None, train_paths=None, held_out_path=None, cases=None, *,
                        n_steps: int = 4, n_samples: int = 32, level: float = 0.95, seed: int = 0,
                        discrepancy="leave_one_path_out", settings=None, max_modes: int = 3, substeps: int = 2,
                        **fit_kwargs) -> dict:
    """Identify an admissible ROM on PART of the virtual gear article's drop-range static test, fly the drops
    along the held-out load path, and compare the article's own full-order drop with the ROM's interval.

    The article (``rom.articles``) is a synthetic full-order FE stand-in, not a test: its full-order drop
    (:func:`rom._drop_full.full_order_drop`, same rig, tire and mass) is the reference "measurement".

    Common to every design:

    * Static test: ramps (``n_steps`` each, both ways) along load lines in the wheel's plane to 5 kN
      (:data:`DROP_STATIC_LOAD_N`), wheel:y and wheel:z measured.  Training = ``train_paths``; held out =
      ``held_out_path`` (default :data:`GEAR_DROP_HELD_OUT_PATH`: vertical + inward scrub, the path the drops
      follow).  The held-out path never enters a fit, an order selection or a discrepancy.
    * Linear part ``linear``: default the article's exact modes 1-7 at wheel:x/y/z (the modal test; modes 1, 4,
      7 move the wheel in the plane, the others out of it and stay linear).  Order: the first
      1..``max_modes`` driven modes x the potential term sets, chosen by AICc on the training data
      (:func:`identification.fit_static_admissible`, ``fit_kwargs`` passed on; admissible over +- the test's
      largest single-DOF load: 5 kN, 5.5 kN for R4).
    * Interval: ``n_samples`` draws of the Laplace posterior (noise = the training residual's std) fly
      ``cases`` (default paper cases A, B, C) as one batched drop per case, each draw with a common stiffness
      factor exp(s xi), xi ~ N(0, 1) (:func:`rom._drop.scale_stiffness`: omega^2, a, b together), a model-form
      discrepancy the coefficient posterior ignores.  The central ``level`` interval of the successful draws.
      ``within_interval``: every case's peak tire force and max deflection inside it.

    ``discrepancy`` sets s:

    * ``"leave_one_path_out"`` (default): :func:`leave_one_path_out` -- each training path left out in turn,
      the chosen order refitted on the others, s = RMS log secant-compliance error on the left-out path's
      drop-range steps.  This is the error the held-out direction asks about (a load direction the fit did
      not see), estimated from the training directions only.
    * ``"training_residual"``: s = the relative RMS displacement residual of the fit on the training paths
      (the first design).  With the default, this interval is flown too and returned beside it
      (``..._training_residual``), as is the posterior-only one (``..._posterior_only``).
    * ``None``: the posterior only.

    History (each design written down before its held-out result was looked at):

    1. Design of 2026-12-17: training paths vertical + outward scrub (:data:`GEAR_DROP_TRAIN_PATHS_2026_12_17`),
       max_modes 2, discrepancy "training_residual".  Measured (32 draws, 4 steps per ramp; 906 s on the
       loaded 2-core machine): it does NOT hold.  AICc picks mode 1 with a quartic potential; training RMS
       20.4 mm (linear ROM 22.0 mm; s = 18 %), held-out static path 16.4 mm; peak tire force +8 / +17 / +16 %
       (A / B / C), max deflection -14 / -22 / -21 %; posterior-only interval 0.1-0.4 % half-width (misses
       everything); with the discrepancy 5-7 % (force) and 16-18 % (deflection), covering 1 of 6.
    2. Revised 2026-12-18 (designs fixed at 02:23-02:43 UTC, before any held-out or leave-one-path-out
       result was seen; the last amendment, after only the training-side order selection: the folds refit
       the chosen order instead of repeating the selection, for compute):

       R1 -- richer form: max_modes 3 (modes 1, 4, 7 and the coupling terms of the cubic / quartic potential).
       Training data alone settle it: the two- and three-mode candidates fit no better than one mode (2 paths:
       modes 1, 7: 20.4-21.7 mm, modes 1, 7, 4: 20.9-21.6 mm and undetermined; mode 1: 19.7-20.4 mm; 3 paths:
       17.6-18.7 / 18.0-18.6 mm against 17.3-17.6 mm) and AICc picks the same mode-1 quartic ROM, so R1's
       held-out result is design 1's (re-measured below as R2's "training_residual" interval).
       R2 -- same two training paths, discrepancy "leave_one_path_out".
       R3 (the default until R4, chosen before its result) -- R2 with a third training path, pure lateral
       (:data:`GEAR_DROP_TRAIN_PATHS_R3`).

       Measured 2026-12-18 (32 draws, 4 steps per ramp, the main job's size; 1104 s for R3 on the loaded 2-core
       machine, load ~6): NONE holds.  R3: AICc again picks mode 1 + quartic potential (training RMS 17.6 mm
       on the three paths, linear ROM 18.9 mm; held-out static path 16.4 mm), and the MAP drop is design 1's
       to the per mille (peak force +8.2 / +17.1 / +16.3 %, max deflection -13.6 / -21.6 / -21.4 %).  The
       leave-one-path-out s is 11.9 % (12 drop-range errors: vertical left out +0.12 / +0.17 / +0.23 in
       compression, -0.10 / -0.13 / -0.17 in extension; outward scrub left out -0.02 to -0.09; the lateral
       path has no drop-range step), SMALLER than the training-residual s (18.1 %).  Half-widths 3.5-4.3 %
       (force), 10-12 % (deflection); covered: A's deflection only (1 of 6); training-residual interval
       5.3-6.8 % / 16-18 %, 1 of 6; posterior only 0.06-0.3 %, 0 of 6.  R2 (699 s): the same
       ROM (training RMS 20.4 mm), leave-one-path-out s 11.8 % (vertical left out, fitted on outward scrub alone:
       the same 6 errors as R3's to 0.002; outward scrub left out: -0.01 to -0.08), training-residual s 18.1 %;
       half-widths 3.4-4.2 % / 10-12 %, 1 of 6 (A's deflection); its training-residual interval (= R1 = design
       1, re-measured) 5.3-6.7 % / 15.6-18.2 %, 1 of 6.
       Why it cannot hold with this form: the held-out inward-scrub path is by far the most nonlinear one.
       The article's log secant compliance relative to the linear ROM at 5 kN (computed after the runs, to
       explain them) is +0.52 there in compression (-0.34 in extension), against +0.18 / -0.22 (vertical),
       -0.08 / -0.10 (outward scrub) and -0.20 / +0.20 (lateral, 4 kN) on the training paths, so no error
       measured between training directions (fit residual or left-out path) reaches the held-out one (the
       largest out-of-path error is log 0.23, their RMS 0.12).  A one-mode potential locks the wheel's y/z
       displacement ratio to the mode shape, and the two- and three-mode potentials that could rotate it
       fit the training paths no better under the positive-definite-tangent constraint.  The check is
       reported as failed; it is not retuned on the held-out result.
    3. Registered 2026-12-18 08:36 UTC (this text committed before any run of its held-out result; nothing of
       R4 or R4b had been computed):

       R4 (the default of this function and of the main job, chosen now, whatever its result, because it is
       the design that matches the question: a test engineer who wants to predict drops loads the static test
       along lines that BRACKET the drop's load direction and holds out the drop's own line) -- training paths
       vertical (F_y = 0) and inward scrub at F_y = -0.5 F_z and F_y = -1.1 F_z (:data:`INWARD_SCRUB_BRACKET`,
       :data:`GEAR_DROP_TRAIN_PATHS_BRACKETING`), each to F_z = 5 kN and ramped both ways as before; held out
       the drop line F_y = -0.8 F_z (:data:`GEAR_DROP_HELD_OUT_PATH`, unchanged), which now lies BETWEEN two
       training directions: a prediction by interpolation in load direction, not extrapolation.  Everything
       else as R3: leave-one-path-out discrepancy (three folds; each path has 6 drop-range steps), max_modes
       3, AICc order selection on the training paths only, 32 draws, 4 steps per ramp, seed 0.  One
       convention follows from the code, not a choice: the admissible range is the test's largest single-DOF
       load, now 5.5 kN (F_y of the -1.1 path) instead of 5 kN.
       R4b (a variant, reported beside R4, never the default whatever its result) -- R4 with the order FIXED
       instead of selected: the first two driven modes of the training test (the in-plane modes 1 and 7
       expected; the ones used are reported) with the richest term set ("quadratic", "cubic": cubic and
       quartic potential with every coupling term), the folds refitting that order.  Why: a one-mode
       potential locks the wheel's y/z displacement ratio to the mode shape, so it cannot follow the
       direction-dependent compliance the bracketing paths show; two in-plane modes with coupling can rotate
       the displacement with load.  If R4's AICc already picks two or more modes with both term sets, R4b is
       R4's form (or contained in it) and is not run separately.

       Measured 2026-12-18 08:37-08:48 UTC (one run, seed 0, 32 draws, 4 steps per ramp: 434 s for R4 on the
       loaded 2-core machine, load ~4).  R4 HOLDS, narrowly: 6 of 6 covered.  AICc picks mode 1 with the
       cubic + quartic potential ("quadratic", "cubic"; the two- and three-mode candidates are undetermined or
       fit worse: 14.0-16.2 mm against 10.6 mm); training RMS 10.6 mm on the three paths (linear ROM 16.2 mm),
       held-out static path 11.8 mm (displacements to 112 mm).  MAP drop against the article's full-order drop:
       peak tire force +5.8 / +12.4 / +11.8 % (A / B / C), max deflection -8.6 / -14.2 / -14.6 %, peak
       acceleration +6.8 / +13.4 / +12.8 % (R3: +8.2 / +17.1 / +16.3 %, -13.6 / -21.6 / -21.4 %).  The
       leave-one-path-out s is 24.4 % (18 drop-range errors, mean log ratio +0.04; vertical left out -0.23 /
       -0.21 / -0.11 in compression, +0.15 / +0.19 / +0.22 in extension; inward scrub 0.5 left out, the one
       interpolating fold, +0.11 / +0.17 / +0.25 and -0.08 / -0.11 / -0.14; inward scrub 1.1 left out +0.23 /
       +0.39 / +0.58 and -0.17 / -0.24 / -0.30), LARGER than the training-residual s (16.2 %), unlike R3.
       Half-widths 8.2 / 10.4 / 10.4 % (force), 27.5 / 24.9 / 25.5 % (deflection); the discrepancy is 98-99 %
       of the interval's variance.  The verdict rests on B's and C's peak force: the article lies 0.046 % and
       0.036 % of its value above the interval's lower end (4148.4 N in [4146.5, 5012.7], 4252.3 N in
       [4250.8, 5134.1]); every other margin is >= 4 %.  Training-residual interval: 4 of 6 (B's and C's
       force missed); posterior only: 0.7-2.1 % half-widths, 0 of 6.  B's and C's MAP drops leave the modal
       box where the fit proved the tangent positive definite (``drop_validity`` verdict "invalid"), A's
       stays inside.  The box is 2x the linear modal response along the test's largest-load step
       (``fit_static_admissible``'s convention), here the -1.1 path, which mode 1 barely feels (phi_1 at
       wheel y / z = 0.85 / 1.17: linear q_1 = 0.025 at that step, against 0.20 at R3's outward-scrub step
       and 0.053 on the drop line at 5 kN), so R4's box starts 8x narrower in q_1 than R3's (the fit doubles
       it only where its own equilibria leave it; computed after the run, to explain the verdict; the
       convention was not changed).
       Sensitivity to the draw seed (run AFTER the result above, to judge it; not a design change, the
       registered result stays seed 0's): seed 1: 4 of 6, NOT within (B's and C's peak force missed, lower
       ends 4202 / 4304 N, 1.3 / 1.2 % above the article); seed 2: 6 of 6 (margins 1.5 / 1.3 %; half-widths
       13.5 / 13.4 % force, 31 % deflection).  Same s and MAP (seed independent); with 32 draws the 2.5 %
       quantile is the interpolation between the two lowest draws, and the article's B / C peak force sits
       at the lower end of the interval: R4's coverage is marginal, not robust.
       With 128 draws (run after the above, 2026-12-18 09:38-09:56 UTC, to take the Monte Carlo error out of
       the interval's ends; not a design change): seed 0: 4 of 6, NOT within (B / C peak force 0.95 / 0.91 %
       below the lower ends 4188 / 4291 N), seed 1: 4 of 6, NOT within (1.23 / 1.14 % below); deflections
       and case A covered with margins >= 3 %.  So the registered 32-draw result (6 of 6) is a Monte Carlo
       effect of the interval's lower end: R4 does NOT hold -- it misses B's and C's peak tire force by about
       1 %, after bracketing cut the force errors from +17 / +16 % (R3) to +12.4 / +11.8 %.
       R4b: no ROM.  The first two driven modes of the bracketing test are 1 and 4 (not 7, as expected above),
       and modes 1, 4 with both term sets are undetermined by the three paths (rank 6 of 9):
       ``fit_static_admissible`` raises "no candidate order is both determined by the data and admissible".
       Modes 1, 7 would be a new design; it was not run.

    Returns a JSON-able dict: per case and quantity (peak tire force N, max deflection mm, peak acceleration
    g, kinematic) the article's value, the ROM's MAP value, its relative error, the interval, its relative
    half-width, ``covered`` (article inside), the same for the posterior-only interval (and with the default,
    the training-residual one), and the variance shares of the interval (test scatter / prior / discrepancy,
    from linear sensitivities over the draws); per case the MAP drop's validity (modal amplitude / load ratios
    to the identified range); the static RMS on the training and the held-out path; ``discrepancy`` (method,
    ``relative_std`` s, what it is, for leave-one-path-out the folds and their errors; the training-residual s
    beside it); ``within_interval``.
    """
    import rom
    from rom._drop import participation_from_article
    from rom._drop_full import full_order_drop

    train_paths, held_out_path = _checked_paths(level, train_paths, held_out_path, GEAR_DROP_TRAIN_PATHS,
                                                GEAR_DROP_HELD_OUT_PATH)
    if not (isinstance(n_samples, (int, np.integer)) and n_samples >= 8):
        raise ValueError(f"n_samples must be an integer >= 8 (posterior draws), got {n_samples!r}")
    method = _discrepancy_method(discrepancy)
    if method == "leave_one_path_out" and len(train_paths) < 2:
        raise ValueError("discrepancy='leave_one_path_out' needs at least two train_paths")
    cases = {k: rom.PAPER_DROP_CASES[k] for k in "ABC"} if cases is None else dict(cases)
    settings = settings or rom.DropSettings(duration=0.2, dt=1e-4, save_every=5)
    dofs = ("wheel:y", "wheel:z")
    lin = article.modal_rom(7, ("wheel:x", "wheel:y", "wheel:z")) if linear is None else linear
    train = article_static_test(article, dofs, patterns=list(train_paths.values()), n_steps=n_steps,
                                substeps=substeps, label="virtual article drop-range static test, training paths "
                                                         "(synthetic)")
    held = article_static_test(article, dofs, patterns=[held_out_path], n_steps=n_steps, substeps=substeps,
                               label="virtual article drop-range static test, held-out path (synthetic)")
    kw: dict[str, Any] = dict(cross_validate=False, max_modes=max_modes, admissible_load=float(np.max(np.abs(train.load_axis()))))
    kw.update(fit_kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_static_admissible(lin, train, **kw)
    model = fit.model
    meas = train.displacement_matrix()
    s_train = float(np.sqrt(np.mean(np.sum((fit.predicted - meas) ** 2, 1)) / np.mean(np.sum(meas**2, 1))))
    disc_train: dict[str, Any] = {"method": "training_residual", "relative_std": s_train,
                  "what": "common stiffness factor exp(s xi), s = relative RMS displacement residual of the fit on "
                          "the training paths (not the held-out data)"}
    if method == "leave_one_path_out":
        loo_kw = {k: v for k, v in kw.items() if k not in ("max_modes", "order")}
        disc: dict[str, Any] | None = dict(leave_one_path_out(lin, train, list(train_paths), n_steps, (len(fit.modes), fit.terms),
                                       **loo_kw), method=method, training_residual_relative_std=s_train)
    else:
        disc = disc_train if method else None
    s_rel = disc["relative_std"] if disc else 0.0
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
    part = participation_from_article(article, model)
    variants = {"": np.exp(s_rel * xi), "_posterior_only": np.ones(len(models))}
    if method == "leave_one_path_out":
        variants["_training_residual"] = np.exp(s_train * xi)
    rigs = {tag: _batched_rig(model, models, f, part) for tag, f in variants.items()}
    factors = variants[""]
    rec = (model.meta.get("extra_fields") or {})["posterior"]
    cov_d = np.asarray(rec["covariance_scaled_from_data"], float)
    cov_p = np.asarray(rec["covariance_scaled_from_prior"], float)
    flown = model.with_meta(**part)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        map_res = rom.drop_test(flown, cases, settings=settings, check=False)
        # cases is a mapping: full_order_drop returns name -> DropResult
        full = cast(dict[str, rom.DropResult], full_order_drop(article, cases, settings=settings))
    g0 = settings.g
    out_cases, within = {}, True
    for name, case in cases.items():
        res = {tag: rom.drop_peak_outputs(r, case, settings) for tag, r in rigs.items()}
        oks = {tag: np.asarray(r["failed"]) == 0 for tag, r in res.items()}
        ok = oks[""]
        val = rom.drop_validity(flown, map_res[name], float(case.attitude_deg))
        entry = {"n_draws": len(models), "n_failed": int(np.sum(~ok)),
                 "n_failed_posterior_only": int(np.sum(~oks["_posterior_only"])),
                 "full_order_succeeded": bool(full[name].succeeded), "map_succeeded": bool(map_res[name].succeeded),
                 "validity": {k: val.get(k) for k in ("verdict", "usable", "max_modal_amplitude_ratio",
                                                      "max_load_ratio", "equilibrium_along_load_path", "messages")
                              if k in val}}
        if "_training_residual" in res:
            entry["n_failed_training_residual"] = int(np.sum(~oks["_training_residual"]))
        for key, peak, scale in DROP_QUANTITIES:
            sc = (1.0 / g0) if scale is None else scale
            src = {"peak_tire_force_n": "peak_tire_force_n", "max_deflection_mm": "max_deflection_m",
                   "peak_acceleration_g": "peak_acceleration_g"}[key]
            f = 1.0 if key == "peak_acceleration_g" else sc
            ys = {tag: np.asarray(r[src], float) * f for tag, r in res.items()}
            y = ys[""]
            ref = float(full[name].peaks[peak]) * sc
            rom_map = float(map_res[name].peaks[peak]) * sc
            q = {"article_full_order": ref, "rom_map": rom_map,
                 "rel_error_map_pct": 100 * (rom_map - ref) / abs(ref)}
            for tag in res:
                q.update({k + tag: v for k, v in interval_coverage(ys[tag][oks[tag]], ref, level).items()})
            # variance shares: linear sensitivity of the output to (scaled coefficients, log stiffness factor)
            x = np.column_stack([samples, np.log(factors)])[ok]
            xc = x - x.mean(0)
            gs = np.linalg.lstsq(xc, y[ok] - y[ok].mean(), rcond=None)[0]
            gt, gk = gs[:-1], gs[-1]
            v = np.array([gt @ cov_d @ gt, gt @ cov_p @ gt, (gk * s_rel) ** 2 if disc else 0.0])
            tot = float(v.sum())
            q["share_test_scatter"], q["share_prior"], q["share_discrepancy"] = (
                [float(t / tot) for t in v] if tot > 0 else [None] * 3)
            entry[key] = q
        within &= all(entry[k]["covered"] for k in ("peak_tire_force_n", "max_deflection_mm"))
        out_cases[name] = entry
    # the checked quantity nearest to (or farthest beyond) its interval's end: how robust the verdict is
    margins = [(out_cases[c][k]["margin_rel_pct"], c, k) for c in out_cases for k in ("peak_tire_force_n", "max_deflection_mm")
               if out_cases[c][k]["margin_rel_pct"] is not None]
    closest = min(margins) if margins else None
    n_covered = {tag.lstrip("_") or (method or "posterior_only"): sum(
        bool(out_cases[c][k]["covered" + tag]) for c in out_cases for k in ("peak_tire_force_n", "max_deflection_mm"))
        for tag in res}
    return {
        "what": ("held-out drop check: ROM identified on the virtual article's drop-range static test along "
                 f"{', '.join(train_paths)} (each both ways) flies the drops, whose load path (vertical + inward "
                 f"scrub, {held_out_path}) the fit never saw; compared with the article's own full-order drop "
                 "(a synthetic stand-in, not a test)"),
        "reference": "full-order FE drop of the virtual article (rom._drop_full.full_order_drop), same rig/tire/mass",
        "train_paths": train_paths,
        "held_out_path": held_out_path,
        "held_out_bracket": load_direction_bracket(train_paths, held_out_path),
        "modes": [int(m) + 1 for m in fit.modes],
        "terms": list(fit.terms),
        "order_selection": [{k: r.get(k) for k in ("modes", "terms", "k", "rms_mm", "aicc", "determined",
                                                   "admissible", "chosen")} for r in fit.order],
        "rms_train_mm": 1e3 * float(fit.rms),
        "rms_held_out_static_mm": 1e3 * float(np.sqrt(np.mean((y_held - m_held) ** 2))),
        "held_out_static_converged": bool(ok_held.all()),
        "largest_held_out_displacement_mm": 1e3 * float(np.max(np.abs(m_held))),
        "noise_std_mm": 1e3 * float(fit.noise_std),
        "discrepancy_method": method,
        "discrepancy": disc,
        "interval": (f"central {100 * level:.0f} % of {len(models)} posterior draws (Laplace: test scatter + "
                     "prior)" + (f" x the discrepancy factor ({method})" if disc else "")
                     + ", one batched drop per case"),
        "n_covered": n_covered,
        "n_checked": 2 * len(out_cases),
        "closest_margin": None if closest is None else {"case": closest[1], "quantity": closest[2],
                                                        "margin_rel_pct": float(closest[0])},
        "level": level,
        "n_posterior_draws": int(n_samples),
        "n_admissible_draws": len(models),
        "drop_settings": {"duration_s": float(settings.duration), "dt_s": float(settings.dt)},
        "cases": out_cases,
        "within_interval": bool(within),
    }
