"""Quadratic and cubic modal stiffness from a static test (seed 000 eqs. 13-19, seed 001 eqs. 8-11).

Static equilibrium of the ROM, per load step i:

    omega^2 q_i + gamma(q_i; a, b) = phi^T F_i,      y_i = phi q_i.

Two estimators, both with omega and phi fixed from the modal test:

* :func:`fit_static_direct` -- the papers' form: q_i = phi_m^+ x_i from the
  measured displacements, then gamma(q_i) = phi^T F_i - omega^2 q_i is *linear*
  in (a, b): one (regularised) linear least-squares solve.
* :func:`fit_static_output_error` -- predict the displacements by solving the
  equilibrium (Newton, differentiated by the implicit function theorem, never
  by unrolling) and minimise the weighted displacement misfit by
  Levenberg-Marquardt (the package's one, identification._least_squares, by
  default; ``optimizer="optimistix"`` for ``optimistix.LevenbergMarquardt``).

Coefficients are fitted in scaled form theta~ so that theta~ = 1 means "this
term alone gives a modal force as large as the linear one at the test's
amplitude" (q_scale_r = max_i |phi_r^T F_i| / omega_r^2).  The regularisation
lambda * ||theta~||^2 is a zero-mean prior in those units.  The optional
conservative parameterisation fits the cubic/quartic potential of
:meth:`rom.ModalROM.from_potential` instead of the general (a, b).
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, field
from typing import Optional, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt
import optimistix as optx
from jax.core import Tracer

import integrators
import rom
from rom import _polynomial as poly
from rom._validity import validity_range

from ._least_squares import levenberg_marquardt, residuals_and_jacobian
from ._static_test import StaticTest

_TERMS = ("quadratic", "cubic")


# ----------------------------------------------------------------------------- equilibrium solve
def _residual(q, omega, a, b, p):
    r = omega**2 * q - p
    if a is not None:
        r = r + a @ poly.monomials(q, 2)
    if b is not None:
        r = r + b @ poly.monomials(q, 3)
    return r


def _tangent(q, omega, a, b):
    jac = jnp.diag(omega**2)
    if a is not None:
        jac = jac + a @ poly.monomial_jacobian(q, 2)
    if b is not None:
        jac = jac + b @ poly.monomial_jacobian(q, 3)
    return jac


_HALVINGS = tuple(2.0 ** -np.arange(12))  # damping: step lengths 1, 1/2, ... so ||R|| never grows


def _residual_of_loads(q, coefficients):
    omega, a, b, p = coefficients
    return _residual(q, omega, a, b, p)


def _residual_and_tangent(q, coefficients):
    omega, a, b, p = coefficients
    return _residual(q, omega, a, b, p), _tangent(q, omega, a, b)


def _newton_one(omega, a, b, p, q0, tol, max_iterations):
    """Damped Newton for one load (integrators.newton_root, max-norm, backtracking): (q, iterations).

    q is differentiable in (omega, a, b, p) by the implicit-function theorem:
    R(q*, theta) = 0  =>  dq* = -(dR/dq)^{-1} (dR/dtheta . dtheta); the guess q0 gets no derivative."""
    scale = jnp.max(jnp.abs(p)) + jnp.max(omega**2 * jnp.abs(q0)) + 1e-300
    sol = integrators.newton_root(_residual_of_loads, q0, (omega, a, b, p), tol=tol * scale,
                                  max_steps=max_iterations, residual_and_jacobian=_residual_and_tangent,
                                  norm="max", step_lengths=_HALVINGS)
    return sol.value, sol.iterations


def _continuation(omega, a, b, p, tol, max_iterations, steps):
    """Newton along the load path p * k / steps (k = 1..steps), each step warm-started.

    The path is walked on frozen coefficients; only the last solve, warm-started at the path's end,
    sees the live ones, so the implicit-function derivative is formed once, not once per step."""
    frozen = jax.lax.stop_gradient((omega, a, b, p))

    def step(carry, frac):
        q, its = carry
        om, aa, bb, pp = frozen
        pk = frac * pp
        q0 = jnp.where(frac == 1.0 / steps, pk / om**2, q * frac / (frac - 1.0 / steps))
        q_new, it = _newton_one(om, aa, bb, pk, q0, tol, max_iterations)
        return (q_new, its + it.astype(p.dtype)), None

    fracs = jnp.arange(1, steps + 1, dtype=p.dtype) / steps
    (q, its), _ = jax.lax.scan(step, (jnp.zeros_like(p), jnp.zeros((), p.dtype)), fracs)
    q, it = _newton_one(omega, a, b, p, q, tol, max_iterations)
    return q, its + it.astype(p.dtype)


def _solver(tol=1e-12, max_iterations=60, steps=4):
    """q*(omega, a, b, p; q0), (q, iterations): ``steps == 1``: damped Newton from the guess q0 (a warm
    start); ``steps > 1``: load continuation from zero (q0 unused)."""

    def solve(omega, a, b, p, q0):
        if steps == 1:
            q, it = _newton_one(omega, a, b, p, q0, tol, max_iterations)
            return q, it.astype(p.dtype)
        return _continuation(omega, a, b, p, tol, max_iterations, steps)

    return solve


def _unrolled_solve(omega, a, b, p, iterations):
    """Plain Newton with a fixed iteration count from q = p / omega^2, differentiated by unrolling
    (only to verify the implicit derivative on small cases)."""

    def body(_, q):
        return q - jnp.linalg.solve(_tangent(q, omega, a, b), _residual(q, omega, a, b, p))

    return jax.lax.fori_loop(0, iterations, body, p / omega**2)


def _filled(model: rom.ModalROM):
    """(omega, a, b) of ``model`` with a missing quadratic/cubic block as zeros: the jitted solves below take
    arrays only, so one compilation serves every model of a size (a None block, or the static ``dofs`` /
    ``meta_json`` of a ModalROM argument, would compile them again per model).  The zeros change nothing:
    they add exact zeros to the residual and the tangent."""
    l = model.n_modes
    dtype = model.omega.dtype
    a = np.zeros((l, poly.n_quadratic(l)), dtype) if model.quadratic is None else model.quadratic
    b = np.zeros((l, poly.n_cubic(l)), dtype) if model.cubic is None else model.cubic
    out = (model.omega, a, b)
    # untraced, all as host arrays: the jitted solves' cache key must not depend on whether a model holds NumPy or
    # device arrays (a NumPy zero block beside device arrays compiled the solve again in a full test run)
    return out if _traced(out) else (np.asarray(model.omega), np.asarray(a), np.asarray(b))


def _load_bucket(n: int) -> int:
    """Padded number of loads of one equilibrium solve: the next power of two, at least 128 (few sizes, few
    compilations: the static stage's 10-81-load solves of a model size share one; the padded lanes are cheap
    and independent of the real ones)."""
    return max(128, 1 << max(int(n) - 1, 0).bit_length())


def _traced(*xs) -> bool:
    return any(isinstance(x, Tracer) for x in jax.tree_util.tree_leaves(xs))


def _padded(p):
    """p (n, l) padded to :func:`_load_bucket` rows by repeating its last row (a load already solved: the
    padded lanes converge with the real ones and are dropped), in NumPy (a jnp pad or slice would compile
    per size op by op).  Callers pad only when nothing is traced (solve_static inside a user's jit, vmap or
    grad: the outer trace compiles once anyway and would pay for the lanes)."""
    p = np.asarray(p)
    n = p.shape[0]
    extra = _load_bucket(n) - n
    return p if extra == 0 else np.concatenate([p, np.broadcast_to(p[-1:], (extra, p.shape[1]))])


@eqx.filter_jit
def _equilibria_arrays(omega, a, b, p, implicit=True, unrolled_iterations=30):
    if implicit:
        return jax.vmap(_solver(), in_axes=(None, None, None, 0, 0))(omega, a, b, p, p)
    q = jax.vmap(lambda pi: _unrolled_solve(omega, a, b, pi, unrolled_iterations))(p)
    return q, jnp.full(p.shape[0], unrolled_iterations)


def _equilibria(model: rom.ModalROM, modal_loads, implicit=True, unrolled_iterations=30):
    """(q, iterations) per row of ``modal_loads``: outside a trace the loads are padded to a bucket size,
    solved and cut back (NumPy, see :func:`_padded`)."""
    coefficients = _filled(model)
    if _traced(coefficients, modal_loads):
        return _equilibria_arrays(*coefficients, jnp.atleast_2d(modal_loads), implicit, unrolled_iterations)
    p = np.atleast_2d(np.asarray(modal_loads))
    q, its = _equilibria_arrays(*coefficients, _padded(p), implicit, unrolled_iterations)
    n = p.shape[0]
    return jnp.asarray(np.asarray(q)[:n]), jnp.asarray(np.asarray(its)[:n])


def solve_static(model: rom.ModalROM, forces, *, implicit: bool = True, unrolled_iterations: int = 30,
                 throw: bool = True, return_info: bool = False, rtol: float = 1e-8):
    """Static equilibria omega^2 q + gamma(q) = phi^T f of ``model`` for forces (n_steps, n_dof) or (n_dof,), N.

    Returns q (n_steps, l) (or (l,) for one load).  The solve is Newton with load
    continuation; its derivative (jax.jvp / jax.grad through ``model`` and
    ``forces``) comes from the implicit function theorem.  ``implicit=False``
    differentiates a fixed number of plain Newton iterations instead (for
    checks only).  With ``throw`` (default), unconverged loads raise
    ``RuntimeError`` naming the step, the iterations and the residual (only
    when called outside jit).  ``return_info`` adds a dict with ``converged``,
    ``residual`` (relative) and ``iterations`` per load.
    """
    forces = jnp.asarray(forces, model.omega.dtype)
    if forces.ndim not in (1, 2) or forces.shape[-1] != model.n_dofs:
        raise ValueError(f"forces must have shape (n_steps, {model.n_dofs}) or ({model.n_dofs},) "
                         f"(one column per model DOF {list(model.dofs)}), got {forces.shape}")
    single = forces.ndim == 1
    p = model.modal_load(jnp.atleast_2d(forces))
    q, its = _equilibria(model, p, implicit, unrolled_iterations)
    rel = _relative_residual_jit(model, q, p)
    converged = rel <= rtol
    if throw and not isinstance(rel, Tracer):
        bad = np.flatnonzero(~np.asarray(converged))
        if bad.size:
            i = int(bad[0])
            raise RuntimeError(
                f"static equilibrium did not converge for {bad.size} of {p.shape[0]} load(s); first: step {i}, "
                f"{int(its[i])} Newton iterations, relative residual {float(rel[i]):.3g} (> {rtol:g}); the load may "
                "exceed a limit point of the polynomial ROM"
            )
    out = q[0] if single else q
    if return_info:
        info = {"converged": converged, "residual": rel, "iterations": its}
        return out, info
    return out


def _relative_residual_of(omega, a, b, q, p):
    r = jax.vmap(lambda qi, pi: _residual(qi, omega, a, b, pi))(q, p)
    scale = jnp.max(jnp.abs(p), axis=-1) + jnp.max(omega**2 * jnp.abs(q), axis=-1) + 1e-300
    return jnp.max(jnp.abs(r), axis=-1) / scale


_relative_residual_of_jit = eqx.filter_jit(_relative_residual_of)


def _relative_residual_jit(model, q, p):
    """Largest force residual / force scale per load (jitted on arrays, padded as :func:`_equilibria`)."""
    coefficients = _filled(model)
    if _traced(coefficients, q, p):
        return _relative_residual_of_jit(*coefficients, q, p)
    n = p.shape[0]
    return jnp.asarray(np.asarray(_relative_residual_of_jit(*coefficients, _padded(q), _padded(p)))[:n])


def static_misfit(model: rom.ModalROM, test: StaticTest, sigma=None):
    """0.5 * sum(((y_model - y_test) / sigma)^2) over the measured DOFs and load steps.

    Differentiable in every array of ``model`` (implicitly through the
    equilibrium solve), e.g. ``jax.grad(static_misfit)(model, test)``.
    ``sigma``: measurement standard deviation (m), scalar or per measured DOF
    (default 1 m, i.e. the plain squared error in m^2).
    """
    test.check_dofs(model.dofs)
    forces = jnp.asarray(test.force_matrix(model.dofs))
    q, _ = _equilibria(model, model.modal_load(forces))
    rows = np.array([model.dof_index(d) for d in test.measured_dofs])
    y = q @ model.phi[rows].T
    sig = 1.0 if sigma is None else jnp.asarray(sigma)
    return 0.5 * jnp.sum(((y - jnp.asarray(test.displacement_matrix())) / sig) ** 2)


# ----------------------------------------------------------------------------- parameterisation
@dataclass(frozen=True)
class _Parameterisation:
    """theta~ (scaled, fitted) -> (a, b) of the general form, a linear map: [a.ravel(); b.ravel()] = M theta~."""

    l: int
    terms: tuple[str, ...]
    conservative: bool
    map_a: Optional[np.ndarray]  # (l * nq, n_theta)
    map_b: Optional[np.ndarray]  # (l * nc, n_theta)
    names: tuple[str, ...]
    physical_scale: np.ndarray  # theta_physical = physical_scale * theta~

    @property
    def size(self) -> int:
        return len(self.names)

    def coefficients(self, theta):
        a = None if self.map_a is None else (jnp.asarray(self.map_a) @ theta).reshape(self.l, poly.n_quadratic(self.l))
        b = None if self.map_b is None else (jnp.asarray(self.map_b) @ theta).reshape(self.l, poly.n_cubic(self.l))
        return a, b


def _mono_name(idx) -> str:
    return "*".join(f"q{int(j) + 1}" for j in idx)


def _parameterisation(omega, q_scale, terms, conservative) -> _Parameterisation:
    l = omega.size
    f_scale = omega**2 * q_scale  # modal force of the linear term at the test amplitude
    names, phys = [], []
    n_total = 0
    specs = []
    for term in terms:
        deg = 2 if term == "quadratic" else 3
        if conservative:
            pot = poly.monomial_indices(l, deg + 1)
            energy = np.array([np.max(f_scale[list(s)] * q_scale[list(s)]) for s in pot])
            scale = energy / np.array([np.prod(q_scale[list(s)]) for s in pot])
            force_map = poly.potential_to_force_map(l, deg + 1).reshape(l * poly.monomial_indices(l, deg).shape[0], -1)
            block = force_map * scale[None, :]
            letter = "c" if deg == 2 else "d"
            nm = [f"{letter}({_mono_name(s)})" for s in pot]
        else:
            mono = poly.monomial_indices(l, deg)
            mono_scale = np.array([np.prod(q_scale[list(s)]) for s in mono])
            scale = (f_scale[:, None] / mono_scale[None, :]).ravel()
            block = np.diag(scale)
            letter = "a" if deg == 2 else "b"
            nm = [f"{letter}[{r + 1}]({_mono_name(s)})" for r in range(l) for s in mono]
        specs.append((deg, block))
        names += nm
        phys.append(scale)
        n_total += block.shape[1]
    offset = 0
    map_a = map_b = None
    for deg, block in specs:
        full = np.zeros((block.shape[0], n_total))
        full[:, offset:offset + block.shape[1]] = block
        offset += block.shape[1]
        if deg == 2:
            map_a = full
        else:
            map_b = full
    return _Parameterisation(l, tuple(terms), bool(conservative), map_a, map_b, tuple(names),
                             np.concatenate(phys) if phys else np.zeros(0))


# ----------------------------------------------------------------------------- result
@dataclass
class StaticFit:
    """Result of a static identification.

    Attributes:
        model: the identified nonlinear ROM (meta records the fit and ``meta["validity"]``).
        method: "direct" or "output-error".
        rms: RMS displacement error over all measured DOFs and load steps (m), re-predicted by
            solving the identified ROM's equilibrium (for both methods).
        rms_per_dof: dof -> RMS error (m).  ``rms_linear``: the same for ``model.linear()``.
        predicted: (n_steps, n_measured) displacements of the identified ROM (m).
        q: (n_steps, l) its modal coordinates.
        names, theta: fitted coefficients (physical units) and their names.
        standard_errors: 1-sigma of ``theta`` from the Gauss-Newton covariance (NaN where undefined).
        identifiability: dict (n_data, n_params, rank, singular_values, condition_number,
            determined: per-coefficient bool, n_load_directions, n_measured, regularisation, ...).
        warnings: identifiability and solver warnings (also emitted with ``warnings.warn``).
        solver: dict (result, steps) of the optimiser (output error) or the LS solve (direct).
    """

    model: rom.ModalROM
    method: str
    rms: float
    rms_per_dof: dict
    rms_linear: float
    predicted: np.ndarray
    q: np.ndarray
    names: tuple
    theta: np.ndarray
    standard_errors: np.ndarray
    covariance: np.ndarray
    identifiability: dict
    test: StaticTest
    warnings: list = field(default_factory=list)
    solver: dict = field(default_factory=dict)

    @property
    def report(self) -> str:
        idf = self.identifiability
        lines = [
            f"static identification ({self.method}{', conservative' if idf.get('conservative') else ''}): "
            f"{self.model.n_modes} mode(s), terms {', '.join(idf['terms']) or 'none'}",
            f"  test: {idf['n_steps']} load step(s), {idf['n_measured']} measured DOF(s), "
            f"{idf['n_load_directions']} independent load direction(s){' -- ' + self.test.label if self.test.label else ''}",
            f"  RMS displacement error {self.rms * 1e3:.4g} mm (linear ROM {self.rms_linear * 1e3:.4g} mm)",
            f"  data {idf['n_data']}, coefficients {idf['n_params']}, rank {idf['rank']}, "
            f"condition number {idf['condition_number']:.3g}, regularisation {idf['regularisation']:g}",
            f"  determined coefficients: {int(np.sum(idf['determined']))} of {idf['n_params']}",
        ]
        order = np.argsort(-np.abs(self.theta / np.where(self.standard_errors > 0, self.standard_errors, np.inf)))
        shown = [i for i in order if idf["determined"][i]][:8]
        for i in shown:
            se = self.standard_errors[i]
            lines.append(f"    {self.names[i]:>22s} = {self.theta[i]: .6g}  +- {se:.3g}")
        for w in self.warnings:
            lines.append(f"  WARNING: {w}")
        return "\n".join(lines)

    def __str__(self) -> str:  # pragma: no cover - convenience
        return self.report


# ----------------------------------------------------------------------------- shared set-up
def _prepare(model, test, modes, terms, conservative):
    if not isinstance(model, rom.ModalROM):
        raise TypeError(f"model must be a rom.ModalROM (linear part from the modal test), got {type(model).__name__}")
    if not isinstance(test, StaticTest):
        raise TypeError(f"test must be an identification.StaticTest, got {type(test).__name__}")
    if isinstance(terms, str):
        terms = (terms,)
    terms = tuple(terms)
    bad = [t for t in terms if t not in _TERMS]
    if bad or len(set(terms)) != len(terms):
        raise ValueError(f"terms must be a subset of {_TERMS} without repeats, got {terms}")
    terms = tuple(t for t in _TERMS if t in terms)
    test.check_dofs(model.dofs)
    lin = model.linear()
    if modes is not None:
        modes = [int(m) for m in modes]
        if not modes or len(set(modes)) != len(modes) or min(modes) < 0 or max(modes) >= model.n_modes:
            raise ValueError(f"modes must be distinct 0-based mode indices in 0..{model.n_modes - 1}, got {modes}")
        lin = rom.ModalROM(lin.omega[np.array(modes)], lin.zeta[np.array(modes)], lin.phi[:, np.array(modes)],
                           lin.dofs, meta=lin.meta)
    forces = test.force_matrix(lin.dofs)
    omega = np.asarray(lin.omega)
    p = forces @ np.asarray(lin.phi)
    q_scale = np.max(np.abs(p), axis=0) / omega**2
    top = np.max(q_scale) if q_scale.size else 0.0
    if top <= 0:
        raise ValueError("the static test loads excite none of the model's modes (phi^T F = 0 for every step)")
    # A mode the loads do not reach directly moves only through couplings: give it a small scale.
    q_scale = np.where(q_scale > 1e-6 * top, q_scale, 1e-2 * top)
    par = _parameterisation(omega, q_scale, terms, conservative)
    rows = np.array([lin.dof_index(d) for d in test.measured_dofs])
    return lin, forces, p, q_scale, par, rows


def _kept(model, modes):
    """0-based indices (into the input model) of the modes the identified ROM keeps."""
    return list(range(model.n_modes)) if modes is None else [int(m) for m in modes]


def _regularisation_vector(regularisation, n):
    lam = np.asarray(regularisation, dtype=float)
    if lam.ndim == 0:
        lam = np.full(n, float(lam))
    if lam.shape != (n,) or not np.all(np.isfinite(lam)) or np.any(lam < 0):
        raise ValueError(f"regularisation must be a scalar >= 0 or an array of {n} values >= 0 (one per coefficient)")
    return lam


def _sigma_matrix(sigma, test):
    n_m = len(test.measured_dofs)
    y = test.displacement_matrix()
    if sigma is None:
        # relative misfit: each DOF normalised by its largest measured displacement
        s = np.max(np.abs(y), axis=0)
        s = np.where(s > 0, s, 1.0)
        return np.broadcast_to(s, y.shape).copy(), False
    s = np.asarray(sigma, dtype=float)
    if s.ndim == 0:
        s = np.full(n_m, float(s))
    if isinstance(sigma, dict):
        s = np.array([float(sigma[d]) for d in test.measured_dofs])
    try:
        s = np.broadcast_to(s, y.shape).copy()
    except ValueError:
        raise ValueError(f"sigma must be a scalar, one value per measured DOF ({n_m}) or shape {y.shape}, "
                         f"got shape {np.shape(s)}") from None  # s = np.asarray(sigma): a dict always broadcasts
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError("sigma (measurement standard deviation, m) must be finite and > 0")
    return s, True


def _check_counts(n_data, n_params, lam, method):
    if n_params == 0:
        raise ValueError("nothing to fit: terms is empty")
    if n_data < n_params and not np.all(lam > 0):
        raise ValueError(
            f"the static test has {n_data} data (load steps x measured DOFs) but {n_params} unknown "
            f"coefficients ({method}); the fit is underdetermined and would be arbitrary. Pass "
            "regularisation=... (> 0, a prior toward zero), fewer modes (modes=...), fewer terms, "
            "conservative=True, or a test with more load steps / load directions / measured DOFs"
        )


def _identifiability(jac, lam, par, test, n_data, method, extra=None):
    """Singular values of the scaled data Jacobian, null-space participation of each coefficient."""
    jac = np.asarray(jac)
    s, v = (np.linalg.svd(jac, full_matrices=True)[1:]) if jac.size else (np.zeros(0), np.eye(par.size))
    smax = s[0] if s.size else 0.0
    tol = max(jac.shape) * np.finfo(float).eps * smax * 1e3
    rank = int(np.sum(s > tol))
    null = v[rank:].T  # (n_params, n_null)
    participation = np.linalg.norm(null, axis=1) if null.size else np.zeros(par.size)
    determined = participation < 0.1
    cond = float(smax / s[rank - 1]) if rank else float("inf")
    info = {
        "method": method,
        "terms": list(par.terms),
        "conservative": par.conservative,
        "n_steps": test.n_steps,
        "n_measured": len(test.measured_dofs),
        "n_load_directions": test.n_load_directions(),
        "n_data": int(n_data),
        "n_params": par.size,
        "rank": rank,
        "singular_values": s.tolist(),
        "condition_number": cond,
        "determined": determined.tolist(),
        "null_space_participation": participation.tolist(),
        "regularisation": float(np.max(lam)) if lam.size else 0.0,
    }
    if extra:
        info.update(extra)
    msgs = []
    if rank < par.size:
        fixed = "set by the regularisation toward zero" if np.all(lam > 0) else "arbitrary (minimum-norm choice)"
        msgs.append(
            f"the static test determines only {rank} of {par.size} coefficient combinations "
            f"({info['n_measured']} measured DOF(s), {info['n_load_directions']} independent load direction(s), "
            f"{info['n_steps']} load steps); {int(np.sum(~determined))} coefficient(s) are not determined by the data "
            f"and are {fixed}. Use a test with more load directions / measured DOFs, or fewer modes/terms"
        )
    elif cond > 1e8:
        msgs.append(f"the coefficients are poorly conditioned (condition number {cond:.3g}); standard errors are large")
    return info, determined, msgs


def _covariance(jac, lam, rss, n_data, absolute_sigma):
    jac = np.asarray(jac)
    h = jac.T @ jac + np.diag(lam)
    h_inv = np.linalg.pinv(h, rcond=1e-14, hermitian=True)
    if absolute_sigma:
        s2 = 1.0
    else:
        dof_eff = n_data - float(np.trace(jac @ h_inv @ jac.T))
        s2 = rss / dof_eff if dof_eff > 0.5 else np.nan
    return s2 * h_inv


def _finish(method, lin, par, theta_s, cov_s, test, forces, rows, lam, ident, msgs, solver, extra_meta):
    a, b = par.coefficients(jnp.asarray(theta_s))
    meta = lin.meta
    model = rom.ModalROM(lin.omega, lin.zeta, lin.phi, lin.dofs, a, b, meta=meta)
    q, info = solve_static(model, forces, throw=False, return_info=True)
    conv = np.asarray(info["converged"])
    if not np.all(conv):
        bad = np.flatnonzero(~conv)
        msgs.append(f"the identified ROM has no converged static equilibrium at load step(s) {bad.tolist()} "
                    f"(relative residual up to {float(np.max(np.asarray(info['residual'])[bad])):.3g})")
    q = np.asarray(q)
    y_all = q @ np.asarray(lin.phi).T
    pred = y_all[:, rows]
    meas = test.displacement_matrix()
    err = pred - meas
    y_lin = (forces @ np.asarray(lin.phi) / np.asarray(lin.omega) ** 2) @ np.asarray(lin.phi)[rows].T
    rms = float(np.sqrt(np.mean(err**2)))
    rms_lin = float(np.sqrt(np.mean((y_lin - meas) ** 2)))
    per_dof = {d: float(np.sqrt(np.mean(err[:, j] ** 2))) for j, d in enumerate(test.measured_dofs)}
    theta = np.asarray(theta_s) * par.physical_scale
    se = np.sqrt(np.clip(np.diag(cov_s), 0, None)) * par.physical_scale
    se = np.where(np.isfinite(np.diag(cov_s)), se, np.nan)
    cov = cov_s * np.outer(par.physical_scale, par.physical_scale)
    validity = validity_range(model, q=q, forces=forces, label=test.label or "static test")
    record = {
        "method": method,
        "terms": list(par.terms),
        "parameterisation": "potential" if par.conservative else "general",
        "rms_m": rms,
        "rms_linear_m": rms_lin,
        "n_steps": test.n_steps,
        "measured_dofs": list(test.measured_dofs),
        "load_dofs": list(test.load_dofs),
        "regularisation": ident["regularisation"],
        "rank": ident["rank"],
        "n_params": ident["n_params"],
        "source": test.label or "static test",
    }
    record.update(extra_meta)
    ident_meta = dict(meta.get("identification") or {})
    ident_meta["static"] = record
    model = model.with_meta(identification=ident_meta, validity=validity,
                            **({"parameterisation": "potential"} if par.conservative else {}))
    for m in msgs:
        warnings.warn(m, UserWarning, stacklevel=3)
    return StaticFit(model, method, rms, per_dof, rms_lin, pred, q, par.names, theta, se, cov, ident, test,
                     msgs, solver)


# ----------------------------------------------------------------------------- estimators
def fit_static_direct(model: rom.ModalROM, test: StaticTest, *, terms: Sequence[str] = _TERMS,
                      modes: Optional[Sequence[int]] = None, regularisation: npt.ArrayLike = 0.0,
                      conservative: bool = False) -> StaticFit:
    """The papers' direct estimator (seed 000 eqs. 13-15).

    q_i = phi_m^+ x_i (pseudo-inverse over the measured DOFs), then
    gamma(q_i) = phi^T F_i - omega^2 q_i is solved for the coefficients by
    linear least squares (rows scaled by the linear modal force at the test
    amplitude, ridge ``regularisation`` on the scaled coefficients).  With fewer
    measured DOFs than modes, q_i is only the minimum-norm guess and a warning
    says so -- prefer :func:`fit_static_output_error` then.
    ``modes``: 0-based indices of the modes of ``model`` to keep (default all).
    """
    lin, forces, p, q_scale, par, rows = _prepare(model, test, modes, terms, conservative)
    lam = _regularisation_vector(regularisation, par.size)
    n_data = test.n_steps * len(rows)
    _check_counts(n_data, par.size, lam, "direct form")
    msgs = []
    phi = np.asarray(lin.phi)
    phi_m = phi[rows]
    if np.linalg.matrix_rank(phi_m) < lin.n_modes:
        msgs.append(
            f"q = phi^+ x is not unique: the {len(rows)} measured DOF(s) cannot separate {lin.n_modes} modes "
            "(rank of phi at the measured DOFs is "
            f"{np.linalg.matrix_rank(phi_m)}); the direct form uses the minimum-norm modal coordinates. "
            "Prefer method='output-error'"
        )
    x = test.displacement_matrix()
    q = x @ np.linalg.pinv(phi_m).T
    omega = np.asarray(lin.omega)
    g = p - omega**2 * q
    f_scale = omega**2 * q_scale

    def gamma_of_theta(theta, qi):
        a, b = par.coefficients(theta)
        return _residual(jnp.asarray(qi), jnp.zeros(lin.n_modes), a, b, jnp.zeros(lin.n_modes))

    # gamma is linear in theta: its Jacobian is the design matrix (exact)
    design = jax.vmap(lambda qi: jax.jacfwd(gamma_of_theta)(jnp.zeros(par.size), qi))(jnp.asarray(q))
    design = np.asarray(design) / f_scale[None, :, None]
    design = design.reshape(-1, par.size)
    rhs = (g / f_scale[None, :]).ravel()
    aug = np.vstack([design, np.diag(np.sqrt(lam))])
    u, s, vt = np.linalg.svd(aug, full_matrices=False)
    rhs_aug = np.concatenate([rhs, np.zeros(par.size)])
    tol = max(aug.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0) * 1e3
    inv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)
    theta_s = vt.T @ (inv * (u.T @ rhs_aug))
    ident, determined, more = _identifiability(design, lam, par, test, n_data, "direct")
    msgs += more
    rss = float(np.sum((design @ theta_s - rhs) ** 2))
    cov_s = _covariance(design, lam, rss, design.shape[0], absolute_sigma=False)
    return _finish("direct", lin, par, theta_s, cov_s, test, forces, rows, lam, ident, msgs,
                   {"result": "successful", "steps": 1, "force_residual_rms": float(np.sqrt(rss / rhs.size))},
                   {"q_scale": q_scale.tolist(), "modes": _kept(model, modes)})


class _OEArgs(eqx.Module):
    """Everything the output-error residual needs, as arrays, so one compiled LM serves every fit of a shape."""

    omega: jax.Array
    map_a: Optional[jax.Array]
    map_b: Optional[jax.Array]
    modal_loads: jax.Array
    phi_measured: jax.Array
    measured: jax.Array
    weights: jax.Array
    sqrt_regularisation: jax.Array


def _jnp_or_none(x):
    return None if x is None else jnp.asarray(x)


def _oe_data_residual(theta, args: _OEArgs, q0=None):
    """Weighted displacement residual; with a warm start q0 (n_steps, l) Newton starts there (one continuation
    step), without it the equilibria are found by load continuation from zero.  Aux: (q, relative residual)."""
    l = args.omega.shape[0]
    a = None if args.map_a is None else (args.map_a @ theta).reshape(l, -1)
    b = None if args.map_b is None else (args.map_b @ theta).reshape(l, -1)
    solve = _solver() if q0 is None else _solver(steps=1)
    start = args.modal_loads if q0 is None else q0
    q, _ = jax.vmap(solve, in_axes=(None, None, None, 0, 0))(args.omega, a, b, args.modal_loads, start)
    r = jax.vmap(lambda qi, pi: _residual(qi, args.omega, a, b, pi))(q, args.modal_loads)
    scale = jnp.max(jnp.abs(args.modal_loads), axis=-1) + jnp.max(args.omega**2 * jnp.abs(q), axis=-1) + 1e-300
    rel = jnp.max(jnp.abs(r), axis=-1) / scale
    return ((q @ args.phi_measured.T - args.measured) * args.weights).ravel(), (q, rel)


def _oe_residual(theta, args: _OEArgs):
    return jnp.concatenate([_oe_data_residual(theta, args)[0], args.sqrt_regularisation * theta])


_EQUILIBRIUM_TOL = 1e-8  # largest relative force residual of an equilibrium the fit accepts


def _oe_lm_residual(theta, args: _OEArgs):
    """[data residual; sqrt(lambda) theta] for the LM; inf where an equilibrium did not converge.

    Every evaluation finds the equilibria by load continuation from zero, so
    the fit always follows the branch that starts at the unloaded state (a warm
    start from the previous iterate can jump to another root of the
    polynomial); a trial whose equilibria do not converge is a rejected step."""
    data, (_, rel) = _oe_data_residual(theta, args)
    data = jnp.where(jnp.all(rel <= _EQUILIBRIUM_TOL), data, jnp.inf)
    return jnp.concatenate([data, args.sqrt_regularisation * theta])


def _levenberg_marquardt(theta0, args, xtol, gtol, max_steps):
    """The package LM on :func:`_oe_lm_residual`: host loop, Nielsen's update of an isotropic damping that
    starts at 1e-3 max(diag(J^T J)).

    A start without converged equilibria is replaced by the linear ROM (zeros)."""
    run = functools.partial(levenberg_marquardt, _oe_lm_residual, args=args, max_steps=max_steps, rtol=1e-15,
                            xtol=xtol, gtol=gtol, patience=1, update="nielsen", scaling="identity",
                            relative_damping=True, loop="host")
    fit = run(jnp.asarray(theta0, float))
    if not bool(jnp.isfinite(fit.initial_cost)):
        fit = run(jnp.zeros(np.shape(theta0)))
    return fit


def fit_static_output_error(model: rom.ModalROM, test: StaticTest, *, terms: Sequence[str] = _TERMS,
                            modes: Optional[Sequence[int]] = None, regularisation: npt.ArrayLike = 0.0, sigma=None,
                            conservative: bool = False, initial=None, rtol: float = 1e-10,
                            atol: float = 1e-12, max_steps: int = 200,
                            optimizer: str = "levenberg-marquardt") -> StaticFit:
    """Output-error estimator: minimise sum(((y_ROM(F_i) - x_i) / sigma)^2) + sum(lambda * theta~^2).

    y_ROM is the equilibrium of the ROM under the test loads (Newton with load
    continuation, implicit-function-theorem derivative); the minimiser is
    the package's Levenberg-Marquardt (``optimizer``).  ``sigma``: measurement standard deviation
    (m; scalar, per measured DOF, a dict or per step).  Without it the misfit is
    relative to each DOF's largest measured displacement and the covariance is
    scaled by the residual variance (like ``scipy.optimize.curve_fit``).
    ``regularisation``: weight of the zero-mean prior on the scaled
    coefficients (scalar or one per coefficient).  ``initial``: scaled start
    (array), "direct" (the direct estimate) or None (zeros = the linear ROM).

    ``optimizer``: "levenberg-marquardt" (default: Nielsen-damped LM driving one
    compiled residual-and-Jacobian function; the Jacobian is the exact forward
    derivative through the implicit equilibrium) or "optimistix"
    (``optimistix.LevenbergMarquardt`` on the same residual).  Both minimise the
    same function; the default is faster on CPU for these small problems (the
    optimistix loop spends ~0.1-0.5 s per step on a loaded 2-core machine).
    Stopping: relative step < ``rtol`` or gradient < ``atol``.
    """
    lin, forces, p, q_scale, par, rows = _prepare(model, test, modes, terms, conservative)
    lam = _regularisation_vector(regularisation, par.size)
    n_data = test.n_steps * len(rows)
    _check_counts(n_data, par.size, lam, "output error")
    sig, absolute = _sigma_matrix(sigma, test)
    meas = jnp.asarray(test.displacement_matrix())
    w = jnp.asarray(1.0 / sig)
    p_j = jnp.asarray(p)
    phi_m = lin.phi[rows]
    sqrt_lam = jnp.asarray(np.sqrt(lam))
    args = _OEArgs(lin.omega, _jnp_or_none(par.map_a), _jnp_or_none(par.map_b), p_j, phi_m, meas, w, sqrt_lam)

    if initial is None:
        theta0 = np.zeros(par.size)
    elif isinstance(initial, str) and initial == "direct":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = fit_static_direct(model, test, terms=terms, modes=modes, regularisation=np.maximum(lam, 1e-12),
                                  conservative=conservative)
        theta0 = d.theta / par.physical_scale
    else:
        theta0 = np.asarray(initial, dtype=float)
        if theta0.shape != (par.size,):
            raise ValueError(f"initial must be 'direct', None or an array of {par.size} scaled coefficients")
    msgs = []
    if optimizer == "optimistix":
        solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
        sol = optx.least_squares(_oe_residual, solver, jnp.asarray(theta0), args, max_steps=max_steps, throw=False)
        theta_s = np.asarray(sol.value)
        ok = sol.result == optx.RESULTS.successful
        result = "successful" if ok else str(sol.result)
        steps = int(sol.stats["num_steps"])
        res_final, jac, _ = eqx.filter_jit(residuals_and_jacobian)(_oe_lm_residual, jnp.asarray(theta_s), args)
    elif optimizer == "levenberg-marquardt":
        fit = _levenberg_marquardt(theta0, args, rtol, atol, max_steps)
        theta_s, ok, steps = np.asarray(fit.theta), bool(fit.converged), int(fit.steps)
        result = "successful" if ok else "max_steps reached"
        res_final, jac = fit.residuals, fit.jacobian
    else:
        raise ValueError(f"optimizer must be 'levenberg-marquardt' or 'optimistix', got {optimizer!r}")
    if not ok:
        msgs.append(f"Levenberg-Marquardt ({optimizer}) stopped with {result} after {steps} steps "
                    f"(max_steps={max_steps}); the coefficients are the last iterate")
    res_final, jac = np.asarray(res_final)[:n_data], np.asarray(jac)[:n_data]  # the data rows, not the prior's
    ident, determined, more = _identifiability(jac, lam, par, test, n_data, "output-error")
    msgs += more
    rss = float(np.sum(np.asarray(res_final) ** 2))
    cov_s = _covariance(jac, lam, rss, n_data, absolute)
    return _finish("output-error", lin, par, theta_s, cov_s, test, forces, rows, lam, ident, msgs,
                   {"result": result, "steps": steps, "optimizer": optimizer, "weighted_rss": rss},
                   {"q_scale": q_scale.tolist(), "sigma_given": bool(absolute), "modes": _kept(model, modes)})


def fit_static(model, test, method: str = "output-error", **kwargs) -> StaticFit:
    """Dispatch to :func:`fit_static_direct` or :func:`fit_static_output_error`."""
    if method == "direct":
        kwargs.pop("sigma", None)
        kwargs.pop("initial", None)
        return fit_static_direct(model, test, **kwargs)
    if method in ("output-error", "output_error"):
        return fit_static_output_error(model, test, **kwargs)
    raise ValueError(f"method must be 'direct' or 'output-error', got {method!r}")
