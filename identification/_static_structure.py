"""Static identification with a structural prior: the nonlinearity as a function of the dominant mode only.

A static test with one load direction and one measured point moves the ROM
along a single curve q(F).  The papers' general form (all a^r_jk, b^r_jkm)
then has far more coefficients than the test determines (e.g. 9 of 120 for
the wing's four modes); a weak prior toward zero fixes the rest arbitrarily
small in *scaled* units, and the fitted polynomial is free to bend wherever
the test did not look.  For the composite wing of seed 001 this produced
restoring forces that soften along the first-mode coordinate (a limit point
just beyond Table 3) and spurious equilibria (a trim at 300 mm tip
deflection), so the ROM diverged in flight and gusts.

The structured fit keeps the papers' general form and the output-error
estimator (:func:`identification.fit_static_output_error`) but uses the
per-coefficient prior to say which terms the test can speak about:

* the *dominant* mode d is the one that carries most of the measured
  displacement under the largest test load (for the wing: first bending);
* the *driven* modes are those whose linear share of the measured displacement
  is at least ``threshold`` of the dominant one's (the wing: modes 1 and 4);
* free coefficients: q_d^2 and q_d^3 in the rows of the driven modes; every
  other coefficient is fixed at zero by a prior of weight ``fixed``.

Stability check (the physical argument): the dominant mode's own restoring
force w^2 q + a q^2 + b q^3 must be monotone for every q, i.e.
b >= 0 and a^2 < 3 w^2 b (or a = b = 0), so every load has exactly one
equilibrium and no limit point; the driven modes are then linear oscillators
forced by a polynomial of a bounded coordinate (a one-way cascade), so the
ROM has a unique static equilibrium for any load and a bounded free response,
inside and outside the tested range.  If the fitted self-terms violate the
condition (a fit can use a softening first mode plus a stiffening second mode
to reproduce the same curve) the dominant mode is kept linear and the fit is
repeated: the hardening of the measured curve is then carried by the
load-dependent shape (the q_d-driven driven modes).

Limitation of the free fit: the shape terms are polynomials in q_d, so the
measured displacement they produce eventually turns over outside the test (for
the wing's Table 3 fit the tip grows only up to ~1.35x the largest test load).
:func:`fit_static_monotone_cascade` fits the same cascade with the dominant
mode's self-terms free (kept monotone by its parameterisation) and a penalty on
any decrease of the measured displacement up to a chosen multiple of the
largest test load; the wing's stage delivers that fit.  It meets Table 3 only
because the virtual article's linear compliance equals Table 3's small-load
slope (rom.articles._wing.wing_calibration imposes it): with the earlier 3 %
too-soft article the fit had to stiffen from q = 0, which no monotone form
could do within 0.26 mm.  ``rom.check_validity`` and ``meta["validity"]`` still
say when a simulation leaves the tested range.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

import rom
from rom import _polynomial as poly
from rom._validity import validity_range

from ._static_fit import StaticFit, fit_static_output_error, solve_static
from ._static_test import StaticTest


@dataclass(frozen=True)
class DominantModeStructure:
    """Which coefficients a one-direction static test may set (0-based mode indices)."""

    dominant: int
    driven: tuple[int, ...]
    shares: tuple[float, ...]  # linear share of each mode in the measured displacement at the largest load
    free_quadratic: tuple[int, ...]  # rows r with a^r(q_d q_d) free
    free_cubic: tuple[int, ...]  # rows r with b^r(q_d q_d q_d) free

    def regularisation(self, n_modes: int, free: float, fixed: float) -> np.ndarray:
        """Per-coefficient prior weights in the order of the general form: a (rows x monomials), then b."""
        nq, nc = poly.n_quadratic(n_modes), poly.n_cubic(n_modes)
        lam = np.full(n_modes * (nq + nc), float(fixed))
        kq = _monomial_position(n_modes, (self.dominant,) * 2)
        kc = _monomial_position(n_modes, (self.dominant,) * 3)
        for r in self.free_quadratic:
            lam[r * nq + kq] = free
        for r in self.free_cubic:
            lam[n_modes * nq + r * nc + kc] = free
        return lam

    def free_names(self) -> list[str]:
        d = self.dominant + 1
        return ([f"a[{r + 1}](q{d}*q{d})" for r in self.free_quadratic]
                + [f"b[{r + 1}](q{d}*q{d}*q{d})" for r in self.free_cubic])

    def without_dominant_self_terms(self) -> "DominantModeStructure":
        keep = tuple(r for r in self.free_quadratic if r != self.dominant)
        return DominantModeStructure(self.dominant, self.driven, self.shares, keep,
                                     tuple(r for r in self.free_cubic if r != self.dominant))


def _monomial_position(l: int, index: tuple[int, ...]) -> int:
    mono = poly.monomial_indices(l, len(index))
    return int(np.flatnonzero(np.all(mono == np.asarray(index), axis=1))[0])


def dominant_mode_structure(model: rom.ModalROM, test: StaticTest, threshold: float = 0.01) -> DominantModeStructure:
    """The dominant and the driven modes of ``test`` for the linear part of ``model`` (see the module doc)."""
    if not 0 < threshold < 1:
        raise ValueError(f"threshold must lie in (0, 1) (share of the dominant mode), got {threshold}")
    test.check_dofs(model.dofs)
    lin = model.linear()
    forces = test.force_matrix(lin.dofs)
    phi = np.asarray(lin.phi)
    rows = [lin.dof_index(d) for d in test.measured_dofs]
    k = int(np.argmax(np.abs(forces).sum(axis=1)))
    q_lin = forces[k] @ phi / np.asarray(lin.omega) ** 2
    share = np.linalg.norm(phi[rows] * q_lin[None, :], axis=0)
    if not share.max() > 0:
        raise ValueError("the static test moves none of the model's modes at the measured DOFs")
    share = share / share.max()
    d = int(np.argmax(share))
    driven = tuple(int(r) for r in np.flatnonzero(share >= threshold))
    return DominantModeStructure(d, driven, tuple(float(s) for s in share), driven, driven)


def dominant_mode_is_monotone(model: rom.ModalROM, structure: DominantModeStructure, rtol: float = 1e-9) -> bool:
    """True if the dominant mode's own restoring force w^2 q + a q^2 + b q^3 increases for every q."""
    d, l = structure.dominant, model.n_modes
    a = 0.0 if model.quadratic is None else float(model.quadratic[d, _monomial_position(l, (d, d))])
    b = 0.0 if model.cubic is None else float(model.cubic[d, _monomial_position(l, (d, d, d))])
    w2 = float(model.omega[d]) ** 2
    if b < 0:
        return False
    if b == 0:
        return abs(a) <= rtol * w2
    return a * a < 3.0 * w2 * b


