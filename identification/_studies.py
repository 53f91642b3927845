"""Static-identification studies shared by the two seed structures: the papers' fits of a published table,
the best straight line, virtual static tests of the full-order articles, recovery checks and the
unique-equilibrium check beyond a test's range.

These are what the ``python -m rom reproduce`` static stage reports; each is a documented function so that a
user (or a test) can rerun one study without the command line.
"""

from __future__ import annotations

import warnings

import numpy as np

from ._static_fit import fit_static_direct, fit_static_output_error, solve_static
from ._static_test import StaticTest


def fit_published(model, test, quick=False, regularisation=1e-6, kinds=("conservative", "direct", "mode1")):
    """Fits of a published table; warnings collected, not emitted.  Returns ({kind: StaticFit}, [messages]).

    ``"general"`` (always): the papers' general form (output error) with all modes of ``model``.
    Unless ``quick``, ``kinds`` adds the conservative (potential) form -- it cannot inject energy in long
    simulations but, with the virtual articles' modes, fits the tables less well -- the papers' direct form
    and mode 1 alone.  ``quick`` (CI) stops Levenberg-Marquardt of the general form after 60 steps (else 200).
    """
    fits = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # quick (CI) runs stop Levenberg-Marquardt earlier; the last steps only polish the fit
        fits["general"] = fit_static_output_error(model, test, regularisation=regularisation,
                                                  max_steps=60 if quick else 200)
        if not quick and "conservative" in kinds:
            fits["conservative"] = fit_static_output_error(model, test, regularisation=regularisation,
                                                           conservative=True)
        if not quick and "direct" in kinds:
            fits["direct"] = fit_static_direct(model, test, regularisation=regularisation)
        if not quick and "mode1" in kinds:
            fits["mode1"] = fit_static_output_error(model, test, modes=[0])
    return fits, [str(w.message) for w in caught]


def best_linear_rms(test: StaticTest) -> float:
    """RMS (m) of the best straight line through the origin x = c F fitted to ``test`` (load axis against the
    first measured DOF): the 'linear' baseline a nonlinear fit of a published table is compared with."""
    f = test.load_axis()
    x = test.displacement_matrix()[:, 0]
    c = float(f @ x / (f @ f))
    return float(np.sqrt(np.mean((c * f - x) ** 2)))


