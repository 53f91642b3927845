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
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    train_paths = dict(GEAR_TRAIN_PATHS if train_paths is None else train_paths)
    held_out_path = dict(GEAR_HELD_OUT_PATH if held_out_path is None else held_out_path)
    if not train_paths:
        raise ValueError("train_paths must name at least one load path {name: {dof: N}}")
    if held_out_path in list(train_paths.values()):
        raise ValueError("held_out_path is one of train_paths: the check needs a path the fit did not see")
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