def _reduced(structure: DominantModeStructure) -> DominantModeStructure:
    """The structure on the driven modes alone (renumbered 0..k-1), the modes the fit needs."""
    idx = {m: i for i, m in enumerate(structure.driven)}
    return DominantModeStructure(idx[structure.dominant], tuple(range(len(structure.driven))),
                                 tuple(structure.shares[m] for m in structure.driven),
                                 tuple(idx[m] for m in structure.free_quadratic),
                                 tuple(idx[m] for m in structure.free_cubic))


def _embed(reduced: rom.ModalROM, full: rom.ModalROM, structure: DominantModeStructure, meta: dict) -> rom.ModalROM:
    """The full-mode ROM carrying the free coefficients of ``reduced`` (fitted on the driven modes).

    Only the free coefficients are copied (the prior-fixed ones are ~1e-10 after the fit, and
    exactly zero here); the modes the test does not drive stay linear."""
    l, k = full.n_modes, len(structure.driven)
    modes = np.asarray(structure.driven)
    a = np.zeros((l, poly.n_quadratic(l)))
    b = np.zeros((l, poly.n_cubic(l)))
    red = _reduced(structure)
    d_red, d = red.dominant, structure.dominant
    for r in red.free_quadratic:
        assert reduced.quadratic is not None  # the reduced fit has these free terms
        a[modes[r], _monomial_position(l, (d, d))] = float(reduced.quadratic[r, _monomial_position(k, (d_red, d_red))])
    for r in red.free_cubic:
        assert reduced.cubic is not None
        b[modes[r], _monomial_position(l, (d,) * 3)] = float(reduced.cubic[r, _monomial_position(k, (d_red,) * 3)])
    return rom.ModalROM(full.omega, full.zeta, full.phi, full.dofs, a, b, meta=meta)


