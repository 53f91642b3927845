"""STEP reference ROM (Muravyov & Rizzi 2003): enforced modal displacements -> a, b.

For a set of modal amplitude vectors q_c (the STEP combinations +-s_j e_j,
+-(s_j e_j +- s_k e_k), +-(s_j e_j + s_k e_k + s_m e_m)), the FE model gives
the modal restoring force F(q_c); the nonlinear part N = F - omega^2 q is
fitted by the quadratic and cubic monomials (least squares over the cases;
the case set determines every coefficient, exactly so for a cubic model).

``condense=True`` (default) enforces only the modal content Phi^T M u = q and
lets every other DOF relax (minimum strain energy under that constraint, the
Lagrange multiplier is the modal force).  Without it (the plain method,
u = Phi q) a cantilever meshed with bending modes alone locks in membrane
stretching and its cubic terms come out far too stiff: the relaxed variant
is what a beam needs when the in-plane modes are not retained.

STAND-IN: built from the synthetic FE model of a virtual article.
"""

from __future__ import annotations

import itertools
import numbers

import jax
import jax.numpy as jnp
import numpy as np

import integrators

from .. import _polynomial as poly
from .._model import ModalROM


def step_cases(scales) -> np.ndarray:
    """(n_cases, l) modal amplitude vectors of the STEP combinations for per-mode amplitudes ``scales``."""
    s = np.asarray(scales, float)
    l = s.size
    e = np.eye(l) * s
    cases = []
    for j in range(l):
        cases += [e[j], -e[j]]
    for j, k in itertools.combinations(range(l), 2):
        cases += [e[j] + e[k], -e[j] - e[k], e[j] - e[k], -e[j] + e[k]]
    for j, k, m in itertools.combinations(range(l), 3):
        cases += [e[j] + e[k] + e[m], -e[j] - e[k] - e[m]]
    return np.stack(cases)


def _kkt_residual(z, problem):
    model, mp, q = problem
    n = mp.shape[0]
    return jnp.concatenate([model.internal_force(z[:n]) - mp @ z[n:], mp.T @ z[:n] - q])


def _kkt_residual_and_jacobian(z, problem):
    model, mp, q = problem
    n = mp.shape[0]
    fint, k = model.force_and_stiffness(z[:n])
    r = jnp.concatenate([fint - mp @ z[n:], mp.T @ z[:n] - q])
    return r, jnp.block([[k, -mp], [mp.T, jnp.zeros((mp.shape[1],) * 2, z.dtype)]])


def _condensed_force(model, mass, phi, q, max_iter=12):
    """Modal force lambda with f_int(u) = M phi lambda and phi^T M u = q (Newton on the KKT system)."""
    n, l = phi.shape
    mp = mass @ phi
    z0 = jnp.concatenate([phi @ q, jnp.zeros(l)])
    sol = integrators.newton_root(_kkt_residual, z0, (model, mp, q),
                                  tol=1e-9 * (1.0 + jnp.linalg.norm(q)), max_steps=max_iter,
                                  residual_and_jacobian=_kkt_residual_and_jacobian)
    z = sol.value
    res = jnp.linalg.norm(_kkt_residual(z, (model, mp, q)))
    return z[n:], res, sol.iterations


def _modal_forces(model, mass, phi, cases, condense):
    if condense:
        lam, res, it = jax.vmap(lambda q: _condensed_force(model, mass, phi, q))(cases)
        return lam, res
    f = jax.vmap(lambda q: phi.T @ model.internal_force(phi @ q))(cases)
    return f, jnp.zeros(cases.shape[0])


_modal_forces_jit = jax.jit(_modal_forces, static_argnums=4)


def step_rom(article, n_modes: int, dofs, zeta: float = 0.02, displacement_scale=None, condense: bool = True,
             modes=None) -> ModalROM:
    """Quadratic + cubic STEP ROM of a virtual article, mass-normalised modes at ``dofs``.

    displacement_scale (m): each mode is enforced at the amplitude that moves
    its largest translation (or rotation x 0.5 m, for torsion modes) by this
    much (default: article meta "step_displacement_scale", else 0.02 m).  ``modes`` picks FE mode indices
    (default the first n_modes).
    """
    dofs = article._check_dofs(dofs, "dofs")
    if not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise ValueError(f"n_modes must be a positive integer, got {n_modes!r}")
    idx = np.arange(n_modes) if modes is None else np.asarray(modes, int)
    if idx.shape != (n_modes,) or len(set(idx.tolist())) != n_modes or idx.min() < 0:
        raise ValueError(f"modes must list {n_modes} distinct FE mode indices, got {modes!r}")
    scale = displacement_scale if displacement_scale is not None else article.meta.get("step_displacement_scale", 0.02)
    if not (isinstance(scale, numbers.Real) and float(scale) > 0):
        raise ValueError(f"displacement_scale must be > 0 m, got {scale!r}")
    omega_all, phi_all = article.modes(int(idx.max()) + 1)
    omega, phi = omega_all[idx], phi_all[:, idx]
    # amplitude: the largest translation, or rotation x rotation_length (torsion modes), reaches the scale
    shape = np.abs(np.asarray(phi)).reshape(-1, 6, n_modes)
    rot_len = float(article.meta.get("step_rotation_length", 0.5))
    amp = scale / np.maximum(shape[:, :3, :].max(axis=(0, 1)), rot_len * shape[:, 3:, :].max(axis=(0, 1)))
    cases = step_cases(amp)
    force, res = _modal_forces_jit(article.model, article.mass_matrix(), phi, jnp.asarray(cases), bool(condense))
    force, res = np.asarray(force), np.asarray(res)
    if not np.all(res <= 1e-6 * (1 + np.abs(force).max())):
        raise RuntimeError(f"STEP: condensed static solve failed for cases {np.flatnonzero(res > 1e-6).tolist()}")
    nonlinear = force - cases * np.asarray(omega) ** 2
    basis = np.concatenate([np.asarray(jax.vmap(lambda q: poly.monomials(q, 2))(cases)),
                            np.asarray(jax.vmap(lambda q: poly.monomials(q, 3))(cases))], axis=1)
    coef, *_ = np.linalg.lstsq(basis, nonlinear, rcond=None)
    nq = poly.n_quadratic(n_modes)
    rows = article.observation_matrix(dofs) @ np.asarray(phi)
    fit = np.abs(basis @ coef - nonlinear).max() / max(np.abs(nonlinear).max(), 1e-30)
    meta = {"source": article.label, "kind": "STEP (Muravyov-Rizzi enforced modal displacements)",
            "condensed": bool(condense), "displacement_scale_m": float(scale), "fe_modes": idx.tolist(),
            "cubic_fit_relative_residual": float(fit)}
    return ModalROM(omega, np.full(n_modes, zeta), rows, dofs, coef[:nq].T, coef[nq:].T, meta=meta)
