"""Physically admissible static identification: a convex potential, the model order from the data, a posterior.

The papers' general form fits a static test with far more coefficients than one load direction and one
measured point determine, and nothing keeps the fitted restoring force stable beyond the test: a ROM
that fits Table 2 of seed 000 to 0.3 mm can have a limit point a few hundred newtons into the other load
direction.  :func:`fit_static_admissible` asks for a model that is physically admissible over a *stated*
range instead:

* **Conservative**: gamma = grad U_nl with U_nl a cubic (+ quartic) polynomial potential in the kept
  modal coordinates (:meth:`rom.ModalROM.from_potential`), so no energy is created.
* **Positive-definite tangent** over a stated range of both load directions: the largest load
  ``admissible_load`` (N, along the pattern of the test's largest load, both signs) defines a box
  |q_r| <= ``box_factor`` x |q_lin,r(admissible_load)| in the kept modal coordinates.  The scaled tangent
  Omega^-1 (Omega^2 + Hess U_nl(q)) Omega^-1 must keep its smallest eigenvalue above ``margin`` on a grid
  over the box (exterior penalty in the least squares), and is checked afterwards on a grid four times
  finer (strictly > 0) together with the equilibria along the load path (all inside the box).  A
  potential whose Hessian is positive definite on a convex box is strictly convex there, so its
  gradient is one-to-one on the box: every load in the range has exactly one equilibrium in it.
* **Model order from the data**: every candidate (the first 1..``max_modes`` modes the test drives,
  ordered by their share of the measured displacement, x potential terms {none (linear), cubic, quartic,
  cubic + quartic}) is fitted by constrained output-error least squares without a prior; a candidate whose
  data Jacobian is rank deficient (coefficients the data do not determine) is *removed* from the
  selection, the others are ranked by AICc (default), BIC or leave-one-load-step-out cross-validation.
  All criterion values are returned.
* **Prior and posterior**: the chosen order is refitted as MAP / Bayesian least squares with a stated
  Gaussian prior on the (scaled) coefficients (:class:`GaussianPrior`; the default's scale says "a
  potential term's force at the test's largest modal amplitude is a priori within +-1x the linear modal
  force there").  Noise: ``noise_std`` (m) if given, else the residual standard deviation of the chosen
  order's fit (stated in the result).  The Laplace posterior N(theta_MAP, (J^T J / s^2 + P)^-1) comes back
  with the model, split into the part from the test scatter (Sigma A Sigma) and from the prior
  (Sigma P Sigma), and is stored in the model file as the top-level ``"posterior"`` field (kept by
  every ``modal-rom/1`` reader in ``meta["extra_fields"]``).

Scaled coefficients (as in :func:`identification.fit_static_output_error`): theta~ = 1 makes the potential
term's force at the test's largest modal amplitude as large as the linear modal force there;
theta_physical = scale x theta~ is the potential coefficient of the named monomial.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Optional, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import rom
from rom import _polynomial as poly
from rom._validity import validity_range

from ._least_squares import residuals_and_jacobian
from ._static_fit import (
    _filled,
    _oe_data_residual,
    _OEArgs,
    _Parameterisation,
    _parameterisation,
    _tangent,
    solve_static,
)
from ._static_test import StaticTest

POSTERIOR_FORMAT = "gaussian-laplace/1"
TERM_SETS = ((), ("quadratic",), ("cubic",), ("quadratic", "cubic"))
"""Candidate force terms: none (linear ROM), quadratic force (cubic potential), cubic force (quartic
potential), both."""
_EQ_TOL = 1e-8


@dataclass(frozen=True)
class GaussianPrior:
    """Independent Gaussian prior on the scaled coefficients theta~ (see the module doc).

    ``mean``, ``std``: scalars or one value per coefficient (in the order of the fit's ``names``);
    ``source``: what the prior says, carried into the results and the model file.
    """

    mean: object = 0.0
    std: object = 1.0
    source: str = ("zero mean, std 1 in scaled units: a potential term's force at the static test's largest "
                   "modal amplitude is a priori within +-1x the linear modal force there")

    def vectors(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        mean = np.broadcast_to(np.asarray(self.mean, float), (n,)).copy()
        std = np.broadcast_to(np.asarray(self.std, float), (n,)).copy()
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std)) and np.all(std > 0)):
            raise ValueError(f"GaussianPrior needs finite means and stds > 0 for {n} coefficients, got "
                             f"mean={self.mean!r}, std={self.std!r}")
        return mean, std


# ----------------------------------------------------------------------------- set-up
@dataclass(frozen=True)
class _Problem:
    """One candidate order on one test: kept modes, parameterisation, data, admissibility grids."""

    lin: rom.ModalROM  # the full linear input model
    kept: tuple[int, ...]  # 0-based modes of lin that carry the potential
    terms: tuple[str, ...]
    par: _Parameterisation  # of the kept modes (conservative)
    p: np.ndarray  # modal loads of the kept modes (n_steps, m)
    rows: np.ndarray  # measured DOF rows
    box: np.ndarray  # half-widths of the admissible box in the kept coordinates (m,)
    n_data: int
    y_other: np.ndarray  # measured-DOF displacement of the other (linear, uncoupled) modes (n_steps, n_measured)

    @property
    def size(self) -> int:
        return self.par.size


def _driven_modes(lin: rom.ModalROM, test: StaticTest, threshold: float) -> list[int]:
    """Modes whose linear share of the measured displacement at the largest load is >= threshold of the
    largest share, ordered by share (largest first)."""
    forces = test.force_matrix(lin.dofs)
    k = int(np.argmax(np.abs(forces).sum(axis=1)))
    phi = np.asarray(lin.phi)
    rows = [lin.dof_index(d) for d in test.measured_dofs]
    q_lin = forces[k] @ phi / np.asarray(lin.omega) ** 2
    share = np.linalg.norm(phi[rows] * q_lin[None, :], axis=0)
    if not share.max() > 0:
        raise ValueError("the static test moves none of the model's modes at the measured DOFs")
    share = share / share.max()
    order = np.argsort(-share)
    return [int(r) for r in order if share[r] >= threshold]


def _problem(lin, test, kept, terms, admissible_load, box_factor) -> _Problem:
    kept = tuple(sorted(int(r) for r in kept))
    idx = np.array(kept)
    forces = test.force_matrix(lin.dofs)
    omega = np.asarray(lin.omega)[idx]
    phi = np.asarray(lin.phi)[:, idx]
    p = forces @ phi
    q_scale = np.max(np.abs(p), axis=0) / omega**2
    q_scale = np.where(q_scale > 1e-6 * q_scale.max(), q_scale, 1e-2 * q_scale.max())
    par = _parameterisation(omega, q_scale, tuple(terms), True)
    k = int(np.argmax(np.abs(forces).sum(axis=1)))
    unit = forces[k] / np.abs(test.load_axis()[k])
    box = box_factor * np.abs(float(admissible_load) * unit @ phi) / omega**2
    box = np.where(box > 1e-9 * box.max(), box, 1e-3 * box.max())  # a mode the load misses still gets a range
    rows = np.array([lin.dof_index(d) for d in test.measured_dofs])
    others = np.array([r for r in range(lin.n_modes) if r not in kept], dtype=int)
    phi_o = np.asarray(lin.phi)[:, others]
    y_other = (forces @ phi_o / np.asarray(lin.omega)[others] ** 2) @ phi_o[rows].T
    return _Problem(lin, kept, tuple(terms), par, p, rows, box, test.n_steps * len(rows), y_other)


def _grid(box: np.ndarray, n_per_axis: int) -> np.ndarray:
    axes = [np.linspace(-h, h, n_per_axis) for h in box]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, box.size)


def _grid_size(m: int, fine: bool) -> int:
    base = {1: 81, 2: 25, 3: 11}.get(m, 7)
    return 4 * base + 1 if fine and m == 1 else (2 * base + 1 if fine else base)


class _Args(eqx.Module):
    oe: _OEArgs
    prior_mean: jax.Array
    prior_precision_sqrt: jax.Array
    grid: jax.Array
    penalty_weight: jax.Array
    margin: jax.Array


def _coefficients(theta, args: _Args):
    l = args.oe.omega.shape[0]
    a = None if args.oe.map_a is None else (args.oe.map_a @ theta).reshape(l, -1)
    b = None if args.oe.map_b is None else (args.oe.map_b @ theta).reshape(l, -1)
    return a, b


def _min_tangent(theta, args: _Args):
    """Smallest eigenvalue of the scaled tangent Omega^-1 K(q) Omega^-1 at each grid point (linear: 1)."""
    a, b = _coefficients(theta, args)
    w = args.oe.omega

    def one(q):
        k = _tangent(q, w, a, b) / (w[:, None] * w[None, :])
        return jnp.linalg.eigvalsh(0.5 * (k + k.T))[0]

    return jax.vmap(one)(args.grid)


def _residual(theta, args: _Args):
    """[data; prior; penalty] and aux (unmasked data, q, relative equilibrium residual, tangent minimum on the
    grid).  Without converged equilibria on the test's branch the data residual is NaN (the trial is rejected);
    the NaN is added, not selected, so the data rows of the Jacobian are those of the data residual either way."""
    data, (q, rel) = _oe_data_residual(theta, args.oe)
    lam = _min_tangent(theta, args)
    masked = data + jnp.where(jnp.all(rel <= _EQ_TOL), 0.0, jnp.nan)
    prior = args.prior_precision_sqrt * (theta - args.prior_mean)
    penalty = args.penalty_weight * jnp.maximum(args.margin - lam, 0.0)
    return jnp.concatenate([masked, prior, penalty]), (data, q, rel, lam)


@eqx.filter_jit
def _residual_and_jacobian(theta, args: _Args):
    """(residual, Jacobian, aux of :func:`_residual`): one compiled function per candidate size serves the
    least-squares iterations and the evaluation at the optimum."""
    return residuals_and_jacobian(_residual, theta, args, has_aux=True)


def _fit_one(theta0, args: _Args):
    """Trust-region least squares (scipy, trf) on the jitted residual and its forward-mode Jacobian: a
    trial without converged equilibria (a non-finite residual) shrinks the trust region."""
    from scipy.optimize import least_squares

    cache: dict = {}

    def both(th):
        key = th.tobytes()
        if key not in cache:
            cache.clear()
            r, j, aux = _residual_and_jacobian(jnp.asarray(th), args)
            cache[key] = (np.asarray(r), np.asarray(j), aux)
        return cache[key]

    # scipy is unannotated: pyright takes jac's type from its default "2-point"
    sol = least_squares(lambda t: both(t)[0], np.asarray(theta0, float),
                        jac=lambda t: both(t)[1],  # pyright: ignore[reportArgumentType]
                        method="trf", xtol=1e-12, ftol=1e-14, gtol=1e-12, max_nfev=400)
    _, j, (data, q, rel, lam) = both(np.asarray(sol.x, float))
    jac = j[: np.asarray(data).size]  # the data rows
    return sol.x, bool(sol.status > 0), int(sol.nfev), np.asarray(data), np.asarray(q), np.asarray(rel), \
        np.asarray(jac), np.asarray(lam)


def _args(prob: _Problem, test: StaticTest, sigma: float, prior_mean, prior_std, constrained: bool, margin: float,
          penalty_weight: float, weights=None) -> _Args:
    idx = np.array(prob.kept)
    lin = prob.lin
    # the modes without nonlinear terms respond linearly and uncoupled: their share is taken off the data
    meas = jnp.asarray(test.displacement_matrix() - prob.y_other)
    w = np.full(meas.shape, 1.0 / sigma) if weights is None else np.asarray(weights)
    # a term set without quadratic (cubic) force terms gets a zero map, not None: the candidate orders of one
    # size then share the compiled residual (zeros add exact zeros to the force and the tangent)
    m, k = len(idx), prob.size
    map_a = np.zeros((m * poly.n_quadratic(m), k)) if prob.par.map_a is None else prob.par.map_a
    map_b = np.zeros((m * poly.n_cubic(m), k)) if prob.par.map_b is None else prob.par.map_b
    # NumPy indexing (exact) before the transfer: jnp gathers would compile op by op per candidate shape
    oe = _OEArgs(jnp.asarray(np.asarray(lin.omega)[idx]), jnp.asarray(map_a), jnp.asarray(map_b),
                 jnp.asarray(prob.p), jnp.asarray(np.asarray(lin.phi)[np.ix_(prob.rows, idx)]), meas, jnp.asarray(w),
                 jnp.asarray(np.zeros(prob.size)))
    prec = np.zeros(prob.size) if prior_std is None else 1.0 / np.asarray(prior_std)
    mean = np.zeros(prob.size) if prior_mean is None else np.asarray(prior_mean)
    grid = _grid(prob.box, _grid_size(len(prob.kept), fine=False))
    return _Args(oe, jnp.asarray(mean), jnp.asarray(prec), jnp.asarray(grid),
                 jnp.asarray(penalty_weight if constrained else 0.0), jnp.asarray(margin))


# ----------------------------------------------------------------------------- model assembly
def _full_monomials(prob: _Problem) -> list[tuple[int, ...]]:
    """The potential monomial of each coefficient, in the full model's (0-based) mode indices."""
    out = []
    for term in prob.terms:
        deg = 3 if term == "quadratic" else 4
        for s in poly.monomial_indices(len(prob.kept), deg):
            out.append(tuple(prob.kept[int(i)] for i in s))
    return out


def potential_model(linear: rom.ModalROM, monomials: Sequence[Sequence[int]], coefficients, meta=None) -> rom.ModalROM:
    """The conservative ROM with U_nl = sum_k coefficients[k] * prod(q[monomials[k]]) (cubic/quartic monomials,
    full-model 0-based mode indices) on the linear part of ``linear``."""
    l = linear.n_modes
    c = np.zeros(poly.n_cubic(l))
    d = np.zeros(poly.n_quartic(l))
    look = {3: {tuple(int(i) for i in s): n for n, s in enumerate(poly.monomial_indices(l, 3))},
            4: {tuple(int(i) for i in s): n for n, s in enumerate(poly.monomial_indices(l, 4))}}
    for mono, value in zip(monomials, np.asarray(coefficients, float)):
        mono = tuple(sorted(int(i) for i in mono))
        if len(mono) not in look or mono not in look[len(mono)]:
            raise ValueError(f"potential monomial {mono} is not a cubic/quartic monomial of {l} modes")
        (c if len(mono) == 3 else d)[look[len(mono)][mono]] += value
    lin = linear.linear()
    meta = dict(lin.meta if meta is None else meta)
    return rom.ModalROM.from_potential(lin.omega, lin.zeta, lin.phi, lin.dofs, c if np.any(c) else None,
                                       d if np.any(d) else None, meta=meta)


def _names(prob: _Problem) -> list[str]:
    return [("c" if len(m) == 3 else "d") + "(" + "*".join(f"q{i + 1}" for i in m) + ")" for m in _full_monomials(prob)]


# ----------------------------------------------------------------------------- checks
@jax.jit
def _tangent_min_on(omega, a, b, q):
    k = jax.vmap(lambda qi: _tangent(qi, omega, a, b))(q) / (omega[:, None] * omega[None, :])
    return jnp.min(jnp.linalg.eigvalsh(0.5 * (k + jnp.swapaxes(k, 1, 2))))


def _tangent_ratio_min(model: rom.ModalROM, kept, box, n_per_axis) -> float:
    """Smallest scaled tangent eigenvalue of ``model`` over a grid of the box in the kept coordinates
    (the other modes at zero: the potential involves only the kept modes)."""
    grid = _grid(np.asarray(box), n_per_axis)
    q = np.zeros((grid.shape[0], model.n_modes))
    q[:, np.array(kept)] = grid
    return float(_tangent_min_on(*_filled(model), jnp.asarray(q)))  # arrays: one compilation per size


def count_equilibria(model: rom.ModalROM, forces, box=None, kept=None, n_starts: int = 7) -> np.ndarray:
    """Number of static equilibria omega^2 q + gamma(q) = phi^T f of ``model`` for each load of ``forces``
    (n, n_dof), N.

    Modes that carry no nonlinear coefficient (in their own row or any monomial) are linear and
    uncoupled: one solution each.  With one nonlinear mode the real roots of its cubic are counted
    exactly; with several, damped Newton from a grid of ``n_starts`` per axis over the box (``box``:
    half-widths in the nonlinear coordinates ``kept``; default 3x the largest load's linear response)
    and the distinct converged roots are counted (a lower bound of the true count).  With ``box``
    only roots inside it count (1-D: also without a box, all real roots)."""
    forces = np.atleast_2d(np.asarray(forces, float))
    w2 = np.asarray(model.omega) ** 2
    a = (
        np.zeros((model.n_modes, poly.n_quadratic(model.n_modes)))
        if model.quadratic is None
        else np.asarray(model.quadratic)
    )
    b = np.zeros((model.n_modes, poly.n_cubic(model.n_modes))) if model.cubic is None else np.asarray(model.cubic)
    if kept is None:
        used = set()
        for deg, coef in ((2, a), (3, b)):
            mono = poly.monomial_indices(model.n_modes, deg)
            for r, n in zip(*np.nonzero(np.abs(coef) > 0)):
                used.add(int(r))
                used.update(int(i) for i in mono[n])
        kept = sorted(used)
    kept = list(kept)
    p = forces @ np.asarray(model.phi)
    if not kept:
        return np.ones(forces.shape[0], int)
    if box is None:
        box = 3.0 * np.max(np.abs(p[:, kept]), axis=0) / w2[kept]
    box = np.asarray(box, float)
    counts = []
    if len(kept) == 1:
        r = kept[0]
        kq = poly.monomial_indices(model.n_modes, 2).tolist().index([r, r])
        kc = poly.monomial_indices(model.n_modes, 3).tolist().index([r, r, r])
        for pi in p[:, r]:
            roots = np.roots([b[r, kc], a[r, kq], w2[r], -pi])
            real = roots[np.abs(roots.imag) <= 1e-9 * (1.0 + np.abs(roots.real))].real
            if box is not None:
                real = real[np.abs(real) <= box[0] * (1 + 1e-12)]
            counts.append(len(np.unique(np.round(real / max(box[0], 1e-300), 9))))
        return np.array(counts)
    starts = _grid(box, n_starts)
    for pi in p:
        found = []
        for q0 in starts:
            q = np.zeros(model.n_modes)
            q[kept] = q0
            q = _newton_numpy(model, q, pi)
            if q is None or np.any(np.abs(q[kept]) > box * (1 + 1e-9)):
                continue
            if not any(np.max(np.abs(q[kept] - f) / box) < 1e-6 for f in found):
                found.append(q[kept])
        counts.append(len(found))
    return np.array(counts)


def _newton_numpy(model, q, p, iterations=60, tol=1e-11):
    w2 = np.asarray(model.omega) ** 2
    for _ in range(iterations):
        qj = jnp.asarray(q)
        r = np.asarray(model.static_force(qj)) - p
        scale = np.max(np.abs(p)) + np.max(w2 * np.abs(q)) + 1e-300
        if np.max(np.abs(r)) <= tol * scale:
            return q
        jac = np.diag(w2) + (np.asarray(model.gamma_jacobian(qj)) if not model.is_linear else 0.0)
        try:
            dq = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            return None
        q = q + dq
        if not np.all(np.isfinite(q)):
            return None
    return None


# ----------------------------------------------------------------------------- result
@dataclass
class AdmissibleFit:
    """Result of :func:`fit_static_admissible`.

    ``model``: the MAP ROM on all modes of the input (potential on ``modes``; meta: ``validity`` (the
    tested range), ``admissible`` (the range with a positive-definite tangent and its checks),
    ``identification.static``, the ``posterior`` top-level field).  ``theta``/``names``: physical
    potential coefficients; ``theta_scaled``, ``covariance_scaled``: the Laplace posterior in scaled
    units, split into ``covariance_data`` (test scatter) + ``covariance_prior``.  ``rms``: RMS
    displacement error of the MAP ROM on the test (m); ``rms_ml``: that of the chosen order's fit
    without the prior.  ``order``: one dict per candidate (modes, terms, k, rss, rms_mm, aicc, bic,
    loo_rms_mm, determined, admissible, chosen).  ``admissible``: the checks of the MAP model.
    """

    model: rom.ModalROM
    modes: tuple[int, ...]
    terms: tuple[str, ...]
    names: tuple[str, ...]
    monomials: list
    scale: np.ndarray
    theta_scaled: np.ndarray
    theta: np.ndarray
    covariance_scaled: np.ndarray
    covariance_data: np.ndarray
    covariance_prior: np.ndarray
    noise_std: float
    noise_source: str
    prior: GaussianPrior
    rms: float
    rms_ml: float
    rms_linear: float
    predicted: np.ndarray
    order: list
    criterion: str
    admissible: dict
    constrained: bool
    test: StaticTest
    box: np.ndarray
    warnings: list = field(default_factory=list)

    def posterior_record(self) -> dict:
        """The JSON-able posterior (top-level ``"posterior"`` of the model file)."""
        mean_p, std_p = self.prior.vectors(len(self.names))
        return {
            "format": POSTERIOR_FORMAT,
            "method": "Laplace (Gauss-Newton) at the MAP of Bayesian output-error least squares",
            "parameterisation": "potential: U_nl(q) = sum_k theta_k prod q[monomials[k]]; theta = scale * theta_scaled",
            "modes": [int(m) for m in self.modes],
            "monomials": [list(m) for m in self.monomials],
            "names": list(self.names),
            "scale": self.scale.tolist(),
            "mean_scaled": self.theta_scaled.tolist(),
            "covariance_scaled": self.covariance_scaled.tolist(),
            "covariance_scaled_from_data": self.covariance_data.tolist(),
            "covariance_scaled_from_prior": self.covariance_prior.tolist(),
            "mean": self.theta.tolist(),
            "prior": {"mean_scaled": mean_p.tolist(), "std_scaled": std_p.tolist(), "source": self.prior.source},
            "noise_std_m": self.noise_std,
            "noise_source": self.noise_source,
            "admissible_box_scaled_modal": self.box.tolist(),
            "source": self.test.label or "static test",
        }

    def sample(self, n: int, seed: int = 0, admissible_only: bool = True):
        """(samples (n_kept, k) of the scaled coefficients, models) from the Laplace posterior; with
        ``admissible_only`` samples whose tangent is not positive definite on the admissible box are
        dropped (a truncated posterior; the kept share is ``len(models) / n``)."""
        return sample_posterior(self.model, n, seed, admissible_only=admissible_only)

    def summary(self) -> dict:
        return {
            "modes": [m + 1 for m in self.modes],
            "terms": list(self.terms),
            "coefficients": dict(zip(self.names, self.theta.tolist())),
            "coefficients_scaled_std": dict(zip(self.names, np.sqrt(np.diag(self.covariance_scaled)).tolist())),
            "rms_mm": 1e3 * self.rms,
            "rms_mm_without_prior": 1e3 * self.rms_ml,
            "rms_mm_linear_rom": 1e3 * self.rms_linear,
            "noise_std_mm": 1e3 * self.noise_std,
            "noise_source": self.noise_source,
            "criterion": self.criterion,
            "order_selection": self.order,
            "prior": self.prior.source,
            "admissible": self.admissible,
            "constrained": self.constrained,
        }


def sample_posterior(model: rom.ModalROM, n: int, seed: int = 0, admissible_only: bool = True):
    """Draws from the ``"posterior"`` field of a model written by :func:`fit_static_admissible` (in the model
    or in ``meta["extra_fields"]`` after loading a file): (scaled samples (n_kept, k), [ModalROM])."""
    rec = (model.meta.get("extra_fields") or {}).get("posterior")
    if not isinstance(rec, dict) or rec.get("format") != POSTERIOR_FORMAT:
        raise ValueError(f"model carries no {POSTERIOR_FORMAT!r} posterior (top-level 'posterior' field); "
                         "identify it with identification.fit_static_admissible")
    mean = np.asarray(rec["mean_scaled"], float)
    cov = np.asarray(rec["covariance_scaled"], float)
    scale = np.asarray(rec["scale"], float)
    rng = np.random.default_rng(seed)
    lchol = np.linalg.cholesky(0.5 * (cov + cov.T) + 1e-300 * np.eye(mean.size))
    draws = mean[None, :] + rng.standard_normal((int(n), mean.size)) @ lchol.T
    kept_draws, models = [], []
    box = np.asarray(rec["admissible_box_scaled_modal"], float)
    for th in draws:
        m = potential_model(model, rec["monomials"], scale * th, meta={})
        if admissible_only and _tangent_ratio_min(m, rec["modes"], box, _grid_size(len(rec["modes"]), True)) <= 0:
            continue
        kept_draws.append(th)
        models.append(m)
    return np.array(kept_draws).reshape(-1, mean.size), models


# ----------------------------------------------------------------------------- the fit
def _information(rss, n, k):
    """AICc and BIC of a Gaussian fit with unknown noise (k fitted coefficients + the noise variance)."""
    kk = k + 1
    base = n * np.log(max(rss, 1e-300) / n)
    aicc = base + 2 * kk + (2 * kk * (kk + 1) / (n - kk - 1) if n - kk - 1 > 0 else np.inf)
    return float(aicc), float(base + kk * np.log(n))


def _rank(jac) -> int:
    if jac.size == 0:
        return 0
    s = np.linalg.svd(np.asarray(jac), compute_uv=False)
    return int(np.sum(s > 1e-8 * s[0])) if s[0] > 0 else 0


def _fit_in_box(prob: _Problem, test, sigma, mean, std, constrained, margin, penalty_weight, admissible_load, theta0,
                max_enlargements: int = 4):
    """Fit; when constrained and the equilibria along +-admissible_load leave the box (a softening fit carries
    the loads further than box_factor x the linear response), double the box and refit (same shapes: no
    recompilation).  Returns (problem, fit outputs)."""
    for _ in range(max_enlargements + 1):
        args = _args(prob, test, sigma, mean, std, constrained, margin, penalty_weight)
        out = _fit_one(theta0, args)
        if not constrained:
            return prob, out, args
        model = potential_model(prob.lin, _full_monomials(prob), prob.par.physical_scale * out[0])
        chk = admissibility_checks(model, test, prob.kept, prob.box, admissible_load, count=False)
        if chk["equilibria_converged"] == chk["n_loads"] and chk["equilibria_inside_box"] == chk["n_loads"]:
            return prob, out, args
        prob = _Problem(prob.lin, prob.kept, prob.terms, prob.par, prob.p, prob.rows, 2.0 * prob.box, prob.n_data,
                        prob.y_other)
    return prob, out, args


def fit_static_admissible(model: rom.ModalROM, test: StaticTest, *, admissible_load: Optional[float] = None,
                          max_modes: int = 2, term_sets: Sequence[Sequence[str]] = TERM_SETS,
                          threshold: float = 1e-3, criterion: str = "aicc", prior: Optional[GaussianPrior] = None,
                          noise_std: Optional[float] = None, constrained: bool = True, margin: float = 0.05,
                          box_factor: float = 2.0, penalty_weight: float = 1e3, cross_validate: bool = True,
                          order: Optional[tuple] = None) -> AdmissibleFit:
    """Admissible static identification (see the module doc).

    ``model``: the linear part (omega, zeta, phi from the modal test; its nonlinear terms are ignored).
    ``admissible_load`` (N): the range of both load directions, along the pattern of the test's largest
    load, over which the tangent must stay positive definite (default: the test's largest load).
    ``max_modes``, ``term_sets``, ``threshold``: the candidate orders (the first 1..max_modes modes whose
    linear share of the measured displacement is >= ``threshold`` of the largest, x the term sets);
    ``order=(n_modes, terms)`` skips the selection.  ``criterion``: "aicc", "bic" or "loo" (leave one load
    step out; needs ``cross_validate``).  ``constrained=False`` drops the tangent constraint (for
    comparison: the same parameterisation fitted freely).  ``margin``: least scaled tangent eigenvalue
    on the grid; ``box_factor``: box half-width / linear response to ``admissible_load``.
    """
    if criterion not in ("aicc", "bic", "loo"):
        raise ValueError(f"criterion must be 'aicc', 'bic' or 'loo', got {criterion!r}")
    if criterion == "loo" and not cross_validate:
        raise ValueError("criterion='loo' needs cross_validate=True")
    if not isinstance(model, rom.ModalROM):
        raise TypeError(f"model must be a rom.ModalROM (linear part from the modal test), got {type(model).__name__}")
    if not isinstance(test, StaticTest):
        raise TypeError(f"test must be an identification.StaticTest, got {type(test).__name__}")
    test.check_dofs(model.dofs)
    lin = model.linear()
    largest = float(np.max(np.abs(test.load_axis())))
    admissible_load = largest if admissible_load is None else float(admissible_load)
    if not admissible_load > 0:
        raise ValueError(f"admissible_load must be > 0 N, got {admissible_load}")
    prior = GaussianPrior() if prior is None else prior
    driven = _driven_modes(lin, test, threshold)
    msgs: list[str] = []
    meas = test.displacement_matrix()
    n = meas.size
    sigma_ref = float(np.max(np.abs(meas))) * 1e-2  # working weight only; the noise is estimated below
    if order is not None:
        candidates = [(int(order[0]), tuple(order[1]))]
    else:
        candidates = [(m, tuple(t)) for m in range(1, min(max_modes, len(driven)) + 1) for t in term_sets]
        candidates = [c for c in candidates if c[0] == 1 or c[1]]  # the linear ROM once
    rows, fitted = [], {}
    for m, terms in candidates:
        kept = driven[:m]
        if not terms:
            prob = _problem(lin, test, kept, ("quadratic",), admissible_load, box_factor)
            y_lin = (test.force_matrix(lin.dofs) @ np.asarray(lin.phi) / np.asarray(lin.omega) ** 2) @ np.asarray(
                lin.phi
            )[prob.rows].T
            rss = float(np.sum((y_lin - meas) ** 2))
            loo = float(np.sqrt(rss / n))
            aicc, bic = _information(rss, n, 0)
            rows.append({"modes": [r + 1 for r in kept], "terms": [], "k": 0, "rss_mm2": 1e6 * rss,
                         "rms_mm": 1e3 * np.sqrt(rss / n), "aicc": aicc, "bic": bic, "loo_rms_mm": 1e3 * loo,
                         "determined": True, "admissible": True, "min_tangent_ratio": 1.0})
            fitted[(m, terms)] = None
            continue
        prob = _problem(lin, test, kept, terms, admissible_load, box_factor)
        theta0 = np.zeros(prob.size)
        prob, (th, conv, steps, data, q, rel, jac, lam), args = _fit_in_box(
            prob, test, sigma_ref, None, None, constrained, margin, penalty_weight, admissible_load, theta0)
        rss = float(np.sum(np.asarray(data) ** 2)) * sigma_ref**2
        rank = _rank(np.asarray(jac))
        ok_eq = bool(np.all(np.asarray(rel) <= _EQ_TOL))
        lam_min = float(np.min(np.asarray(lam)))
        loo = np.nan
        if cross_validate:
            err = []
            for i in range(test.n_steps):
                w = np.full(meas.shape, 1.0 / sigma_ref)
                w[i] = 0.0  # leave load step i out
                th_i = _fit_one(np.asarray(th), eqx.tree_at(lambda x: x.oe.weights, args, jnp.asarray(w)))[0]
                r_i, (_, rel_i) = _oe_data_residual(jnp.asarray(th_i), args.oe)
                ok_i = bool(np.all(np.asarray(rel_i) <= _EQ_TOL))
                err.append(
                    np.asarray(r_i).reshape(meas.shape)[i] * sigma_ref if ok_i else np.full(meas.shape[1], np.inf)
                )
            loo = float(np.sqrt(np.mean(np.square(err))))
        aicc, bic = _information(rss, n, prob.size)
        row = {"modes": [r + 1 for r in kept], "terms": list(terms), "k": prob.size, "rss_mm2": 1e6 * rss,
               "rms_mm": 1e3 * np.sqrt(rss / n), "aicc": aicc, "bic": bic,
               "loo_rms_mm": 1e3 * loo if np.isfinite(loo) else None, "determined": rank == prob.size,
               "rank": rank, "admissible": (lam_min > 0) if constrained else bool(lam_min > 0),
               "min_tangent_ratio": lam_min, "equilibria_converged": ok_eq, "solver_converged": bool(conv),
               "evaluations": int(steps)}
        rows.append(row)
        fitted[(m, terms)] = (prob, np.asarray(th), rss)
    key = {"aicc": "aicc", "bic": "bic", "loo": "loo_rms_mm"}[criterion]
    eligible = [i for i, r in enumerate(rows) if r["determined"] and (r["admissible"] or not constrained)
                and r[key] is not None and np.isfinite(r[key])]
    if not eligible:
        raise RuntimeError("no candidate order is both determined by the data and admissible: "
                           + "; ".join(f"{r['modes']} {r['terms']}: rank {r.get('rank')} of {r['k']}, "
                                       f"min tangent {r['min_tangent_ratio']:.3g}" for r in rows))
    best = min(eligible, key=lambda i: rows[i][key])
    for i, r in enumerate(rows):
        r["chosen"] = i == best
        if not r["determined"]:
            r["note"] = "removed: the data do not determine all its coefficients"
    m_best, terms_best = candidates[best]
    if not terms_best:
        # the linear ROM wins: nothing nonlinear to identify, keep a cubic-potential slot at the prior
        msgs.append("the information criterion prefers the linear ROM; the nonlinear terms are set by the prior "
                    "(mean) and carry its uncertainty")
        terms_best = ("quadratic",)
        prob = _problem(lin, test, driven[:m_best], terms_best, admissible_load, box_factor)
        rss_ml = rows[best]["rss_mm2"] * 1e-6
    else:
        prob, _, rss_ml = fitted[(m_best, terms_best)]
    k_best = rows[best]["k"]
    if noise_std is None:
        sigma = float(np.sqrt(rss_ml / max(n - k_best, 1)))
        noise_source = (f"residual standard deviation of the chosen order's fit without the prior "
                        f"(sqrt(RSS / (n - k)), n = {n}, k = {k_best})")
    else:
        sigma = float(noise_std)
        noise_source = "given (noise_std)"
    if not sigma > 0:
        raise ValueError(f"noise standard deviation must be > 0 m, got {sigma}")
    mean_p, std_p = prior.vectors(prob.size)
    prob, (th, conv, steps, data, q, rel, jac, lam), args = _fit_in_box(
        prob, test, sigma, mean_p, std_p, constrained, margin, penalty_weight, admissible_load, mean_p)
    th = np.asarray(th)
    if not bool(conv):
        msgs.append(f"the MAP least squares stopped after {int(steps)} evaluations without meeting its tolerance")
    if not bool(np.all(np.asarray(rel) <= _EQ_TOL)):
        msgs.append("the MAP ROM has no converged equilibrium at some test load")
    a_inf = np.asarray(jac).T @ np.asarray(jac)  # data information (jac is already weighted by 1/sigma)
    p_inf = np.diag(1.0 / std_p**2)
    cov = np.linalg.inv(a_inf + p_inf)
    cov = 0.5 * (cov + cov.T)
    cov_data, cov_prior = cov @ a_inf @ cov, cov @ p_inf @ cov
    lam_map = np.asarray(lam)
    active = bool(constrained and np.min(lam_map) < margin * 1.01)
    if active:
        msgs.append("the tangent constraint is active at the MAP: the Laplace posterior ignores it; samples "
                    "that violate it are dropped when sampling")
    monomials = _full_monomials(prob)
    names = tuple(_names(prob))
    theta_phys = prob.par.physical_scale * th
    forces = test.force_matrix(lin.dofs)
    out_model = potential_model(lin, monomials, theta_phys)
    q_all, _ = solve_static(out_model, forces, throw=False, return_info=True)
    q_all = np.asarray(q_all)
    pred = q_all @ np.asarray(lin.phi)[prob.rows].T
    rms = float(np.sqrt(np.mean((pred - meas) ** 2)))
    y_lin = (forces @ np.asarray(lin.phi) / np.asarray(lin.omega) ** 2) @ np.asarray(lin.phi)[prob.rows].T
    rms_lin = float(np.sqrt(np.mean((y_lin - meas) ** 2)))
    checks = admissibility_checks(out_model, test, prob.kept, prob.box, admissible_load)
    if constrained and not checks["admissible"]:
        msgs.append(f"the admissibility check after the fit failed: {checks['summary']}")
    fit = AdmissibleFit(out_model, prob.kept, prob.terms, names, monomials, prob.par.physical_scale, th, theta_phys,
                        cov, cov_data, cov_prior, sigma, noise_source, prior, rms, float(np.sqrt(rss_ml / n)),
                        rms_lin, pred, rows, criterion, dict(checks, constraint_active_at_map=active),
                        constrained, test, prob.box, msgs)
    record = {"method": "admissible output error (MAP, Laplace posterior)" if constrained else
              "potential output error without the tangent constraint (MAP)",
              "modes": list(prob.kept), "terms": list(prob.terms), "rms_m": rms, "rms_linear_m": rms_lin,
              "criterion": criterion, "order_selection": rows, "prior": prior.source, "noise_std_m": sigma,
              "source": test.label or "static test"}
    ident_meta = dict(lin.meta.get("identification") or {})
    ident_meta["static"] = record
    extra = dict(lin.meta.get("extra_fields") or {})
    extra["posterior"] = fit.posterior_record()
    fit.model = out_model.with_meta(identification=ident_meta,
                                    validity=validity_range(out_model, q=q_all, forces=forces,
                                                            label=test.label or "static test"),
                                    admissible=fit.admissible, extra_fields=extra)
    for m in msgs:
        warnings.warn(m, UserWarning, stacklevel=2)
    return fit


def admissibility_checks(model: rom.ModalROM, test: StaticTest, kept, box, admissible_load: float,
                         n_loads: int = 41, count: bool = True) -> dict:
    """The after-fit checks: smallest scaled tangent eigenvalue on the fine grid over the box, and the
    equilibria for ``n_loads`` loads in [-admissible_load, +admissible_load] along the pattern of the test's
    largest load (converged by continuation from zero, inside the box, and -- counted -- exactly one)."""
    forces = test.force_matrix(model.dofs)
    k = int(np.argmax(np.abs(forces).sum(axis=1)))
    unit = forces[k] / np.abs(test.load_axis()[k])
    levels = np.linspace(-admissible_load, admissible_load, n_loads)
    path = levels[:, None] * unit[None, :]
    lam_fine = _tangent_ratio_min(model, kept, box, _grid_size(len(kept), fine=True))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        q, info = solve_static(model, path, throw=False, return_info=True)
    q = np.asarray(q)
    conv = np.asarray(info["converged"])
    inside = np.all(np.abs(q[:, list(kept)]) <= np.asarray(box)[None, :] * (1 + 1e-9), axis=1)
    counts = count_equilibria(model, path, box=box, kept=list(kept)) if count else np.ones(n_loads, int)
    ok = bool(lam_fine > 0 and np.all(conv) and np.all(inside) and np.all(counts == 1))
    summary = (f"min scaled tangent eigenvalue on the fine grid {lam_fine:.3g}; equilibria converged at "
               f"{int(conv.sum())}/{n_loads} loads in +-{admissible_load:g} N, inside the box at "
               f"{int(inside.sum())}, exactly one at {int(np.sum(counts == 1))}")
    return {
        "admissible": ok,
        "load_range_n": [-admissible_load, admissible_load],
        "box_scaled_modal": list(map(float, box)),
        "modes": [int(r) for r in kept],
        "min_tangent_ratio_fine_grid": lam_fine,
        "equilibria_converged": int(conv.sum()),
        "equilibria_inside_box": int(inside.sum()),
        "exactly_one_equilibrium": int(np.sum(counts == 1)),
        "n_loads": n_loads,
        "summary": summary,
    }


# ----------------------------------------------------------------------------- propagation to drops
def drop_posterior_intervals(model: rom.ModalROM, cases: dict, settings=None, n_samples: int = 64, seed: int = 0,
                             level: float = 0.95) -> dict:
    """Intervals of the drop peaks propagated from the identification posterior of ``model``.

    ``n_samples`` draws of the coefficients (:func:`sample_posterior`, inadmissible draws dropped) fly
    every case of ``cases`` (name -> ``rom.DropCase``) as ONE batched drop per case
    (``rom.drop_peak_outputs`` with the coefficients on a leading sample axis).  Per case and output
    (peak_tire_force_n, peak_acceleration_g, max_deflection_mm): the central ``level`` interval over the
    samples that succeeded, the failed count (never dropped silently: the interval is then marked as
    taken over the rest), and how much of the output's variance comes from the test scatter and how much
    from the prior -- the split Sigma = Sigma A Sigma + Sigma P Sigma of the Laplace covariance, projected on
    the output's linear sensitivity to the coefficients (a least-squares slope over the samples).
    """
    rec = (model.meta.get("extra_fields") or {}).get("posterior")
    samples, models = sample_posterior(model, n_samples, seed)
    if not models:
        raise RuntimeError("no admissible posterior sample: cannot propagate the posterior")
    assert isinstance(rec, dict)  # sample_posterior raised otherwise
    rig0 = rom.DropRig.from_model(model, warn=False)
    l = model.n_modes
    zeros_a, zeros_b = jnp.zeros((l, poly.n_quadratic(l))), jnp.zeros((l, poly.n_cubic(l)))
    a = jnp.stack([zeros_a if m.quadratic is None else m.quadratic for m in models])
    b = jnp.stack([zeros_b if m.cubic is None else m.cubic for m in models])
    # one polynomial structure for every sample (a term the MAP lacks is a zero array)
    rig0 = rom.DropRig(rig0.omega, rig0.zeta, zeros_a, zeros_b, rig0.wheel_shapes, rig0.rotation_shapes,
                       rig0.participation, rig0.gear_mass, rig0.tire, rig0.extra_forces, rig0.extra_shapes)
    rig = eqx.tree_at(lambda r: (r.quadratic, r.cubic), rig0, (a, b))
    cov_d = np.asarray(rec["covariance_scaled_from_data"], float)
    cov_p = np.asarray(rec["covariance_scaled_from_prior"], float)
    lo_q, hi_q = 50 * (1 - level), 50 * (1 + level)
    out = {"n_samples": int(n_samples), "n_admissible": len(models), "level": level}
    for name, case in cases.items():
        res = rom.drop_peak_outputs(rig, case, settings)
        ok = np.asarray(res["failed"]) == 0
        entry: dict[str, object] = {"n_failed": int(np.sum(~ok))}
        for key, scale in (("peak_tire_force_n", 1.0), ("peak_acceleration_g", 1.0), ("max_deflection_mm", 1e3)):
            src = "max_deflection_m" if key == "max_deflection_mm" else key
            y = np.asarray(res[src], float) * scale
            y_ok, th_ok = y[ok], samples[ok]
            if y_ok.size < 3:
                entry[key] = {"ci": None, "note": "fewer than 3 successful samples"}
                continue
            ci = [float(np.percentile(y_ok, lo_q)), float(np.percentile(y_ok, hi_q))]
            centred = th_ok - th_ok.mean(0)
            g = np.linalg.lstsq(centred, y_ok - y_ok.mean(), rcond=None)[0]
            v_d, v_p = float(g @ cov_d @ g), float(g @ cov_p @ g)
            tot = v_d + v_p
            entry[key] = {"ci": ci, "share_test_scatter": v_d / tot if tot > 0 else None,
                          "share_prior": v_p / tot if tot > 0 else None,
                          "note": "" if entry["n_failed"] == 0 else
                          f"{entry['n_failed']} failed sample(s) excluded: the interval is over the rest"}
        out[name] = entry
    return out