@dataclass
class StructuredFit:
    """Result of :func:`fit_static_dominant_mode`.

    ``fit``: the output-error fit on the driven modes (``model`` is it embedded
    into all modes, the prior-fixed coefficients exactly zero); ``rms``: RMS displacement error of ``model``
    re-solved on the test (m); ``structure``: the structure finally used;
    ``rejected``: the first fit's free coefficients when its dominant mode was
    not monotone (then refitted with that mode linear), else None.
    """

    model: rom.ModalROM
    fit: StaticFit
    rms: float
    structure: DominantModeStructure
    monotone: bool
    rejected: dict | None
    coefficients: dict
    unconstrained: dict | None = None  # fit_static_monotone_cascade: the same fit without the monotone penalty

    def summary(self) -> dict:
        s = self.structure
        return {
            "dominant_mode": s.dominant + 1,
            "driven_modes": [r + 1 for r in s.driven],
            "free_coefficients": self.coefficients,
            "dominant_mode_monotone": self.monotone,
            "dominant_mode_linear": s.dominant not in s.free_quadratic,
            "rejected_fit": self.rejected,
            "rms_mm": self.rms * 1e3,
            "unconstrained_fit": self.unconstrained,
        }


def fit_static_dominant_mode(model: rom.ModalROM, test: StaticTest, *, threshold: float = 0.01,
                             free: float = 1e-6, fixed: float = 1e10, max_steps: int = 60,
                             structure: DominantModeStructure | None = None) -> StructuredFit:
    """Output-error fit of the general form with the dominant-mode structural prior (see the module doc).

    The fit runs on the driven modes alone (``modes=`` of :func:`fit_static_output_error`: the
    others carry no free coefficient and their linear share of the measured displacement is below
    ``threshold``); the result is embedded back into all modes of ``model``, the undriven modes
    linear.  ``free``/``fixed``: prior weights (scaled units of :func:`fit_static_output_error`)
    of the free and the fixed coefficients.  Identifiability warnings about the fixed
    coefficients are expected (the prior sets them on purpose) and are not re-emitted; solver
    warnings are.
    """
    structure = dominant_mode_structure(model, test, threshold) if structure is None else structure
    rejected = None
    lin = model.linear()

    def run(st):
        red = _reduced(st)
        lam = red.regularisation(len(st.driven), free, fixed)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            f = fit_static_output_error(lin, test, modes=list(st.driven), regularisation=lam, max_steps=max_steps)
        if sorted(f.names[i] for i in np.flatnonzero(lam == free)) != sorted(red.free_names()):
            raise RuntimeError("coefficient ordering of fit_static_output_error changed; update _static_structure")
        for w in caught:
            msg = str(w.message)
            if "coefficient combinations" not in msg:
                warnings.warn(msg, UserWarning, stacklevel=3)
        named = dict(zip(f.names, f.theta.tolist()))
        # report the coefficients under the full model's mode numbers
        coeffs = {n: named[m] for n, m in zip(st.free_names(), red.free_names())}
        return f, red, coeffs

    fit, red, coeffs = run(structure)
    monotone = dominant_mode_is_monotone(fit.model, red)
    if not monotone and structure.dominant in structure.free_quadratic:
        rejected = dict(coeffs, rms_mm=fit.rms * 1e3)
        structure = structure.without_dominant_self_terms()
        fit, red, coeffs = run(structure)
    meta = dict(fit.model.meta)
    meta["identification"] = dict(meta.get("identification") or {})
    meta["identification"]["static"] = dict(meta["identification"].get("static") or {},
                                            modes=list(range(model.n_modes)), fitted_modes=list(structure.driven))
    meta["static_structure"] = {"kind": "dominant-mode cascade", "dominant_mode": structure.dominant + 1,
                                "driven_modes": [r + 1 for r in structure.driven], "free": structure.free_names(),
                                }
    full = _embed(fit.model, model, structure, meta)
    monotone = dominant_mode_is_monotone(full, structure)
    full = full.with_meta(static_structure=dict(meta["static_structure"], dominant_mode_monotone=bool(monotone)))
    forces = test.force_matrix(full.dofs)
    q = np.asarray(solve_static(full, forces))
    rows = [full.dof_index(d) for d in test.measured_dofs]
    err = q @ np.asarray(full.phi)[rows].T - test.displacement_matrix()
    rms = float(np.sqrt(np.mean(err**2)))
    full = full.with_meta(validity=validity_range(full, q=q, forces=forces, label=test.label or "static test"))
    return StructuredFit(full, fit, rms, structure, monotone, rejected, coeffs)