def static_response(model, forces, rows=None):
    """(displacements (k, r) at DOF rows ``rows`` (default all), converged (k,)) of the equilibria under
    ``forces`` (k, n_dof), N, followed from zero (:func:`identification.solve_static`, its warnings
    silenced: the studies report convergence themselves)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        q, info = solve_static(model, forces, throw=False, return_info=True)
    phi = np.asarray(model.phi)
    y = np.asarray(q) @ (phi if rows is None else phi[rows]).T
    return y, np.asarray(info["converged"], bool)


def unique_equilibrium_check(model, test: StaticTest, factor: float = 3.0, n: int = 61):
    """Static equilibria along the test's load direction from 0 to ``factor`` x its largest load.

    Returns (all converged, load multiple up to which the measured displacement still increases,
    displacement there in m).  Flight and gust loads exceed the test, so this says how far the
    identified polynomial can be trusted beyond it.
    """
    f = test.force_matrix(model.dofs)
    k = int(np.argmax(np.abs(f).sum(axis=1)))
    mult = np.linspace(0.0, factor, n)
    y, converged = static_response(model, mult[:, None] * f[k][None, :], [model.dof_index(test.measured_dofs[0])])
    y = y[:, 0] * np.sign(np.sum(test.displacement_matrix()[:, 0]))
    down = np.flatnonzero(np.diff(y) <= 0)
    j = int(down[0]) if down.size else n - 1
    return bool(np.all(converged)), float(mult[j]), float(y[j])


def article_static_test(art, dofs, load_scales=None, n_steps: int = 5, patterns=None, substeps: int = 2,
                        label: str = "virtual article static test (synthetic stand-in)") -> StaticTest:
    """A virtual static test of an article: ramps (monotonic, from zero, so the full-order solver follows one
    branch) of given load patterns, each in both signs.

    ``load_scales`` {dof: N}: ramps along each loaded DOF alone and -- for two loaded DOFs -- along the four
    combined directions (+-, +-): the cross terms of the polynomial are only determined when loads act
    together (with the axis ramps alone the recovery of the gear stays at 2.5 %).  ``patterns``: instead,
    a sequence of full-scale load distributions {dof: N} (e.g. :func:`identification.wing_recovery_patterns`).
    ``substeps``: load increments per step of the full-order Newton (``VirtualArticle.static_test``; it
    retries with 4x more where one fails).  The steps are ordered ramp by ramp (``n_steps`` per ramp; for
    ``load_scales`` with two DOFs: +a, -a, +b, -b, then (+,+), (+,-), (-,+), (-,-))."""
    if (load_scales is None) == (patterns is None):
        raise ValueError("give exactly one of load_scales ({dof: N}) or patterns (sequence of {dof: N})")
    frac = np.arange(1, n_steps + 1) / n_steps
    if patterns is None:
        assert load_scales is not None  # exactly one of the two, checked above
        names = list(load_scales)
        directions = [{d: sign * (1.0 if d == e else 0.0) * load_scales[d] for d in names}
                      for e in names for sign in (1.0, -1.0)]
        if len(names) == 2:
            directions += [{names[0]: s0 * load_scales[names[0]], names[1]: s1 * load_scales[names[1]]}
                           for s0 in (1.0, -1.0) for s1 in (1.0, -1.0)]
    else:
        names = sorted({d for pat in patterns for d in pat}, key=lambda d: art.dof_names.index(d))
        directions = [{d: sign * float(pat.get(d, 0.0)) for d in names} for pat in patterns for sign in (1.0, -1.0)]
    loads = {d: [] for d in names}
    disp = {d: [] for d in dofs}
    for direction in directions:
        ramp = {d: direction[d] * frac for d in names}
        y = _article_static_response(art, ramp, dofs, substeps)
        for d in names:
            loads[d].append(ramp[d])
        for d in dofs:
            disp[d].append(y[d])
    return StaticTest({d: np.concatenate(v) for d, v in loads.items()},
                      {d: np.concatenate(v) for d, v in disp.items()},
                      label=label)


def _article_static_response(art, ramp, dofs, substeps):
    """{dof: displacement} of the article's full-order static test.  Translations at beam nodes are read
    straight from the solution (exact, and it skips compiling ``static_test``'s output map over all of the
    article's named DOFs); anything else goes through ``VirtualArticle.static_test``."""
    try:
        idx = [art.dof_index(d) for d in dofs]
    except ValueError:  # a point offset from the beam axis
        idx = None
    if idx is None or any(d.rsplit(":", 1)[1] not in ("x", "y", "z") for d in dofs):
        y = art.static_test(ramp, substeps=substeps)
        return {d: y[d] for d in dofs}
    for n_sub in (substeps, 4 * substeps):  # the retry of VirtualArticle.static_test
        sol, _ = art.static_solution(ramp, n_sub)
        if bool(np.all(np.asarray(sol.converged))):
            u = np.asarray(sol.u)
            return {d: u[:, i] for d, i in zip(dofs, idx)}
    bad = np.flatnonzero(~np.asarray(sol.converged))
    raise RuntimeError(f"{art.name}: static Newton did not converge at load steps {bad.tolist()}")


def recovery_fit(model, test: StaticTest):
    """(fit, max over DOFs of largest |error| / largest |displacement|) of the general form to ``test``.

    Output error started from the direct estimate: from zero (the linear ROM) Levenberg-Marquardt
    stops in a local minimum at ~3 % on the gear; from the direct estimate it reaches 0.2 %.  Modes the
    loads and sensors do not see (the gear's out-of-plane modes, the wing's in-plane and torsion modes)
    are left out: they would carry only undetermined terms."""
    phi = np.abs(np.asarray(model.phi)[[model.dof_index(d) for d in set(test.measured_dofs) | set(test.load_dofs)]])
    seen = [int(r) for r in np.flatnonzero(phi.max(0) > 1e-6 * phi.max())]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_static_output_error(model, test, modes=seen, regularisation=1e-10, initial="direct")
    meas = test.displacement_matrix()
    rel = float(np.max(np.abs(fit.predicted - meas) / np.max(np.abs(meas), axis=0)))
    return fit, rel
