"""Small dense Levenberg-Marquardt for few parameters and many residuals (traced: jit/vmap-ready).

One LM for the package: ``fn(theta, args) -> residuals`` (1-D), the Jacobian by
forward mode (one pass carries the primal and the p tangents: p is small, the
residual vector long, e.g. a whole free-run simulation).  Written for ``vmap``
over starting points / problems: no data-dependent Python control flow, the
loop is a ``lax.while_loop`` (lanes that have stopped are frozen).

(``optimistix.LevenbergMarquardt`` does the same job but, batched under vmap on
CPU, ran 5-30x slower for the diagnosis fits.)
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class LeastSquaresResult(NamedTuple):
    """theta: the minimiser; cost: sum r^2 there; converged: the stopping rule held; steps: LM iterations."""

    theta: jax.Array
    cost: jax.Array
    converged: jax.Array
    steps: jax.Array


def residuals_and_jacobian(fn, theta, args):
    """(r, J = dr/dtheta) in one forward-mode pass."""

    def both(x):
        r = fn(x, args)
        return r, r

    J, r = jax.jacfwd(both, has_aux=True)(theta)
    return r, J


def levenberg_marquardt(fn, theta0, args=None, *, max_steps=40, rtol: float = 1e-7, xtol: float = 0.0,
                        gtol: float = 0.0, patience: int = 2, damping0: float = 1e-3, update: str = "marquardt",
                        max_damping: float = 1e10) -> LeastSquaresResult:
    """Minimise sum(fn(theta, args)**2) from ``theta0`` (shape (p,)).

    Step: (J^T J + mu diag(J^T J)) delta = -J^T r (Marquardt scaling).  A step
    is accepted if the cost is finite and lower.  Damping update:
    ``"marquardt"`` divides mu by 3 on acceptance and multiplies it by 4 on
    rejection; ``"nielsen"`` uses the gain ratio rho = actual / predicted
    decrease: mu *= max(1/3, 1 - (2 rho - 1)^3) on acceptance, mu *= nu,
    nu *= 2 on rejection (Nielsen 1999, as in the static and calibration fits).
    Stopping: an accepted step whose relative cost decrease is under ``rtol``
    (or whose largest component is under ``xtol``) is "calm"; the fit stops
    after ``patience`` calm steps in a row, when max|J^T r| <= ``gtol`` (if
    ``gtol`` > 0), when mu exceeds ``max_damping`` (no descent left), or after
    ``max_steps`` (may be traced).  The first three count as converged.  A
    non-finite residual is a rejected step, so ``fn`` may signal "no solution
    here" with inf/NaN (a failed inner solve, say).  Regularisation toward a
    prior: append sqrt(lambda) * (theta - prior) to the residual.
    """
    if update not in ("marquardt", "nielsen"):
        raise ValueError(f"update must be 'marquardt' or 'nielsen', got {update!r}")
    theta0 = jnp.asarray(theta0)
    p = theta0.shape[0]
    nielsen = update == "nielsen"

    def cost_of(th):
        r = fn(th, args)
        return jnp.sum(r**2)

    def cond(state):
        k, calm = state[3], state[4]
        return (k < max_steps) & (calm < patience)

    def body(state):
        th, cost, lam, k, calm, nu = state
        r, J = residuals_and_jacobian(fn, th, args)
        g = J.T @ r
        H = J.T @ J
        d = jnp.diag(H) + 1e-12 * (jnp.trace(H) / p + 1e-300)
        step = -jnp.linalg.solve(H + lam * jnp.diag(d), g)
        th_new = th + step
        cost_new = cost_of(th_new)
        ok = jnp.isfinite(cost_new) & (cost_new < cost)
        rel = jnp.where(ok, (cost - cost_new) / jnp.maximum(cost, 1e-300), 0.0)
        small = rel < rtol
        if xtol > 0:
            small = small | (jnp.max(jnp.abs(step)) < xtol)
        calm = jnp.where(ok & small, calm + 1, jnp.where(ok, 0, calm))
        calm = jnp.where(lam > max_damping, patience, calm)
        if gtol > 0:
            calm = jnp.where(jnp.max(jnp.abs(g)) <= gtol, patience, calm)
            ok = ok & (jnp.max(jnp.abs(g)) > gtol)
        if nielsen:
            predicted = -(2.0 * g @ step + step @ H @ step)
            rho = (cost - cost_new) / jnp.maximum(predicted, 1e-300)
            lam_new = jnp.where(ok, lam * jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), lam * nu)
            nu = jnp.where(ok, 2.0, 2.0 * nu)
        else:
            lam_new = jnp.where(ok, lam / 3.0, lam * 4.0)
        return (jnp.where(ok, th_new, th), jnp.where(ok, cost_new, cost), lam_new, k + 1, calm, nu)

    state = (theta0, cost_of(theta0), jnp.asarray(damping0, theta0.dtype), jnp.asarray(0), jnp.asarray(0),
             jnp.asarray(2.0, theta0.dtype))
    th, cost, _, k, calm, _ = jax.lax.while_loop(cond, body, state)
    return LeastSquaresResult(th, cost, calm >= patience, k)