def fit_static_monotone_cascade(model: rom.ModalROM, test: StaticTest, *, monotone_factor: float = 3.0,
                                n_check: int = 41, weight: float = 1e3, threshold: float = 0.01,
                                extrapolate_like_dominant: bool = False,
                                structure: DominantModeStructure | None = None) -> StructuredFit:
    """Dominant-mode cascade (a_d q_d^2 + b_d q_d^3 in the dominant row, a_r q_d^2 + b_r q_d^3 in each driven
    row) fitted by output error with the measured displacement kept monotone in the load up to
    ``monotone_factor`` x the largest test load.

    :func:`fit_static_dominant_mode` fits the same coefficients without that constraint; on the wing's
    Table 3 its shape terms (polynomials in q_d feeding the driven modes) make the tip deflection turn
    over at 1.35x the largest test load.  Here the tangent compliance dy/dF along the test direction is
    evaluated at ``n_check`` loads from 0 to ``monotone_factor`` x the largest and every negative value is
    penalised with ``weight`` (relative to one linear step, to the data residuals in m): an exterior-penalty output-error
    fit (scipy's trust-region least squares on the few free coefficients), the equilibria solved
    exactly (the dominant mode's monotone cubic by Newton from the linear guess, the driven modes
    explicit); the slope is the difference between neighbouring check loads.  With
    ``extrapolate_like_dominant`` the tip must also grow beyond the largest test load at least
    as fast as the dominant-mode-only fit's (q_d^2, q_d^3 in its own row, the start of the fit): the
    shape terms explain the tested curve but may not stiffen the extrapolation further, so the tip lies
    between that plain hardening law's and the linear ROM's (off by default: on Table 3 it leaves the
    shape terms at zero, RMS 0.32 mm, above the 0.26 mm target).  The dominant mode's monotonicity
    (b >= 0, a^2 < 3 w^2 b) is kept by the
    parameterisation b = e^s, a = sqrt(3 w^2 b) tanh(t).  The result is re-solved with
    :func:`identification.solve_static` for the reported RMS.
    """
    from scipy.optimize import least_squares

    test.check_dofs(model.dofs)
    if len(test.measured_dofs) != 1 or test.n_load_directions() != 1:
        raise ValueError("fit_static_monotone_cascade needs a test with one measured DOF and one load direction, "
                         f"got {list(test.measured_dofs)} and {test.n_load_directions()} direction(s)")
    reference = fit_static_dominant_mode(model, test, threshold=threshold, structure=structure)
    structure = reference.structure
    if structure.dominant not in structure.free_cubic:
        structure = dominant_mode_structure(model, test, threshold)
    lin = model.linear()
    d = structure.dominant
    others = [r for r in structure.driven if r != d]
    forces = test.force_matrix(lin.dofs)
    phi = np.asarray(lin.phi)
    w2 = np.asarray(lin.omega) ** 2
    rows = [lin.dof_index(m) for m in test.measured_dofs]
    row = rows[0]
    x = test.displacement_matrix()[:, 0]
    k = int(np.argmax(np.abs(forces).sum(axis=1)))
    modal = forces @ phi  # (n, l)
    mult = np.linspace(0.0, monotone_factor, n_check)[1:]
    check = mult[:, None] * (forces[k] @ phi)[None, :]
    floor = np.zeros(mult.size)  # least tip increment per check step (set below beyond the test)
    sign = np.sign(np.sum(x))
    scale_q = np.max(np.abs(modal[:, d])) / w2[d]

    def coeffs(p):
        b = np.exp(p[0]) * w2[d] / scale_q**2
        a = np.sqrt(3 * w2[d] * b) * np.tanh(p[1])
        shape = p[2:].reshape(len(others), 2) * w2[others][:, None] / np.array([scale_q, scale_q**2])
        return a, b, shape

    def equilibrium(p, g):
        a, b, shape = coeffs(p)
        q1 = g[:, d] / w2[d]
        for _ in range(60):
            r = w2[d] * q1 + a * q1**2 + b * q1**3 - g[:, d]
            q1 = q1 - r / (w2[d] + 2 * a * q1 + 3 * b * q1**2)
        q = g / w2[None, :]
        q[:, d] = q1
        dq1 = 1.0 / (w2[d] + 2 * a * q1 + 3 * b * q1**2)
        for i, r_ in enumerate(others):
            q[:, r_] = (g[:, r_] - shape[i, 0] * q1**2 - shape[i, 1] * q1**3) / w2[r_]
        return q, q1, dq1, shape

    def residuals(p, weight):
        q, _, _, _ = equilibrium(p, modal)
        data = q @ phi[row] - x
        yc = equilibrium(p, check)[0] @ phi[row]
        lin_step = abs(check[0] / w2) @ np.abs(phi[row])  # scale of one step of the check grid
        bad = np.minimum((sign * np.diff(np.concatenate([[0.0], yc])) - floor) / lin_step, 0.0)
        return np.concatenate([data, weight * abs(x).max() * bad])

    # Start from the best dominant-mode-only fit (shape terms zero: monotone up to far beyond the test
    # when the dominant mode hardens moderately), then free the shape terms with the penalty on.
    n_shape = 2 * len(others)
    best = None
    for p0 in ([np.log(1e-2), 0.0], [np.log(1e-1), 0.5], [np.log(1.0), 0.9], [np.log(1e-3), -0.5]):
        r = least_squares(lambda p: residuals(np.concatenate([p, np.zeros(n_shape)]), weight), p0)
        if best is None or r.cost < best.cost:
            best = r
    start = np.concatenate([best.x, np.zeros(n_shape)])
    if extrapolate_like_dominant:
        # beyond the test the tip may not stiffen faster than the dominant-mode-only hardening fit: the
        # shape terms explain the tested curve, the extrapolation stays with the plain hardening law
        y_ref = sign * (equilibrium(start, check)[0] @ phi[row])
        floor = np.where(mult > 1.0 + 1e-12, np.diff(np.concatenate([[0.0], y_ref])), 0.0)
    best = least_squares(lambda p: residuals(p, weight), start)
    a, b, shape = coeffs(best.x)
    l = lin.n_modes
    qa = np.zeros((l, poly.n_quadratic(l)))
    cb = np.zeros((l, poly.n_cubic(l)))
    kq, kc = _monomial_position(l, (d, d)), _monomial_position(l, (d, d, d))
    qa[d, kq], cb[d, kc] = a, b
    names = {f"a[{d + 1}](q{d + 1}*q{d + 1})": float(a), f"b[{d + 1}](q{d + 1}*q{d + 1}*q{d + 1})": float(b)}
    for i, r_ in enumerate(others):
        qa[r_, kq], cb[r_, kc] = shape[i]
        names[f"a[{r_ + 1}](q{d + 1}*q{d + 1})"] = float(shape[i, 0])
        names[f"b[{r_ + 1}](q{d + 1}*q{d + 1}*q{d + 1})"] = float(shape[i, 1])
    meta = dict(reference.model.meta)
    meta["static_structure"] = {"kind": "dominant-mode cascade, monotone output-error fit",
                                "dominant_mode": d + 1, "driven_modes": [r + 1 for r in structure.driven],
                                "free": list(names), "monotone_up_to_load_factor": float(monotone_factor),
                                "dominant_mode_monotone": True}
    full = rom.ModalROM(lin.omega, lin.zeta, lin.phi, lin.dofs, qa, cb, meta=meta)
    q = np.asarray(solve_static(full, forces))
    pred = q @ phi[rows].T
    rms = float(np.sqrt(np.mean((pred - test.displacement_matrix()) ** 2)))
    full = full.with_meta(validity=validity_range(full, q=q, forces=forces, label=test.label or "static test"))
    # the unconstrained fit of the same coefficients, for the report (its tip turns over where it does)
    unconstrained = dict(reference.coefficients, rms_mm=reference.rms * 1e3)
    n = len(names)
    fit = dataclasses.replace(
        reference.fit, model=full, method="output-error, monotone penalty", rms=rms,
        rms_per_dof={dof: float(np.sqrt(np.mean((pred[:, i] - test.displacement_matrix()[:, i]) ** 2)))
                     for i, dof in enumerate(test.measured_dofs)},
        predicted=pred, q=q, names=tuple(names), theta=np.array(list(names.values())),
        standard_errors=np.full(n, np.nan), covariance=np.full((n, n), np.nan),
        solver={"result": "scipy least_squares (trf)", "status": int(best.status), "nfev": int(best.nfev),
                "penalty_cost": float(0.5 * np.sum(residuals(best.x, weight)[x.size:] ** 2))})
    return StructuredFit(full, fit, rms, structure, dominant_mode_is_monotone(full, structure), None, names,
                         unconstrained=unconstrained)
